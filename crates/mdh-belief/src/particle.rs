//! The bootstrap (SIR) particle filter.
//!
//! One update `b -> b'` with action `a` and observation `o`:
//!
//! 1. **Resample the prior if it is degenerate.** When the normalised effective sample size of `b`
//!    is below [`ParticleFilterConfig::resample_threshold`] (or the threshold is 1, "always"),
//!    ancestors are drawn by systematic (low-variance) resampling and the prior weights become
//!    uniform. Resampling is done here, at the start of the next update, rather than at the end of
//!    the previous one: the posterior a caller sees keeps its weights (so its mean, covariance and
//!    ESS carry the observation's full information), and the resampled ancestors are propagated
//!    straight into the new particle vector, so no state is ever cloned.
//! 2. **Propagate** each (ancestor) particle with the model's generative transition, 32 at a
//!    time (then 8, then one) through `Pomdp::transitions`, which a problem may override to
//!    integrate a batch in lock-step; the random numbers are drawn as one call per particle would
//!    draw them, so the batch sizes never change a result. Each batch is scored in one call of
//!    `ObservationModel::observation_log_likelihoods` (`ParticleModel::log_likelihoods` when
//!    filtering only; bit for bit the per-particle values).
//! 3. **Weight** with the likelihood in log space, max-subtracted before exponentiation:
//!    `w'_j = w_j exp(ll_j - max_k ll_k)`, then normalised; the prior weights are kept (multiplied
//!    into) when no resampling happened. The exponentials of an update are taken together in
//!    vector lanes ([`mdh_core::exp`], `f64::exp`'s bits on x86-64 glibc with FMA). (Should that
//!    sum be subnormal, because the particles that explain `o` best have tiny prior weights, the
//!    weighting is redone on `ln w_j + ll_j`.)
//! 4. **Marginal likelihood**: `ln p(o | b, a) = ln sum_j w_j p(o | s_j, a, s'_j)` with the
//!    normalised prior weights (the standard SIR estimate), which is the logsumexp of step 3.
//!
//! **Depletion.** When every new weight is zero or non-finite (the observation lies outside what
//! any propagated particle can explain; a NaN or `+inf` log-likelihood, which the
//! `ObservationModel` contract forbids, counts as zero weight), the update reports
//! [`Recovery::ParticleDepletion`] and recovers by the rule: *keep the propagated particles with
//! their prior weights (the observation is ignored for this hypothesis) and report
//! `ln p(o | b, a) =` [`DEPLETED_LOG_LIKELIHOOD`]*, a finite value far below any log-likelihood a
//! particle can explain, so that a hypothesis that cannot explain the data loses against one that
//! can, while the hypothesis weights stay finite. The constant does not scale with the other
//! hypotheses' likelihoods (a Gaussian hypothesis facing a 10^6-sigma outlier scores about
//! `-5e11`, below it); the multiple-model step therefore caps a depleted hypothesis' score below
//! the worst hypothesis that explained `o` (the degradation rule of [`mdh_core::MultipleModel`]).
//!
//! **Filtering only.** The same filter runs over a [`ParticleModel`] (transition draws and
//! `ln p(o | s, a, s')` only) through [`Filter`]: `init`, `predict` (propagate every particle,
//! weights kept) and `step` (the update above without the reward).

use mdh_core::simd::Vectorizer;
use mdh_core::{ActionOf, Error, ObservationModel, ObservationOf, Recovery, Result, StateOf};
use mdh_core::{Filter, FilterStep, ParticleModel, ReduceBelief, Update, Updater};
use nalgebra::{SMatrix, SVector};
use rand::{Rng, RngExt};

pub use mdh_core::DEPLETED_LOG_LIKELIHOOD;

/// Configuration of a [`ParticleFilter`].
///
/// With the `serde` feature it (de)serialises with these field names (unknown fields rejected;
/// `resample_threshold` defaults to 0.5), so experiment configs embed it as it is.
///
/// ```
/// use mdh_belief::ParticleFilterConfig;
/// let cfg = ParticleFilterConfig { particles: 250, resample_threshold: 0.5 };
/// assert!(cfg.validate().is_ok());
/// let bad = ParticleFilterConfig { particles: 0, ..cfg };
/// assert!(bad.validate().unwrap_err().to_string().contains("particles"));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct ParticleFilterConfig {
    /// Number of particles drawn for the initial belief (the paper uses 250 per hypothesis).
    pub particles: usize,
    /// Resample when the normalised effective sample size `ESS / n` falls below this value; in
    /// `[0, 1]`, where 0 means never and 1 means at every update.
    #[cfg_attr(feature = "serde", serde(default = "default_resample_threshold"))]
    pub resample_threshold: f64,
}

#[cfg(feature = "serde")]
fn default_resample_threshold() -> f64 {
    ParticleFilterConfig::default().resample_threshold
}

/// The most particles one filter may hold: far more than any use needs, and few enough that the
/// particle arrays of a multiple-model filter fit in memory (10^7 six-dimensional states are
/// 480 MB per hypothesis).
pub const MAX_PARTICLES: usize = 10_000_000;

impl Default for ParticleFilterConfig {
    /// 250 particles, resampling below half the particle count.
    fn default() -> Self {
        Self {
            particles: 250,
            resample_threshold: 0.5,
        }
    }
}

