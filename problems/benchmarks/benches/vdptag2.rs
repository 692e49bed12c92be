//! Tree queries per second of POMCPOW and PFT-DPW on VDPTag2 (no barriers): 1,000 queries per
//! planning call, depth 10, random rollouts, the published widening parameters (and POMCPOW.jl /
//! MCTS.jl defaults for comparison). Criterion's throughput line reads directly in queries/s.
#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mdh_belief::{ParticleFilter, ParticleFilterConfig};
use mdh_benchmarks::{VdpTag2, published};
use mdh_core::{
    DecisionRule, HypothesisReward, HypothesisRewardKind, JointBelief, MdhBmdp, Planner, Pomdp,
    RandomPolicy, StateRollout, rng_from_seed,
};
use mdh_planner::{Dpw, DpwConfig, FoRollout, MaxUcb, ParticleSet, Pomcpow, PomcpowConfig};
use std::hint::black_box;

const QUERIES: u64 = 1000;

fn pomcpow_published() -> PomcpowConfig {
    let p = published::POMCPOW;
    PomcpowConfig {
        tree_queries: QUERIES,
        max_depth: published::DEPTH,
        criterion: MaxUcb { c: p.c },
        k_action: p.k_action,
        alpha_action: p.alpha_action,
        k_observation: p.k_observation,
        alpha_observation: p.alpha_observation,
        ..Default::default()
    }
}

fn pft_published() -> DpwConfig {
    let p = published::PFT;
    DpwConfig {
        tree_queries: QUERIES,
        depth: published::DEPTH,
        exploration_constant: p.c,
        k_action: p.k_action,
        alpha_action: p.alpha_action,
        k_state: p.k_state,
        alpha_state: p.alpha_state,
        enable_action_pw: true,
        ..Default::default()
    }
}

fn bench(c: &mut Criterion) {
    let pomdp = VdpTag2::default();
    let mut rng = rng_from_seed(1);
    let mut group = c.benchmark_group("vdptag2_1000_queries");
    group.throughput(Throughput::Elements(QUERIES));
    group.sample_size(20);

    let root: Vec<_> = (0..1000).map(|_| pomdp.initial_state(&mut rng)).collect();
    let root = ParticleSet::uniform(root).unwrap();
    for (name, cfg) in [
        ("pomcpow_published", pomcpow_published()),
        (
            "pomcpow_defaults",
            PomcpowConfig {
                tree_queries: QUERIES,
                max_depth: 10,
                ..Default::default()
            },
        ),
    ] {
        let mut planner = Pomcpow::new(pomdp.clone(), cfg, FoRollout(RandomPolicy)).unwrap();
        group.bench_function(name, |b| {
            b.iter(|| black_box(planner.action(&root, &mut rng).unwrap()))
        });
    }

    // PFT-DPW: DPW on the particle belief MDP (one hypothesis, no hypothesis reward) with
    // 10-particle node beliefs, resampled at every update.
    let filter = ParticleFilter::new(
        pomdp.clone(),
        ParticleFilterConfig {
            particles: 10,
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
    let states: Vec<_> = (0..10).map(|_| pomdp.initial_state(&mut rng)).collect();
    let b0 = JointBelief::new(
        &[1.0],
        vec![ParticleFilter::<VdpTag2>::belief_from_particles(states)],
        0,
    )
    .unwrap();
    for (name, cfg) in [
        ("pft_dpw_published", pft_published()),
        (
            "pft_dpw_defaults",
            DpwConfig {
                tree_queries: QUERIES,
                enable_action_pw: true,
                ..Default::default()
            },
        ),
    ] {
        let mut planner = Dpw::new(bmdp.clone(), cfg, StateRollout(RandomPolicy)).unwrap();
        group.bench_function(name, |b| {
            b.iter(|| black_box(planner.action(&b0, &mut rng).unwrap()))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
