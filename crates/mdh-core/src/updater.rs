//! The belief updater interface (POMDPs.jl's `Updater`).

use crate::{Pomdp, Result};
use rand::Rng;

/// What went wrong inside an update that the filter recovered from. Reported, never silent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recovery {
    /// Every particle weight was zero or non-finite; the filter fell back to its documented rule.
    ParticleDepletion,
    /// A covariance was not positive definite and was repaired (e.g. by diagonal jitter).
    CovarianceRepaired,
}

/// The result of one predict + correct step.
#[derive(Debug, Clone)]
pub struct Update<B> {
    /// The posterior belief `b'`.
    pub belief: B,
    /// `ln p(o | b, a)`: the log marginal likelihood of the observation under the prior belief.
    /// Finite even after a recovery (very small when the model could not explain `o`).
    pub log_marginal_likelihood: f64,
    /// `E_{s ~ b}[R(s, a)]` estimated from the particles or sigma points propagated in this update,
    /// with the prior weights, using [`Pomdp::reward`] (the reward with the observation averaged
    /// out, never the realised reward of `o`).
    pub expected_reward: f64,
    /// A recovery the filter had to make, if any.
    pub recovery: Option<Recovery>,
}

/// A Bayesian filter for one POMDP: `update(b, a, o) -> b'` with an explicit RNG.
///
/// The updater owns (or borrows) the POMDP it filters for, so that a hypothesis of the MDH-BMDP is
/// exactly one updater: its model is the hypothesis-conditioned POMDP `P_i`.
pub trait Updater {
    /// The POMDP this updater filters for.
    type Model: Pomdp;
    /// The belief representation (particles, a Gaussian, ...).
    type Belief: Clone + std::fmt::Debug;

    /// The POMDP whose dynamics and observations this updater uses.
    fn model(&self) -> &Self::Model;

    /// The initial belief `b0`.
    fn initial_belief<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Self::Belief>;

    /// Predict with the model's dynamics and correct with `o`.
    fn update<R: Rng + ?Sized>(
        &self,
        b: &Self::Belief,
        a: &ActionOf<Self>,
        o: &ObservationOf<Self>,
        rng: &mut R,
    ) -> Result<Update<Self::Belief>>;

    /// Draws a state `s ~ b`.
    fn sample_state<R: Rng + ?Sized>(&self, b: &Self::Belief, rng: &mut R) -> StateOf<Self>;

    /// `E_{s ~ b}[f(s)]` (weighted mean over particles, or over sigma points for a Gaussian).
    fn expectation<F: FnMut(&StateOf<Self>) -> f64>(&self, b: &Self::Belief, f: F) -> f64;

    /// Whether the belief is terminal: by default, when at least half of its mass is on terminal
    /// states.
    fn is_terminal(&self, b: &Self::Belief) -> bool {
        let m = self.model();
        self.expectation(b, |s| if m.is_terminal(s) { 1.0 } else { 0.0 }) >= 0.5
    }
}

/// The state type of an updater's model.
pub type StateOf<U> = <<U as Updater>::Model as Pomdp>::State;
/// The action type of an updater's model.
pub type ActionOf<U> = <<U as Updater>::Model as Pomdp>::Action;
/// The observation type of an updater's model.
pub type ObservationOf<U> = <<U as Updater>::Model as Pomdp>::Observation;

/// An updater whose beliefs can be represented by fewer particles: the in-tree particle budget of
/// PFT-DPW, where the planner's belief nodes carry `n` particles per hypothesis while the real
/// belief keeps its own count. Every later update of a reduced belief keeps its size.
pub trait ReduceBelief: Updater {
    /// A belief of at most `n` equally weighted particles representing `b`, drawn
    /// deterministically (no random numbers, so planning from it consumes the same random stream
    /// as planning from `b`); a clone of `b` when it has `n` particles or fewer.
    fn reduce(&self, b: &Self::Belief, n: usize) -> Self::Belief;
}