impl ParticleFilterConfig {
    /// Checks the fields: `1 <= particles <= MAX_PARTICLES`, `resample_threshold` in `[0, 1]`.
    pub fn validate(&self) -> Result<()> {
        if self.particles == 0 {
            return Err(Error::invalid(
                "particles",
                self.particles,
                "a particle filter needs at least 1 particle",
            ));
        }
        if self.particles > MAX_PARTICLES {
            return Err(Error::invalid(
                "particles",
                self.particles,
                format!("must be at most {MAX_PARTICLES} (memory)"),
            ));
        }
        if !(0.0..=1.0).contains(&self.resample_threshold) {
            return Err(Error::invalid(
                "resample_threshold",
                self.resample_threshold,
                "must lie in [0, 1] (0 = never resample, 1 = always)",
            ));
        }
        Ok(())
    }
}

/// A weighted particle belief: states `s_j` with normalised weights `w_j`.
///
/// The cumulative weights are not stored (8 bytes per particle less in every belief of a search
/// tree): they are recomputed, in order and with the same rounding as a stored table would have,
/// by the few operations that need them (drawing, resampling), with no allocation.
///
/// ```
/// use mdh_belief::ParticleBelief;
/// let b = ParticleBelief::from_weighted(vec![0.0, 1.0, 2.0], vec![1.0, 2.0, 1.0]).unwrap();
/// assert_eq!(b.weights(), &[0.25, 0.5, 0.25]);
/// assert!((b.expectation(|x| *x) - 1.0).abs() < 1e-15);
/// assert!((b.effective_sample_size() - 1.0 / 0.375).abs() < 1e-12);
/// assert!(ParticleBelief::from_weighted(vec![0.0], vec![-1.0]).is_err());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ParticleBelief<S> {
    particles: Vec<S>,
    weights: Vec<f64>,
    /// How the cumulative weights follow from `weights`.
    cumulative: Cumulative,
    ess: f64,
}

/// The rule for the cumulative weights `c_j` of a [`ParticleBelief`] (see [`Cursor`]).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Cumulative {
    /// Equal weights `w = 1/n`: `c_j = (j + 1) w`, the last exactly 1.
    Uniform,
    /// Running sums of the normalised weights in order, exactly 1 from the last positive weight
    /// on (so a draw `u` in `[0, 1)` never runs past the table or lands on a trailing zero-weight
    /// particle).
    Sums {
        /// Index of the last positive weight.
        last_positive: usize,
    },
}

/// A forward walk through the cumulative weights of a belief: [`index`](Self::index) gives, for
/// non-decreasing `u`, the first particle whose `c_j > u` (the last particle if none), which is
/// the inverse of the cumulative distribution. One pass over the weights for any number of
/// sorted draws.
struct Cursor<'a> {
    weights: &'a [f64],
    rule: Cumulative,
    /// The current index and its cumulative weight.
    k: usize,
    c: f64,
    /// The running sum of the weights up to `k`.
    acc: f64,
    /// `1 / n`, the equal weight of [`Cumulative::Uniform`].
    inv_n: f64,
}

impl<'a> Cursor<'a> {
    fn new<S>(b: &'a ParticleBelief<S>) -> Self {
        let mut cursor = Self {
            weights: &b.weights,
            rule: b.cumulative,
            k: 0,
            c: 0.0,
            acc: 0.0,
            inv_n: 1.0 / b.weights.len().max(1) as f64,
        };
        if !b.weights.is_empty() {
            cursor.c = cursor.at(0);
        }
        cursor
    }

    /// `c_k`, with `acc` advanced to include weight `k` (called for k = 0, 1, 2, ... in order).
    #[inline]
    fn at(&mut self, k: usize) -> f64 {
        let n = self.weights.len();
        self.acc += self.weights[k];
        match self.rule {
            Cumulative::Uniform if k + 1 == n => 1.0,
            Cumulative::Uniform => (k + 1) as f64 * self.inv_n,
            Cumulative::Sums { last_positive } if k >= last_positive => 1.0,
            Cumulative::Sums { .. } => self.acc,
        }
    }

    /// The first index from the current one on whose cumulative weight exceeds `u` (the last
    /// index if none).
    #[inline]
    fn index(&mut self, u: f64) -> usize {
        while self.k + 1 < self.weights.len() && self.c <= u {
            self.k += 1;
            self.c = self.at(self.k);
        }
        self.k
    }
}

impl<S> ParticleBelief<S> {
    /// A belief with equal weights `1/n` on `states`. An empty set is allowed but carries no
    /// information: updating it is an error, and drawing from it falls back to the model's initial
    /// state distribution.
    pub fn uniform(states: Vec<S>) -> Self {
        let n = states.len();
        let w = 1.0 / n.max(1) as f64;
        let weights = vec![w; n];
        Self {
            particles: states,
            weights,
            cumulative: Cumulative::Uniform,
            ess: n as f64,
        }
    }

