//! Particle filter behaviour with exact answers: weighting, resampling, the marginal likelihood,
//! depletion, sampling, and a one-step comparison with the Kalman filter.

mod common;

use common::{Linear, kalman};
use mdh_belief::{
    DEPLETED_LOG_LIKELIHOOD, ParticleBelief, ParticleFilter, ParticleFilterConfig, mm_pf,
};
use mdh_core::{
    Actions, DecisionRule, Error, HypothesisReward, HypothesisRewardKind, ObservationModel, Pomdp,
    Recovery, Updater, rng_from_seed,
};
use nalgebra::{SMatrix, SVector};
use rand::{Rng, RngExt};

/// Static states (`s' = s`), `ln p(o | s') = -(o - s')^2 / 2`; with `bounded`, `-inf` when
/// `|o - s'| > 1`; `nan_at` makes that one state's log-likelihood NaN (a broken model).
#[derive(Debug, Clone)]
struct Static {
    offset: f64,
    bounded: bool,
    nan_at: Option<f64>,
}

impl Static {
    fn new(offset: f64) -> Self {
        Self {
            offset,
            bounded: false,
            nan_at: None,
        }
    }
    fn ll(&self, s: f64, o: f64) -> f64 {
        if Some(s) == self.nan_at {
            return f64::NAN;
        }
        if self.bounded && (o - s).abs() > 1.0 {
            return f64::NEG_INFINITY;
        }
        -0.5 * (o - s) * (o - s)
    }
}

impl Pomdp for Static {
    type State = f64;
    type Action = ();
    type Observation = f64;
    fn discount(&self) -> f64 {
        0.9
    }
    fn is_terminal(&self, s: &f64) -> bool {
        *s >= 100.0
    }
    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        self.offset + rng.random_range(0..5) as f64
    }
    fn actions(&self) -> Actions<'_, ()> {
        Actions::Finite(&[()])
    }
    fn transition<R: Rng + ?Sized>(&self, s: &f64, _: &(), _: &mut R) -> f64 {
        *s
    }
    fn observation<R: Rng + ?Sized>(&self, _: &f64, _: &(), sp: &f64, _: &mut R) -> f64 {
        *sp
    }
    fn reward(&self, _: &f64, _: &(), sp: &f64) -> f64 {
        *sp
    }
}

impl ObservationModel for Static {
    fn observation_log_likelihood(&self, _: &f64, _: &(), sp: &f64, o: &f64) -> f64 {
        self.ll(*sp, *o)
    }
}

fn cfg(particles: usize, resample_threshold: f64) -> ParticleFilterConfig {
    ParticleFilterConfig {
        particles,
        resample_threshold,
    }
}

fn no_reward() -> HypothesisReward {
    HypothesisReward::new(
        HypothesisRewardKind::None,
        0.0,
        DecisionRule::new(0.2, 30).unwrap(),
    )
    .unwrap()
}

#[test]
fn config_is_validated_with_named_fields() {
    assert_eq!(ParticleFilterConfig::default(), cfg(250, 0.5));
    for (c, field) in [
        (cfg(0, 0.5), "particles"),
        (cfg(10, 1.5), "resample_threshold"),
        (cfg(10, -0.1), "resample_threshold"),
        (cfg(10, f64::NAN), "resample_threshold"),
    ] {
        let e = ParticleFilter::new(Static::new(0.0), c).unwrap_err();
        assert!(
            matches!(e, Error::InvalidParameter { field: ref f, .. } if f == field),
            "{e}"
        );
    }
}

#[test]
fn initial_belief_is_uniform_over_initial_states() {
    let pf = ParticleFilter::new(Static::new(10.0), cfg(100, 0.5)).unwrap();
    let b = pf.initial_belief(&mut rng_from_seed(1)).unwrap();
    assert_eq!(b.len(), 100);
    assert!(b.weights().iter().all(|w| *w == 0.01));
    assert_eq!(b.effective_sample_size(), 100.0);
    assert!(b.particles().iter().all(|s| (10.0..15.0).contains(s)));
}

