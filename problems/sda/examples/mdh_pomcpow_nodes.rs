//! How well MdhPomcpow's node beliefs match the GM-UKF on SDA: one search from the initial
//! belief (the head-to-head's settings, resolution time w 150), then every node of depth 1-4 is
//! compared with the GM-UKF posterior along its `(a, o)` path: the share of nodes decided by the
//! tree and by the filter, falsely decided and missed, and the mean absolute error of the
//! negative entropy, split by whether the node's observation holds a measurement.
//!
//! `cargo run --release -p sda --example mdh_pomcpow_nodes -- [bag_size] [min_ess] [cpu_s] [seed]`: the
//! search runs for `cpu_s` seconds of thread CPU time (default 0.5), so the query count it
//! reaches measures the cost per query whatever the machine's load.

use mdh_belief::{UkfConfig, gm_ukf};
use mdh_core::{
    DecisionRule, FixedPolicy, HypothesisReward, HypothesisRewardKind, negative_entropy,
    rng_from_seed,
};
use mdh_planner::{FoRollout, MaxUcb, MdhPomcpow, MdhPomcpowConfig, PomcpowConfig};
use sda::{Sda, SdaAction, SdaParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let arg = |i: usize, d: f64| -> Result<f64, Box<dyn std::error::Error>> {
        Ok(std::env::args().nth(i).map_or(Ok(d), |s| s.parse())?)
    };
    let (bag, min_ess, cpu_s) = (arg(1, 64.0)? as usize, arg(2, 1.5)?, arg(3, 0.5)?);
    let params = SdaParams::default();
    let hyps = Sda::hypotheses(&params)?;
    let n = hyps.len();
    let rule = DecisionRule::new(1.0 - params.decision_probability, params.deadline_step())?;
    let reward = HypothesisReward::new(HypothesisRewardKind::ResolutionTime, 150.0, rule)?;
    let bmdp = gm_ukf(hyps, UkfConfig::default(), vec![1.0 / n as f64; n], reward)?;
    let config = MdhPomcpowConfig {
        search: PomcpowConfig {
            tree_queries: 1 << 28,
            max_cpu: Some(std::time::Duration::from_secs_f64(cpu_s)),
            max_depth: 10,
            criterion: MaxUcb { c: 20.0 },
            enable_action_pw: false,
            k_observation: 10.0,
            alpha_observation: 0.5,
            ..PomcpowConfig::default()
        },
        bag_size: bag,
        min_ess,
        ..MdhPomcpowConfig::default()
    };
    let mut rng = rng_from_seed(arg(4, 7.0)? as u64);
    let b0 = bmdp.initial_belief(&mut rng)?;
    let planner = MdhPomcpow::from_bmdp(&bmdp, config, FoRollout(FixedPolicy(SdaAction::Nominal)))?;
    let mut p = planner.for_bmdp(&bmdp);
    use mdh_core::Planner;
    let (a, info) = p.action(&b0, &mut rng)?;
    println!(
        "bag {bag}, min_ess {min_ess}, {cpu_s} s CPU: {} queries, action {a:?}",
        info.queries
    );
    for s in &info.root {
        println!("  {:?}: n {}, Q {:.2}", s.action, s.visits, s.q);
    }
    let t = p.inner();
    // [measured?][depth]: (nodes, tree decided, filter decided, false, missed, |dH|)
    let mut stats = [[(0usize, 0usize, 0usize, 0usize, 0usize, 0.0f64); 5]; 2];
    let mut beliefs = vec![Some(b0.clone())];
    let mut depth = vec![0usize];
    for i in 1..t.observation_node_count() {
        let node = t.observation_node(i).ok_or("node")?;
        let (parent, an) = node.parent.ok_or("parent")?;
        depth.push(depth[parent] + 1);
        let d = depth[i];
        let post = match (&beliefs[parent], d <= 4) {
            (Some(bp), true) => {
                let act = t.action_of(an).ok_or("action")?;
                let o = t.observation_of(i).ok_or("observation")?;
                Some(bmdp.update(bp, act, o, &mut rng)?.0)
            }
            _ => None,
        };
        if let Some(post) = &post {
            let exact = post.hypothesis_probs();
            let measured = usize::from(!t.observation_of(i).ok_or("observation")?.is_empty());
            let e = rule.test(&exact, node.t).is_some();
            let s = &mut stats[measured][d];
            s.0 += 1;
            s.1 += usize::from(node.decided);
            s.2 += usize::from(e);
            s.3 += usize::from(node.decided && !e);
            s.4 += usize::from(!node.decided && e);
            s.5 += (negative_entropy(&node.hypothesis_probs) - negative_entropy(&exact)).abs();
        }
        beliefs.push(post);
    }
    println!("obs | depth | nodes | tree decided | filter decided | false | missed | MAE -H");
    for (m, rows) in stats.iter().enumerate() {
        for (d, s) in rows.iter().enumerate().skip(1) {
            if s.0 == 0 {
                continue;
            }
            let c = s.0 as f64;
            println!(
                "{} | {d} | {} | {:.1} % | {:.1} % | {:.1} % | {:.1} % | {:.3}",
                if m == 1 { "measured" } else { "none" },
                s.0,
                100.0 * s.1 as f64 / c,
                100.0 * s.2 as f64 / c,
                100.0 * s.3 as f64 / c,
                100.0 * s.4 as f64 / c,
                s.5 / c
            );
        }
    }
    Ok(())
}
