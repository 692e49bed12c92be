//! Filtering without planning: the models a filter needs, and the filter interface.
//!
//! A filter user implements only one model trait:
//!
//! * [`ParticleModel`]: draws of the initial state and of the transition, and the observation
//!   log-likelihood (what a bootstrap particle filter uses);
//! * [`KalmanModel`]: additive-noise `x' = f(x, a) + w`, `w ~ N(0, Q)`, and measurement blocks
//!   `z_k = h_k(x') + v_k`, `v_k ~ N(0, R_k)` (what an unscented Kalman filter uses), in the
//!   vocabulary of filterpy (`fx`, `hx`, `Q`, `R`, `residual_x`, `residual_z`).
//!
//! The POMDP interfaces build on these: every [`ObservationModel`] is a [`ParticleModel`] and
//! every [`GaussianModel`] is a [`KalmanModel`] (blanket implementations), so a problem written
//! for planning is also a filter model, and a model written for filtering needs no reward,
//! actions, discount or terminal states. The method names differ from the POMDP ones on purpose:
//! both kinds of trait can be in scope at once (e.g. through a prelude) without ambiguity.
//!
//! [`Filter`] is a Bayesian filter over such a model: `init`, `predict` and `step` (predict and
//! correct with one observation, returning `ln p(o | b, a)`). [`crate::MultipleModel`] runs `n`
//! of them as a multiple-model (hypothesis-mixture) filter.

use crate::{GaussianModel, ObservationModel, Recovery, Result};
use nalgebra::{SMatrix, SVector};
use rand::Rng;

/// A state-space model as a particle filter sees it: initial and transition draws, and
/// `ln p(o | s, a, s')`.
///
/// Every [`ObservationModel`] implements it (forwarding to `initial_state`, `transition`,
/// `transitions` and `observation_log_likelihood`).
///
/// ```
/// use mdh_core::prelude::*;
///
/// /// A Gaussian random walk seen through Gaussian noise.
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
/// let mut rng = rng_from_seed(1);
/// let x0 = Walk.sample_initial(&mut rng);
/// let [a, b] = Walk.sample_transitions([&x0, &x0], &(), &mut rng);
/// assert_ne!(a, b); // two independent draws
/// assert!(Walk.log_likelihood(&x0, &(), &1.0, &1.0) > Walk.log_likelihood(&x0, &(), &1.0, &3.0));
/// ```
pub trait ParticleModel {
    /// The (hidden) state `s`.
    type State: Clone + std::fmt::Debug;
    /// The control input `a` (`()` when there is none).
    type Action;
    /// The observation `o`.
    type Observation;

    /// Draws `s0` from the initial distribution.
    fn sample_initial<R: Rng + ?Sized>(&self, rng: &mut R) -> Self::State;

    /// Draws `s' ~ p(. | s, a)`.
    fn sample_transition<R: Rng + ?Sized>(
        &self,
        s: &Self::State,
        a: &Self::Action,
        rng: &mut R,
    ) -> Self::State;

    /// Draws `s'` for a batch of `B` states, as `B` calls of
    /// [`sample_transition`](Self::sample_transition) in order would (the default); override to
    /// interleave the batch's arithmetic, drawing random numbers in the same order.
    fn sample_transitions<R: Rng + ?Sized, const B: usize>(
        &self,
        s: [&Self::State; B],
        a: &Self::Action,
        rng: &mut R,
    ) -> [Self::State; B] {
        s.map(|s| self.sample_transition(s, a, rng))
    }

    /// `ln p(o | s, a, s')`. May be `-inf` for impossible observations; must not be NaN.
    fn log_likelihood(
        &self,
        s: &Self::State,
        a: &Self::Action,
        next_state: &Self::State,
        o: &Self::Observation,
    ) -> f64;

    /// `ln p(o | s_i, a, s'_i)` for a batch of `B` transitions, as `B` calls of
    /// [`log_likelihood`](Self::log_likelihood) would give (the default); an override must return
    /// the same values bit for bit.
    fn log_likelihoods<const B: usize>(
        &self,
        s: [&Self::State; B],
        a: &Self::Action,
        next_states: &[Self::State; B],
        o: &Self::Observation,
    ) -> [f64; B] {
        std::array::from_fn(|i| self.log_likelihood(s[i], a, &next_states[i], o))
    }
}

impl<P: ObservationModel> ParticleModel for P {
    type State = P::State;
    type Action = P::Action;
    type Observation = P::Observation;

    fn sample_initial<R: Rng + ?Sized>(&self, rng: &mut R) -> Self::State {
        self.initial_state(rng)
    }

    fn sample_transition<R: Rng + ?Sized>(
        &self,
        s: &Self::State,
        a: &Self::Action,
        rng: &mut R,
    ) -> Self::State {
        self.transition(s, a, rng)
    }

    fn sample_transitions<R: Rng + ?Sized, const B: usize>(
        &self,
        s: [&Self::State; B],
        a: &Self::Action,
        rng: &mut R,
    ) -> [Self::State; B] {
        self.transitions(s, a, rng)
    }