/// Without resampling, the weights are the normalised product of the likelihoods, and
/// `ln p(o | b)` is the log of the prior-weighted likelihood sum, exactly.
#[test]
fn weights_accumulate_without_resampling() {
    let pf = ParticleFilter::new(Static::new(0.0), cfg(5, 0.0)).unwrap();
    let states = vec![0.0, 1.0, 2.0, 3.0, 4.0];
    let b0 = ParticleFilter::<Static>::belief_from_particles(states.clone());
    let mut rng = rng_from_seed(2);
    let (o1, o2) = (1.2, 2.9);
    let u1 = pf.update(&b0, &(), &o1, &mut rng).unwrap();
    let u2 = pf.update(&u1.belief, &(), &o2, &mut rng).unwrap();
    assert_eq!(u2.belief.particles(), &states[..]);
    let lik = |s: f64, o: f64| (-0.5 * (o - s) * (o - s)).exp();
    let w2: Vec<f64> = states.iter().map(|&s| lik(s, o1) * lik(s, o2)).collect();
    let sum2: f64 = w2.iter().sum();
    for (w, e) in u2.belief.weights().iter().zip(&w2) {
        assert!((w - e / sum2).abs() < 1e-14);
    }
    let ll1 = (states.iter().map(|&s| lik(s, o1)).sum::<f64>() / 5.0).ln();
    assert!((u1.log_marginal_likelihood - ll1).abs() < 1e-14);
    let w1: Vec<f64> = u1.belief.weights().to_vec();
    let ll2 = states
        .iter()
        .zip(&w1)
        .map(|(&s, w)| w * lik(s, o2))
        .sum::<f64>()
        .ln();
    assert!((u2.log_marginal_likelihood - ll2).abs() < 1e-14);
    // Expected reward with the prior weights: sum_j w1_j s_j.
    let er: f64 = states.iter().zip(&w1).map(|(s, w)| s * w).sum();
    assert!((u2.expected_reward - er).abs() < 1e-14);
    assert!(
        (u2.belief.effective_sample_size()
            - 1.0 / w2.iter().map(|w| (w / sum2).powi(2)).sum::<f64>())
        .abs()
            < 1e-12
    );
}

/// Systematic resampling: each particle `j` is drawn `c_j` times with `|c_j - n w_j| < 1`, zero
/// weights never, and the weights are then the new likelihoods alone; without resampling every
/// particle is propagated once.
#[test]
fn systematic_resampling_counts() {
    let pattern = [0.05, 0.0, 0.3, 0.1, 0.0, 0.25, 0.05, 0.05, 0.2, 0.0];
    let n = 1000;
    // Distinct states, so that a posterior particle names its ancestor (the model is static).
    let states: Vec<f64> = (0..n).map(f64::from).collect();
    let weights: Vec<f64> = (0..n).map(|j| pattern[j as usize % 10] / 100.0).collect();
    let big = ParticleBelief::from_weighted(states, weights.clone()).unwrap();
    assert!(big.effective_sample_size() < 0.5 * f64::from(n));
    for (threshold, must_resample) in [(1.0, true), (0.5, true), (0.4, false), (0.0, false)] {
        let pf = ParticleFilter::new(Static::new(0.0), cfg(n as usize, threshold)).unwrap();
        for seed in 0..5 {
            let u = pf
                .update(&big, &(), &4.0, &mut rng_from_seed(seed))
                .unwrap();
            let mut counts = vec![0usize; n as usize];
            for s in u.belief.particles() {
                counts[*s as usize] += 1;
            }
            for (j, (&c, &w)) in counts.iter().zip(&weights).enumerate() {
                if must_resample {
                    let e = w * f64::from(n);
                    assert!(
                        (c as f64 - e).abs() < 1.0 + 1e-9,
                        "threshold {threshold} seed {seed} particle {j}: {c} vs {e}"
                    );
                    if w == 0.0 {
                        assert_eq!(c, 0);
                    }
                } else {
                    assert_eq!(c, 1);
                }
            }
            if must_resample {
                // Uniform prior weights: posterior weights are proportional to the likelihood.
                let (s0, w0) = (u.belief.particles()[0], u.belief.weights()[0]);
                for (s, w) in u.belief.particles().iter().zip(u.belief.weights()) {
                    let ratio = (-0.5 * (4.0 - s).powi(2) + 0.5 * (4.0 - s0).powi(2)).exp();
                    assert!((w / w0 - ratio).abs() < 1e-9 * ratio.max(1.0));
                }
            }
        }
    }
}

