//! A few full VDPTrack MDH-BMDP episodes with DPW (the plan-act-observe-estimate loop written out,
//! independent of mdh-sim), as a sanity check of the recommended planner settings. Run in release:
//!
//! ```sh
//! cargo run --release -p vdptrack --example episode -- [episodes] [none|resolution|entropy] [w] [k_state] [alpha_state]
//! ```
//!
//! Defaults: 3 episodes, resolution time, w 50, k_state 2, alpha_state 0.1.
//!
//! The true hypothesis of episode `i` is `i % 3`; prints per episode the discounted base reward
//! (true states), the decision (hypothesis, step) and whether it is correct and in time.

use mdh_belief::{ParticleFilterConfig, mm_pf};
use mdh_core::{
    DecisionRule, FixedPolicy, HypothesisReward, HypothesisRewardKind, Planner, Pomdp,
    StateRollout, derive_seed, rng_from_seed,
};
use mdh_planner::{Dpw, DpwConfig};
use vdptrack::{PAPER_OOI_MUS, VdpTrack, VdpTrackParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let episodes: u64 = args.get(1).map_or(Ok(3), |a| a.parse())?;
    let kind = match args.get(2).map_or("resolution", String::as_str) {
        "none" => HypothesisRewardKind::None,
        "resolution" => HypothesisRewardKind::ResolutionTime,
        "entropy" => HypothesisRewardKind::NegativeEntropy,
        other => return Err(format!("reward must be none|resolution|entropy, got {other}").into()),
    };
    let w: f64 = args.get(3).map_or(Ok(50.0), |a| a.parse())?;
    let k_state: f64 = args.get(4).map_or(Ok(2.0), |a| a.parse())?;
    let alpha_state: f64 = args.get(5).map_or(Ok(0.1), |a| a.parse())?;
    let params = VdpTrackParams::table1();
    let models = VdpTrack::hypotheses(&params, &PAPER_OOI_MUS)?;
    let rule = DecisionRule::new(0.2, 30)?;
    let reward = HypothesisReward::new(kind, w, rule)?;
    let mdp = mm_pf(
        models.clone(),
        ParticleFilterConfig::default(),
        vec![1.0 / 3.0; 3],
        reward,
    )?;
    let config = DpwConfig {
        tree_queries: 1000,
        depth: 20,
        exploration_constant: 20.0,
        k_state,
        alpha_state,
        ..DpwConfig::default()
    };
    let mut planner = Dpw::new(mdp, config, StateRollout(FixedPolicy(1usize)))?;
    println!(
        "reward {kind} w {w}, k_state {k_state}, alpha_state {alpha_state}, {episodes} episodes"
    );
    let (mut n_correct_in_time, mut looks_ooi, mut ret_sum) = (0, 0, 0.0);
    for ep in 0..episodes {
        let truth = (ep % 3) as usize;
        let model = &models[truth];
        let mut rng = rng_from_seed(derive_seed(2025, &[ep]));
        let mut s = model.initial_state(&mut rng);
        let mut b = planner.mdp().initial_belief(&mut rng)?;
        let (mut ret, mut disc) = (0.0, 1.0);
        let mut actions = [0usize; 3];
        while !model.is_terminal(&s) {
            let (a, _) = planner.action(&b, &mut rng)?;
            actions[a] += 1;
            let tr = model.step(&s, &a, &mut rng);
            ret += disc * tr.reward;
            disc *= model.discount();
            let (bn, _) = planner.mdp().update(&b, &a, &tr.observation, &mut rng)?;
            b = bn;
            s = tr.next_state;
        }
        let probs = b.hypothesis_probs();
        looks_ooi += actions[2];
        ret_sum += ret;
        if let Some(d) = b.decision()
            && d.hypothesis == truth
            && rule.in_time(&d)
        {
            n_correct_in_time += 1;
        }
        match b.decision() {
            Some(d) => println!(
                "ep {ep}: truth H{} return {ret:.1} decided H{} at t {} ({}, {}) actions {actions:?} final b_H {probs:.2?}",
                truth + 1,
                d.hypothesis + 1,
                d.t,
                if d.hypothesis == truth {
                    "correct"
                } else {
                    "wrong"
                },
                if rule.in_time(&d) { "in time" } else { "late" },
            ),
            None => println!(
                "ep {ep}: truth H{} return {ret:.1} no decision, actions {actions:?} final b_H {probs:.2?}",
                truth + 1
            ),
        }
    }
    println!(
        "summary: mean return {:.1}, correct in time {n_correct_in_time}/{episodes}, mean looks at the OOI {:.1}",
        ret_sum / episodes as f64,
        looks_ooi as f64 / episodes as f64
    );
    Ok(())
}