    /// A belief with the given (unnormalised) weights, which must be finite, non-negative, one
    /// per state, with a positive sum.
    pub fn from_weighted(states: Vec<S>, weights: Vec<f64>) -> Result<Self> {
        if states.is_empty() || weights.len() != states.len() {
            return Err(Error::invalid(
                "weights",
                weights.len(),
                format!(
                    "need one weight per particle ({}), and at least one particle",
                    states.len()
                ),
            ));
        }
        if let Some(w) = weights.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
            return Err(Error::invalid(
                "weights",
                w,
                "particle weights must be finite and >= 0",
            ));
        }
        let mut b = Self {
            particles: states,
            weights,
            cumulative: Cumulative::Uniform,
            ess: 0.0,
        };
        if !b.normalise() {
            return Err(Error::invalid(
                "weights",
                0,
                "particle weights must have a positive sum",
            ));
        }
        Ok(b)
    }

    /// Normalises `weights` in place and sets the cumulative rule ([`Cumulative::Sums`]) and the
    /// ESS. Returns false (leaving the weights untouched) when their sum is not positive and
    /// finite.
    fn normalise(&mut self) -> bool {
        let sum: f64 = self.weights.iter().sum();
        if !(sum > 0.0 && sum.is_finite()) {
            return false;
        }
        let inv = 1.0 / sum;
        let mut sq = 0.0;
        let mut last_positive = 0;
        for (j, w) in self.weights.iter_mut().enumerate() {
            *w *= inv;
            sq += *w * *w;
            if *w > 0.0 {
                last_positive = j;
            }
        }
        self.cumulative = Cumulative::Sums { last_positive };
        self.ess = 1.0 / sq;
        true
    }

    /// The particles `s_j`.
    pub fn particles(&self) -> &[S] {
        &self.particles
    }

    /// The normalised weights `w_j` (summing to 1).
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// The number of particles.
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    /// Whether the belief holds no particle.
    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }

    /// The effective sample size `1 / sum_j w_j^2`, in `[1, n]`.
    pub fn effective_sample_size(&self) -> f64 {
        self.ess
    }

    /// Index of the particle selected by `u` in `[0, 1)` (inverse of the cumulative weights).
    fn index_of(&self, u: f64) -> usize {
        Cursor::new(self).index(u)
    }

    /// Draws a particle with probability `w_j` (a scan of the cumulative weights; no allocation).
    /// `None` when the belief is empty.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Option<&S> {
        if self.particles.is_empty() {
            return None;
        }
        Some(&self.particles[self.index_of(rng.random::<f64>())])
    }

    /// `n` equally weighted particles by systematic resampling with the fixed offset 1/2: the
    /// `j`-th is the particle where the cumulative weight passes `(j + 1/2) / n`. Deterministic
    /// (no random numbers); an empty belief stays empty.
    pub fn systematic(&self, n: usize) -> Self
    where
        S: Clone,
    {
        if self.particles.is_empty() || n == 0 {
            return Self::uniform(Vec::new());
        }
        // the points (j + 1/2) / n increase, so one forward walk finds them all
        let mut cursor = Cursor::new(self);
        let states = (0..n)
            .map(|j| self.particles[cursor.index((0.5 + j as f64) / n as f64)].clone())
            .collect();
        Self::uniform(states)
    }

    /// At most `n` particles: a clone when the belief has `n` or fewer, else
    /// [`systematic`](Self::systematic)`(n)` (the in-tree reduction of [`ReduceBelief`]).
    pub fn at_most(&self, n: usize) -> Self
    where
        S: Clone,
    {
        if self.len() <= n {
            self.clone()
        } else {
            self.systematic(n)
        }
    }

    /// `sum_j w_j f(s_j)`.
    pub fn expectation<F: FnMut(&S) -> f64>(&self, mut f: F) -> f64 {
        self.particles
            .iter()
            .zip(&self.weights)
            .filter(|(_, w)| **w > 0.0)
            .map(|(s, w)| w * f(s))
            .sum()
    }

    /// Whether at least half of the mass is on particles for which `pred` holds:
    /// `expectation(1[pred]) >= 0.5` (the default [`Updater::is_terminal`] rule), with the same
    /// answer in every case. When no particle satisfies `pred` (a belief that is not terminal, the
    /// common case in a tree search) the weighted sum is exactly 0, so a scan of `pred` decides
    /// without the chain of additions.
    pub fn at_least_half<F: FnMut(&S) -> bool>(&self, mut pred: F) -> bool {
        if !self.particles.iter().any(&mut pred) {
            return false;
        }
        self.expectation(|s| if pred(s) { 1.0 } else { 0.0 }) >= 0.5
    }

    /// Weighted mean `m = sum_j w_j f(s_j)` and covariance `sum_j w_j (f(s_j) - m)(f(s_j) - m)^T`
    /// (the weighted maximum-likelihood covariance, not the unbiased one) of a feature `f` of the
    /// state. Two passes over the particles, so `f` is called twice per particle; no allocation.
    pub fn mean_and_covariance<const N: usize>(
        &self,
        f: impl Fn(&S) -> SVector<f64, N>,
    ) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        let mut mean = SVector::<f64, N>::zeros();
        for (s, &w) in self.particles.iter().zip(&self.weights) {
            if w > 0.0 {
                mean += f(s) * w;
            }
        }
        let mut cov = SMatrix::<f64, N, N>::zeros();
        for (s, &w) in self.particles.iter().zip(&self.weights) {
            if w > 0.0 {
                let d = f(s) - mean;
                cov += (d * d.transpose()) * w;
            }
        }
        (mean, cov)
    }
}

