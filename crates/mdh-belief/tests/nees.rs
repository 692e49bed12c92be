//! Consistency of the UKF on a nonlinear problem: the normalised estimation error squared (NEES)
//! averaged over 100 seeded runs lies in the 95% chi-square interval.
//!
//! The problem: a constant-velocity target seen by range and bearing that passes behind the
//! sensor's negative x-axis, so the bearing crosses +-pi and the angle hooks (wrapped residual,
//! circular mean) are exercised; the step count rides in the UKF's context.

mod common;

use common::{RangeBearing, chol};
use mdh_belief::{Ukf, UkfConfig};
use mdh_core::{Pomdp, Updater, derive_seed, rng_from_seed};
use nalgebra::{Cholesky, SMatrix, SVector};

const RUNS: usize = 100;
const STEPS: usize = 25;
const N: f64 = 4.0;

/// Chi-square quantile by the Wilson-Hilferty approximation (relative error below 1e-3 for the
/// hundreds of degrees of freedom used here).
fn chi2_quantile(dof: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * dof);
    dof * (1.0 - a + z * a.sqrt()).powi(3)
}

fn model() -> RangeBearing {
    let dt = 1.0;
    let q = 0.01;
    let (a, b, c) = (
        dt * dt * dt * dt / 4.0 * q,
        dt * dt * dt / 2.0 * q,
        dt * dt * q,
    );
    let qm = SMatrix::<f64, 4, 4>::from_row_slice(&[
        a, 0.0, b, 0.0, //
        0.0, a, 0.0, b, //
        b, 0.0, c, 0.0, //
        0.0, b, 0.0, c,
    ]);
    let p0 = SMatrix::<f64, 4, 4>::from_diagonal(&SVector::<f64, 4>::new(1.0, 1.0, 0.04, 0.04));
    let f = SMatrix::<f64, 4, 4>::from_row_slice(&[
        1.0, 0.0, dt, 0.0, //
        0.0, 1.0, 0.0, dt, //
        0.0, 0.0, 1.0, 0.0, //
        0.0, 0.0, 0.0, 1.0,
    ]);
    let r = SMatrix::<f64, 2, 2>::new(0.3 * 0.3, 0.0, 0.0, 0.02 * 0.02);
    RangeBearing {
        f,
        q: qm,
        q_l: chol(&qm),
        r,
        x0: SVector::<f64, 4>::new(-10.0, 4.0, 0.05, -0.35),
        p0,
        p0_l: chol(&p0),
        wrap: true,
    }
}

#[test]
fn ukf_nees_is_chi_square_consistent() {
    let m = model();
    let ukf = Ukf::<_, 4, 2>::new(m.clone(), UkfConfig::default()).unwrap();
    let mut per_step = [0.0; STEPS];
    let mut crossings = 0;
    for run in 0..RUNS {
        let mut rng = rng_from_seed(derive_seed(77, &[run as u64]));
        let mut truth = m.initial_state(&mut rng);
        let mut b = ukf.initial_belief(&mut rng).unwrap();
        let mut crossed = false;
        for (k, nees) in per_step.iter_mut().enumerate() {
            let next = m.transition(&truth, &(), &mut rng);
            let z = m.observation(&truth, &(), &next, &mut rng);
            crossed |= next.x[0] < 0.0 && next.x[1].signum() != truth.x[1].signum();
            truth = next;
            let up = ukf.update(&b, &(), &z, &mut rng).unwrap();
            assert_eq!(up.recovery, None);
            b = up.belief;
            assert_eq!(b.context.t, k + 1);
            let e = truth.x - b.mean;
            let c = Cholesky::new(b.covariance).expect("posterior covariance is PD");
            *nees += e.dot(&c.solve(&e)) / RUNS as f64;
        }
        crossings += usize::from(crossed);
    }
    // Most runs cross the +-pi bearing cut, so the wrapping hooks matter.
    assert!(crossings > RUNS / 2, "{crossings} crossings");
    // Per step, RUNS * mean NEES ~ chi2(RUNS * N); the time average has a smaller spread, so the
    // per-step interval is a conservative bound for it.
    let dof = RUNS as f64 * N;
    let (lo, hi) = (
        chi2_quantile(dof, -1.959_964) / RUNS as f64,
        chi2_quantile(dof, 1.959_964) / RUNS as f64,
    );
    let avg = per_step.iter().sum::<f64>() / STEPS as f64;
    let inside = per_step.iter().filter(|v| (lo..=hi).contains(*v)).count();
    println!(
        "NEES: average {avg:.3} in [{lo:.3}, {hi:.3}]; {inside}/{STEPS} steps inside; per step {per_step:.2?}"
    );
    assert!(
        (lo..=hi).contains(&avg),
        "average NEES {avg} outside [{lo}, {hi}]"
    );
    // 95% per step; allow a few outside for chance.
    assert!(inside >= STEPS * 8 / 10, "{inside}/{STEPS}");
}

/// The same problem without the wrapping hooks breaks at the +-pi cut: the check above is not
/// vacuous.
#[test]
fn without_angle_hooks_the_filter_is_inconsistent() {
    let mut m = model();
    m.wrap = false;
    let ukf = Ukf::<_, 4, 2>::new(m.clone(), UkfConfig::default()).unwrap();
    let mut wrapped = model();
    wrapped.wrap = true;
    let mut total = 0.0;
    for run in 0..RUNS {
        let mut rng = rng_from_seed(derive_seed(77, &[run as u64]));
        let mut truth = wrapped.initial_state(&mut rng);
        let mut b = ukf.initial_belief(&mut rng).unwrap();
        for _ in 0..STEPS {
            let next = wrapped.transition(&truth, &(), &mut rng);
            let z = wrapped.observation(&truth, &(), &next, &mut rng);
            truth = next;
            match ukf.update(&b, &(), &z, &mut rng) {
                Ok(up) => b = up.belief,
                Err(_) => break,
            }
            let e = truth.x - b.mean;
            if let Some(c) = Cholesky::new(b.covariance) {
                total += e.dot(&c.solve(&e));
            }
        }
    }
    let avg = total / (RUNS * STEPS) as f64;
    assert!(avg > 10.0 * N, "unwrapped average NEES {avg}");
}
