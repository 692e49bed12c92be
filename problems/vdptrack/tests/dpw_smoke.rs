//! One DPW plan step on the VDPTrack MDH-BMDP (MM-PF over the paper's three hypotheses): the
//! search runs, its statistics are consistent, and with an obvious choice it takes it.

use mdh_belief::{ParticleBelief, ParticleFilter, ParticleFilterConfig, mm_pf};
use mdh_core::{
    DecisionRule, FixedPolicy, HypothesisReward, HypothesisRewardKind, JointBelief, MdhBmdp,
    Planner, Pomdp, StateRollout, Updater, rng_from_seed,
};
use mdh_planner::{Dpw, DpwConfig};
use nalgebra::Vector2;
use vdptrack::{PAPER_OOI_MUS, VdpState, VdpTrack, VdpTrackParams};

fn bmdp(kind: HypothesisRewardKind, w: f64, particles: usize) -> MdhBmdp<ParticleFilter<VdpTrack>> {
    let models = VdpTrack::hypotheses(&VdpTrackParams::table1(), &PAPER_OOI_MUS).unwrap();
    let rule = DecisionRule::new(0.2, 30).unwrap();
    let reward = HypothesisReward::new(kind, w, rule).unwrap();
    let config = ParticleFilterConfig {
        particles,
        ..ParticleFilterConfig::default()
    };
    mm_pf(models, config, vec![1.0 / 3.0; 3], reward).unwrap()
}

fn dpw_config(queries: u64, depth: usize) -> DpwConfig {
    DpwConfig {
        tree_queries: queries,
        depth,
        exploration_constant: 20.0,
        ..DpwConfig::default()
    }
}

#[test]
fn one_plan_step_from_the_initial_belief() {
    let mdp = bmdp(HypothesisRewardKind::ResolutionTime, 50.0, 40);
    let mut rng = rng_from_seed(17);
    let b = mdp.initial_belief(&mut rng).unwrap();
    let gamma = mdp.updaters()[0].model().discount();
    let mut planner = Dpw::new(mdp, dpw_config(60, 10), StateRollout(FixedPolicy(1usize))).unwrap();
    let (a, info) = planner.action(&b, &mut rng).unwrap();
    assert!(a < 3);
    assert_eq!(info.queries, 60);
    assert_eq!(info.root.iter().map(|s| s.visits).sum::<u64>(), 60);
    assert_eq!(info.root.len(), 3);
    // A Q value is at most the discounted sum of the largest possible detection reward (objects
    // stay within ~6.5 of the origin from the [-4, 4] box) plus one resolution reward of 50.
    let bound = 7.0 / (1.0 - gamma) + 50.0;
    for s in &info.root {
        assert!(s.q.is_finite() && s.q >= 0.0 && s.q <= bound, "{s:?}");
    }
    // The chosen action has the highest Q among the root actions.
    let best = info
        .root
        .iter()
        .map(|s| s.q)
        .fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(info.root.iter().find(|s| s.action == a).unwrap().q, best);
}

#[test]
fn without_hypothesis_reward_it_looks_at_the_far_reliable_object() {
    // Every particle has object 1 (p_detect 0.95) at range ~4.2 and objects 2, 3 near the origin:
    // the base reward makes looking at object 1 the clear best action.
    let mdp = bmdp(HypothesisRewardKind::None, 0.0, 30);
    let mut rng = rng_from_seed(3);
    let beliefs = (0..3)
        .map(|_| {
            let states = (0..30)
                .map(|j| {
                    let e = 0.01 * j as f64;
                    VdpState::new(
                        [
                            Vector2::new(3.0 + e, 3.0),
                            Vector2::new(0.1, -e),
                            Vector2::new(-0.1, e),
                        ],
                        0,
                    )
                })
                .collect();
            ParticleBelief::uniform(states)
        })
        .collect();
    let b = JointBelief::new(&[1.0 / 3.0; 3], beliefs, 0).unwrap();
    let mut planner = Dpw::new(mdp, dpw_config(100, 3), StateRollout(FixedPolicy(1usize))).unwrap();
    let (a, info) = planner.action(&b, &mut rng).unwrap();
    assert_eq!(a, 0, "{info:?}");
}