/// A bootstrap (SIR) particle filter for the POMDP `P` (see the module documentation for the
/// algorithm and the depletion rule).
///
/// # Example: a random walk, filtering only
///
/// ```
/// use mdh_belief::prelude::*;
///
/// /// `x' = x + w`, `w ~ N(0, 0.1^2)`; `z = x + v`, `v ~ N(0, 1)`.
/// struct Walk;
///
/// impl ParticleModel for Walk {
///     type State = f64;
///     type Action = ();
///     type Observation = f64;
///     fn sample_initial<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
///         rng.sample(StandardNormal)
///     }
///     fn sample_transition<R: Rng + ?Sized>(&self, x: &f64, _: &(), rng: &mut R) -> f64 {
///         x + 0.1 * rng.sample::<f64, _>(StandardNormal)
///     }
///     fn log_likelihood(&self, _: &f64, _: &(), x: &f64, z: &f64) -> f64 {
///         -0.5 * (z - x).powi(2) - 0.5 * (2.0 * std::f64::consts::PI).ln()
///     }
/// }
///
/// let pf = ParticleFilter::new(Walk, ParticleFilterConfig { particles: 2000, ..Default::default() })?;
/// let mut rng = rng_from_seed(11);
/// let mut b = pf.init(&mut rng)?;
/// for _ in 0..20 {
///     b = pf.step(&b, &(), &2.0, &mut rng)?.belief;
/// }
/// // Twenty measurements at 2: the posterior mean is near 2 and its spread has shrunk.
/// let (mean, var) = b.mean_and_covariance(|x| SVector::<f64, 1>::new(*x));
/// assert!((mean[0] - 2.0).abs() < 0.3 && var[(0, 0)] < 0.2);
/// let prior = pf.predict(&b, &(), &mut rng)?; // same weights, particles moved
/// assert_eq!(prior.weights(), b.weights());
/// # Ok::<(), mdh_core::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct ParticleFilter<P> {
    model: P,
    config: ParticleFilterConfig,
}

impl<P> ParticleFilter<P> {
    /// A filter for `model`; fails with [`Error::InvalidParameter`] naming `particles` or
    /// `resample_threshold` when the configuration is out of range.
    pub fn new(model: P, config: ParticleFilterConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self { model, config })
    }

    /// The configuration.
    pub fn config(&self) -> &ParticleFilterConfig {
        &self.config
    }

    /// A belief with equal weights on the caller's own samples (same as
    /// [`ParticleBelief::uniform`]).
    pub fn belief_from_particles<S>(states: Vec<S>) -> ParticleBelief<S> {
        ParticleBelief::uniform(states)
    }
}

impl<P: ObservationModel> Updater for ParticleFilter<P> {
    type Model = P;
    type Belief = ParticleBelief<P::State>;

    fn model(&self) -> &P {
        &self.model
    }

    /// `particles` draws of [`Pomdp::initial_state`](mdh_core::Pomdp::initial_state), equally weighted.
    fn initial_belief<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Self::Belief> {
        let states = (0..self.config.particles)
            .map(|_| self.model.initial_state(rng))
            .collect();
        Ok(ParticleBelief::uniform(states))
    }

    fn update<R: Rng + ?Sized>(
        &self,
        b: &Self::Belief,
        a: &ActionOf<Self>,
        o: &ObservationOf<Self>,
        rng: &mut R,
    ) -> Result<Update<Self::Belief>> {
        let m = &self.model;
        let mut ancestors = Vec::new();
        let resampled = select_ancestors(&self.config, b, rng, &mut ancestors)?;
        let mut out = Propagated::new(b.len(), resampled);
        propagate(b, &ancestors, rng, &mut out, Transitions(m, a, o));
        out.finish(b)
    }

    /// A particle drawn with probability `w_j`; from an empty belief, a draw of the model's
    /// initial state.
    fn sample_state<R: Rng + ?Sized>(&self, b: &Self::Belief, rng: &mut R) -> StateOf<Self> {
        match b.sample(rng) {
            Some(s) => s.clone(),
            None => self.model.initial_state(rng),
        }
    }

    fn expectation<F: FnMut(&StateOf<Self>) -> f64>(&self, b: &Self::Belief, f: F) -> f64 {
        b.expectation(f)
    }

    /// The default rule (at least half the mass on terminal states), through
    /// [`ParticleBelief::at_least_half`].
    fn is_terminal(&self, b: &Self::Belief) -> bool {
        b.at_least_half(|s| self.model.is_terminal(s))
    }
}

impl<P: ObservationModel> ReduceBelief for ParticleFilter<P> {
    /// [`ParticleBelief::at_most`]`(n)`.
    fn reduce(&self, b: &Self::Belief, n: usize) -> Self::Belief {
        b.at_most(n)
    }
}

impl<P: ParticleModel> Filter for ParticleFilter<P> {
    type Action = P::Action;
    type Observation = P::Observation;
    type Belief = ParticleBelief<P::State>;

    /// `particles` draws of [`ParticleModel::sample_initial`], equally weighted.
    fn init<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Self::Belief> {
        let states = (0..self.config.particles)
            .map(|_| self.model.sample_initial(rng))
            .collect();
        Ok(ParticleBelief::uniform(states))
    }

    /// Propagates every particle once (no resampling), keeping its weight: a draw of the
    /// predictive distribution `p(s' | b, a)`.
    fn predict<R: Rng + ?Sized>(
        &self,
        b: &Self::Belief,
        a: &Self::Action,
        rng: &mut R,
    ) -> Result<Self::Belief> {
        let m = &self.model;
        if b.is_empty() {
            return Err(Error::invalid(
                "belief",
                0,
                "cannot predict from an empty particle set",
            ));
        }
        let ancestors: Vec<usize> = (0..b.len()).collect();
        let mut out = Propagated::new(b.len(), false);
        propagate(b, &ancestors, rng, &mut out, SampleTransitions(m, a, None));
        Ok(ParticleBelief {
            particles: out.particles,
            weights: b.weights.clone(),
            cumulative: b.cumulative,
            ess: b.ess,
        })
    }

