//! The planners on VDPTag2: with the target's position known, one step away, and no barriers,
//! both POMCPOW and PFT-DPW head towards where the target will be, expecting a
//! tag, and the same seed gives the same search.

use mdh_belief::{ParticleFilter, ParticleFilterConfig};
use mdh_benchmarks::{TagState, VdpTag2, published};
use mdh_core::{
    DecisionRule, HypothesisReward, HypothesisRewardKind, JointBelief, MdhBmdp, Planner,
    RandomPolicy, StateRollout, rng_from_seed,
};
use mdh_planner::{Dpw, DpwConfig, FoRollout, MaxUcb, ParticleSet, Pomcpow, PomcpowConfig};
use nalgebra::Vector2;
use std::f64::consts::PI;
use std::time::Duration;

fn known_state() -> TagState {
    TagState {
        agent: Vector2::zeros(),
        // The field is slow here: the target's next noise-free position is about 0.51 from the
        // agent, one step of 0.5 away, so heading there tags it with high probability.
        target: Vector2::new(0.35, 0.35),
    }
}

fn angle_gap(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(2.0 * PI);
    d.min(2.0 * PI - d)
}

#[test]
fn pomcpow_heads_for_a_known_target() {
    let pomdp = VdpTag2::default();
    let s = known_state();
    let pp = published::POMCPOW;
    let cfg = PomcpowConfig {
        tree_queries: 3000,
        max_depth: published::DEPTH,
        criterion: MaxUcb { c: pp.c },
        k_action: pp.k_action,
        alpha_action: pp.alpha_action,
        k_observation: pp.k_observation,
        alpha_observation: pp.alpha_observation,
        ..Default::default()
    };
    let mut p = Pomcpow::new(pomdp.clone(), cfg, FoRollout(RandomPolicy)).unwrap();
    let root = ParticleSet::uniform(vec![s; 50]).unwrap();
    let (a, mut info) = p.action(&root, &mut rng_from_seed(5)).unwrap();
    let ml = pomdp.ml_heading(s.agent, s.target);
    let reach = (pomdp.next_ml_target(s.target) - s.agent).norm();
    assert!((reach - 0.5).abs() < 0.05, "{reach}");
    assert!(angle_gap(a.angle, ml) < 0.5, "{} vs {ml}", a.angle);
    let best_q = info.root.iter().map(|x| x.q).fold(f64::MIN, f64::max);
    assert!(best_q > 20.0, "{best_q}");
    assert_eq!(info.queries, 3000);
    let (a2, mut info2) = p.action(&root, &mut rng_from_seed(5)).unwrap();
    info.elapsed = Duration::ZERO;
    info2.elapsed = Duration::ZERO;
    assert_eq!((a, info), (a2, info2));
}

#[test]
fn pft_dpw_heads_for_a_known_target() {
    let pomdp = VdpTag2::default();
    let s = known_state();
    let filter = ParticleFilter::new(
        pomdp.clone(),
        ParticleFilterConfig {
            particles: 20,
            resample_threshold: 1.0,
        },
    )
    .unwrap();
    let reward = HypothesisReward::new(
        HypothesisRewardKind::None,
        0.0,
        DecisionRule::new(0.01, 100).unwrap(),
    )
    .unwrap();
    let bmdp = MdhBmdp::new(vec![filter], vec![1.0], reward).unwrap();
    let b = JointBelief::new(
        &[1.0],
        vec![ParticleFilter::<VdpTag2>::belief_from_particles(vec![
            s;
            20
        ])],
        0,
    )
    .unwrap();
    let pp = published::PFT;
    let cfg = DpwConfig {
        tree_queries: 2000,
        exploration_constant: pp.c,
        k_action: pp.k_action,
        alpha_action: pp.alpha_action,
        k_state: pp.k_state,
        alpha_state: pp.alpha_state,
        enable_action_pw: true,
        ..Default::default()
    };
    let mut p = Dpw::new(&bmdp, cfg, StateRollout(RandomPolicy)).unwrap();
    let (a, info) = p.action(&b, &mut rng_from_seed(6)).unwrap();
    let ml = pomdp.ml_heading(s.agent, s.target);
    assert!(angle_gap(a.angle, ml) < 0.5, "{} vs {ml}", a.angle);
    let best_q = info.root.iter().map(|x| x.q).fold(f64::MIN, f64::max);
    assert!(best_q > 20.0, "{best_q}");
    assert!(info.tree_size > 100);
    let (a2, _) = p.action(&b, &mut rng_from_seed(6)).unwrap();
    assert_eq!(a, a2);
}
