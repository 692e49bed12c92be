//! The UKF against filterpy's UnscentedKalmanFilter + MerweScaledSigmaPoints
//! (`tests/data/ukf_cv_range_bearing.json`, copied from the shared reference data).

mod common;

use common::{RangeBearing, close, json, matn, vecn};
use mdh_belief::{Ukf, UkfConfig};
use mdh_core::{Updater, rng_from_seed};
use nalgebra::SVector;

const TOL: f64 = 1e-8;

fn assert_close_slice(what: &str, step: usize, got: &[f64], want: &[f64]) {
    assert_eq!(got.len(), want.len());
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            close(*g, *w, TOL),
            "step {step}: {what}[{i}] = {g}, filterpy {w}"
        );
    }
}

#[test]
fn ukf_reproduces_filterpy_every_step() {
    let d = json("ukf_cv_range_bearing.json");
    let model = RangeBearing::from_json(&d);
    let sp = &d["sigma_points"];
    let config = UkfConfig {
        alpha: sp["alpha"].as_f64().unwrap(),
        beta: sp["beta"].as_f64().unwrap(),
        kappa: sp["kappa"].as_f64().unwrap(),
    };
    let ukf = Ukf::<_, 4, 2>::new(model, config).unwrap();
    let mut rng = rng_from_seed(1);
    let mut b = ukf.initial_belief(&mut rng).unwrap();
    let nothing = SVector::<f64, 2>::new(f64::NAN, f64::NAN);
    let steps = d["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 30);
    for (k, st) in steps.iter().enumerate() {
        // The prior: the same update with no measurement block (a pure prediction).
        let prior = ukf.update(&b, &(), &nothing, &mut rng).unwrap();
        assert_eq!(prior.log_marginal_likelihood, 0.0);
        assert_close_slice(
            "prior_mean",
            k,
            prior.belief.mean.as_slice(),
            vecn::<4>(&st["prior_mean"]).as_slice(),
        );
        assert_close_slice(
            "prior_cov",
            k,
            prior.belief.covariance.as_slice(),
            matn::<4, 4>(&st["prior_cov"]).as_slice(),
        );

        let z = vecn::<2>(&st["z"]);
        let up = ukf.update(&b, &(), &z, &mut rng).unwrap();
        assert_eq!(up.recovery, None);
        assert_close_slice(
            "post_mean",
            k,
            up.belief.mean.as_slice(),
            vecn::<4>(&st["post_mean"]).as_slice(),
        );
        assert_close_slice(
            "post_cov",
            k,
            up.belief.covariance.as_slice(),
            matn::<4, 4>(&st["post_cov"]).as_slice(),
        );
        let ll = st["log_likelihood"].as_f64().unwrap();
        assert!(
            close(up.log_marginal_likelihood, ll, TOL),
            "step {k}: ll {} vs {ll}",
            up.log_marginal_likelihood
        );
        // The known part of the state (the step count) is carried by the context.
        assert_eq!(up.belief.context.t, k + 1);
        assert_eq!(up.belief.context.x, up.belief.mean);
        // Expected reward over the sigma points of R = t' (the same for every point).
        assert!((up.expected_reward - (k + 1) as f64).abs() < 1e-9);
        b = up.belief;
    }
}
