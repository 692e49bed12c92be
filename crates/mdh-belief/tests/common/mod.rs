//! Test models shared by the integration tests: a linear-Gaussian system (exact answers from the
//! Kalman filter) and a constant-velocity target seen by range and bearing.
#![allow(dead_code)]

use mdh_belief::wrap_angle;
use mdh_core::{Actions, GaussianModel, ObservationModel, Pomdp};
use nalgebra::{Cholesky, SMatrix, SVector};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use serde_json::Value;
use std::f64::consts::PI;

/// Reads `tests/data/<name>`.
pub fn json(name: &str) -> Value {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(&path).expect(&path)).expect("valid JSON")
}

/// A JSON array of numbers as a vector.
pub fn vecn<const N: usize>(v: &Value) -> SVector<f64, N> {
    let a = v.as_array().expect("array");
    assert_eq!(a.len(), N);
    SVector::from_fn(|i, _| a[i].as_f64().unwrap())
}

/// A JSON array of rows as a matrix.
pub fn matn<const R: usize, const C: usize>(v: &Value) -> SMatrix<f64, R, C> {
    let rows = v.as_array().expect("array");
    assert_eq!(rows.len(), R);
    SMatrix::from_fn(|i, j| rows[i][j].as_f64().unwrap())
}

/// Draws `L z`, `z ~ N(0, I)`.
pub fn gauss<const N: usize, R: Rng + ?Sized>(
    l: &SMatrix<f64, N, N>,
    rng: &mut R,
) -> SVector<f64, N> {
    l * SVector::<f64, N>::from_fn(|_, _| rng.sample(StandardNormal))
}

/// The lower Cholesky factor (PD input).
pub fn chol<const N: usize>(p: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    Cholesky::new(*p).expect("positive definite").l()
}

/// Relative error for entries of magnitude >= 1, absolute below.
pub fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

/// `x' = F x + w`, `w ~ N(0, Q)`; `o = x'[0] + v`, `v ~ N(0, r)`; reward `-x'[0]^2`.
#[derive(Debug, Clone)]
pub struct Linear {
    pub f: SMatrix<f64, 2, 2>,
    pub q: SMatrix<f64, 2, 2>,
    pub q_l: SMatrix<f64, 2, 2>,
    pub r: f64,
    pub x0: SVector<f64, 2>,
    pub p0: SMatrix<f64, 2, 2>,
    pub p0_l: SMatrix<f64, 2, 2>,
}

impl Linear {
    pub fn new(
        f: SMatrix<f64, 2, 2>,
        q: SMatrix<f64, 2, 2>,
        r: f64,
        x0: SVector<f64, 2>,
        p0: SMatrix<f64, 2, 2>,
    ) -> Self {
        Self {
            f,
            q,
            q_l: chol(&q),
            r,
            x0,
            p0,
            p0_l: chol(&p0),
        }
    }

    /// The three hypotheses of `mm_linear_gaussian.json`.
    pub fn hypotheses(d: &Value) -> Vec<Self> {
        let q = matn::<2, 2>(&d["Q"]);
        let r = d["R"][0][0].as_f64().unwrap();
        let x0 = vecn::<2>(&d["x0"]);
        let p0 = matn::<2, 2>(&d["P0"]);
        d["F"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| Self::new(matn::<2, 2>(f), q, r, x0, p0))
            .collect()
    }
}

impl Pomdp for Linear {
    type State = SVector<f64, 2>;
    type Action = ();
    type Observation = f64;

    fn discount(&self) -> f64 {
        0.95
    }
    fn is_terminal(&self, _: &Self::State) -> bool {
        false
    }
    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> Self::State {
        self.x0 + gauss(&self.p0_l, rng)
    }
    fn actions(&self) -> Actions<'_, ()> {
        Actions::Finite(&[()])
    }
    fn transition<R: Rng + ?Sized>(&self, s: &Self::State, _: &(), rng: &mut R) -> Self::State {
        self.f * s + gauss(&self.q_l, rng)
    }
    fn observation<R: Rng + ?Sized>(
        &self,
        _: &Self::State,
        _: &(),
        sp: &Self::State,
        rng: &mut R,
    ) -> f64 {
        sp[0] + self.r.sqrt() * rng.sample::<f64, _>(StandardNormal)
    }
    fn reward(&self, _: &Self::State, _: &(), sp: &Self::State) -> f64 {
        -sp[0] * sp[0]
    }
}