    /// The SIR update of the module documentation (the same draws as [`Updater::update`]).
    fn step<R: Rng + ?Sized>(
        &self,
        b: &Self::Belief,
        a: &Self::Action,
        o: &Self::Observation,
        rng: &mut R,
    ) -> Result<FilterStep<Self::Belief>> {
        let m = &self.model;
        let mut ancestors = Vec::new();
        let resampled = select_ancestors(&self.config, b, rng, &mut ancestors)?;
        let mut out = Propagated::new(b.len(), resampled);
        propagate(
            b,
            &ancestors,
            rng,
            &mut out,
            SampleTransitions(m, a, Some(o)),
        );
        let up = out.finish(b)?;
        Ok(FilterStep {
            belief: up.belief,
            log_marginal_likelihood: up.log_marginal_likelihood,
            recovery: up.recovery,
        })
    }
}

/// Whether a prior with this ESS over `n` particles is resampled before propagation.
fn needs_resampling(config: &ParticleFilterConfig, ess: f64, n: usize) -> bool {
    let t = config.resample_threshold;
    t >= 1.0 || ess < t * n as f64
}

/// The batch sizes of [`propagate`]'s batched transition calls ([`Pomdp::transitions`],
/// [`mdh_core::FactoredPomdp::factor_transitions`]): as many batches of `WIDE` as fit, then of
/// `BATCH`, then single particles. Wide batches give a problem that integrates in lock-step enough
/// independent dependency chains to fill wide vector units; the batch sizes never change a result
/// (the batched methods draw as one call per particle would).
///
/// [`Pomdp::transitions`]: mdh_core::Pomdp::transitions
pub(crate) const WIDE: usize = 32;
/// See [`WIDE`].
pub(crate) const BATCH: usize = 8;

/// One SIR step for a batch of any size `B`: what [`propagate`] calls, one implementation per
/// pair of batched model methods (transitions, log-likelihoods).
pub(crate) trait BatchStep<S, R: ?Sized> {
    /// The next states of the batch `s`, in order.
    fn many<const B: usize>(&mut self, s: [&S; B], rng: &mut R) -> [S; B];

    /// `ln p(o | s_i, a, s'_i)` and the belief reward of each transition `s_i -> s'_i` of the
    /// batch, as two arrays.
    fn scores<const B: usize>(&self, s: [&S; B], next: &[S; B]) -> ([f64; B], [f64; B]);
}

/// [`Pomdp::transitions`](mdh_core::Pomdp::transitions) with action `a`, scored against
/// observation `o` with the reward [`Pomdp::reward`](mdh_core::Pomdp::reward).
struct Transitions<'a, P: ObservationModel>(&'a P, &'a P::Action, &'a P::Observation);

impl<P: ObservationModel, R: Rng + ?Sized> BatchStep<P::State, R> for Transitions<'_, P> {
    #[inline]
    fn many<const B: usize>(&mut self, s: [&P::State; B], rng: &mut R) -> [P::State; B] {
        self.0.transitions(s, self.1, rng)
    }

    #[inline]
    fn scores<const B: usize>(
        &self,
        s: [&P::State; B],
        next: &[P::State; B],
    ) -> ([f64; B], [f64; B]) {
        let Self(m, a, o) = *self;
        let ll = m.observation_log_likelihoods(s, a, next, o);
        (ll, std::array::from_fn(|i| m.reward(s[i], a, &next[i])))
    }
}

/// [`ParticleModel::sample_transitions`] with action `a`, scored against observation `o` (no
/// reward; every score 0 when there is no observation, for a prediction).
struct SampleTransitions<'a, P: ParticleModel>(&'a P, &'a P::Action, Option<&'a P::Observation>);

impl<P: ParticleModel, R: Rng + ?Sized> BatchStep<P::State, R> for SampleTransitions<'_, P> {
    #[inline]
    fn many<const B: usize>(&mut self, s: [&P::State; B], rng: &mut R) -> [P::State; B] {
        self.0.sample_transitions(s, self.1, rng)
    }

    #[inline]
    fn scores<const B: usize>(
        &self,
        s: [&P::State; B],
        next: &[P::State; B],
    ) -> ([f64; B], [f64; B]) {
        let ll = match self.2 {
            Some(o) => self.0.log_likelihoods(s, self.1, next, o),
            None => [0.0; B],
        };
        (ll, [0.0; B])
    }
}

/// Phase 2 of an SIR update (the algorithm of the module documentation), shared by the joint and
/// the factored filter: propagates the prior particles of `b` named by `ancestors`, in order, in
/// batches of [`WIDE`], then [`BATCH`], then one, and records each new particle with its
/// [`BatchStep::scores`] `(ln p(o | s, a, s'), belief reward)`.
pub(crate) fn propagate<S, R, T>(
    b: &ParticleBelief<S>,
    ancestors: &[usize],
    rng: &mut R,
    out: &mut Propagated<S>,
    mut step: T,
) where
    R: Rng + ?Sized,
    T: BatchStep<S, R>,
{
    let rest = propagate_batches::<WIDE, _, _, _>(b, ancestors, rng, out, &mut step);
    let rest = propagate_batches::<BATCH, _, _, _>(b, rest, rng, out, &mut step);
    propagate_batches::<1, _, _, _>(b, rest, rng, out, &mut step);
}

