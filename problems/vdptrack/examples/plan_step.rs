//! One DPW plan step on the VDPTrack MDH-BMDP (MM-PF, 3 x 250 particles, resolution-time reward
//! w = 50) for several planner settings: prints the tree size, depth reached, root statistics and
//! time, to choose the settings documented in docs/experiments/vdptrack.md. Run in release:
//!
//! ```sh
//! cargo run --release -p vdptrack --example plan_step
//! ```

use mdh_belief::{ParticleFilterConfig, mm_pf};
use mdh_core::{
    DecisionRule, FixedPolicy, HypothesisReward, HypothesisRewardKind, Planner, RolloutPolicy,
    StateRollout, rng_from_seed,
};
use mdh_planner::{Dpw, DpwConfig};
use vdptrack::{GreedyRangePolicy, PAPER_OOI_MUS, VdpTrack, VdpTrackParams};

fn run<P: RolloutPolicy<VdpTrack> + Clone>(
    label: &str,
    params: &VdpTrackParams,
    config: DpwConfig,
    policy: P,
) -> Result<(), Box<dyn std::error::Error>> {
    let models = VdpTrack::hypotheses(params, &PAPER_OOI_MUS)?;
    let rule = DecisionRule::new(0.2, 30)?;
    let reward = HypothesisReward::new(HypothesisRewardKind::ResolutionTime, 50.0, rule)?;
    let mdp = mm_pf(
        models,
        ParticleFilterConfig::default(),
        vec![1.0 / 3.0; 3],
        reward,
    )?;
    let mut rng = rng_from_seed(1);
    let b = mdp.initial_belief(&mut rng)?;
    let mut planner = Dpw::new(mdp, config, StateRollout(policy))?;
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..5 {
        let (a, info) = planner.action(&b, &mut rng)?;
        times.push(info.elapsed.as_secs_f64());
        last = Some((a, info));
    }
    let (a, info) = last.expect("five plans");
    let t = times.iter().sum::<f64>() / times.len() as f64;
    let q: Vec<String> = info
        .root
        .iter()
        .map(|s| format!("a{}: n {} q {:.1}", s.action, s.visits, s.q))
        .collect();
    println!(
        "{label:<40} {:>8.0} q/s  {:>6.3} s/plan  tree {:>5}  depth {:>2}  action {a}  [{}]",
        info.queries as f64 / t,
        t,
        info.tree_size,
        info.depth_reached,
        q.join(", ")
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let base = DpwConfig {
        tree_queries: 1000,
        depth: 20,
        exploration_constant: 20.0,
        ..DpwConfig::default()
    };
    let t1 = VdpTrackParams::table1();
    for (k, alpha) in [(10.0, 0.5), (4.0, 0.1), (2.0, 0.1)] {
        let c = DpwConfig {
            k_state: k,
            alpha_state: alpha,
            ..base.clone()
        };
        run(
            &format!("table1 k_state {k} alpha {alpha} fixed(1)"),
            &t1,
            c.clone(),
            FixedPolicy(1usize),
        )?;
        run(
            &format!("table1 k_state {k} alpha {alpha} greedy"),
            &t1,
            c,
            GreedyRangePolicy,
        )?;
    }
    let c = DpwConfig {
        k_state: 4.0,
        alpha_state: 0.1,
        ..base
    };
    run(
        "box05 k_state 4 alpha 0.1 fixed(1)",
        &VdpTrackParams::box05(),
        c,
        FixedPolicy(1usize),
    )?;
    Ok(())
}
