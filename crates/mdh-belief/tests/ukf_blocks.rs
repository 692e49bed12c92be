//! Sequential measurement blocks: on a linear model, processing the blocks one after another must
//! equal the joint Kalman update with the stacked measurement, and the log-likelihoods must add
//! up to the joint `ln N(z; H m, H P H^T + R)`; zero blocks is a pure prediction.

use mdh_belief::{Ukf, UkfConfig};
use mdh_core::{Actions, GaussianModel, Pomdp, Updater, rng_from_seed};
use nalgebra::{Cholesky, SMatrix, SVector};
use rand::Rng;
use std::f64::consts::PI;

type V2 = SVector<f64, 2>;
type M2 = SMatrix<f64, 2, 2>;

/// `x' = F x + w`; block 0 measures `x_0` (noise `r[0]`), block 1 measures `x_0 + x_1` (`r[1]`).
/// The observation lists the measured block values in order (0, 1 or 2 of them).
#[derive(Debug, Clone)]
struct TwoBlocks {
    f: M2,
    q: M2,
    r: [f64; 2],
}

const H: [[f64; 2]; 2] = [[1.0, 0.0], [1.0, 1.0]];

impl Pomdp for TwoBlocks {
    type State = V2;
    type Action = ();
    type Observation = Vec<f64>;
    fn discount(&self) -> f64 {
        1.0
    }
    fn is_terminal(&self, _: &V2) -> bool {
        false
    }
    fn initial_state<R: Rng + ?Sized>(&self, _: &mut R) -> V2 {
        V2::zeros()
    }
    fn actions(&self) -> Actions<'_, ()> {
        Actions::Finite(&[()])
    }
    fn transition<R: Rng + ?Sized>(&self, s: &V2, _: &(), _: &mut R) -> V2 {
        self.f * s
    }
    fn observation<R: Rng + ?Sized>(&self, _: &V2, _: &(), _: &V2, _: &mut R) -> Vec<f64> {
        Vec::new()
    }
    fn reward(&self, _: &V2, _: &(), _: &V2) -> f64 {
        0.0
    }
}

impl GaussianModel<2, 1> for TwoBlocks {
    fn initial_gaussian(&self) -> (V2, M2) {
        (V2::new(0.5, -1.0), M2::new(0.4, 0.1, 0.1, 0.3))
    }
    fn initial_context(&self) -> V2 {
        V2::zeros()
    }
    fn state_vector(&self, s: &V2) -> V2 {
        *s
    }
    fn with_state_vector(&self, _: &V2, x: &V2) -> V2 {
        *x
    }
    fn mean_transition(&self, s: &V2, _: &()) -> V2 {
        self.f * s
    }
    fn process_noise(&self, _: &V2, _: &()) -> M2 {
        self.q
    }
    fn measurement_count(&self, _: &(), o: &Vec<f64>) -> usize {
        o.len()
    }
    fn measurement(&self, _: &(), o: &Vec<f64>, k: usize) -> SVector<f64, 1> {
        SVector::<f64, 1>::new(o[k])
    }
    fn measurement_function(&self, sp: &V2, _: &(), _: &Vec<f64>, k: usize) -> SVector<f64, 1> {
        SVector::<f64, 1>::new(H[k][0] * sp[0] + H[k][1] * sp[1])
    }
    fn measurement_noise(&self, _: &(), _: &Vec<f64>, k: usize) -> SMatrix<f64, 1, 1> {
        SMatrix::<f64, 1, 1>::new(self.r[k])
    }
}

