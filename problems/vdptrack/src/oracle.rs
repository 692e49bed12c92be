//! The oracle-greedy reference policy: an upper-level yardstick for the base reward.

use crate::model::{OBJECTS, VdpTrack};
use mdh_core::{Pomdp, rng_from_seed};

/// The object an oracle that knows the true positions looks at: the one maximising the expected
/// reward `p_detect[a] * |p_a|` (ties go to the lower index).
pub fn oracle_greedy_action(model: &VdpTrack, s: &crate::VdpState) -> usize {
    let mut best = (0, f64::NEG_INFINITY);
    for a in 0..OBJECTS {
        let r = model.expected_reward(s, a);
        if r > best.1 {
            best = (a, r);
        }
    }
    best.0
}

/// Discounted base return of one episode of the oracle-greedy policy on `model` (the true
/// dynamics), from an initial state drawn with `seed`: the sampled rewards `detected * |p_a|`,
/// discounted by `gamma^t`, until the horizon.
pub fn oracle_greedy_return(model: &VdpTrack, seed: u64) -> f64 {
    let mut rng = rng_from_seed(seed);
    let gamma = model.discount();
    let mut s = model.initial_state(&mut rng);
    let (mut total, mut discount) = (0.0, 1.0);
    while !model.is_terminal(&s) {
        let a = oracle_greedy_action(model, &s);
        let tr = model.step(&s, &a, &mut rng);
        total += discount * tr.reward;
        discount *= gamma;
        s = tr.next_state;
    }
    total
}

/// Rollout policy that looks at the object with the largest expected reward
/// `p_detect[a] * |p_a|` in the rolled-out state (the oracle-greedy rule applied to a sampled
/// state): an alternative to the authors' "always look at object 2" for
/// `mdh_core::StateRollout`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GreedyRangePolicy;

impl mdh_core::RolloutPolicy<VdpTrack> for GreedyRangePolicy {
    fn action<R: rand::Rng + ?Sized>(
        &mut self,
        pomdp: &VdpTrack,
        s: &crate::VdpState,
        _rng: &mut R,
    ) -> usize {
        oracle_greedy_action(pomdp, s)
    }
}