/// [`propagate`] for as many batches of `B` as `ancestors` holds; returns the ancestors left.
#[inline]
fn propagate_batches<'a, const B: usize, S, R, T>(
    b: &ParticleBelief<S>,
    ancestors: &'a [usize],
    rng: &mut R,
    out: &mut Propagated<S>,
    step: &mut T,
) -> &'a [usize]
where
    R: Rng + ?Sized,
    T: BatchStep<S, R>,
{
    let parts = &b.particles;
    let mut batches = ancestors.chunks_exact(B);
    for batch in &mut batches {
        let prior: [&S; B] = std::array::from_fn(|i| &parts[batch[i]]);
        let next = step.many(prior, rng);
        let (ll, r) = step.scores(prior, &next);
        out.push(b, batch, next, ll, r);
    }
    batches.remainder()
}

/// The unnormalised weights `w_j = prior_j * e_j` (`prior` `None`: a resampled prior, every
/// `prior_j` taken as 1) from `e`, which holds the `e_j`, and their sum in particle order.
#[inline(always)]
fn weigh(mut e: Vec<f64>, prior: Option<&[f64]>) -> (Vec<f64>, f64) {
    let mut sum = 0.0;
    match prior {
        None => {
            for &w in &e {
                sum += w;
            }
        }
        Some(prior) => {
            for (w, &w0) in e.iter_mut().zip(prior) {
                *w *= w0;
                sum += *w;
            }
        }
    }
    (e, sum)
}

/// Phase 1 of an SIR update: fills `ancestors` with the index of the prior particle each new
/// particle descends from, in order, and returns whether the prior was resampled (systematic
/// resampling when its ESS is below the threshold, one draw of `rng`; otherwise every particle
/// is its own ancestor and `rng` is not used).
pub(crate) fn select_ancestors<S, R: Rng + ?Sized>(
    config: &ParticleFilterConfig,
    b: &ParticleBelief<S>,
    rng: &mut R,
    ancestors: &mut Vec<usize>,
) -> Result<bool> {
    let n = b.len();
    if n == 0 {
        return Err(Error::invalid(
            "belief",
            0,
            "a particle belief needs at least one particle to be updated",
        ));
    }
    ancestors.clear();
    ancestors.reserve(n);
    let resample = needs_resampling(config, b.ess, n);
    if resample {
        // Systematic resampling in order: u_j = (u0 + j) / n are sorted, so the ancestor index
        // only moves forward through the cumulative table.
        let inv_n = 1.0 / n as f64;
        let u0: f64 = rng.random();
        let mut cursor = Cursor::new(b);
        for j in 0..n {
            ancestors.push(cursor.index((u0 + j as f64) * inv_n));
        }
    } else {
        ancestors.extend(0..n);
    }
    Ok(resample)
}

/// Phase 2 of an SIR update: the propagated particles, their log-likelihoods and the running
/// expected reward, filled in ancestor order, a batch at a time, by [`push`](Self::push).
pub(crate) struct Propagated<S> {
    resampled: bool,
    inv_n: f64,
    particles: Vec<S>,
    /// `ln p(o | s_j, a, s'_j)`, or -inf where unusable.
    ll: Vec<f64>,
    expected_reward: f64,
    /// The largest log-likelihood among particles with positive prior weight.
    max_ll: f64,
}

impl<S> Propagated<S> {
    /// Room for `n` particles; `resampled` as returned by [`select_ancestors`].
    pub(crate) fn new(n: usize, resampled: bool) -> Self {
        Self {
            resampled,
            inv_n: 1.0 / n.max(1) as f64,
            particles: Vec::with_capacity(n),
            ll: Vec::with_capacity(n),
            expected_reward: 0.0,
            max_ll: f64::NEG_INFINITY,
        }
    }

    /// Records the next particles `next[i]`, propagated from ancestors `ancestors[i]` of `b`,
    /// with their log-likelihoods `ll[i]` and belief rewards `r[i]`. The running sums are kept
    /// in registers for the batch and added to in particle order, as one particle at a time would.
    #[inline]
    pub(crate) fn push<const B: usize>(
        &mut self,
        b: &ParticleBelief<S>,
        ancestors: &[usize],
        next: [S; B],
        mut ll: [f64; B],
        r: [f64; B],
    ) {
        let (mut expected_reward, mut max_ll) = (self.expected_reward, self.max_ll);
        for ((l, r), &k) in ll.iter_mut().zip(r).zip(ancestors) {
            let w = if self.resampled {
                self.inv_n
            } else {
                b.weights[k]
            };
            expected_reward += w * r;
            // NaN and +inf (forbidden by the ObservationModel contract) count as zero weight.
            if !(l.is_finite() && w > 0.0) {
                *l = f64::NEG_INFINITY;
            }
            max_ll = max_ll.max(*l);
        }
        (self.expected_reward, self.max_ll) = (expected_reward, max_ll);
        self.ll.extend_from_slice(&ll);
        self.particles.extend(next);
    }

