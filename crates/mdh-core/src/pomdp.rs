//! The generative POMDP interface and its optional capabilities.
//!
//! A problem implements [`Pomdp`] (the generative model `step(s, a, rng) -> (s', o, r)`, split into
//! its transition, observation and reward parts so that filters can call the part they need), then
//! whichever capabilities its updaters need: [`ObservationModel`] for particle filters,
//! [`GaussianModel`] for Kalman-type filters.

use nalgebra::{SMatrix, SVector};
use rand::{Rng, RngExt};

/// The action space of a problem.
#[derive(Debug, Clone, Copy)]
pub enum Actions<'a, A> {
    /// A finite, state-independent set of actions.
    Finite(&'a [A]),
    /// A continuous (or very large) space: draw actions with [`Pomdp::sample_action`].
    Continuous,
}

impl<A> Actions<'_, A> {
    /// The finite action slice, if the space is finite.
    pub fn as_slice(&self) -> Option<&[A]> {
        match self {
            Actions::Finite(a) => Some(a),
            Actions::Continuous => None,
        }
    }
}

/// One draw of the generative model: next state, observation and reward.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition<S, O> {
    /// The next state `s'`.
    pub next_state: S,
    /// The observation `o ~ Z(. | a, s')`.
    pub observation: O,
    /// The realised reward `R(s, a, s', o)` ([`Pomdp::sampled_reward`]).
    pub reward: f64,
}

/// A generative POMDP (the paper's Algorithm 1; POMDPs.jl's `gen`).
///
/// The three parts [`transition`](Self::transition), [`observation`](Self::observation) and
/// [`reward`](Self::reward) are separate so that a particle filter can propagate particles without
/// drawing observations; [`step`](Self::step) composes them.
///
/// Rewards come in two methods so that a belief's reward is right by construction:
/// [`reward`](Self::reward)`(s, a, s')` is the reward with the observation averaged out, which
/// beliefs are scored with, and [`sampled_reward`](Self::sampled_reward)`(s, a, s', o)` is the
/// realised reward that [`step`](Self::step) returns, by default the same. Only a problem whose
/// reward depends on the observation overrides `sampled_reward`; it cannot score a belief with
/// the realised observation by mistake, since `reward` never sees one.
pub trait Pomdp {
    /// Underlying state `s` (include the step count when the problem has a horizon).
    type State: Clone + std::fmt::Debug;
    /// Action `a`.
    type Action: Clone + PartialEq + std::fmt::Debug;
    /// Observation `o`.
    type Observation: Clone + std::fmt::Debug;

    /// Discount factor `gamma` in `(0, 1]`.
    fn discount(&self) -> f64;

    /// Whether `s` is terminal (no further reward).
    fn is_terminal(&self, s: &Self::State) -> bool;

    /// Draws an initial state `s0 ~ b0`.
    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> Self::State;

    /// The action space.
    fn actions(&self) -> Actions<'_, Self::Action>;

    /// Draws an action (uniformly from a finite set by default). Problems with
    /// [`Actions::Continuous`] must override this.
    fn sample_action<R: Rng + ?Sized>(&self, _s: &Self::State, rng: &mut R) -> Self::Action {
        match self.actions() {
            Actions::Finite(a) => a[rng.random_range(0..a.len())].clone(),
            Actions::Continuous => unimplemented!(
                "a problem with a continuous action space must implement Pomdp::sample_action"
            ),
        }
    }

    /// Draws `s' ~ T(. | s, a)`.
    fn transition<R: Rng + ?Sized>(
        &self,
        s: &Self::State,
        a: &Self::Action,
        rng: &mut R,
    ) -> Self::State;

    /// Whether [`transition`](Self::transition)'s distribution is the same for every action: the
    /// action changes only what is observed or rewarded (sensor tasking, pointing a camera), not
    /// how the state moves. A planner may then propagate one sample of a node's states and share
    /// it among the node's actions (MdhPomcpow's bags). `false` by default; return `true` only
    /// when it holds for every state and action.
    fn transition_ignores_action(&self) -> bool {
        false
    }

    /// Draws `s'` for a batch of `B` states, as `B` calls of [`transition`](Self::transition) in
    /// order would (which is the default). Particle filters propagate through this method, so a
    /// problem may override it to interleave the batch's independent computations (e.g.
    /// integrate `B` states in lock-step), drawing its random numbers in the same order as the
    /// calls, so that results do not depend on the batching.
    fn transitions<R: Rng + ?Sized, const B: usize>(
        &self,
        s: [&Self::State; B],
        a: &Self::Action,
        rng: &mut R,
    ) -> [Self::State; B] {
        s.map(|s| self.transition(s, a, rng))
    }

