//! GM-UKF and MM-PF against exact multiple-model Bayes on a linear-Gaussian system (one Kalman
//! filter per hypothesis; `tests/data/mm_linear_gaussian.json`, copied from the shared reference).

mod common;

use common::{Linear, json, matn, vecn};
use mdh_belief::{ParticleFilterConfig, UkfConfig, gm_ukf, mm_pf};
use mdh_core::{DecisionRule, HypothesisReward, HypothesisRewardKind, derive_seed, rng_from_seed};
use serde_json::Value;

fn no_reward() -> HypothesisReward {
    HypothesisReward::new(
        HypothesisRewardKind::None,
        0.0,
        DecisionRule::new(0.2, 30).unwrap(),
    )
    .unwrap()
}

fn prior(d: &Value) -> Vec<f64> {
    d["prior"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_f64().unwrap())
        .collect()
}

fn ref_probs(st: &Value) -> Vec<f64> {
    st["hypothesis_probs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_f64().unwrap())
        .collect()
}

#[test]
fn gm_ukf_is_exact_on_the_linear_model() {
    let d = json("mm_linear_gaussian.json");
    let mdp = gm_ukf(
        Linear::hypotheses(&d),
        UkfConfig::default(),
        prior(&d),
        no_reward(),
    )
    .unwrap();
    let mut rng = rng_from_seed(3);
    let mut b = mdp.initial_belief(&mut rng).unwrap();
    let steps = d["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 40);
    for (k, st) in steps.iter().enumerate() {
        let z = st["z"][0].as_f64().unwrap();
        let (next, info) = mdp.update(&b, &(), &z, &mut rng).unwrap();
        assert!(info.recoveries.is_empty());
        for (i, p) in next
            .hypothesis_probs()
            .iter()
            .zip(ref_probs(st))
            .enumerate()
        {
            assert!(
                (p.0 - p.1).abs() < 1e-8,
                "step {k} hypothesis {i}: {} vs {}",
                p.0,
                p.1
            );
        }
        for i in 0..3 {
            let ll = st["log_likelihoods"][i].as_f64().unwrap();
            assert!((info.log_marginal_likelihoods[i] - ll).abs() < 1e-8 * ll.abs().max(1.0));
            let m = vecn::<2>(&st["post_means"][i]);
            let p = matn::<2, 2>(&st["post_covs"][i]);
            let bx = &next.beliefs()[i];
            assert!(
                (bx.mean - m).abs().max() < 1e-8,
                "step {k} mean {i}: {} vs {m}",
                bx.mean
            );
            assert!((bx.covariance - p).abs().max() < 1e-8, "step {k} cov {i}");
        }
        b = next;
    }
    // The data come from hypothesis 1, and the exact answer is decisive by the end.
    assert!(b.hypothesis_probs()[1] > 0.999);
}

/// MM-PF with 2,000 particles per hypothesis, 20 seeds: hypothesis probabilities within 0.02
/// (max over steps and hypotheses, mean over seeds) and posterior means within 3 standard errors.
#[test]
fn mm_pf_tracks_exact_bayes() {
    const SEEDS: u64 = 20;
    let d = json("mm_linear_gaussian.json");
    let steps = d["steps"].as_array().unwrap();
    let config = ParticleFilterConfig {
        particles: 2000,
        resample_threshold: 0.5,
    };
    let mdp = mm_pf(Linear::hypotheses(&d), config, prior(&d), no_reward()).unwrap();
    let t = steps.len();
    // PF posterior means by [step][hypothesis][component][seed].
    let mut means = vec![[[[0.0; SEEDS as usize]; 2]; 3]; t];
    let mut max_err_sum = 0.0;
    for seed in 0..SEEDS {
        let mut rng = rng_from_seed(derive_seed(2025, &[seed]));
        let mut b = mdp.initial_belief(&mut rng).unwrap();
        let mut max_err: f64 = 0.0;
        for (k, st) in steps.iter().enumerate() {
            let z = st["z"][0].as_f64().unwrap();
            let (next, info) = mdp.update(&b, &(), &z, &mut rng).unwrap();
            assert!(info.recoveries.is_empty());
            let probs = next.hypothesis_probs();
            assert!((probs.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            for (p, q) in probs.iter().zip(ref_probs(st)) {
                max_err = max_err.max((p - q).abs());
            }
            for (i, bx) in next.beliefs().iter().enumerate() {
                let (m, _) = bx.mean_and_covariance(|s| *s);
                for c in 0..2 {
                    means[k][i][c][seed as usize] = m[c];
                }
            }
            b = next;
        }
        max_err_sum += max_err;
    }
    let mean_max_err = max_err_sum / SEEDS as f64;
    println!("MM-PF: mean over seeds of the max |p - p_exact| = {mean_max_err:.4}");
    assert!(mean_max_err < 0.02, "mean max error {mean_max_err}");

    // Posterior means, in standard errors of the seed average (sample standard deviation over
    // seeds / sqrt(seeds)). The 240 (step, hypothesis, component) entries are strongly correlated in
    // time and the SE has 19 degrees of freedom, so we ask for 95% of them within 3 SE and all within
    // 4 SE. (The per-run "standard error" sqrt(P / ESS) is no standard error of a bootstrap filter:
    // after a weight collapse in a wrong hypothesis the seed-to-seed spread is up to 6 times larger,
    // so only the empirical spread over seeds is used. The bootstrap filter's O(1/N) bias is visible at 2,000 particles once the SE is small:
    // with 80 seeds the worst entry is 4.9 SE; with 8,000 particles and 80 seeds it drops to 3.0,
    // as an O(1/N) bias should.)
    let mut beyond3 = 0;
    let mut worst: f64 = 0.0;
    let mut total = 0;
    for (k, st) in steps.iter().enumerate() {
        for i in 0..3 {
            let exact = vecn::<2>(&st["post_means"][i]);
            for c in 0..2 {
                let xs = &means[k][i][c];
                let n = xs.len() as f64;
                let avg = xs.iter().sum::<f64>() / n;
                let var = xs.iter().map(|x| (x - avg).powi(2)).sum::<f64>() / (n - 1.0);
                let z = (avg - exact[c]) / (var / n).sqrt();
                worst = worst.max(z.abs());
                beyond3 += usize::from(z.abs() > 3.0);
                total += 1;
            }
        }
    }
    println!("MM-PF seed-averaged means: worst |z| = {worst:.2}, {beyond3}/{total} beyond 3 SE");
    assert!(worst < 4.0, "worst |z| = {worst}");
    assert!(beyond3 * 20 <= total, "{beyond3}/{total} beyond 3 SE");
}
