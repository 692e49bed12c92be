//! One episode of the plan-act-observe-estimate loop (POMDPs.jl's `simulate` with a
//! `HistoryRecorder`), generic over the true world, the belief updater and the planner.
//!
//! The loop is the only code here: what is measured, recorded, written or displayed is done by
//! [`Observer`]s (as argmin's observers), so the loop stays the same whether a run is traced,
//! streamed to JSONL, scored by the MDH decision metrics or shown on a progress bar.

use crate::SimError;
use mdh_core::{
    JointBelief, MdhBmdp, MdhUpdateInfo, PlanInfo, Planner, Pomdp, Updater, derive_seed,
    rng_from_seed,
};
use rand::Rng;

/// Sub-stream indices under an episode's seed: one generator per purpose, so that (e.g.) a
/// planner drawing more numbers never changes the true world's trajectory.
pub mod stream {
    /// The true world: initial state, transitions, observations.
    pub const WORLD: u64 = 0;
    /// The belief updater: initial belief and every update.
    pub const BELIEF: u64 = 1;
    /// The planner, one generator per step: `derive_seed(seed, [PLANNER, step])`.
    pub const PLANNER: u64 = 2;
    /// The draw of the true hypothesis from the prior.
    pub const TRUTH: u64 = 3;
}

/// A belief updater as the loop sees it (POMDPs.jl's `Updater`): an initial belief and
/// `update(b, a, o)`, with whatever the update reports (`Info`) passed on to the observers.
pub trait BeliefUpdater {
    /// The belief.
    type Belief;
    /// The action type.
    type Action;
    /// The observation type.
    type Observation;
    /// What one update reports (e.g. [`MdhUpdateInfo`]).
    type Info;
    /// The initial belief.
    fn initial_belief<R: Rng + ?Sized>(&self, rng: &mut R) -> mdh_core::Result<Self::Belief>;
    /// The posterior after action `a` and observation `o`, and the update's report.
    fn update<R: Rng + ?Sized>(
        &self,
        b: &Self::Belief,
        a: &Self::Action,
        o: &Self::Observation,
        rng: &mut R,
    ) -> mdh_core::Result<(Self::Belief, Self::Info)>;
}

/// The MDH-BMDP is the joint belief's updater (Algorithm 3).
impl<U: Updater> BeliefUpdater for MdhBmdp<U> {
    type Belief = JointBelief<U::Belief>;
    type Action = mdh_core::ActionOf<U>;
    type Observation = mdh_core::ObservationOf<U>;
    type Info = MdhUpdateInfo;
    fn initial_belief<R: Rng + ?Sized>(&self, rng: &mut R) -> mdh_core::Result<Self::Belief> {
        MdhBmdp::initial_belief(self, rng)
    }
    fn update<R: Rng + ?Sized>(
        &self,
        b: &Self::Belief,
        a: &Self::Action,
        o: &Self::Observation,
        rng: &mut R,
    ) -> mdh_core::Result<(Self::Belief, MdhUpdateInfo)> {
        MdhBmdp::update(self, b, a, o, rng)
    }
}

/// The coordinates of one episode: its seed and its step limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EpisodeSetup {
    /// The episode's seed: every random stream of the episode is derived from it ([`stream`]).
    pub seed: u64,
    /// At most this many steps (the world's terminal condition may end the episode earlier).
    pub max_steps: usize,
}

/// One step as the observers see it: the true transition, the beliefs before and after, and what
/// the planner and the updater reported.
#[derive(Debug)]
pub struct Step<'a, W: Pomdp, U: BeliefUpdater> {
    /// Actions taken before this one (0 for the first step).
    pub t: usize,
    /// The true state before the action.
    pub state: &'a W::State,
    /// The action taken.
    pub action: &'a W::Action,
    /// The true next state.
    pub next_state: &'a W::State,
    /// The observation received.
    pub observation: &'a W::Observation,
    /// The realised base reward with the true states, `R(s, a, s', o)` (`Pomdp::sampled_reward`,
    /// undiscounted).
    pub reward: f64,
    /// The belief the action was planned from.
    pub belief: &'a U::Belief,
    /// The belief after the update with `observation`.
    pub next_belief: &'a U::Belief,
    /// The planner's report.
    pub plan: &'a PlanInfo<W::Action>,
    /// The updater's report.
    pub update: &'a U::Info,
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeEnd {
    /// Actions taken.
    pub steps: usize,
    /// `sum_t gamma^t r_t` with the true states.
    pub discounted_reward: f64,
    /// `sum_t r_t`.
    pub total_reward: f64,
    /// Whether the world reached a terminal state (otherwise the step limit ended it).
    pub terminal: bool,
}

