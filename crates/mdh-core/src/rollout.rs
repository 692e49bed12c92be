//! Rollout policies on the underlying POMDP and the state-rollout value estimate for belief MDPs.
//!
//! A rollout through a belief MDP would run a full belief update per step; instead, as in PFT-DPW,
//! the leaf value of a belief is estimated by sampling a state from it and rolling out the
//! underlying POMDP with a cheap policy.

use crate::{JointBelief, MdhBmdp, Mdp, Pomdp, Result, StateOf, Updater, ValueEstimate};
use rand::Rng;

/// A policy on the underlying POMDP's states, used for rollouts.
pub trait RolloutPolicy<P: Pomdp + ?Sized> {
    /// The action to take in state `s`.
    fn action<R: Rng + ?Sized>(&mut self, pomdp: &P, s: &P::State, rng: &mut R) -> P::Action;

    /// The exact value [`rollout`] would compute for this policy from `s` over at most `depth`
    /// steps, when it is known in closed form for every random draw; [`rollout`] then returns it
    /// without simulating (and draws no random numbers). `None` (the default) means "simulate".
    fn closed_form_value(&self, _pomdp: &P, _s: &P::State, _depth: usize) -> Option<f64> {
        None
    }
}

/// Uniformly random actions ([`Pomdp::sample_action`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RandomPolicy;

impl<P: Pomdp + ?Sized> RolloutPolicy<P> for RandomPolicy {
    fn action<R: Rng + ?Sized>(&mut self, pomdp: &P, s: &P::State, rng: &mut R) -> P::Action {
        pomdp.sample_action(s, rng)
    }
}

/// Always the same action (e.g. VDPTrack's "always look at object 2").
#[derive(Debug, Clone, PartialEq)]
pub struct FixedPolicy<A>(pub A);

impl<P: Pomdp<Action = A> + ?Sized, A: Clone> RolloutPolicy<P> for FixedPolicy<A> {
    fn action<R: Rng + ?Sized>(&mut self, _: &P, _: &P::State, _: &mut R) -> A {
        self.0.clone()
    }

    /// The problem's closed form for this action, if it declares one
    /// ([`Pomdp::fixed_action_return`]).
    fn closed_form_value(&self, pomdp: &P, s: &P::State, depth: usize) -> Option<f64> {
        pomdp.fixed_action_return(s, &self.0, depth)
    }
}

/// Discounted return of `policy` from state `s` over at most `depth` steps of `pomdp` (stopping at
/// a terminal state). When the policy declares the value in closed form
/// ([`RolloutPolicy::closed_form_value`]) that value is returned and nothing is simulated.
pub fn rollout<P: Pomdp + ?Sized, Pol: RolloutPolicy<P>, R: Rng + ?Sized>(
    pomdp: &P,
    policy: &mut Pol,
    s: &P::State,
    depth: usize,
    rng: &mut R,
) -> f64 {
    if let Some(v) = policy.closed_form_value(pomdp, s, depth) {
        return v;
    }
    let gamma = pomdp.discount();
    let mut s = s.clone();
    let (mut value, mut discount) = (0.0, 1.0);
    for _ in 0..depth {
        if pomdp.is_terminal(&s) {
            break;
        }
        let a = policy.action(pomdp, &s, rng);
        let t = pomdp.step(&s, &a, rng);
        value += discount * t.reward;
        discount *= gamma;
        s = t.next_state;
    }
    value
}

/// Leaf value of a joint belief: draw `s_H ~ b_H`, `s ~ b_x[s_H]`, and roll out hypothesis
/// `s_H`'s POMDP with the policy. Only the base reward is estimated (the hypothesis reward is left
/// to the tree). The draws of `s_H` and `s` are made even when the policy's value is known in
/// closed form (it may depend on them); only the simulation is skipped.
#[derive(Debug, Clone, PartialEq)]
pub struct StateRollout<Pol>(pub Pol);

impl<U, Pol> ValueEstimate<MdhBmdp<U>, JointBelief<U::Belief>> for StateRollout<Pol>
where
    U: Updater,
    Pol: RolloutPolicy<U::Model>,
{
    fn estimate<R: Rng + ?Sized>(
        &mut self,
        mdp: &MdhBmdp<U>,
        b: &JointBelief<U::Belief>,
        depth: usize,
        rng: &mut R,
    ) -> Result<f64> {
        if mdp.is_terminal(b) {
            return Ok(0.0);
        }
        let h = mdp.sample_hypothesis(b, rng);
        let u = &mdp.updaters()[h];
        let s: StateOf<U> = u.sample_state(&b.beliefs()[h], rng);
        Ok(rollout(u.model(), &mut self.0, &s, depth, rng))
    }
}

/// The same estimate for planners that borrow the MDH-BMDP.
impl<U, Pol> ValueEstimate<&MdhBmdp<U>, JointBelief<U::Belief>> for StateRollout<Pol>
where
    U: Updater,
    Pol: RolloutPolicy<U::Model>,
{
    fn estimate<R: Rng + ?Sized>(
        &mut self,
        mdp: &&MdhBmdp<U>,
        b: &JointBelief<U::Belief>,
        depth: usize,
        rng: &mut R,
    ) -> Result<f64> {
        <Self as ValueEstimate<MdhBmdp<U>, _>>::estimate(self, *mdp, b, depth, rng)
    }
}