    /// Draws `o ~ Z(. | s, a, s')`.
    fn observation<R: Rng + ?Sized>(
        &self,
        s: &Self::State,
        a: &Self::Action,
        next_state: &Self::State,
        rng: &mut R,
    ) -> Self::Observation;

    /// The reward of a step from `s` to `s'` under `a`, with the observation averaged out:
    /// `R(s, a, s') = E[R(s, a, s', o) | s, a, s']` (POMDPs.jl's `reward(m, s, a, sp)`).
    ///
    /// This is the reward a belief is scored with: the base term `E_{s ~ b}[R(s, a)]` of the
    /// belief reward is estimated by averaging `reward(s, a, s')` over the belief's particles or
    /// sigma points `s` and their propagated `s'`. It takes no observation on purpose: the
    /// observation an agent receives is one draw conditioned on the *true* state, so scoring every
    /// particle with it would not average the reward over the observation that particle would
    /// produce. A problem whose realised reward depends on `o` (e.g. a reward paid only on
    /// detection) returns its conditional mean here (e.g. `p_detect * value`) and the realised
    /// value in [`sampled_reward`](Self::sampled_reward).
    fn reward(&self, s: &Self::State, a: &Self::Action, next_state: &Self::State) -> f64;

    /// The realised reward `R(s, a, s', o)` of a step that produced the observation `o`: what
    /// [`step`](Self::step) returns (and so what the simulated agent collects and rollouts add).
    /// The default is [`reward`](Self::reward), which is right whenever the reward does not depend
    /// on `o`. A problem whose reward does depend on `o` overrides this method with the realised
    /// value and keeps `reward` its conditional mean over `o ~ Z(. | s, a, s')`, so that
    /// `E[sampled_reward(s, a, s', o) | s, a, s'] = reward(s, a, s')`.
    fn sampled_reward(
        &self,
        s: &Self::State,
        a: &Self::Action,
        next_state: &Self::State,
        _o: &Self::Observation,
    ) -> f64 {
        self.reward(s, a, next_state)
    }

    /// The exact discounted return of taking action `a` at every step from `s` for at most
    /// `depth` steps, stopping at a terminal state, when it is the same for every random draw and
    /// known in closed form (e.g. a "keep the plan" action whose reward is always 0). A rollout
    /// with [`crate::FixedPolicy`]`(a)` returns it instead of simulating, so it must equal, bit
    /// for bit, what the simulated rollout would return. `None` (the default): simulate.
    fn fixed_action_return(
        &self,
        _s: &Self::State,
        _a: &Self::Action,
        _depth: usize,
    ) -> Option<f64> {
        None
    }

    /// The generative model `G(P, s, a) -> (s', o, r)` (the paper's Algorithm 1).
    fn step<R: Rng + ?Sized>(
        &self,
        s: &Self::State,
        a: &Self::Action,
        rng: &mut R,
    ) -> Transition<Self::State, Self::Observation> {
        let next_state = self.transition(s, a, rng);
        let observation = self.observation(s, a, &next_state, rng);
        let reward = self.sampled_reward(s, a, &next_state, &observation);
        Transition {
            next_state,
            observation,
            reward,
        }
    }
}

/// Observation log-likelihood `ln p(o | s, a, s')`: the capability particle filters need.
pub trait ObservationModel: Pomdp {
    /// `ln p(o | s, a, s')`. May be `-inf` for impossible observations; must not be NaN.
    fn observation_log_likelihood(
        &self,
        s: &Self::State,
        a: &Self::Action,
        next_state: &Self::State,
        o: &Self::Observation,
    ) -> f64;

    /// `ln p(o | s_i, a, s'_i)` for a batch of `B` transitions, in order, as `B` calls of
    /// [`observation_log_likelihood`](Self::observation_log_likelihood) would give (which is the
    /// default). Particle filters weight each batch they propagate through this method, so a
    /// problem may override it to compute the batch in lock-step; it must then return the same
    /// values bit for bit, so that results do not depend on the batching.
    fn observation_log_likelihoods<const B: usize>(
        &self,
        s: [&Self::State; B],
        a: &Self::Action,
        next_states: &[Self::State; B],
        o: &Self::Observation,
    ) -> [f64; B] {
        std::array::from_fn(|i| self.observation_log_likelihood(s[i], a, &next_states[i], o))
    }
}

