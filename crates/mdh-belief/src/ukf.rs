//! The unscented Kalman filter over a [`KalmanModel`] (every [`GaussianModel`] is one).
//!
//! Scaled sigma points (Wan & van der Merwe): with `n = N`, `lambda = alpha^2 (n + kappa) - n`,
//! the `2n + 1` points are `m`, `m + c L_i`, `m - c L_i` for the columns `L_i` of the lower
//! Cholesky factor of `P` and `c = sqrt(n + lambda)` (so `c L` is the lower factor of
//! `(n + lambda) P`), with weights `Wm_0 = lambda / (n + lambda)`,
//! `Wc_0 = Wm_0 + 1 - alpha^2 + beta`, `Wm_i = Wc_i = 1 / (2 (n + lambda))`.
//!
//! One update: the sigma points of the prior go through the noise-free transition, their
//! unscented mean and covariance plus `Q` is the prediction; then each measurement block `k` of
//! the observation is processed in turn with sigma points *redrawn* from the current mean and
//! covariance (as filterpy does before its update), the innovation covariance `S`, the cross
//! covariance, the gain from a Cholesky solve of `S` (never an explicit inverse), and
//! `ln N(y; 0, S)` from the same factor. The log-likelihood of the observation is the sum over the
//! blocks (zero blocks: a pure prediction with log-likelihood 0). Covariances are symmetrised
//! after every step. The update's expected reward is `sum_i Wm_i reward(X_i, a, f(X_i))`
//! over the prior's sigma points `X_i` and their noise-free transitions.
//!
//! **Positive definiteness.** When a Cholesky factorisation fails, the filter adds diagonal jitter
//! `eps I`, starting at `eps = 1e-10 * max(mean |diag|, 1e-300)` and growing tenfold for at most
//! [`MAX_JITTER_RETRIES`] retries; the jittered matrix replaces the original (so the reported
//! covariance is the one used) and the update reports [`Recovery::CovarianceRepaired`]. If every
//! retry fails, or a covariance holds a non-finite entry, the update returns [`Error::Filter`].
//!
//! **No allocation.** Sigma points live on the stack: `2N + 1` cannot be an array length on
//! stable Rust, so a set of points is a `[[SVector<f64, D>; N]; 3]`, whose flattened slice (`3N`
//! points, `3N >= 2N + 1`) is cut to its first `2N + 1` entries; the contiguous slice is what the
//! model's `state_mean` / `measurement_mean` hooks receive.

use mdh_core::{ActionOf, Error, GaussianModel, ObservationOf, Recovery, Result, StateOf};
use mdh_core::{Filter, FilterStep, KalmanModel, Update, Updater};
use nalgebra::{Cholesky, SMatrix, SVector};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use std::f64::consts::{PI, TAU};

/// At most this many diagonal-jitter retries (tenfold growth each) repair a covariance that is not
/// positive definite before the update fails with [`Error::Filter`].
pub const MAX_JITTER_RETRIES: usize = 8;

/// Wraps an angle to `(-pi, pi]` (for the residual and mean hooks of angular measurements or
/// states). Non-finite input gives NaN.
///
/// ```
/// use mdh_belief::wrap_angle;
/// use std::f64::consts::PI;
/// assert_eq!(wrap_angle(PI), PI);
/// assert!((wrap_angle(1.5 * PI) + 0.5 * PI).abs() < 1e-15);
/// ```
pub fn wrap_angle(a: f64) -> f64 {
    let r = a.rem_euclid(TAU);
    if r > PI { r - TAU } else { r }
}

/// How a [`Ukf`] computes the covariance after a measurement block. `H = C^T P^-1` below is the
/// statistical linearisation of `h` (`C` the cross covariance, `P` the predicted covariance),
/// exact for a linear `h`; all four forms agree for a linear `h` up to rounding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CovarianceUpdate {
    /// `P - K S K^T` (filterpy's): exact for the unscented transform, but it cancels when `R`
    /// is tiny against `P` (absolute error about `eps |P|`: `R = 1e-200` leaves the jitter floor
    /// or a covariance no jitter repairs).
    Standard,
    /// The Joseph form `(I - K H) P (I - K H)^T + K R K^T`: positive semi-definite by
    /// construction and never below `K R K^T`; its error is about `eps^2 |P|`. For a nonlinear
    /// `h` it leaves out the sigma points' nonlinearity term of `S`.
    Joseph,
    /// The information form `(P^-1 + H^T R^-1 H)^-1`: relative accuracy whatever `R / P`
    /// (`R = 1e-200` gives `P R / (P + R)` to rounding); needs `R` positive definite (else it
    /// falls back to `Joseph`). Same nonlinearity caveat as `Joseph`.
    Information,
    /// `Standard`, switched to `Information` for a block whose standard result cancelled (some
    /// variance below `sqrt(eps)` times its predicted value, or not positive). Bit-identical to
    /// `Standard` whenever no block cancels. The default: filterpy's results where they are
    /// accurate, the information form where they are not.
    #[default]
    Auto,
}

