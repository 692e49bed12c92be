//! A fixed amount of DPW planning on VDPTrack at the Table 1 settings (1,000 queries, depth 20,
//! c 20, k_state 2, alpha_state 0.1, rollout "look at object 2", resolution time w 50), for a
//! profiler: `valgrind --tool=callgrind` counts instructions, which do not depend on the
//! machine's load (docs/experiments/vdptrack.md, "Where a tree query's time goes").
//!
//! ```sh
//! cargo build --release -p vdptrack --example profile_plan
//! valgrind --tool=callgrind target/release/examples/profile_plan joint 2
//! ```
//!
//! Arguments: the filter (`joint` = MM-PF, `factored` = factored MM-PF with common random
//! numbers), the number of plans (default 2), and optionally `tree_particles` (the root reduced
//! to that many particles per hypothesis, PFT-DPW's in-tree budget).

#[path = "common/mod.rs"]
mod common;
use mdh_belief::{ParticleFilterConfig, mm_factored_pf, mm_pf};
use mdh_core::{
    DecisionRule, FixedPolicy, HypothesisReward, HypothesisRewardKind, MdhBmdp, Planner,
    ReduceBelief, StateRollout, rng_from_seed,
};
use mdh_planner::Dpw;
use vdptrack::{PAPER_OOI_MUS, VdpTrack, VdpTrackParams};

fn plans<U: ReduceBelief<Model = VdpTrack>>(
    mdp: MdhBmdp<U>,
    n: usize,
    tree_particles: Option<usize>,
) -> Result<(), Box<dyn std::error::Error>> {
    let config = common::table1_dpw();
    let mut rng = rng_from_seed(1);
    let b = mdp.initial_belief(&mut rng)?;
    let b = match tree_particles {
        Some(k) => mdp.reduced_belief(&b, k),
        None => b,
    };
    let mut planner = Dpw::new(mdp, config, StateRollout(FixedPolicy(1usize)))?;
    for _ in 0..n {
        let (a, info) = planner.action(&b, &mut rng)?;
        println!(
            "action {a}: {} queries in {:.3} s, tree {}",
            info.queries,
            info.elapsed.as_secs_f64(),
            info.tree_size
        );
    }
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let filter = args.first().map_or("joint", String::as_str);
    let n = args.get(1).map_or(Ok(2), |s| s.parse())?;
    let tree_particles = args.get(2).map(|s| s.parse()).transpose()?;
    let models = VdpTrack::hypotheses(&VdpTrackParams::table1(), &PAPER_OOI_MUS)?;
    let reward = HypothesisReward::new(
        HypothesisRewardKind::ResolutionTime,
        50.0,
        DecisionRule::new(0.2, 30)?,
    )?;
    let cfg = ParticleFilterConfig::default();
    let prior = vec![1.0 / 3.0; 3];
    match filter {
        "joint" => plans(mm_pf(models, cfg, prior, reward)?, n, tree_particles),
        "factored" => plans(
            mm_factored_pf(models, cfg, prior, reward)?.with_common_random_numbers(true),
            n,
            tree_particles,
        ),
        other => Err(format!("unknown filter {other:?}: joint or factored").into()),
    }
}