/// The Gaussian (Kalman-type) view of a POMDP: a filtered part `x in R^N` of the state with
/// additive-noise dynamics `x' = f(x, a) + w`, `w ~ N(0, Q)`, and an observation made of zero or
/// more measurement blocks `z_k = h_k(x') + v_k`, `v_k ~ N(0, R_k)`, each of dimension `M` and
/// mutually independent (so a filter may process them one after another).
///
/// The rest of the state (e.g. the step count, objects the belief does not track) is *known*: the
/// filter keeps a context state and lets the problem carry it forward in
/// [`mean_transition`](Self::mean_transition).
///
/// Vocabulary: a *state* is a full POMDP state ([`Pomdp::State`]); the *state vector* `x` is its
/// filtered part in `R^N`; a *context* is a full state of which only the known part is read.
/// [`state_vector`](Self::state_vector) reads `x` out of a state and
/// [`with_state_vector`](Self::with_state_vector) writes `x` into a copy of a context. Every
/// `GaussianModel` is also a [`crate::KalmanModel`] (with the POMDP state as its context); a
/// model used for filtering only can implement that trait alone.
pub trait GaussianModel<const N: usize, const M: usize>: Pomdp {
    /// Initial mean and covariance of the filtered part.
    fn initial_gaussian(&self) -> (SVector<f64, N>, SMatrix<f64, N, N>);

    /// A context carrying the known part of the initial state (e.g. `t = 0`); its filtered part
    /// is ignored (the filter writes the initial mean into it).
    fn initial_context(&self) -> Self::State;

    /// The filtered part of a state.
    fn state_vector(&self, s: &Self::State) -> SVector<f64, N>;

    /// The full state with the known part of `context` and the state vector `x` (e.g. a sigma
    /// point).
    fn with_state_vector(&self, context: &Self::State, x: &SVector<f64, N>) -> Self::State;

    /// The noise-free transition `f(s, a)`: the filtered part's mean dynamics, and the known part
    /// carried forward (e.g. `t + 1`).
    fn mean_transition(&self, s: &Self::State, a: &Self::Action) -> Self::State;

    /// The noise-free transitions of a batch of `B` states, as `B` calls of
    /// [`mean_transition`](Self::mean_transition) would give (the default). A Kalman-type filter
    /// propagates its sigma points through this method, so a problem may override it to integrate
    /// the batch in lock-step; the results must be those of the single calls.
    fn mean_transitions<const B: usize>(
        &self,
        s: [&Self::State; B],
        a: &Self::Action,
    ) -> [Self::State; B] {
        s.map(|s| self.mean_transition(s, a))
    }

    /// Process noise covariance `Q` for a step from `s` with action `a`.
    fn process_noise(&self, s: &Self::State, a: &Self::Action) -> SMatrix<f64, N, N>;

    /// Number of measurement blocks of the filtered part that `o` holds (0 when nothing was measured).
    fn measurement_count(&self, a: &Self::Action, o: &Self::Observation) -> usize;

    /// The value `z_k` of measurement block `k < measurement_count`.
    fn measurement(&self, a: &Self::Action, o: &Self::Observation, k: usize) -> SVector<f64, M>;

    /// The predicted measurement `h_k(s')` of block `k` for the (full) state `s'`.
    fn measurement_function(
        &self,
        next_state: &Self::State,
        a: &Self::Action,
        o: &Self::Observation,
        k: usize,
    ) -> SVector<f64, M>;

    /// Measurement noise covariance `R_k` of block `k`.
    fn measurement_noise(
        &self,
        a: &Self::Action,
        o: &Self::Observation,
        k: usize,
    ) -> SMatrix<f64, M, M>;

    /// Residual `z - z_hat` (override to wrap angles to `(-pi, pi]`).
    fn measurement_residual(
        &self,
        z: &SVector<f64, M>,
        z_hat: &SVector<f64, M>,
    ) -> SVector<f64, M> {
        z - z_hat
    }

    /// Residual `x - x_hat` of the filtered part (override for angle states).
    fn state_residual(&self, x: &SVector<f64, N>, x_hat: &SVector<f64, N>) -> SVector<f64, N> {
        x - x_hat
    }

    /// Weighted mean of measurement sigma points (override for angles, e.g. a circular mean).
    fn measurement_mean(&self, points: &[SVector<f64, M>], weights: &[f64]) -> SVector<f64, M> {
        crate::filter::weighted_mean(points, weights)
    }