#[test]
fn depletion_is_reported_and_recovered_finitely() {
    let mut m = Static::new(0.0);
    m.bounded = true;
    let pf = ParticleFilter::new(m.clone(), cfg(50, 0.5)).unwrap();
    let mut rng = rng_from_seed(4);
    let b = pf.initial_belief(&mut rng).unwrap();
    let u = pf.update(&b, &(), &50.0, &mut rng).unwrap();
    assert_eq!(u.recovery, Some(Recovery::ParticleDepletion));
    assert_eq!(u.log_marginal_likelihood, DEPLETED_LOG_LIKELIHOOD);
    assert!(u.belief.weights().iter().all(|w| w.is_finite()));
    assert!((u.belief.weights().iter().sum::<f64>() - 1.0).abs() < 1e-12);
    // Rule: propagated particles with their prior weights.
    for (a, b) in u.belief.weights().iter().zip(b.weights()) {
        assert!((a - b).abs() < 1e-15);
    }
    assert_eq!(u.belief.particles(), b.particles());

    // In the MM-PF, the hypothesis that cannot explain the data loses, with finite weights.
    let mut far = Static::new(48.0);
    far.bounded = true;
    let mdp = mm_pf(
        vec![m.clone(), far],
        cfg(50, 0.5),
        vec![0.5, 0.5],
        no_reward(),
    )
    .unwrap();
    let jb = mdp.initial_belief(&mut rng).unwrap();
    let (next, info) = mdp.update(&jb, &(), &50.0, &mut rng).unwrap();
    assert_eq!(info.recoveries, vec![(0, Recovery::ParticleDepletion)]);
    assert!(!info.hypothesis_probs_kept);
    let p = next.hypothesis_probs();
    assert!(p[1] > 1.0 - 1e-12 && p[0] >= 0.0);
    assert!(next.log_hypothesis_probs().iter().all(|l| l.is_finite()));

    // Both depleted: the hypothesis weights are unchanged (to the 1e-10 relative precision left
    // after adding DEPLETED_LOG_LIKELIHOOD in log space) and finite.
    let (both, info) = mdp.update(&jb, &(), &1000.0, &mut rng).unwrap();
    assert_eq!(info.recoveries.len(), 2);
    for (a, b) in both.hypothesis_probs().iter().zip([0.5, 0.5]) {
        assert!((a - b).abs() < 1e-9);
    }
}

#[test]
fn nan_log_likelihood_counts_as_zero_weight() {
    let mut m = Static::new(0.0);
    m.nan_at = Some(2.0);
    let pf = ParticleFilter::new(m, cfg(5, 0.0)).unwrap();
    let b = ParticleFilter::<Static>::belief_from_particles(vec![0.0, 1.0, 2.0, 3.0, 4.0]);
    let u = pf.update(&b, &(), &2.0, &mut rng_from_seed(5)).unwrap();
    assert_eq!(u.belief.weights()[2], 0.0);
    assert!(u.belief.weights().iter().all(|w| w.is_finite()));
    assert!(u.log_marginal_likelihood.is_finite());
}