    /// Phase 3: weighting, the marginal likelihood and the depletion rule (module documentation).
    pub(crate) fn finish(self, b: &ParticleBelief<S>) -> Result<Update<ParticleBelief<S>>> {
        let Self {
            resampled: resample,
            inv_n,
            particles,
            ll,
            expected_reward,
            max_ll,
        } = self;
        let n = b.len();
        if particles.len() != n {
            return Err(Error::filter(format!(
                "{} particles were propagated from a belief of {n}",
                particles.len()
            )));
        }
        let prior_weight = |j: usize| if resample { inv_n } else { b.weights[j] };
        if !expected_reward.is_finite() {
            return Err(Error::filter(format!(
                "the model's reward gave a non-finite expected reward ({expected_reward})"
            )));
        }

        if max_ll == f64::NEG_INFINITY {
            // Depletion: keep the propagated particles with their prior weights.
            let mut belief = ParticleBelief {
                particles,
                weights: (0..n).map(prior_weight).collect(),
                cumulative: Cumulative::Uniform,
                ess: 0.0,
            };
            if !belief.normalise() {
                return Err(Error::filter("prior particle weights do not sum to 1"));
            }
            return Ok(Update {
                belief,
                log_marginal_likelihood: DEPLETED_LOG_LIKELIHOOD,
                expected_reward,
                recovery: Some(Recovery::ParticleDepletion),
            });
        }

        // w'_j = w_j exp(ll_j - max ll): no logarithm of the prior weights is needed, and the sum
        // is at least the prior weight of the best-explaining particle.
        // When every log-likelihood is 0 (a factor the observation says nothing about), every
        // shifted one is 0 and `exp(0) = 1` exactly: the same weights without an `exp` each.
        // (The scan runs only when the largest is exactly 0, which an informative likelihood
        // almost never gives, and stops at the first term that is not 0.)
        let uninformative = max_ll == 0.0 && ll.iter().all(|&l| l == 0.0);
        let prior = (!resample).then_some(&b.weights[..]);
        let e = if uninformative {
            vec![1.0; n]
        } else {
            // exp(ll_j - max ll) for the whole update in vector lanes (mdh_core::exp: f64::exp's
            // bits on x86-64 glibc with FMA, the same rule on every machine)
            let mut e: Vec<f64> = ll.iter().map(|&l| l - max_ll).collect();
            mdh_core::exp::exp_in_place(Vectorizer::from_env()?, &mut e);
            e
        };
        let (mut weights, mut sum) = weigh(e, prior);
        if resample {
            sum *= inv_n;
        }
        let mut log_marginal_likelihood = max_ll + sum.ln();
        if sum < f64::MIN_POSITIVE {
            // The particles that explain o best had (sub)normal-tiny prior weights: redo the
            // weighting fully in log space, max-subtracted over ln w_j + ll_j.
            let lw = |j: usize| prior_weight(j).ln() + ll[j];
            let max_lw = (0..n).map(lw).fold(f64::NEG_INFINITY, f64::max);
            weights.clear();
            let mut s = 0.0;
            for j in 0..n {
                let w = mdh_core::exp::exp(lw(j) - max_lw);
                s += w;
                weights.push(w);
            }
            log_marginal_likelihood = max_lw + s.ln();
        }
        let mut belief = ParticleBelief {
            particles,
            weights,
            cumulative: Cumulative::Uniform,
            ess: 0.0,
        };
        if !belief.normalise() || !log_marginal_likelihood.is_finite() {
            return Err(Error::filter(format!(
                "posterior weights could not be normalised (ln p(o) = {log_marginal_likelihood})"
            )));
        }
        Ok(Update {
            belief,
            log_marginal_likelihood,
            expected_reward,
            recovery: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_belief_tables() {
        let b = ParticleBelief::uniform(vec![1, 2, 3, 4]);
        assert_eq!(b.weights(), &[0.25; 4]);
        assert_eq!(stored_table(&b), vec![0.25, 0.5, 0.75, 1.0]);
        let mut cursor = Cursor::new(&b);
        let walked: Vec<f64> = std::iter::once(cursor.c)
            .chain((1..4).map(|k| cursor.at(k)))
            .collect();
        assert_eq!(walked, vec![0.25, 0.5, 0.75, 1.0]);
        assert_eq!(b.effective_sample_size(), 4.0);
        assert_eq!(b.index_of(0.0), 0);
        assert_eq!(b.index_of(0.2499), 0);
        assert_eq!(b.index_of(0.25), 1);
        assert_eq!(b.index_of(0.999_999), 3);
    }

    /// The cumulative table as it was stored before (running sums of the normalised weights,
    /// exactly 1 from the last positive one on; `(j + 1) / n` products for a uniform belief).
    fn stored_table(b: &ParticleBelief<u32>) -> Vec<f64> {
        let n = b.len();
        let mut table: Vec<f64> = match b.cumulative {
            Cumulative::Uniform => (1..=n).map(|j| j as f64 * (1.0 / n as f64)).collect(),
            Cumulative::Sums { .. } => {
                let mut acc = 0.0;
                b.weights
                    .iter()
                    .map(|w| {
                        acc += w;
                        acc
                    })
                    .collect()
            }
        };
        let from = match b.cumulative {
            Cumulative::Uniform => n - 1,
            Cumulative::Sums { .. } => b.weights.iter().rposition(|w| *w > 0.0).unwrap(),
        };
        for c in &mut table[from..] {
            *c = 1.0;
        }
        table
    }

    /// The forward walk gives the stored table's bits and its binary-search inverse for every
    /// draw, sorted or single, on random beliefs with zero weights (leading, inner, trailing).
    #[test]
    fn the_cursor_is_the_stored_table() {
        use rand::RngExt;
        let mut rng = mdh_core::rng_from_seed(17);
        for case in 0..300 {
            let n = 1 + case % 40;
            let states: Vec<u32> = (0..n as u32).collect();
            let b = if case % 7 == 0 {
                ParticleBelief::uniform(states)
            } else {
                let w = (0..n)
                    .map(|j| {
                        if (j + case) % 4 == 0 {
                            0.0
                        } else {
                            rng.random::<f64>()
                        }
                    })
                    .collect();
                match ParticleBelief::from_weighted(states, w) {
                    Ok(b) => b,
                    Err(_) => continue,
                }
            };
            let table = stored_table(&b);
            let mut fresh = Cursor::new(&b);
            let mut got = vec![fresh.c.to_bits()];
            for k in 1..n {
                got.push(fresh.at(k).to_bits());
            }
            assert_eq!(got, table.iter().map(|c| c.to_bits()).collect::<Vec<_>>());
            let inverse = |u: f64| table.partition_point(|&c| c <= u).min(n - 1);
            let mut us: Vec<f64> = (0..50).map(|_| rng.random::<f64>()).collect();
            us.extend(table.iter().flat_map(|&c| [c, c.next_down(), c.next_up()]));
            us.retain(|u| (0.0..1.0).contains(u));
            for &u in &us {
                assert_eq!(b.index_of(u), inverse(u), "case {case} u {u}");
            }
            us.sort_by(f64::total_cmp);
            let mut walk = Cursor::new(&b);
            for &u in &us {
                assert_eq!(walk.index(u), inverse(u), "case {case} sorted u {u}");
            }
        }
    }

    #[test]
    fn zero_weight_particles_are_never_selected() {
        let b = ParticleBelief::from_weighted(vec![0, 1, 2, 3], vec![0.0, 2.0, 0.0, 0.0]).unwrap();
        assert_eq!(b.weights(), &[0.0, 1.0, 0.0, 0.0]);
        assert_eq!(b.effective_sample_size(), 1.0);
        for u in [0.0, 0.3, 0.999_999_999] {
            assert_eq!(b.index_of(u), 1);
        }
    }

    #[test]
    fn weighted_belief_rejects_bad_weights() {
        for w in [
            vec![1.0],
            vec![-1.0, 1.0],
            vec![f64::NAN, 1.0],
            vec![0.0, 0.0],
        ] {
            let e = ParticleBelief::from_weighted(vec![0, 1], w).unwrap_err();
            assert!(matches!(e, Error::InvalidParameter { ref field, .. } if field == "weights"));
        }
    }
    /// `at_least_half` gives the default terminal rule's answer (`expectation >= 0.5`) for
    /// beliefs where no, some, most and all particles satisfy the predicate, zero weights
    /// included.
    #[test]
    fn at_least_half_is_the_expectation_rule() {
        use rand::RngExt;
        let mut rng = mdh_core::rng_from_seed(3);
        let mut seen = [0usize; 2];
        for case in 0..400 {
            let n = 1 + case % 17;
            let states: Vec<u32> = (0..n).map(|_| rng.random_range(0..10)).collect();
            // every fifth weight 0 (a weight vector of zeros only is refused and skipped)
            let weights: Vec<f64> = (0..n)
                .map(|j| if j % 5 == 4 { 0.0 } else { rng.random::<f64>() })
                .collect();
            let Ok(b) = ParticleBelief::from_weighted(states, weights) else {
                continue;
            };
            let cut = (case % 11) as u32;
            let pred = |s: &u32| *s < cut;
            let want = b.expectation(|s| if pred(s) { 1.0 } else { 0.0 }) >= 0.5;
            assert_eq!(b.at_least_half(pred), want);
            seen[usize::from(want)] += 1;
        }
        assert!(seen[0] > 50 && seen[1] > 50, "{seen:?}");
    }

    /// Weighting with every log-likelihood 0 (the shortcut without `exp`) gives the weights, bit
    /// for bit, that a constant log-likelihood `c` gives through the `exp` path, and a log
    /// marginal likelihood smaller by exactly `c`; resampled and weighted priors, zero weights
    /// included.
    #[test]
    fn an_uninformative_observation_weights_as_exp_would() {
        use rand::RngExt;
        let mut rng = mdh_core::rng_from_seed(11);
        let finish = |b: &ParticleBelief<u32>, resampled: bool, l: f64| {
            let n = b.len();
            let mut out = Propagated::new(n, resampled);
            let ancestors: Vec<usize> = (0..n).collect();
            for (j, &k) in ancestors.iter().enumerate() {
                out.push::<1>(b, &[k], [j as u32], [l], [0.0]);
            }
            out.finish(b).unwrap()
        };
        for case in 0..60 {
            let n = 1 + case % 13;
            let weights: Vec<f64> = (0..n)
                .map(|j| if j % 4 == 3 { 0.0 } else { rng.random::<f64>() })
                .collect();
            let Ok(b) = ParticleBelief::from_weighted((0..n as u32).collect(), weights) else {
                continue;
            };
            for resampled in [false, true] {
                let zero = finish(&b, resampled, 0.0);
                for c in [-3.7, 1e-300, 42.0] {
                    let shifted = finish(&b, resampled, c);
                    let bits = |u: &Update<ParticleBelief<u32>>| {
                        u.belief
                            .weights()
                            .iter()
                            .map(|w| w.to_bits())
                            .collect::<Vec<_>>()
                    };
                    assert_eq!(bits(&zero), bits(&shifted), "case {case}, c {c}");
                    assert_eq!(
                        zero.log_marginal_likelihood + c,
                        shifted.log_marginal_likelihood
                    );
                }
            }
        }
    }
}
