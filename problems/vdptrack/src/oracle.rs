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