/// Relative variance below which [`CovarianceUpdate::Auto`] treats the standard update as
/// cancelled: `sqrt(f64::EPSILON)`, where half the significant digits are lost.
const CANCELLATION: f64 = 1.490_116_119_384_765_6e-8;

/// Sigma-point parameters of a [`Ukf`].
///
/// With the `serde` feature it (de)serialises with these field names (all required, unknown
/// fields rejected), so experiment configs embed it as it is.
///
/// ```
/// use mdh_belief::UkfConfig;
/// let cfg = UkfConfig::default(); // alpha 1, beta 2, kappa 0
/// assert!(cfg.validate(6).is_ok());
/// // kappa must keep n + kappa > 0 for the state dimension n.
/// assert!(UkfConfig { kappa: -6.0, ..cfg }.validate(6).is_err());
/// assert!(UkfConfig { alpha: 1.5, ..cfg }.validate(6).is_err());
/// ```
///
/// With `serde`, omitted fields take the [`Default`] values, as every other config block does.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct UkfConfig {
    /// Spread of the sigma points around the mean, in `(0, 1]`.
    pub alpha: f64,
    /// Prior knowledge of the distribution (2 is optimal for a Gaussian), `>= 0`.
    pub beta: f64,
    /// Secondary scaling; `n + kappa > 0` is required.
    pub kappa: f64,
}

impl Default for UkfConfig {
    /// `alpha = 1, beta = 2, kappa = 0`: `lambda = 0`, so the central mean weight is 0 and every
    /// covariance weight is non-negative (`Wc_0 = 2`); the unscented covariance is then positive
    /// semi-definite by construction and sigma-point expectations are convex combinations, which
    /// the classic `alpha = 1e-3` (central weight near `-10^6`) does not give. (The filterpy
    /// reference test uses `alpha = 0.5, beta = 2, kappa = 0`.)
    fn default() -> Self {
        Self {
            alpha: 1.0,
            beta: 2.0,
            kappa: 0.0,
        }
    }
}

impl UkfConfig {
    /// Checks the parameters for a state of dimension `n`: `alpha` in `(0, 1]` (the scaled
    /// unscented transform's range), `beta` finite and `>= 0` (a negative `beta` subtracts
    /// spread from the covariance), `kappa` finite with `n + kappa > 0`.
    pub fn validate(&self, n: usize) -> Result<()> {
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return Err(Error::invalid("alpha", self.alpha, "must lie in (0, 1]"));
        }
        if !(self.beta.is_finite() && self.beta >= 0.0) {
            return Err(Error::invalid("beta", self.beta, "must be finite and >= 0"));
        }
        if !(self.kappa.is_finite() && n as f64 + self.kappa > 0.0) {
            return Err(Error::invalid(
                "kappa",
                self.kappa,
                format!("must be finite with n + kappa > 0 (n = {n})"),
            ));
        }
        Ok(())
    }
}

/// A Gaussian belief over the filtered part `x in R^N` of the state, with the known part carried
/// in `context`.
///
/// A belief made by a [`Ukf`] update also keeps the lower Cholesky factor the update computed of
/// its covariance, so that the next update, a draw or an expectation does not factorise the same
/// matrix again. The factor is used only while `covariance` holds exactly the bits it was computed
/// from: a caller that changes the public field gets a fresh factorisation. Equality compares the
/// mean, covariance and context only.
#[derive(Debug, Clone)]
pub struct GaussianBelief<S, const N: usize> {
    /// Mean of `x`.
    pub mean: SVector<f64, N>,
    /// Covariance of `x` (symmetric positive definite).
    pub covariance: SMatrix<f64, N, N>,
    /// A state holding the known part of the state (and, after an update, `mean` as its filtered
    /// part).
    pub context: S,
    factor: Option<StoredFactor<N>>,
}

/// A lower Cholesky factor and the (symmetric) matrix it factorises.
#[derive(Debug, Clone, Copy)]
struct StoredFactor<const N: usize> {
    matrix: SMatrix<f64, N, N>,
    lower: SMatrix<f64, N, N>,
}

impl<S: PartialEq, const N: usize> PartialEq for GaussianBelief<S, N> {
    fn eq(&self, other: &Self) -> bool {
        self.mean == other.mean
            && self.covariance == other.covariance
            && self.context == other.context
    }
}

impl<S, const N: usize> GaussianBelief<S, N> {
    /// A belief from its mean, covariance and context (factorised when first used).
    pub fn new(mean: SVector<f64, N>, covariance: SMatrix<f64, N, N>, context: S) -> Self {
        Self {
            mean,
            covariance,
            context,
            factor: None,
        }
    }

    /// The lower Cholesky factor of the symmetrised covariance `p` with the documented jitter
    /// recovery (`p` replaced by the jittered matrix when one was needed): the stored factor when
    /// `p` has exactly the bits of the matrix it factorises (which a factorisation of `p` would
    /// factorise at the first try, with the same result), else a new factorisation.
    fn lower_factor(
        &self,
        p: &mut SMatrix<f64, N, N>,
        what: &str,
        repaired: &mut bool,
    ) -> Result<SMatrix<f64, N, N>> {
        if let Some(f) = &self.factor {
            let same = p
                .as_slice()
                .iter()
                .zip(f.matrix.as_slice())
                .fold(true, |ok, (a, b)| ok & (a.to_bits() == b.to_bits()));
            if same {
                return Ok(f.lower);
            }
        }
        Ok(cholesky_repaired(p, what, repaired)?.l())
    }
}