#[test]
fn sequential_blocks_equal_the_joint_update() {
    let m = TwoBlocks {
        f: M2::new(1.0, 0.3, -0.2, 0.9),
        q: M2::new(0.05, 0.01, 0.01, 0.08),
        r: [0.2, 0.5],
    };
    let ukf = Ukf::<_, 2, 1>::new(m.clone(), UkfConfig::default()).unwrap();
    let mut rng = rng_from_seed(1);
    let b = ukf.initial_belief(&mut rng).unwrap();
    let (x0, p0) = m.initial_gaussian();
    let xp = m.f * x0;
    let pp = m.f * p0 * m.f.transpose() + m.q;

    // Zero blocks: the prediction, with log-likelihood 0.
    let pred = ukf.update(&b, &(), &Vec::new(), &mut rng).unwrap();
    assert_eq!(pred.log_marginal_likelihood, 0.0);
    assert!((pred.belief.mean - xp).abs().max() < 1e-12);
    assert!((pred.belief.covariance - pp).abs().max() < 1e-12);

    // Two blocks against the joint (stacked) Kalman update.
    let z = V2::new(0.9, -0.4);
    let h = M2::new(H[0][0], H[0][1], H[1][0], H[1][1]);
    let r = M2::new(m.r[0], 0.0, 0.0, m.r[1]);
    let s = h * pp * h.transpose() + r;
    let sc = Cholesky::new(s).unwrap();
    let y = z - h * xp;
    let k = pp * h.transpose() * sc.inverse();
    let mean = xp + k * y;
    let cov = pp - k * s * k.transpose();
    let ll = -0.5 * (y.dot(&sc.solve(&y)) + s.determinant().ln() + 2.0 * (2.0 * PI).ln());
    let up = ukf.update(&b, &(), &vec![z[0], z[1]], &mut rng).unwrap();
    assert!(
        (up.belief.mean - mean).abs().max() < 1e-10,
        "{} vs {mean}",
        up.belief.mean
    );
    assert!((up.belief.covariance - cov).abs().max() < 1e-10);
    assert!(
        (up.log_marginal_likelihood - ll).abs() < 1e-10,
        "{} vs {ll}",
        up.log_marginal_likelihood
    );
    assert_eq!(up.belief.covariance, up.belief.covariance.transpose());
}

#[test]
fn a_non_finite_measurement_is_a_typed_error() {
    let m = TwoBlocks {
        f: M2::identity(),
        q: M2::identity() * 0.1,
        r: [0.2, 0.5],
    };
    let ukf = Ukf::<_, 2, 1>::new(m, UkfConfig::default()).unwrap();
    let mut rng = rng_from_seed(2);
    let b = ukf.initial_belief(&mut rng).unwrap();
    let e = ukf
        .update(&b, &(), &vec![1.0, f64::INFINITY], &mut rng)
        .unwrap_err();
    assert!(
        matches!(e, mdh_core::Error::InvalidParameter { ref field, .. } if field == "measurement"),
        "{e}"
    );
}

#[test]
fn sampling_expectation_and_covariance_repair() {
    let m = TwoBlocks {
        f: M2::identity(),
        q: M2::zeros(),
        r: [0.2, 0.5],
    };
    let ukf = Ukf::<_, 2, 1>::new(m, UkfConfig::default()).unwrap();
    let mut rng = rng_from_seed(3);
    let b = ukf.initial_belief(&mut rng).unwrap();
    // Sigma-point expectations are exact for polynomials of degree 2.
    let (x0, p0) = (b.mean, b.covariance);
    assert!((ukf.expectation(&b, |s| s[0]) - x0[0]).abs() < 1e-12);
    assert!((ukf.expectation(&b, |s| s[0] * s[1]) - (x0[0] * x0[1] + p0[(0, 1)])).abs() < 1e-12);
    // Draws: mean and covariance within a few standard errors.
    let n = 20_000;
    let draws: Vec<V2> = (0..n).map(|_| ukf.sample_state(&b, &mut rng)).collect();
    let mean = draws.iter().fold(V2::zeros(), |a, d| a + d) / n as f64;
    let cov = draws
        .iter()
        .fold(M2::zeros(), |a, d| a + (d - mean) * (d - mean).transpose())
        / n as f64;
    for i in 0..2 {
        assert!((mean[i] - x0[i]).abs() < 4.0 * (p0[(i, i)] / n as f64).sqrt());
        for j in 0..2 {
            assert!((cov[(i, j)] - p0[(i, j)]).abs() < 0.05 * p0[(i, i)].max(p0[(j, j)]));
        }
    }
    // A singular covariance (Q = 0) is repaired with jitter and reported.
    let mut singular = b.clone();
    singular.covariance = M2::new(1.0, 1.0, 1.0, 1.0);
    let up = ukf.update(&singular, &(), &vec![0.3], &mut rng).unwrap();
    assert_eq!(up.recovery, Some(mdh_core::Recovery::CovarianceRepaired));
    assert!(Cholesky::new(up.belief.covariance).is_some());
    // A negative-definite one cannot be repaired by bounded jitter: a typed filter error.
    let mut broken = b;
    broken.covariance = M2::new(-1.0, 0.0, 0.0, -1.0);
    let e = ukf.update(&broken, &(), &vec![0.3], &mut rng).unwrap_err();
    assert!(matches!(e, mdh_core::Error::Filter { .. }), "{e}");
}