#[test]
fn empty_beliefs_are_typed_errors_not_panics() {
    let pf = ParticleFilter::new(Static::new(7.0), cfg(5, 0.5)).unwrap();
    let empty = ParticleFilter::<Static>::belief_from_particles(Vec::new());
    let e = pf
        .update(&empty, &(), &1.0, &mut rng_from_seed(6))
        .unwrap_err();
    assert!(matches!(e, Error::InvalidParameter { ref field, .. } if field == "belief"));
    let s = pf.sample_state(&empty, &mut rng_from_seed(6));
    assert!((7.0..12.0).contains(&s));
}

#[test]
fn sampling_moments_and_ess_of_a_weighted_belief() {
    let b = ParticleBelief::from_weighted(vec![0.0, 1.0, 2.0], vec![1.0, 2.0, 7.0]).unwrap();
    assert!((b.effective_sample_size() - 1.0 / (0.01 + 0.04 + 0.49)).abs() < 1e-12);
    let (m, c) = b.mean_and_covariance(|s| SVector::<f64, 1>::new(*s));
    assert!((m[0] - 1.6).abs() < 1e-12);
    assert!((c[(0, 0)] - 0.44).abs() < 1e-12);
    let pf = ParticleFilter::new(Static::new(0.0), cfg(3, 0.5)).unwrap();
    assert!((pf.expectation(&b, |s| *s * *s) - 3.0).abs() < 1e-12);
    let mut rng = rng_from_seed(7);
    let draws = 100_000;
    let mut counts = [0usize; 3];
    for _ in 0..draws {
        counts[pf.sample_state(&b, &mut rng) as usize] += 1;
    }
    for (c, p) in counts.iter().zip([0.1, 0.2, 0.7]) {
        let sd = (draws as f64 * p * (1.0 - p)).sqrt();
        assert!(
            (*c as f64 - draws as f64 * p).abs() < 4.0 * sd,
            "{counts:?}"
        );
    }
}

/// One step on a linear-Gaussian model with many particles against the exact Kalman answer.
#[test]
fn one_step_matches_the_kalman_filter() {
    let f = SMatrix::<f64, 2, 2>::new(0.9, 0.5, -0.4, 0.8);
    let q = SMatrix::<f64, 2, 2>::new(0.02, 0.0, 0.0, 0.05);
    let p0 = SMatrix::<f64, 2, 2>::new(0.2, 0.05, 0.05, 0.1);
    let x0 = SVector::<f64, 2>::new(1.0, -0.5);
    let m = Linear::new(f, q, 0.3, x0, p0);
    let n = 20_000;
    let pf = ParticleFilter::new(m.clone(), cfg(n, 0.5)).unwrap();
    let mut rng = rng_from_seed(8);
    let b = pf.initial_belief(&mut rng).unwrap();
    let z = 1.4;
    let u = pf.update(&b, &(), &z, &mut rng).unwrap();
    let (xk, pk, llk) = kalman(&m, &x0, &p0, z);
    let ess = u.belief.effective_sample_size();
    let (mean, cov) = u.belief.mean_and_covariance(|s| *s);
    for i in 0..2 {
        let se = (pk[(i, i)] / ess).sqrt();
        assert!(
            (mean[i] - xk[i]).abs() < 4.0 * se,
            "mean {i}: {} vs {}",
            mean[i],
            xk[i]
        );
        assert!(
            (cov[(i, i)] - pk[(i, i)]).abs() < 0.05 * pk[(i, i)],
            "var {i}"
        );
    }
    // The SIR estimate of ln p(z): relative error of the likelihood ~ 1/sqrt(n).
    assert!(
        (u.log_marginal_likelihood - llk).abs() < 0.03,
        "{} vs {llk}",
        u.log_marginal_likelihood
    );
    // Expected reward E[-x'_0^2] under the prediction: -(m_0^2 + P_00).
    let xp = f * x0;
    let pp = f * p0 * f.transpose() + q;
    let er = -(xp[0] * xp[0] + pp[(0, 0)]);
    assert!(
        (u.expected_reward - er).abs() < 0.03,
        "{} vs {er}",
        u.expected_reward
    );
}

