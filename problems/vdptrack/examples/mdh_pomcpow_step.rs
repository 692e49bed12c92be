//! One plan step of `MdhPomcpow` and of DPW over the MM-PF on the VDPTrack MDH-BMDP (3 x 250
//! particles, resolution-time reward w 50, tau 30) from the same real beliefs (the initial one
//! and the one after 10 steps looking at object 3, truth hypothesis 0): queries/s, tree size,
//! depth reached, root statistics, averaged over 5 plans. Run in release:
//!
//! ```sh
//! cargo run --release -p vdptrack --example mdh_pomcpow_step
//! ```

#[path = "common/mod.rs"]
mod common;
use mdh_belief::{ParticleFilterConfig, mm_pf};
use mdh_core::{
    DecisionRule, FixedPolicy, HypothesisReward, HypothesisRewardKind, PlanInfo, Planner, Pomdp,
    StateRollout, Updater, rng_from_seed,
};
use mdh_planner::{Dpw, FoRollout, MaxUcb, MdhPomcpow, MdhPomcpowConfig, PomcpowConfig};
use vdptrack::{PAPER_OOI_MUS, VdpTrack, VdpTrackParams};

fn report(label: &str, infos: &[(usize, PlanInfo<usize>)]) {
    let t: f64 = infos
        .iter()
        .map(|(_, i)| i.elapsed.as_secs_f64())
        .sum::<f64>()
        / infos.len() as f64;
    let (a, info) = &infos[infos.len() - 1];
    let q: Vec<String> = info
        .root
        .iter()
        .map(|s| format!("a{}: n {} q {:.1}", s.action, s.visits, s.q))
        .collect();
    println!(
        "{label:<44} {:>7.0} q/s {:>7.4} s/plan  tree {:>6}  depth {:>2}  action {a}  [{}]",
        info.queries as f64 / t,
        t,
        info.tree_size,
        info.depth_reached,
        q.join(", ")
    );
}

/// Over the last tree's observation nodes: how many there are, the fraction that counts as
/// decided, the mean effective sample size per hypothesis of their clouds, and the mean
/// visits.
fn node_beliefs<V, G>(p: &MdhPomcpow<VdpTrack, V, G>) {
    let (mut nodes, mut decided, mut ess, mut count) = (0usize, 0usize, 0.0, 0u64);
    for i in 1..p.observation_node_count() {
        let Some(node) = p.observation_node(i) else {
            continue;
        };
        nodes += 1;
        decided += usize::from(node.decided);
        ess += node.ess.iter().sum::<f64>() / node.ess.len() as f64;
        count += node.backups;
    }
    let n = nodes.max(1) as f64;
    println!(
        "    nodes: {nodes}, decided {:.0} %, mean ESS per hypothesis {:.2}, mean backups {:.1}",
        100.0 * decided as f64 / n,
        ess / n,
        count as f64 / n
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let models = VdpTrack::hypotheses(&VdpTrackParams::table1(), &PAPER_OOI_MUS)?;
    let rule = DecisionRule::new(0.2, 30)?;
    let w = std::env::args()
        .nth(1)
        .map_or(Ok(50.0), |s| s.parse::<f64>())?;
    let reward = HypothesisReward::new(HypothesisRewardKind::ResolutionTime, w, rule)?;
    let mdp = mm_pf(
        models,
        ParticleFilterConfig::default(),
        vec![1.0 / 3.0; 3],
        reward,
    )?;
    let mut rng = rng_from_seed(1);
    let b0 = mdp.initial_belief(&mut rng)?;
    let world = mdp.updaters()[0].model();
    let mut s = world.initial_state(&mut rng);
    let mut b10 = b0.clone();
    for _ in 0..10 {
        let tr = world.step(&s, &2, &mut rng);
        b10 = mdp.update(&b10, &2, &tr.observation, &mut rng)?.0;
        s = tr.next_state;
    }
    println!(
        "w = {w}; b_H after 10 looks at object 3: {:?}",
        b10.hypothesis_probs()
    );
    for (label, b) in [("t0", &b0), ("t10", &b10)] {
        for (k, alpha, bag) in [
            (10.0, 0.5, 8),
            (2.0, 0.1, 8),
            (2.0, 0.1, 32),
            (4.0, 0.25, 16),
        ] {
            let config = MdhPomcpowConfig {
                search: PomcpowConfig {
                    tree_queries: 1000,
                    max_depth: 20,
                    criterion: MaxUcb { c: 20.0 },
                    enable_action_pw: false,
                    k_observation: k,
                    alpha_observation: alpha,
                    ..PomcpowConfig::default()
                },
                bag_size: bag,
                ..MdhPomcpowConfig::default()
            };
            let mut p = MdhPomcpow::from_bmdp(&mdp, config, FoRollout(FixedPolicy(1usize)))?;
            let infos = (0..5)
                .map(|i| p.plan(b, &mut rng_from_seed(10 + i)))
                .collect::<Result<Vec<_>, _>>()?;
            report(
                &format!("{label} mdh_pomcpow k {k} a {alpha} bag {bag}"),
                &infos,
            );
            node_beliefs(&p);
        }
        let config = common::table1_dpw();
        let mut p = Dpw::new(&mdp, config, StateRollout(FixedPolicy(1usize)))?;
        let infos = (0..5)
            .map(|i| p.action(b, &mut rng_from_seed(10 + i)))
            .collect::<Result<Vec<_>, _>>()?;
        report(&format!("{label} dpw mm-pf k_state 2 a 0.1"), &infos);
    }
    Ok(())
}