/// `2N + 1` points of dimension `D` on the stack; see the module documentation.
type Points<const D: usize, const N: usize> = [[SVector<f64, D>; N]; 3];
/// One weight per sigma point (the tail beyond `2N + 1` is zero and unused).
type Weights<const N: usize> = [[f64; N]; 3];

/// An unscented Kalman filter for the POMDP `P`, filtering `x in R^N` with measurement blocks in
/// `R^M` (see the module documentation).
///
/// # Example: constant velocity, position measured
///
/// ```
/// use mdh_belief::prelude::*;
///
/// /// `x = [position, velocity]`, `x' = F x + w`; `z = position + v`.
/// struct Cv { r: f64 }
///
/// impl KalmanModel<2, 1> for Cv {
///     type Context = ();
///     type Action = ();
///     type Observation = f64;
///     fn prior(&self) -> (SVector<f64, 2>, SMatrix<f64, 2, 2>, ()) {
///         (SVector::<f64, 2>::zeros(), SMatrix::<f64, 2, 2>::identity(), ())
///     }
///     fn fx(&self, _: &(), x: &SVector<f64, 2>, _: &()) -> SVector<f64, 2> {
///         SVector::<f64, 2>::new(x[0] + x[1], x[1])
///     }
///     fn next_context(&self, _: &(), _: &SVector<f64, 2>, _: &()) {}
///     fn q(&self, _: &(), _: &SVector<f64, 2>, _: &()) -> SMatrix<f64, 2, 2> {
///         SMatrix::<f64, 2, 2>::identity() * 0.01
///     }
///     fn z_count(&self, _: &(), _: &f64) -> usize { 1 }
///     fn z(&self, _: &(), z: &f64, _: usize) -> SVector<f64, 1> { SVector::<f64, 1>::new(*z) }
///     fn hx(&self, _: &(), x: &SVector<f64, 2>, _: &(), _: &f64, _: usize) -> SVector<f64, 1> {
///         SVector::<f64, 1>::new(x[0])
///     }
///     fn r(&self, _: &(), _: &f64, _: usize) -> SMatrix<f64, 1, 1> {
///         SMatrix::<f64, 1, 1>::new(self.r)
///     }
/// }
///
/// let ukf = Ukf::new(Cv { r: 0.25 }, UkfConfig::default())?;
/// let mut rng = rng_from_seed(0);
/// let b0 = ukf.init(&mut rng)?;
/// // The prediction is the Kalman one, F P F^T + Q (the UT is exact on a linear model).
/// let p = ukf.predict(&b0, &(), &mut rng)?;
/// assert!((p.covariance[(0, 0)] - 2.01).abs() < 1e-12);
/// let step = ukf.step(&b0, &(), &1.0, &mut rng)?;
/// // ln N(1; 0, 2.01 + 0.25), the innovation likelihood.
/// let s: f64 = 2.26;
/// let expected = -0.5 * (1.0 / s + (2.0 * std::f64::consts::PI * s).ln());
/// assert!((step.log_marginal_likelihood - expected).abs() < 1e-12);
///
/// // A measurement far more precise than the prior: pick a covariance update that cannot cancel.
/// let precise = Ukf::new(Cv { r: 1e-200 }, UkfConfig::default())?
///     .with_covariance_update(CovarianceUpdate::Auto);
/// let b = precise.step(&b0, &(), &1.0, &mut rng)?.belief;
/// assert!((b.covariance[(0, 0)] / 1e-200 - 1.0).abs() < 1e-6);
/// # Ok::<(), mdh_core::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct Ukf<P, const N: usize, const M: usize> {
    model: P,
    config: UkfConfig,
    covariance_update: CovarianceUpdate,
    /// `sqrt(n + lambda)`.
    gamma: f64,
    wm: Weights<N>,
    wc: Weights<N>,
}

