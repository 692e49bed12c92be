//! The UKF per hypothesis on SDA: NEES consistency on the true hypothesis, and the GM-UKF's
//! hypothesis identification under focused tasking versus the nominal plan.

use mdh_belief::{GaussianBelief, Ukf, UkfConfig, gm_ukf};
use mdh_core::{
    DecisionRule, HypothesisReward, HypothesisRewardKind, Pomdp, SimRng, Updater, derive_seed,
    rng_from_seed,
};
use sda::{OOI, Sda, SdaAction, SdaParams, SdaState};

/// Chi-square quantile by the Wilson-Hilferty approximation (accurate to <0.5% for k >= 30).
fn chi2_quantile(k: f64, z: f64) -> f64 {
    let c = 2.0 / (9.0 * k);
    k * (1.0 - c + z * c.sqrt()).powi(3)
}

/// Re-task a sensor that nominally sees the OOI at the measurement time (and is not already on it);
/// otherwise keep the plan.
fn focused(sda: &Sda, t: usize) -> SdaAction {
    (0..sda.sensor_count())
        .find(|&j| sda.nominally_visible(t + 1, j, OOI) && sda.nominal_plan()[t][j] != Some(OOI))
        .map(SdaAction::Retask)
        .unwrap_or(SdaAction::Nominal)
}

fn nees(b: &GaussianBelief<SdaState, 6>, truth: &SdaState) -> f64 {
    let e = truth.x - b.mean;
    let chol = b
        .covariance
        .cholesky()
        .expect("posterior covariance is SPD");
    e.dot(&chol.solve(&e))
}

#[test]
fn ukf_is_nees_consistent_on_the_true_hypothesis() {
    let params = SdaParams::default();
    let hyps = Sda::hypotheses(&params).unwrap();
    let (runs, steps) = (20usize, 40usize);
    let lo = chi2_quantile(6.0 * runs as f64, -1.959_964) / runs as f64;
    let hi = chi2_quantile(6.0 * runs as f64, 1.959_964) / runs as f64;
    for (h, model) in hyps.iter().enumerate() {
        let ukf = Ukf::<Sda, 6, 3>::new(model.clone(), UkfConfig::default()).unwrap();
        let mut sum = vec![0.0; steps];
        let mut measured = 0usize;
        for run in 0..runs {
            let mut rng: SimRng = rng_from_seed(derive_seed(2025, &[h as u64, run as u64]));
            let mut truth = model.initial_state(&mut rng);
            let mut b = ukf.initial_belief(&mut rng).unwrap();
            for (t, acc) in sum.iter_mut().enumerate() {
                let a = focused(model, t);
                let tr = model.step(&truth, &a, &mut rng);
                measured += tr.observation.len();
                let up = ukf.update(&b, &a, &tr.observation, &mut rng).unwrap();
                assert!(up.log_marginal_likelihood.is_finite());
                b = up.belief;
                truth = tr.next_state;
                *acc += nees(&b, &truth);
            }
        }
        assert!(measured > runs * 15, "too few measurements: {measured}");
        let means: Vec<f64> = sum.iter().map(|s| s / runs as f64).collect();
        let inside = means.iter().filter(|&&m| m >= lo && m <= hi).count();
        let overall = means.iter().sum::<f64>() / steps as f64;
        eprintln!(
            "H{h}: {inside}/{steps} steps with mean NEES in [{lo:.2}, {hi:.2}], time-averaged {overall:.2}"
        );
        // per-step average NEES in the 95% band at >= 85% of the steps (5% expected outside), and
        // the time-averaged NEES near its expectation 6
        assert!(
            inside as f64 >= 0.85 * steps as f64,
            "H{h}: only {inside}/{steps} steps in [{lo:.2}, {hi:.2}]: {means:.2?}"
        );
        assert!(
            (4.8..=7.2).contains(&overall),
            "H{h}: mean NEES {overall:.2}"
        );
    }
}

/// Runs the GM-UKF with a tasking policy until the deadline; returns P(true hypothesis) at tau.
fn identify(params: &SdaParams, truth_h: usize, run: u64, focused_tasking: bool) -> f64 {
    let hyps = Sda::hypotheses(params).unwrap();
    let tau = params.deadline_step();
    let rule = DecisionRule::new(1.0 - params.decision_probability, tau).unwrap();
    let reward = HypothesisReward::new(HypothesisRewardKind::None, 0.0, rule).unwrap();
    let n = hyps.len();
    let bmdp = gm_ukf(
        hyps.clone(),
        UkfConfig::default(),
        vec![1.0 / n as f64; n],
        reward,
    )
    .unwrap();
    let model = &hyps[truth_h];
    let mut rng = rng_from_seed(derive_seed(
        77,
        &[truth_h as u64, run, focused_tasking as u64],
    ));
    let mut truth = model.initial_state(&mut rng);
    let mut b = bmdp.initial_belief(&mut rng).unwrap();
    for t in 0..tau {
        let a = if focused_tasking {
            focused(model, t)
        } else {
            SdaAction::Nominal
        };
        let tr = model.step(&truth, &a, &mut rng);
        let (nb, info) = bmdp.update(&b, &a, &tr.observation, &mut rng).unwrap();
        assert!(!info.hypothesis_probs_kept);
        b = nb;
        truth = tr.next_state;
    }
    b.hypothesis_probs()[truth_h]
}

#[test]
fn gm_ukf_identifies_the_hypothesis_better_with_focused_tasking() {
    let runs = 8;
    let table1 = SdaParams::default();
    // the informative-nominal variant (configs/sda-informative-nominal.json)
    let informative = SdaParams {
        nominal_plan: sda::NominalPlanRule::GreedyMaxMin,
        hypothesis_ballistic_coefficients: vec![0.022, 0.55, 5.5],
        ..SdaParams::default()
    };
    let mut mean_focused = [0.0; 3];
    let mut mean_nominal = [0.0; 3];
    let mut mean_informative = [0.0; 3];
    for h in 0..3 {
        for run in 0..runs {
            mean_focused[h] += identify(&table1, h, run, true) / runs as f64;
            mean_nominal[h] += identify(&table1, h, run, false) / runs as f64;
            mean_informative[h] += identify(&informative, h, run, false) / runs as f64;
        }
    }
    eprintln!(
        "P(true) at tau, focused {mean_focused:.3?}, nominal {mean_nominal:.3?}, informative nominal plan {mean_informative:.3?}"
    );
    // Table 1's nominal plan does not look at the OOI before tau: b_H stays at the prior
    for (h, p) in mean_nominal.iter().enumerate() {
        assert!((p - 1.0 / 3.0).abs() < 1e-9, "H{h}");
    }
    // the large panel is unmistakable once the OOI is looked at
    assert!(mean_focused[2] > 0.99 && mean_informative[2] > 0.95);
    // focused tasking identifies the closest pair (no panel / small panel)
    for (h, p) in mean_focused.iter().enumerate().take(2) {
        assert!(*p > 0.6, "H{h}: {p}");
    }
}
