//! The generative MDP interface the planners see, and the planner interface.

use crate::{Actions, Result};
use rand::{Rng, RngExt};
use std::time::Duration;

/// A generative MDP: what a tree search plans in. A belief MDP (such as the MDH-BMDP) is one whose
/// states are beliefs.
pub trait Mdp {
    /// State (for a belief MDP, a belief).
    type State: Clone + std::fmt::Debug;
    /// Action.
    type Action: Clone + PartialEq + std::fmt::Debug;

    /// Discount factor `gamma`.
    fn discount(&self) -> f64;

    /// Whether `s` is terminal: a function of `s` alone (planners may evaluate it once per tree
    /// node and keep the answer).
    fn is_terminal(&self, s: &Self::State) -> bool;

    /// The action space.
    fn actions(&self) -> Actions<'_, Self::Action>;

    /// Draws an action (uniformly from a finite set by default). Problems with
    /// [`Actions::Continuous`] must override this.
    fn sample_action<R: Rng + ?Sized>(&self, _s: &Self::State, rng: &mut R) -> Self::Action {
        match self.actions() {
            Actions::Finite(a) => a[rng.random_range(0..a.len())].clone(),
            Actions::Continuous => unimplemented!(
                "an MDP with a continuous action space must implement Mdp::sample_action"
            ),
        }
    }

    /// Draws `(s', r)` from the generative model. Errors (e.g. a filter failure inside a belief
    /// update) propagate to the planner's caller.
    fn step<R: Rng + ?Sized>(
        &self,
        s: &Self::State,
        a: &Self::Action,
        rng: &mut R,
    ) -> Result<(Self::State, f64)>;
}

impl<M: Mdp + ?Sized> Mdp for &M {
    type State = M::State;
    type Action = M::Action;
    fn discount(&self) -> f64 {
        (**self).discount()
    }
    fn is_terminal(&self, s: &Self::State) -> bool {
        (**self).is_terminal(s)
    }
    fn actions(&self) -> Actions<'_, Self::Action> {
        (**self).actions()
    }
    fn sample_action<R: Rng + ?Sized>(&self, s: &Self::State, rng: &mut R) -> Self::Action {
        (**self).sample_action(s, rng)
    }
    fn step<R: Rng + ?Sized>(
        &self,
        s: &Self::State,
        a: &Self::Action,
        rng: &mut R,
    ) -> Result<(Self::State, f64)> {
        (**self).step(s, a, rng)
    }
}

/// Statistics of one root action after a search.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionStats<A> {
    /// The action.
    pub action: A,
    /// Visit count `N(s, a)`.
    pub visits: u64,
    /// Value estimate `Q(s, a)`.
    pub q: f64,
}

/// What a planner reports about one planning call.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanInfo<A> {
    /// Root actions with their visit counts and values.
    pub root: Vec<ActionStats<A>>,
    /// Number of nodes in the tree (state/belief nodes plus action nodes).
    pub tree_size: usize,
    /// Deepest level reached by a simulation.
    pub depth_reached: usize,
    /// Tree queries (simulations) performed.
    pub queries: u64,
    /// Wall-clock time spent planning.
    pub elapsed: Duration,
}

/// An online planner (POMDPs.jl's `Policy` produced by a `Solver`): chooses an action for a state or
/// belief, and says how it got there.
pub trait Planner {
    /// What the planner plans from (an MDP state, a belief, a particle set).
    type Belief;
    /// The action type.
    type Action;

    /// Plans from `b` and returns the chosen action with the search statistics.
    fn action<R: Rng + ?Sized>(
        &mut self,
        b: &Self::Belief,
        rng: &mut R,
    ) -> Result<(Self::Action, PlanInfo<Self::Action>)>;
}

/// A leaf value estimate for tree search (MCTS.jl's and POMCPOW.jl's `estimate_value`): the
/// value of `s` with `depth` steps left to plan in the model `M` the search plans in.
///
/// `S` is what a search holds at its leaves: DPW an [`Mdp`]'s state (a belief, in a belief MDP:
/// `ValueEstimate<M, M::State>`), POMCPOW and MdhPomcpow a [`Pomdp`](crate::Pomdp)'s state
/// (`ValueEstimate<P, P::State>`). One trait serves both, so one estimate (a constant, a
/// rollout) is written once for every planner that can use it.
pub trait ValueEstimate<M: ?Sized, S: ?Sized> {
    /// Estimates the discounted value of `s` over the remaining `depth` steps.
    fn estimate<R: Rng + ?Sized>(
        &mut self,
        model: &M,
        s: &S,
        depth: usize,
        rng: &mut R,
    ) -> Result<f64>;
}

/// A constant leaf value.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ConstantValue(pub f64);

impl<M: ?Sized, S: ?Sized> ValueEstimate<M, S> for ConstantValue {
    fn estimate<R: Rng + ?Sized>(&mut self, _: &M, _: &S, _: usize, _: &mut R) -> Result<f64> {
        Ok(self.0)
    }
}

/// Rollout with uniformly random actions in the MDP itself, to the remaining depth.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RandomMdpRollout;

impl<M: Mdp + ?Sized> ValueEstimate<M, M::State> for RandomMdpRollout {
    fn estimate<R: Rng + ?Sized>(
        &mut self,
        mdp: &M,
        s: &M::State,
        depth: usize,
        rng: &mut R,
    ) -> Result<f64> {
        let gamma = mdp.discount();
        let mut s = s.clone();
        let (mut value, mut discount) = (0.0, 1.0);
        for _ in 0..depth {
            if mdp.is_terminal(&s) {
                break;
            }
            let a = mdp.sample_action(&s, rng);
            let (sp, r) = mdp.step(&s, &a, rng)?;
            value += discount * r;
            discount *= gamma;
            s = sp;
        }
        Ok(value)
    }
}