/// Receives an episode's start, every step and its end. Every call may fail; the loop then stops
/// and returns the error.
pub trait Observer<W: Pomdp, U: BeliefUpdater> {
    /// Called once with the true initial state and the initial belief.
    fn on_start(&mut self, _state: &W::State, _belief: &U::Belief) -> Result<(), SimError> {
        Ok(())
    }
    /// Called after each step's update.
    fn on_step(&mut self, step: &Step<'_, W, U>) -> Result<(), SimError>;
    /// Called once at the end with the final belief.
    fn on_end(&mut self, _end: &EpisodeEnd, _belief: &U::Belief) -> Result<(), SimError> {
        Ok(())
    }
}

/// An observer that does nothing.
impl<W: Pomdp, U: BeliefUpdater> Observer<W, U> for () {
    fn on_step(&mut self, _: &Step<'_, W, U>) -> Result<(), SimError> {
        Ok(())
    }
}

impl<W: Pomdp, U: BeliefUpdater, O: Observer<W, U> + ?Sized> Observer<W, U> for &mut O {
    fn on_start(&mut self, s: &W::State, b: &U::Belief) -> Result<(), SimError> {
        (**self).on_start(s, b)
    }
    fn on_step(&mut self, step: &Step<'_, W, U>) -> Result<(), SimError> {
        (**self).on_step(step)
    }
    fn on_end(&mut self, end: &EpisodeEnd, b: &U::Belief) -> Result<(), SimError> {
        (**self).on_end(end, b)
    }
}

/// Two observers, called in order.
impl<W: Pomdp, U: BeliefUpdater, A: Observer<W, U>, B: Observer<W, U>> Observer<W, U> for (A, B) {
    fn on_start(&mut self, s: &W::State, b: &U::Belief) -> Result<(), SimError> {
        self.0.on_start(s, b)?;
        self.1.on_start(s, b)
    }
    fn on_step(&mut self, step: &Step<'_, W, U>) -> Result<(), SimError> {
        self.0.on_step(step)?;
        self.1.on_step(step)
    }
    fn on_end(&mut self, end: &EpisodeEnd, b: &U::Belief) -> Result<(), SimError> {
        self.0.on_end(end, b)?;
        self.1.on_end(end, b)
    }
}

/// Runs one episode: from a true initial state of `world` and the updater's initial belief,
/// repeat plan, act, observe, estimate until the true state is terminal or `max_steps` actions
/// were taken.
///
/// The world, the belief and each step's planner draw from their own generators derived from the
/// setup's seed ([`stream`]), so a planner's randomness depends neither on how many numbers
/// earlier steps drew nor on the filter. A non-finite base reward is an error.
pub fn simulate<W, U, P, O>(
    world: &W,
    updater: &U,
    planner: &mut P,
    setup: &EpisodeSetup,
    observer: &mut O,
) -> Result<EpisodeEnd, SimError>
where
    W: Pomdp,
    U: BeliefUpdater<Action = W::Action, Observation = W::Observation>,
    P: Planner<Belief = U::Belief, Action = W::Action>,
    O: Observer<W, U> + ?Sized,
{
    let gamma = world.discount();
    let mut world_rng = rng_from_seed(derive_seed(setup.seed, &[stream::WORLD]));
    let mut belief_rng = rng_from_seed(derive_seed(setup.seed, &[stream::BELIEF]));

    let mut s = world.initial_state(&mut world_rng);
    let mut b = updater.initial_belief(&mut belief_rng)?;
    observer.on_start(&s, &b)?;

    let (mut disc, mut total, mut discount) = (0.0, 0.0, 1.0);
    let mut steps = 0usize;
    while steps < setup.max_steps && !world.is_terminal(&s) {
        let mut plan_rng = rng_from_seed(derive_seed(setup.seed, &[stream::PLANNER, steps as u64]));
        let (a, plan) = planner.action(&b, &mut plan_rng)?;
        let tr = world.step(&s, &a, &mut world_rng);
        if !tr.reward.is_finite() {
            return Err(mdh_core::Error::Model(format!(
                "base reward is {} at step {steps}: non-finite values are not recorded",
                tr.reward
            ))
            .into());
        }
        disc += discount * tr.reward;
        total += tr.reward;
        discount *= gamma;
        let (b_next, info) = updater.update(&b, &a, &tr.observation, &mut belief_rng)?;
        observer.on_step(&Step {
            t: steps,
            state: &s,
            action: &a,
            next_state: &tr.next_state,
            observation: &tr.observation,
            reward: tr.reward,
            belief: &b,
            next_belief: &b_next,
            plan: &plan,
            update: &info,
        })?;
        s = tr.next_state;
        b = b_next;
        steps += 1;
    }
    let end = EpisodeEnd {
        steps,
        discounted_reward: disc,
        total_reward: total,
        terminal: world.is_terminal(&s),
    };
    observer.on_end(&end, &b)?;
    Ok(end)
}