    /// Weighted mean of state sigma points (override for angle states).
    fn state_mean(&self, points: &[SVector<f64, N>], weights: &[f64]) -> SVector<f64, N> {
        crate::filter::weighted_mean(points, weights)
    }
}

/// A POMDP whose state is a product of `K` independent factors (e.g. independently moving
/// objects): the capability a factored particle filter needs, which keeps one particle set per
/// factor instead of one over the joint state.
///
/// Contract (what makes the factored filter exact in the limit of many particles):
/// * the initial state distribution is the product of [`initial_factor`](Self::initial_factor)
///   over `k < K`;
/// * each factor moves independently of the others
///   ([`factor_transition`](Self::factor_transition) depends on factor `k` and the action only);
/// * the observation likelihood is a sum of per-factor terms,
///   `ln p(o | s, a, s') = sum_k factor_log_likelihood(k, s_k, a, s'_k, o)`, where a factor the
///   observation says nothing about contributes exactly 0;
/// * the reward [`Pomdp::reward`] is a sum of per-factor terms likewise
///   ([`factor_reward`](Self::factor_reward)).
///
/// Under this contract the posterior stays a product over factors, so evidence about one factor
/// never resamples (and so never impoverishes) the particles of another.
pub trait FactoredPomdp: Pomdp {
    /// The state of one factor.
    type Factor: Clone + std::fmt::Debug;

    /// The number of factors `K` (at least 1).
    fn factor_count(&self) -> usize;

    /// Draws factor `k` of an initial state.
    fn initial_factor<R: Rng + ?Sized>(&self, k: usize, rng: &mut R) -> Self::Factor;

    /// Draws factor `k` of the next state from its current value `s_k`.
    fn factor_transition<R: Rng + ?Sized>(
        &self,
        k: usize,
        s_k: &Self::Factor,
        a: &Self::Action,
        rng: &mut R,
    ) -> Self::Factor;

    /// Draws factor `k`'s next values for a batch of `B` particles, as `B` calls of
    /// [`factor_transition`](Self::factor_transition) in order would (which is the default). A
    /// problem may override it to interleave the batch's independent computations (e.g. integrate
    /// `B` particles in lock-step), drawing its random numbers in the same order as the calls, so
    /// that results do not depend on the batching.
    fn factor_transitions<R: Rng + ?Sized, const B: usize>(
        &self,
        k: usize,
        s: [&Self::Factor; B],
        a: &Self::Action,
        rng: &mut R,
    ) -> [Self::Factor; B] {
        s.map(|s_k| self.factor_transition(k, s_k, a, rng))
    }

    /// Factor `k`'s term of `ln p(o | s, a, s')`; exactly 0 when `o` carries no information about
    /// factor `k`. May be `-inf`; must not be NaN.
    fn factor_log_likelihood(
        &self,
        k: usize,
        s_k: &Self::Factor,
        a: &Self::Action,
        next_k: &Self::Factor,
        o: &Self::Observation,
    ) -> f64;

    /// Factor `k`'s terms of `ln p(o | s, a, s')` for a batch of `B` particles, in order, as `B`
    /// calls of [`factor_log_likelihood`](Self::factor_log_likelihood) would give (which is the
    /// default); an override must return the same values bit for bit.
    fn factor_log_likelihoods<const B: usize>(
        &self,
        k: usize,
        s: [&Self::Factor; B],
        a: &Self::Action,
        next: &[Self::Factor; B],
        o: &Self::Observation,
    ) -> [f64; B] {
        std::array::from_fn(|i| self.factor_log_likelihood(k, s[i], a, &next[i], o))
    }

    /// Factor `k`'s term of [`Pomdp::reward`]:
    /// `reward(s, a, s') = sum_k factor_reward(k, s_k, a, s'_k)`.
    fn factor_reward(
        &self,
        k: usize,
        s_k: &Self::Factor,
        a: &Self::Action,
        next_k: &Self::Factor,
    ) -> f64;

    /// Whether factor `k`'s value marks the state terminal (e.g. it carries the step count).
    fn factor_is_terminal(&self, k: usize, s_k: &Self::Factor) -> bool;

    /// The joint state whose factor `k` is `part(k)`, for `k < K` in order.
    fn compose<F: FnMut(usize) -> Self::Factor>(&self, part: F) -> Self::State;
}