impl ObservationModel for Linear {
    fn observation_log_likelihood(
        &self,
        _: &Self::State,
        _: &(),
        sp: &Self::State,
        o: &f64,
    ) -> f64 {
        let d = o - sp[0];
        -0.5 * d * d / self.r - 0.5 * (2.0 * PI * self.r).ln()
    }
}

impl GaussianModel<2, 1> for Linear {
    fn initial_gaussian(&self) -> (SVector<f64, 2>, SMatrix<f64, 2, 2>) {
        (self.x0, self.p0)
    }
    fn initial_context(&self) -> Self::State {
        self.x0
    }
    fn state_vector(&self, s: &Self::State) -> SVector<f64, 2> {
        *s
    }
    fn with_state_vector(&self, _: &Self::State, x: &SVector<f64, 2>) -> Self::State {
        *x
    }
    fn mean_transition(&self, s: &Self::State, _: &()) -> Self::State {
        self.f * s
    }
    fn process_noise(&self, _: &Self::State, _: &()) -> SMatrix<f64, 2, 2> {
        self.q
    }
    fn measurement_count(&self, _: &(), o: &f64) -> usize {
        usize::from(!o.is_nan())
    }
    fn measurement(&self, _: &(), o: &f64, _: usize) -> SVector<f64, 1> {
        SVector::<f64, 1>::new(*o)
    }
    fn measurement_function(&self, sp: &Self::State, _: &(), _: &f64, _: usize) -> SVector<f64, 1> {
        SVector::<f64, 1>::new(sp[0])
    }
    fn measurement_noise(&self, _: &(), _: &f64, _: usize) -> SMatrix<f64, 1, 1> {
        SMatrix::<f64, 1, 1>::new(self.r)
    }
}

/// The exact Kalman step for [`Linear`]: returns (mean, cov, log-likelihood).
pub fn kalman(
    m: &Linear,
    x: &SVector<f64, 2>,
    p: &SMatrix<f64, 2, 2>,
    z: f64,
) -> (SVector<f64, 2>, SMatrix<f64, 2, 2>, f64) {
    let xp = m.f * x;
    let pp = m.f * p * m.f.transpose() + m.q;
    let s = pp[(0, 0)] + m.r;
    let k = pp.column(0) / s;
    let y = z - xp[0];
    let ll = -0.5 * (y * y / s + (2.0 * PI * s).ln());
    (xp + k * y, pp - k * k.transpose() * s, ll)
}

/// A state of the range-bearing problem: the target `[x, y, vx, vy]` and the step count (the
/// known part a UKF carries in its context).
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    pub x: SVector<f64, 4>,
    pub t: usize,
}

/// Constant-velocity target, `z = [hypot(x, y), atan2(y, x)] + v`; the bearing residual and mean
/// are wrapped when `wrap` is set.
#[derive(Debug, Clone)]
pub struct RangeBearing {
    pub f: SMatrix<f64, 4, 4>,
    pub q: SMatrix<f64, 4, 4>,
    pub q_l: SMatrix<f64, 4, 4>,
    pub r: SMatrix<f64, 2, 2>,
    pub x0: SVector<f64, 4>,
    pub p0: SMatrix<f64, 4, 4>,
    pub p0_l: SMatrix<f64, 4, 4>,
    pub wrap: bool,
}

impl RangeBearing {
    pub fn from_json(d: &Value) -> Self {
        let q = matn::<4, 4>(&d["Q"]);
        let p0 = matn::<4, 4>(&d["P0"]);
        Self {
            f: matn(&d["F"]),
            q,
            q_l: chol(&q),
            r: matn(&d["R"]),
            x0: vecn(&d["x0"]),
            p0,
            p0_l: chol(&p0),
            wrap: false,
        }
    }