    fn log_likelihood(
        &self,
        s: &Self::State,
        a: &Self::Action,
        next_state: &Self::State,
        o: &Self::Observation,
    ) -> f64 {
        self.observation_log_likelihood(s, a, next_state, o)
    }

    fn log_likelihoods<const B: usize>(
        &self,
        s: [&Self::State; B],
        a: &Self::Action,
        next_states: &[Self::State; B],
        o: &Self::Observation,
    ) -> [f64; B] {
        self.observation_log_likelihoods(s, a, next_states, o)
    }
}

/// An additive-Gaussian-noise model as a Kalman-type filter sees it: a state vector `x in R^N`,
/// `x' = fx(c, x, a) + w` with `w ~ N(0, q(c, x, a))`, and an observation made of zero or more
/// mutually independent measurement blocks `z_k = hx(c', x', a, o, k) + v_k`,
/// `v_k ~ N(0, r(a, o, k))` of dimension `M`.
///
/// `Context` is a known, deterministically evolving part of the state that `f` and `h` may read
/// (a time step, a sensor pose); use `()` when there is none. Every [`GaussianModel`]
/// implements this trait with its POMDP state as the context.
///
/// A complete model and a three-hypothesis mixture over it are in the crate documentation of
/// mdh-belief; `crates/mdh-belief/examples/filter_only.rs` checks one against exact Bayes.
pub trait KalmanModel<const N: usize, const M: usize> {
    /// The known part of the state (`()` when there is none).
    type Context: Clone + std::fmt::Debug;
    /// The control input `a` (`()` when there is none).
    type Action;
    /// The observation `o` (holding the measurement blocks).
    type Observation;

    /// The initial mean, covariance and context.
    fn prior(&self) -> (SVector<f64, N>, SMatrix<f64, N, N>, Self::Context);

    /// The noise-free transition `f(x, a)` in context `c`.
    fn fx(&self, c: &Self::Context, x: &SVector<f64, N>, a: &Self::Action) -> SVector<f64, N>;

    /// The context after a step from context `c` and mean `x` with action `a`.
    fn next_context(
        &self,
        c: &Self::Context,
        x: &SVector<f64, N>,
        a: &Self::Action,
    ) -> Self::Context;

    /// The noise-free step of `B` points from context `c`: `f(x_i, a)` and the context after
    /// each, as [`fx`](Self::fx) and [`next_context`](Self::next_context) give them (the
    /// default). A UKF propagates its sigma points through this method (the mean alone, then the
    /// others 8 at a time, then 4, then one), so a model may override it to integrate a batch in
    /// lock-step or to share work between `f` and the next context; the results must be those of
    /// the single calls.
    fn transitions<const B: usize>(
        &self,
        c: &Self::Context,
        xs: [&SVector<f64, N>; B],
        a: &Self::Action,
    ) -> [(SVector<f64, N>, Self::Context); B] {
        xs.map(|x| (self.fx(c, x, a), self.next_context(c, x, a)))
    }

    /// The process noise covariance `Q` of a step from context `c` and mean `x` with action `a`.
    fn q(&self, c: &Self::Context, x: &SVector<f64, N>, a: &Self::Action) -> SMatrix<f64, N, N>;

    /// The number of measurement blocks in `o` (0: nothing measured, a pure prediction).
    fn z_count(&self, a: &Self::Action, o: &Self::Observation) -> usize;

    /// The value `z_k` of measurement block `k < z_count`.
    fn z(&self, a: &Self::Action, o: &Self::Observation, k: usize) -> SVector<f64, M>;

    /// The noise-free measurement `h_k(x')` of block `k`, in the next context `c'`.
    fn hx(
        &self,
        c: &Self::Context,
        x: &SVector<f64, N>,
        a: &Self::Action,
        o: &Self::Observation,
        k: usize,
    ) -> SVector<f64, M>;

    /// The measurement noise covariance `R_k` of block `k`.
    fn r(&self, a: &Self::Action, o: &Self::Observation, k: usize) -> SMatrix<f64, M, M>;

    /// Residual `z - z_hat` (override to wrap angles).
    fn residual_z(&self, z: &SVector<f64, M>, z_hat: &SVector<f64, M>) -> SVector<f64, M> {
        z - z_hat
    }

    /// Residual `x - x_hat` (override for angle states).
    fn residual_x(&self, x: &SVector<f64, N>, x_hat: &SVector<f64, N>) -> SVector<f64, N> {
        x - x_hat
    }

    /// Weighted mean of measurement sigma points (override for angles).
    fn z_mean(&self, points: &[SVector<f64, M>], weights: &[f64]) -> SVector<f64, M> {
        weighted_mean(points, weights)
    }

    /// Weighted mean of state sigma points (override for angle states).
    fn x_mean(&self, points: &[SVector<f64, N>], weights: &[f64]) -> SVector<f64, N> {
        weighted_mean(points, weights)
    }
}