impl<P, const N: usize, const M: usize> Ukf<P, N, M> {
    /// A filter for `model`; fails with [`Error::InvalidParameter`] naming `alpha`, `beta` or
    /// `kappa` when the configuration is out of range (and `N` or `M` is 0: `dimension`).
    pub fn new(model: P, config: UkfConfig) -> Result<Self> {
        if N == 0 || M == 0 {
            return Err(Error::invalid(
                "dimension",
                format!("N = {N}, M = {M}"),
                "the state and measurement dimensions must be at least 1",
            ));
        }
        config.validate(N)?;
        let n = N as f64;
        let c = config.alpha * config.alpha * (n + config.kappa);
        let lambda = c - n;
        let mut wm = [[0.0; N]; 3];
        let mut wc = [[0.0; N]; 3];
        {
            let (wm, wc) = (wm.as_flattened_mut(), wc.as_flattened_mut());
            for i in 1..=2 * N {
                wm[i] = 0.5 / c;
                wc[i] = 0.5 / c;
            }
            wm[0] = lambda / c;
            wc[0] = lambda / c + 1.0 - config.alpha * config.alpha + config.beta;
        }
        Ok(Self {
            model,
            config,
            covariance_update: CovarianceUpdate::default(),
            gamma: c.sqrt(),
            wm,
            wc,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &UkfConfig {
        &self.config
    }

    /// Uses `update` for the covariance after each measurement block (default
    /// [`CovarianceUpdate::Auto`]).
    pub fn with_covariance_update(mut self, update: CovarianceUpdate) -> Self {
        self.covariance_update = update;
        self
    }

    /// The covariance update in use.
    pub fn covariance_update(&self) -> CovarianceUpdate {
        self.covariance_update
    }

    /// The model.
    pub fn kalman_model(&self) -> &P {
        &self.model
    }

    /// The mean weights of the `2N + 1` sigma points (centre, then `+L_i`, then `-L_i`).
    pub fn mean_weights(&self) -> &[f64] {
        &self.wm.as_flattened()[..2 * N + 1]
    }

    /// The covariance weights of the `2N + 1` sigma points.
    pub fn covariance_weights(&self) -> &[f64] {
        &self.wc.as_flattened()[..2 * N + 1]
    }

    /// Writes the sigma points of `(mean, lower factor l)` into `out` (`2N + 1` entries).
    fn fill_sigma_points(
        &self,
        mean: &SVector<f64, N>,
        l: &SMatrix<f64, N, N>,
        out: &mut [SVector<f64, N>],
    ) {
        out[0] = *mean;
        for i in 0..N {
            let d = l.column(i) * self.gamma;
            out[1 + i] = mean + d;
            out[1 + N + i] = mean - d;
        }
    }
}

/// Makes `p` exactly symmetric.
fn symmetrise<const D: usize>(p: &mut SMatrix<f64, D, D>) {
    for i in 0..D {
        for j in 0..i {
            let v = 0.5 * (p[(i, j)] + p[(j, i)]);
            p[(i, j)] = v;
            p[(j, i)] = v;
        }
    }
}

/// Whether every entry of `m` is finite: one pass over the contiguous entries without an early
/// exit, which vectorises (nalgebra's element iterator, with `all`, was 40 % of the cost of a
/// factorisation in the SDA profile).
#[inline]
fn all_finite<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> bool {
    m.as_slice().iter().fold(true, |ok, v| ok & v.is_finite())
}

/// Cholesky factorisation of `p` with the documented jitter recovery; `p` is replaced by the
/// jittered matrix when one was needed, and `repaired` is set.
fn cholesky_repaired<const D: usize>(
    p: &mut SMatrix<f64, D, D>,
    what: &str,
    repaired: &mut bool,
) -> Result<Cholesky<f64, nalgebra::Const<D>>> {
    if !all_finite(p) {
        return Err(Error::filter(format!("{what} has a non-finite entry")));
    }
    if let Some(c) = Cholesky::new(*p) {
        return Ok(c);
    }
    let scale = (p.diagonal().abs().sum() / D as f64).max(1e-300);
    let mut eps = 1e-10 * scale;
    for _ in 0..MAX_JITTER_RETRIES {
        let q = *p + SMatrix::<f64, D, D>::identity() * eps;
        if let Some(c) = Cholesky::new(q) {
            *p = q;
            *repaired = true;
            return Ok(c);
        }
        eps *= 10.0;
    }
    Err(Error::filter(format!(
        "{what} is not positive definite, even with diagonal jitter up to {:.3e}",
        eps / 10.0
    )))
}

/// `ln det` from a Cholesky factor.
fn log_det<const D: usize>(c: &Cholesky<f64, nalgebra::Const<D>>) -> f64 {
    2.0 * c.l_dirty().diagonal().iter().map(|d| d.ln()).sum::<f64>()
}

/// The reward of a sigma point's step: `(x_i, context after its transition) -> r_i`.
type StepReward<'a, P, const N: usize, const M: usize> =
    dyn Fn(&SVector<f64, N>, &<P as KalmanModel<N, M>>::Context) -> f64 + 'a;

/// The sigma points `xs` (all but the mean) through [`KalmanModel::transitions`], `B` at a time
/// for as many whole batches as `xs` holds: `f(x_i)` into `ys` and, with a `reward`, the step's
/// reward from `x_i` to its next context into `rs`. Returns how many points it did.
#[inline]
fn point_batches<P: KalmanModel<N, M>, const N: usize, const M: usize, const B: usize>(
    m: &P,
    c: &P::Context,
    xs: &[SVector<f64, N>],
    a: &P::Action,
    reward: Option<&StepReward<'_, P, N, M>>,
    ys: &mut [SVector<f64, N>],
    rs: &mut [f64],
) -> usize {
    for ((x, y), r) in xs
        .chunks_exact(B)
        .zip(ys.chunks_exact_mut(B))
        .zip(rs.chunks_exact_mut(B))
    {
        let next = m.transitions::<B>(c, std::array::from_fn(|i| &x[i]), a);
        for (i, (yi, ci)) in next.into_iter().enumerate() {
            r[i] = reward.map_or(0.0, |f| f(&x[i], &ci));
            y[i] = yi;
        }
    }
    xs.len() / B * B
}

impl<P: KalmanModel<N, M>, const N: usize, const M: usize> Ukf<P, N, M> {
    /// One UKF step (module documentation); `o = None` predicts only. With a `reward` (the
    /// updater's), the expected reward is `sum_i Wm_i reward(X_i, c_i)` over the prior's sigma
    /// points `X_i` and the contexts `c_i` after their transitions; without one it is 0. The
    /// posterior's context is the mean's next context.
    fn run(
        &self,
        b: &GaussianBelief<P::Context, N>,
        a: &P::Action,
        o: Option<&P::Observation>,
        reward: Option<&StepReward<'_, P, N, M>>,
    ) -> Result<Update<GaussianBelief<P::Context, N>>> {
        let m = &self.model;
        let wm = self.mean_weights();
        let wc = self.covariance_weights();
        let k_points = 2 * N + 1;
        let mut repaired = false;

        // --- predict --------------------------------------------------------------------------
        let mut p = b.covariance;
        symmetrise(&mut p);
        let l = b.lower_factor(&mut p, "prior covariance", &mut repaired)?;
        let mut xs_buf: Points<N, N> = [[SVector::zeros(); N]; 3];
        let xs = &mut xs_buf.as_flattened_mut()[..k_points];
        self.fill_sigma_points(&b.mean, &l, xs);

        let mut ys_buf: Points<N, N> = [[SVector::zeros(); N]; 3];
        let ys = &mut ys_buf.as_flattened_mut()[..k_points];
        let c = &b.context;
        let [(y0, next0)] = m.transitions(c, [&b.mean], a);
        let q = m.q(c, &b.mean, a);
        ys[0] = y0;
        let mut expected_reward = wm[0] * reward.map_or(0.0, |f| f(&b.mean, &next0));
        let mut rs_buf: Weights<N> = [[0.0; N]; 3];
        let rs = &mut rs_buf.as_flattened_mut()[..k_points];
        let (mut xs_rest, mut ys_rest, mut rs_rest) = (&xs[1..], &mut ys[1..], &mut rs[1..]);
        let done = point_batches::<P, N, M, 8>(m, c, xs_rest, a, reward, ys_rest, rs_rest);
        (xs_rest, ys_rest, rs_rest) =
            (&xs_rest[done..], &mut ys_rest[done..], &mut rs_rest[done..]);
        let done = point_batches::<P, N, M, 4>(m, c, xs_rest, a, reward, ys_rest, rs_rest);
        (xs_rest, ys_rest, rs_rest) =
            (&xs_rest[done..], &mut ys_rest[done..], &mut rs_rest[done..]);
        point_batches::<P, N, M, 1>(m, c, xs_rest, a, reward, ys_rest, rs_rest);
        for (&w, &r) in wm[1..].iter().zip(&rs[1..]) {
            expected_reward += w * r;
        }
        let mut mean = m.x_mean(ys, wm);
        let mut cov = q;
        for (y, &w) in ys.iter().zip(wc) {
            let d = m.residual_x(y, &mean);
            cov += (d * d.transpose()) * w;
        }
        symmetrise(&mut cov);

        // --- correct, one measurement block at a time -------------------------------------------
        let mut log_likelihood = 0.0;
        let mut zs_buf: Points<M, N> = [[SVector::zeros(); N]; 3];
        let zs = &mut zs_buf.as_flattened_mut()[..k_points];
        let blocks = o.map_or(0, |o| m.z_count(a, o));
        for k in 0..blocks {
            let o = o.expect("blocks > 0 only with an observation");
            let z = m.z(a, o, k);
            if !z.iter().all(|v| v.is_finite()) {
                return Err(Error::invalid(
                    "measurement",
                    format!("block {k} = {:?}", z.as_slice()),
                    "measurements must be finite",
                ));
            }
            let chol = cholesky_repaired(&mut cov, "predicted covariance", &mut repaired)?;
            self.fill_sigma_points(&mean, &chol.l(), xs);
            for (x, zi) in xs.iter().zip(zs.iter_mut()) {
                *zi = m.hx(&next0, x, a, o, k);
            }
            let z_hat = m.z_mean(zs, wm);
            let r = m.r(a, o, k);
            let mut s_cov = r;
            let mut cross = SMatrix::<f64, N, M>::zeros();
            for ((x, zi), &w) in xs.iter().zip(zs.iter()).zip(wc) {
                let dz = m.residual_z(zi, &z_hat);
                let dx = m.residual_x(x, &mean);
                s_cov += (dz * dz.transpose()) * w;
                cross += (dx * dz.transpose()) * w;
            }
            symmetrise(&mut s_cov);
            let s_chol = cholesky_repaired(&mut s_cov, "innovation covariance", &mut repaired)?;
            let y = m.residual_z(&z, &z_hat);
            // K = cross S^-1, i.e. K^T = S^-1 cross^T (S symmetric).
            let gain = s_chol.solve(&cross.transpose()).transpose();
            let sy = s_chol.solve(&y);
            log_likelihood -= 0.5 * (y.dot(&sy) + log_det(&s_chol) + M as f64 * (2.0 * PI).ln());
            mean += gain * y;
            cov = self.posterior_covariance(&cov, &chol, &cross, &gain, &s_cov, &r);
            symmetrise(&mut cov);
        }

        if !(all_finite(&mean) && all_finite(&cov) && log_likelihood.is_finite()) {
            return Err(Error::filter(
                "the UKF update produced a non-finite mean, covariance or log-likelihood",
            ));
        }
        if !expected_reward.is_finite() {
            return Err(Error::filter(format!(
                "the model's reward gave a non-finite expected reward ({expected_reward})"
            )));
        }
        // The posterior must itself be factorisable, so that sampling and the next update work;
        // its factor is kept for them.
        let lower = cholesky_repaired(&mut cov, "posterior covariance", &mut repaired)?.l();
        Ok(Update {
            belief: GaussianBelief {
                mean,
                covariance: cov,
                context: next0,
                factor: Some(StoredFactor { matrix: cov, lower }),
            },
            log_marginal_likelihood: log_likelihood,
            expected_reward,
            recovery: repaired.then_some(Recovery::CovarianceRepaired),
        })
    }

    /// The posterior covariance of one measurement block from the predicted covariance `p` (with
    /// its Cholesky factor), the cross covariance, the gain, the innovation covariance and `R`
    /// (see [`CovarianceUpdate`]).
    fn posterior_covariance(
        &self,
        p: &SMatrix<f64, N, N>,
        p_chol: &Cholesky<f64, nalgebra::Const<N>>,
        cross: &SMatrix<f64, N, M>,
        gain: &SMatrix<f64, N, M>,
        s_cov: &SMatrix<f64, M, M>,
        r: &SMatrix<f64, M, M>,
    ) -> SMatrix<f64, N, N> {
        // Statistical linearisation H = C^T P^-1 (exact for a linear h).
        let h = || p_chol.solve(cross).transpose();
        let joseph = |h: SMatrix<f64, M, N>| {
            let i_kh = SMatrix::<f64, N, N>::identity() - gain * h;
            i_kh * p * i_kh.transpose() + gain * r * gain.transpose()
        };
        let information = || {
            let h = h();
            let info = Cholesky::new(*r).and_then(|r_chol| {
                let mut a = p_chol.inverse() + h.transpose() * r_chol.solve(&h);
                symmetrise(&mut a);
                Cholesky::new(a).map(|c| c.inverse())
            });
            info.unwrap_or_else(|| joseph(h))
        };
        match self.covariance_update {
            CovarianceUpdate::Joseph => joseph(h()),
            CovarianceUpdate::Information => information(),
            CovarianceUpdate::Standard | CovarianceUpdate::Auto => {
                let standard = p - gain * s_cov * gain.transpose();
                let cancelled = self.covariance_update == CovarianceUpdate::Auto
                    && (0..N).any(|i| {
                        standard[(i, i)].is_nan() || standard[(i, i)] < CANCELLATION * p[(i, i)]
                    });
                if cancelled { information() } else { standard }
            }
        }
    }
}

impl<P: GaussianModel<N, M>, const N: usize, const M: usize> Updater for Ukf<P, N, M> {
    type Model = P;
    type Belief = GaussianBelief<P::State, N>;

    fn model(&self) -> &P {
        &self.model
    }

    /// The filter's [`init`](Filter::init): the model's initial Gaussian (validated: finite,
    /// symmetric, positive definite) and its context with the mean written in.
    fn initial_belief<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Self::Belief> {
        self.init(rng)
    }

    fn update<R: Rng + ?Sized>(
        &self,
        b: &Self::Belief,
        a: &ActionOf<Self>,
        o: &ObservationOf<Self>,
        _rng: &mut R,
    ) -> Result<Update<Self::Belief>> {
        let m = &self.model;
        let reward = |x: &SVector<f64, N>, next: &P::State| {
            m.reward(&m.with_state_vector(&b.context, x), a, next)
        };
        let mut up = self.run(b, a, Some(o), Some(&reward))?;
        // The POMDP context is a full state: its filtered part is the posterior mean.
        up.belief.context = m.with_state_vector(&up.belief.context, &up.belief.mean);
        Ok(up)
    }

    /// `x ~ N(mean, covariance)` (lower Cholesky factor times standard normals; jitter as in the
    /// update, and the mean itself if the covariance cannot be factorised), combined with the
    /// context's known part.
    fn sample_state<R: Rng + ?Sized>(&self, b: &Self::Belief, rng: &mut R) -> StateOf<Self> {
        let mut p = b.covariance;
        symmetrise(&mut p);
        let mut repaired = false;
        let x = match b.lower_factor(&mut p, "covariance", &mut repaired) {
            Ok(l) => {
                let z = SVector::<f64, N>::from_fn(|_, _| rng.sample(StandardNormal));
                b.mean + l * z
            }
            Err(_) => b.mean,
        };
        self.model.with_state_vector(&b.context, &x)
    }

    /// `sum_i Wm_i f(X_i)` over the belief's sigma points (the mean alone if the covariance cannot
    /// be factorised). With a negative central weight (small `alpha`), this is not a convex
    /// combination.
    fn expectation<F: FnMut(&StateOf<Self>) -> f64>(&self, b: &Self::Belief, mut f: F) -> f64 {
        let mut p = b.covariance;
        symmetrise(&mut p);
        let mut repaired = false;
        let Ok(l) = b.lower_factor(&mut p, "covariance", &mut repaired) else {
            return f(&self.model.with_state_vector(&b.context, &b.mean));
        };
        let mut xs_buf: Points<N, N> = [[SVector::zeros(); N]; 3];
        let xs = &mut xs_buf.as_flattened_mut()[..2 * N + 1];
        self.fill_sigma_points(&b.mean, &l, xs);
        xs.iter()
            .zip(self.mean_weights())
            .map(|(x, w)| w * f(&self.model.with_state_vector(&b.context, x)))
            .sum()
    }
}

/// Checks an initial mean and covariance: finite, symmetric, positive definite.
fn validate_prior<const N: usize>(
    mean: &SVector<f64, N>,
    covariance: &SMatrix<f64, N, N>,
) -> Result<()> {
    if !mean.iter().all(|v| v.is_finite()) {
        return Err(Error::invalid(
            "initial_mean",
            format!("{:?}", mean.as_slice()),
            "must be finite",
        ));
    }
    let asym = (covariance - covariance.transpose()).abs().max();
    let scale = covariance.abs().max().max(f64::MIN_POSITIVE);
    if !covariance.iter().all(|v| v.is_finite())
        || asym > 1e-9 * scale
        || Cholesky::new(*covariance).is_none()
    {
        return Err(Error::invalid(
            "initial_covariance",
            format!("{:?}", covariance.as_slice()),
            "must be finite, symmetric and positive definite",
        ));
    }
    Ok(())
}

impl<P: KalmanModel<N, M>, const N: usize, const M: usize> Filter for Ukf<P, N, M> {
    type Action = P::Action;
    type Observation = P::Observation;
    type Belief = GaussianBelief<P::Context, N>;

    /// The model's prior (validated: finite, symmetric, positive definite).
    fn init<R: Rng + ?Sized>(&self, _rng: &mut R) -> Result<Self::Belief> {
        let (mean, covariance, context) = self.model.prior();
        validate_prior(&mean, &covariance)?;
        Ok(GaussianBelief::new(mean, covariance, context))
    }

    /// The unscented prediction: sigma points through `fx`, plus `Q`.
    fn predict<R: Rng + ?Sized>(
        &self,
        b: &Self::Belief,
        a: &Self::Action,
        _rng: &mut R,
    ) -> Result<Self::Belief> {
        Ok(self.run(b, a, None, None)?.belief)
    }

    /// Predict, then correct with each measurement block of `o` in turn.
    fn step<R: Rng + ?Sized>(
        &self,
        b: &Self::Belief,
        a: &Self::Action,
        o: &Self::Observation,
        _rng: &mut R,
    ) -> Result<FilterStep<Self::Belief>> {
        let up = self.run(b, a, Some(o), None)?;
        Ok(FilterStep {
            belief: up.belief,
            log_marginal_likelihood: up.log_marginal_likelihood,
            recovery: up.recovery,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_range() {
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(-7.0) - (-7.0 + TAU)).abs() < 1e-12);
        assert_eq!(wrap_angle(0.25), 0.25);
        assert!(wrap_angle(f64::NAN).is_nan());
    }

    #[test]
    fn weights_sum_to_one_and_match_the_formulas() {
        let u = Ukf::<(), 4, 2>::new(
            (),
            UkfConfig {
                alpha: 0.5,
                beta: 2.0,
                kappa: 0.0,
            },
        )
        .unwrap();
        // lambda = 0.25 * 4 - 4 = -3, n + lambda = 1.
        let wm = u.mean_weights();
        assert_eq!(wm.len(), 9);
        assert!((wm[0] + 3.0).abs() < 1e-15);
        assert!((wm[1] - 0.5).abs() < 1e-15);
        assert!((wm.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        assert!((u.covariance_weights()[0] - (-3.0 + 1.0 - 0.25 + 2.0)).abs() < 1e-15);
        assert!((u.gamma - 1.0).abs() < 1e-15);
    }

    #[test]
    fn config_is_validated() {
        let bad = [
            (
                UkfConfig {
                    alpha: 0.0,
                    ..Default::default()
                },
                "alpha",
            ),
            (
                UkfConfig {
                    beta: f64::NAN,
                    ..Default::default()
                },
                "beta",
            ),
            (
                UkfConfig {
                    kappa: -3.0,
                    ..Default::default()
                },
                "kappa",
            ),
        ];
        for (c, field) in bad {
            let e = Ukf::<(), 3, 1>::new((), c).unwrap_err();
            assert!(
                matches!(e, Error::InvalidParameter { field: ref f, .. } if f == field),
                "{e}"
            );
        }
    }

    #[test]
    fn jitter_repairs_a_singular_covariance_and_rejects_nan() {
        let mut p = SMatrix::<f64, 2, 2>::new(1.0, 1.0, 1.0, 1.0);
        let mut repaired = false;
        let c = cholesky_repaired(&mut p, "p", &mut repaired).unwrap();
        assert!(repaired);
        assert!(p[(0, 0)] > 1.0 && p[(0, 0)] < 1.0 + 1e-5);
        assert!(log_det(&c).is_finite());
        let mut q = SMatrix::<f64, 2, 2>::new(f64::NAN, 0.0, 0.0, 1.0);
        assert!(cholesky_repaired(&mut q, "q", &mut repaired).is_err());
        let mut neg = SMatrix::<f64, 2, 2>::new(-1.0, 0.0, 0.0, -1.0);
        assert!(cholesky_repaired(&mut neg, "neg", &mut repaired).is_err());
    }

    /// A pendulum-like 2-D model with a range measurement: nonlinear in both steps, so that every
    /// rounding of a factorisation shows in the results.
    struct Swing;

    impl KalmanModel<2, 1> for Swing {
        type Context = ();
        type Action = ();
        type Observation = f64;
        fn prior(&self) -> (SVector<f64, 2>, SMatrix<f64, 2, 2>, ()) {
            let p = SMatrix::<f64, 2, 2>::new(0.3, 0.05, 0.05, 0.2);
            (SVector::<f64, 2>::new(0.7, -0.2), p, ())
        }
        fn fx(&self, _: &(), x: &SVector<f64, 2>, _: &()) -> SVector<f64, 2> {
            SVector::<f64, 2>::new(x[0] + 0.1 * x[1], x[1] - 0.1 * x[0].sin())
        }
        fn next_context(&self, _: &(), _: &SVector<f64, 2>, _: &()) {}
        fn q(&self, _: &(), _: &SVector<f64, 2>, _: &()) -> SMatrix<f64, 2, 2> {
            SMatrix::<f64, 2, 2>::identity() * 1e-3
        }
        fn z_count(&self, _: &(), _: &f64) -> usize {
            1
        }
        fn z(&self, _: &(), z: &f64, _: usize) -> SVector<f64, 1> {
            SVector::<f64, 1>::new(*z)
        }
        fn hx(&self, _: &(), x: &SVector<f64, 2>, _: &(), _: &f64, _: usize) -> SVector<f64, 1> {
            SVector::<f64, 1>::new((1.0 + x[0] * x[0] + x[1] * x[1]).sqrt())
        }
        fn r(&self, _: &(), _: &f64, _: usize) -> SMatrix<f64, 1, 1> {
            SMatrix::<f64, 1, 1>::new(0.05)
        }
    }

    fn bits<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Vec<u64> {
        m.iter().map(|v| v.to_bits()).collect()
    }

    /// An updated belief's stored factor gives the bits a fresh factorisation gives, in the next
    /// step and as the factor itself; and once the public covariance is changed, the stale factor is not used.
    #[test]
    fn the_stored_factor_is_the_fresh_one_and_is_dropped_when_the_covariance_changes() {
        let ukf = Ukf::new(Swing, UkfConfig::default()).unwrap();
        let mut rng = mdh_core::rng_from_seed(7);
        let mut b = ukf.init(&mut rng).unwrap();
        for (i, z) in [1.3, 1.1, 1.25, 1.4, 1.2].into_iter().enumerate() {
            let stored = ukf.step(&b, &(), &z, &mut rng).unwrap().belief;
            assert!(stored.factor.is_some());
            let fresh = GaussianBelief::new(stored.mean, stored.covariance, ());
            let (a, c) = (
                ukf.step(&stored, &(), &z, &mut rng).unwrap(),
                ukf.step(&fresh, &(), &z, &mut rng).unwrap(),
            );
            assert_eq!(bits(&a.belief.mean), bits(&c.belief.mean), "step {i}");
            assert_eq!(bits(&a.belief.covariance), bits(&c.belief.covariance));
            assert_eq!(
                a.log_marginal_likelihood.to_bits(),
                c.log_marginal_likelihood.to_bits()
            );
            let (la, lc) = (
                stored.lower_factor(&mut stored.covariance.clone(), "p", &mut false),
                fresh.lower_factor(&mut fresh.covariance.clone(), "p", &mut false),
            );
            assert_eq!(bits(&la.unwrap()), bits(&lc.unwrap()));

            // a caller scales the covariance: the update must factorise the new matrix
            let mut changed = stored.clone();
            changed.covariance *= 4.0;
            let want = GaussianBelief::new(changed.mean, changed.covariance, ());
            let (g, w) = (
                ukf.step(&changed, &(), &z, &mut rng).unwrap(),
                ukf.step(&want, &(), &z, &mut rng).unwrap(),
            );
            assert_eq!(bits(&g.belief.covariance), bits(&w.belief.covariance));
            assert_ne!(bits(&g.belief.covariance), bits(&a.belief.covariance));
            b = stored;
        }
    }
}
