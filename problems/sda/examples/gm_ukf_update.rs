//! The criterion bench `sda_gm_ukf_update_3_hypotheses_1_block` (benches/gm_ukf.rs) as a plain
//! program, for instruction counts: the same belief (three hypotheses, advanced to step 3), the
//! same re-tasking and one radar block, updated `N` times (default 1,000) inside
//! `updates`, which a profiler can select:
//!
//! ```text
//! cargo build --release -p sda --example gm_ukf_update
//! valgrind --tool=callgrind --toggle-collect='*gm_ukf_update*updates*' \
//!     target/release/examples/gm_ukf_update 1000
//! ```
//!
//! It prints a checksum of the posteriors (mean, covariance, weights, log-likelihood), so two
//! builds can be checked for the same bits.

use mdh_belief::{GaussianBelief, GmUkf, UkfConfig, gm_ukf};
use mdh_core::{
    DecisionRule, HypothesisReward, HypothesisRewardKind, JointBelief, Pomdp, rng_from_seed,
};
use sda::{Sda, SdaAction, SdaObservation, SdaParams};
use std::hint::black_box;

type Belief = JointBelief<GaussianBelief<sda::SdaState, 6>>;

/// `n` updates of `b` by `(a, o)`; returns a checksum of the last posterior's bits (xor of the
/// per-hypothesis mean and covariance bits, the weights and the log-likelihood).
#[inline(never)]
fn updates(
    bmdp: &GmUkf<Sda, 6, 3>,
    b: &Belief,
    a: &SdaAction,
    o: &SdaObservation,
    n: usize,
) -> u64 {
    let mut rng = rng_from_seed(2);
    let mut check = 0u64;
    for _ in 0..n {
        let (post, info) = bmdp.update(b, a, black_box(o), &mut rng).expect("update");
        check = checksum(&post);
        for v in info
            .log_marginal_likelihoods
            .iter()
            .chain(&info.expected_rewards)
        {
            check = check.rotate_left(7) ^ v.to_bits();
        }
    }
    check
}

fn checksum(b: &Belief) -> u64 {
    let mut h = 0u64;
    let mut mix = |v: f64| h = h.rotate_left(7) ^ v.to_bits();
    for (w, g) in b.probs().iter().zip(b.beliefs()) {
        mix(*w);
        g.mean.iter().for_each(|&v| mix(v));
        g.covariance.iter().for_each(|&v| mix(v));
    }
    h
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n: usize = std::env::args().nth(1).map_or(Ok(1000), |s| s.parse())?;
    let params = SdaParams::default();
    let hyps = Sda::hypotheses(&params)?;
    let rule = DecisionRule::new(0.2, params.deadline_step())?;
    let reward = HypothesisReward::new(HypothesisRewardKind::ResolutionTime, 150.0, rule)?;
    let bmdp = gm_ukf(
        hyps.clone(),
        UkfConfig::default(),
        vec![1.0 / 3.0; 3],
        reward,
    )?;
    let mut rng = rng_from_seed(1);
    let mut b = bmdp.initial_belief(&mut rng)?;
    let mut truth = hyps[1].initial_state(&mut rng);
    for _ in 0..3 {
        let tr = hyps[1].step(&truth, &SdaAction::Nominal, &mut rng);
        b = bmdp
            .update(&b, &SdaAction::Nominal, &tr.observation, &mut rng)?
            .0;
        truth = tr.next_state;
    }
    let a = SdaAction::Retask(0);
    let tr = hyps[1].step(&truth, &a, &mut rng);
    assert_eq!(tr.observation.len(), 1);
    let check = updates(&bmdp, &b, &a, &tr.observation, n);
    println!("{n} updates, checksum {check:016x}");
    Ok(())
}
