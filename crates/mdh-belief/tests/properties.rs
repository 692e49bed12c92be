//! Property tests: particle weights stay normalised and finite after any update, UKF covariances
//! stay symmetric positive definite, and hypothesis probabilities sum to 1.

mod common;

use common::Linear;
use mdh_belief::{ParticleFilter, ParticleFilterConfig, Ukf, UkfConfig, gm_ukf, mm_pf};
use mdh_core::{DecisionRule, HypothesisReward, HypothesisRewardKind, Updater, rng_from_seed};
use nalgebra::{Cholesky, SMatrix, SVector};
use proptest::prelude::*;

fn linear(f: [f64; 4], q: [f64; 2], r: f64) -> Linear {
    Linear::new(
        SMatrix::<f64, 2, 2>::new(f[0], f[1], f[2], f[3]),
        SMatrix::<f64, 2, 2>::new(q[0], 0.0, 0.0, q[1]),
        r,
        SVector::<f64, 2>::new(1.0, 0.0),
        SMatrix::<f64, 2, 2>::new(0.1, 0.0, 0.0, 0.1),
    )
}

fn reward() -> HypothesisReward {
    HypothesisReward::new(
        HypothesisRewardKind::NegativeEntropy,
        1.0,
        DecisionRule::new(0.1, 30).unwrap(),
    )
    .unwrap()
}

fn observations() -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(
        prop_oneof![-5.0..5.0f64, -1e4..1e4f64, Just(1e150), Just(-1e150)],
        1..8,
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn particle_weights_stay_normalised(
        particles in 1usize..60,
        threshold in 0.0..=1.0f64,
        f in prop::array::uniform4(-1.5..1.5f64),
        q in prop::array::uniform2(1e-8..1.0f64),
        r in 1e-6..10.0f64,
        obs in observations(),
        seed in any::<u64>(),
    ) {
        let pf = ParticleFilter::new(linear(f, q, r), ParticleFilterConfig { particles, resample_threshold: threshold }).unwrap();
        let mut rng = rng_from_seed(seed);
        let mut b = pf.initial_belief(&mut rng).unwrap();
        for o in obs {
            let u = pf.update(&b, &(), &o, &mut rng).unwrap();
            prop_assert!(u.log_marginal_likelihood.is_finite());
            prop_assert!(u.expected_reward.is_finite());
            let w = u.belief.weights();
            prop_assert_eq!(w.len(), particles);
            prop_assert!(w.iter().all(|w| w.is_finite() && *w >= 0.0));
            prop_assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            let ess = u.belief.effective_sample_size();
            prop_assert!(ess >= 1.0 - 1e-9 && ess <= particles as f64 + 1e-9);
            b = u.belief;
        }
    }

    #[test]
    fn ukf_covariance_stays_symmetric_pd(
        f in prop::array::uniform4(-1.5..1.5f64),
        q in prop::array::uniform2(1e-8..1.0f64),
        r in 1e-6..10.0f64,
        alpha in 0.1..1.0f64,
        obs in prop::collection::vec(-1e3..1e3f64, 1..10),
    ) {
        let ukf = Ukf::<_, 2, 1>::new(linear(f, q, r), UkfConfig { alpha, beta: 2.0, kappa: 0.0 }).unwrap();
        let mut rng = rng_from_seed(1);
        let mut b = ukf.initial_belief(&mut rng).unwrap();
        for o in obs {
            let u = ukf.update(&b, &(), &o, &mut rng).unwrap();
            prop_assert!(u.log_marginal_likelihood.is_finite());
            let p = u.belief.covariance;
            prop_assert_eq!(p, p.transpose());
            prop_assert!(Cholesky::new(p).is_some(), "not PD: {}", p);
            prop_assert!(u.belief.mean.iter().all(|v| v.is_finite()));
            b = u.belief;
        }
    }

    #[test]
    fn hypothesis_probabilities_sum_to_one(
        ks in prop::array::uniform3(0.5..1.5f64),
        obs in observations(),
        seed in any::<u64>(),
    ) {
        let models: Vec<Linear> = ks.iter().map(|k| linear([1.0, 0.5, -0.5 * k, 1.0 - 0.05], [1e-3, 4e-3], 0.25)).collect();
        let prior = vec![0.2, 0.3, 0.5];
        let pf = mm_pf(models.clone(), ParticleFilterConfig { particles: 30, resample_threshold: 0.5 }, prior.clone(), reward()).unwrap();
        let ukf = gm_ukf(models, UkfConfig::default(), prior, reward()).unwrap();
        let mut rng = rng_from_seed(seed);
        let mut bp = pf.initial_belief(&mut rng).unwrap();
        let mut bu = ukf.initial_belief(&mut rng).unwrap();
        // Adding a log-likelihood of magnitude L in log space leaves a relative precision of
        // about eps * L in b_H, so the tolerance grows with the largest |ln p(o | H_i)|.
        let tol = |lls: &[f64]| 1e-12 + 16.0 * f64::EPSILON * lls.iter().fold(0.0f64, |m, l| m.max(l.abs()));
        for o in obs {
            let (next_p, info_p) = pf.update(&bp, &(), &o, &mut rng).unwrap();
            let (next_u, info_u) = ukf.update(&bu, &(), &o, &mut rng).unwrap();
            bp = next_p;
            bu = next_u;
            for (p, info) in [(bp.hypothesis_probs(), info_p), (bu.hypothesis_probs(), info_u)] {
                prop_assert!(info.log_marginal_likelihoods.iter().all(|l| l.is_finite()));
                prop_assert!(p.iter().all(|x| x.is_finite() && *x >= 0.0));
                let t = tol(&info.log_marginal_likelihoods);
                prop_assert!((p.iter().sum::<f64>() - 1.0).abs() < t, "{:?} vs tolerance {}", p, t);
            }
        }
    }
}