    pub fn h(x: &SVector<f64, 4>) -> SVector<f64, 2> {
        SVector::<f64, 2>::new(x[0].hypot(x[1]), x[1].atan2(x[0]))
    }
}

impl Pomdp for RangeBearing {
    type State = Target;
    type Action = ();
    type Observation = SVector<f64, 2>;

    fn discount(&self) -> f64 {
        0.95
    }
    fn is_terminal(&self, _: &Target) -> bool {
        false
    }
    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> Target {
        Target {
            x: self.x0 + gauss(&self.p0_l, rng),
            t: 0,
        }
    }
    fn actions(&self) -> Actions<'_, ()> {
        Actions::Finite(&[()])
    }
    fn transition<R: Rng + ?Sized>(&self, s: &Target, _: &(), rng: &mut R) -> Target {
        Target {
            x: self.f * s.x + gauss(&self.q_l, rng),
            t: s.t + 1,
        }
    }
    fn observation<R: Rng + ?Sized>(
        &self,
        _: &Target,
        _: &(),
        sp: &Target,
        rng: &mut R,
    ) -> Self::Observation {
        let mut z = Self::h(&sp.x) + gauss(&chol(&self.r), rng);
        if self.wrap {
            z[1] = wrap_angle(z[1]);
        }
        z
    }
    fn reward(&self, _: &Target, _: &(), sp: &Target) -> f64 {
        sp.t as f64
    }
}

impl GaussianModel<4, 2> for RangeBearing {
    fn initial_gaussian(&self) -> (SVector<f64, 4>, SMatrix<f64, 4, 4>) {
        (self.x0, self.p0)
    }
    fn initial_context(&self) -> Target {
        Target { x: self.x0, t: 0 }
    }
    fn state_vector(&self, s: &Target) -> SVector<f64, 4> {
        s.x
    }
    fn with_state_vector(&self, c: &Target, x: &SVector<f64, 4>) -> Target {
        Target { x: *x, t: c.t }
    }
    fn mean_transition(&self, s: &Target, _: &()) -> Target {
        Target {
            x: self.f * s.x,
            t: s.t + 1,
        }
    }
    fn process_noise(&self, _: &Target, _: &()) -> SMatrix<f64, 4, 4> {
        self.q
    }
    /// A NaN range means "nothing measured" (used to read the UKF's prior).
    fn measurement_count(&self, _: &(), o: &Self::Observation) -> usize {
        usize::from(!o[0].is_nan())
    }
    fn measurement(&self, _: &(), o: &Self::Observation, _: usize) -> SVector<f64, 2> {
        *o
    }
    fn measurement_function(
        &self,
        sp: &Target,
        _: &(),
        _: &Self::Observation,
        _: usize,
    ) -> SVector<f64, 2> {
        Self::h(&sp.x)
    }
    fn measurement_noise(&self, _: &(), _: &Self::Observation, _: usize) -> SMatrix<f64, 2, 2> {
        self.r
    }
    fn measurement_residual(
        &self,
        z: &SVector<f64, 2>,
        z_hat: &SVector<f64, 2>,
    ) -> SVector<f64, 2> {
        let mut d = z - z_hat;
        if self.wrap {
            d[1] = wrap_angle(d[1]);
        }
        d
    }
    fn measurement_mean(&self, points: &[SVector<f64, 2>], weights: &[f64]) -> SVector<f64, 2> {
        let (mut range, mut s, mut c) = (0.0, 0.0, 0.0);
        for (p, w) in points.iter().zip(weights) {
            range += w * p[0];
            s += w * p[1].sin();
            c += w * p[1].cos();
        }
        if self.wrap {
            SVector::<f64, 2>::new(range, s.atan2(c))
        } else {
            points
                .iter()
                .zip(weights)
                .fold(SVector::zeros(), |acc, (p, w)| acc + p * *w)
        }
    }
}