/// `sum_i w_i p_i`: the default mean of sigma points (of [`KalmanModel`] and
/// [`GaussianModel`]), summed in point order.
pub(crate) fn weighted_mean<const D: usize>(
    points: &[SVector<f64, D>],
    weights: &[f64],
) -> SVector<f64, D> {
    points
        .iter()
        .zip(weights)
        .fold(SVector::zeros(), |acc, (p, &w)| acc + p * w)
}

impl<P: GaussianModel<N, M>, const N: usize, const M: usize> KalmanModel<N, M> for P {
    type Context = P::State;
    type Action = P::Action;
    type Observation = P::Observation;

    fn prior(&self) -> (SVector<f64, N>, SMatrix<f64, N, N>, Self::Context) {
        let (mean, cov) = self.initial_gaussian();
        let context = self.with_state_vector(&self.initial_context(), &mean);
        (mean, cov, context)
    }

    fn fx(&self, c: &Self::Context, x: &SVector<f64, N>, a: &Self::Action) -> SVector<f64, N> {
        self.state_vector(&self.mean_transition(&self.with_state_vector(c, x), a))
    }

    fn next_context(
        &self,
        c: &Self::Context,
        x: &SVector<f64, N>,
        a: &Self::Action,
    ) -> Self::Context {
        self.mean_transition(&self.with_state_vector(c, x), a)
    }

    /// Through [`GaussianModel::mean_transitions`]: each next state is `f(x_i)`'s state and the
    /// next context at once.
    fn transitions<const B: usize>(
        &self,
        c: &Self::Context,
        xs: [&SVector<f64, N>; B],
        a: &Self::Action,
    ) -> [(SVector<f64, N>, Self::Context); B] {
        let s = xs.map(|x| self.with_state_vector(c, x));
        self.mean_transitions(s.each_ref(), a)
            .map(|next| (self.state_vector(&next), next))
    }

    fn q(&self, c: &Self::Context, x: &SVector<f64, N>, a: &Self::Action) -> SMatrix<f64, N, N> {
        self.process_noise(&self.with_state_vector(c, x), a)
    }

    fn z_count(&self, a: &Self::Action, o: &Self::Observation) -> usize {
        self.measurement_count(a, o)
    }

    fn z(&self, a: &Self::Action, o: &Self::Observation, k: usize) -> SVector<f64, M> {
        self.measurement(a, o, k)
    }

    fn hx(
        &self,
        c: &Self::Context,
        x: &SVector<f64, N>,
        a: &Self::Action,
        o: &Self::Observation,
        k: usize,
    ) -> SVector<f64, M> {
        self.measurement_function(&self.with_state_vector(c, x), a, o, k)
    }

    fn r(&self, a: &Self::Action, o: &Self::Observation, k: usize) -> SMatrix<f64, M, M> {
        self.measurement_noise(a, o, k)
    }

    fn residual_z(&self, z: &SVector<f64, M>, z_hat: &SVector<f64, M>) -> SVector<f64, M> {
        self.measurement_residual(z, z_hat)
    }

    fn residual_x(&self, x: &SVector<f64, N>, x_hat: &SVector<f64, N>) -> SVector<f64, N> {
        self.state_residual(x, x_hat)
    }

    fn z_mean(&self, points: &[SVector<f64, M>], weights: &[f64]) -> SVector<f64, M> {
        self.measurement_mean(points, weights)
    }

    fn x_mean(&self, points: &[SVector<f64, N>], weights: &[f64]) -> SVector<f64, N> {
        self.state_mean(points, weights)
    }
}

/// The result of one filter step (predict and correct).
#[derive(Debug, Clone)]
pub struct FilterStep<B> {
    /// The posterior belief.
    pub belief: B,
    /// `ln p(o | b, a)`: the log marginal likelihood of the observation under the predicted
    /// belief. Finite even after a recovery.
    pub log_marginal_likelihood: f64,
    /// A recovery the filter had to make, if any.
    pub recovery: Option<Recovery>,
}

/// A Bayesian filter: `init`, `predict`, and `step` (predict, then correct with `o`).
///
/// Implemented by the particle filter over a [`ParticleModel`] and the UKF over a
/// [`KalmanModel`] (mdh-belief); [`crate::MultipleModel`] runs one filter per hypothesis.
pub trait Filter {
    /// The control input.
    type Action;
    /// The observation.
    type Observation;
    /// The belief representation (particles, a Gaussian, ...).
    type Belief: Clone + std::fmt::Debug;

    /// The initial belief from the model's prior.
    fn init<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Self::Belief>;

    /// The predicted belief `p(s' | b, a)`, with no observation.
    fn predict<R: Rng + ?Sized>(
        &self,
        b: &Self::Belief,
        a: &Self::Action,
        rng: &mut R,
    ) -> Result<Self::Belief>;

    /// Predict with `a`, then correct with `o`.
    fn step<R: Rng + ?Sized>(
        &self,
        b: &Self::Belief,
        a: &Self::Action,
        o: &Self::Observation,
        rng: &mut R,
    ) -> Result<FilterStep<Self::Belief>>;
}