/// The best-explaining particle has a subnormal prior weight: the log-space fallback keeps the
/// posterior and the marginal likelihood exact.
#[test]
fn tiny_prior_weights_of_the_best_particles_are_handled() {
    let pf = ParticleFilter::new(Static::new(0.0), cfg(2, 0.0)).unwrap();
    let tiny = 1e-310; // subnormal
    let b = ParticleBelief::from_weighted(vec![0.0, 40.0], vec![1.0, tiny]).unwrap();
    let u = pf.update(&b, &(), &40.0, &mut rng_from_seed(10)).unwrap();
    assert_eq!(u.recovery, None);
    // ln(1 * e^{-800} + tiny * e^0) with tiny = 1e-310 ~ e^{-713.8}: the second term dominates.
    let l0 = -0.5 * 40.0f64 * 40.0;
    let l1 = tiny.ln();
    let mx = l0.max(l1);
    let exact = mx + ((l0 - mx).exp() + (l1 - mx).exp()).ln();
    assert!(
        (u.log_marginal_likelihood - exact).abs() < 1e-9,
        "{} vs {exact}",
        u.log_marginal_likelihood
    );
    let w1 = 1.0 / (1.0 + (l0 - l1).exp());
    assert!((u.belief.weights()[1] - w1).abs() < 1e-12);
}

/// PFT-DPW's in-tree particle budget: a belief reduced to `n` particles is deterministic, equally
/// weighted, keeps the weighted mean up to the systematic grid's error, and stays at `n`
/// particles through later updates; the joint belief keeps `b_H`, `t` and the decision.
#[test]
fn reduced_beliefs_are_deterministic_and_keep_their_size() {
    use mdh_core::ReduceBelief;
    let pf = ParticleFilter::new(Static::new(0.0), cfg(200, 0.5)).unwrap();
    let mut rng = rng_from_seed(8);
    let b = pf.initial_belief(&mut rng).unwrap();
    // An uneven weighting: one observation at 1.5.
    let b = pf.update(&b, &(), &1.5, &mut rng).unwrap().belief;
    let mean = b.expectation(|s| *s);
    let r = pf.reduce(&b, 20);
    assert_eq!(r.len(), 20);
    assert!(r.weights().iter().all(|w| (w - 0.05).abs() < 1e-15));
    // Systematic resampling: every particle's count is within one of n w_j, so the mean of a
    // state in [0, 5) moves by at most 5 * (number of distinct states) / n.
    assert!((r.expectation(|s| *s) - mean).abs() < 5.0 * 5.0 / 20.0);
    assert_eq!(pf.reduce(&b, 20).particles(), r.particles()); // no random numbers
    assert_eq!(pf.reduce(&b, 500).particles(), b.particles()); // not larger: a clone
    assert_eq!(pf.update(&r, &(), &1.0, &mut rng).unwrap().belief.len(), 20);

    let mdp = mm_pf(
        vec![Static::new(0.0), Static::new(2.0)],
        cfg(200, 0.5),
        vec![0.5, 0.5],
        no_reward(),
    )
    .unwrap();
    let jb = mdp.initial_belief(&mut rng).unwrap();
    let (jb, _) = mdp.update(&jb, &(), &1.5, &mut rng).unwrap();
    let small = mdp.reduced_belief(&jb, 10);
    assert_eq!(small.hypothesis_probs(), jb.hypothesis_probs());
    assert_eq!(small.t(), jb.t());
    assert_eq!(small.decision(), jb.decision());
    assert!(small.beliefs().iter().all(|b| b.len() == 10));
    let (next, _) = mdp.update(&small, &(), &1.0, &mut rng).unwrap();
    assert!(next.beliefs().iter().all(|b| b.len() == 10));
}
