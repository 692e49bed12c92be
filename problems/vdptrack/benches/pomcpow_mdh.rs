//! Tree queries per second on the VDPTrack MDH-BMDP: `MdhPomcpow` (one `(hypothesis, state)`
//! particle per query, hypothesis reward from the tree's own particles) against DPW over the
//! MM-PF (one 3 x 250-particle update per new tree node), both at 1,000 queries from the same
//! real MM-PF belief (the initial one, and the one after 10 real steps looking at object 3),
//! depth 20, c 20, leaf values "always look at object 2", resolution-time reward w 50.
//! Criterion's throughput is in tree queries.
#![allow(missing_docs)]

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, Throughput, criterion_group, criterion_main};
use mdh_belief::{MmPf, ParticleFilterConfig, mm_pf};
use mdh_core::{
    DecisionRule, FixedPolicy, HypothesisReward, HypothesisRewardKind, JointBelief, Planner, Pomdp,
    StateRollout, Updater, rng_from_seed,
};
use mdh_planner::{Dpw, DpwConfig, FoRollout, MaxUcb, MdhPomcpow, MdhPomcpowConfig, PomcpowConfig};
use std::hint::black_box;
use std::time::Duration;
use vdptrack::{PAPER_OOI_MUS, VdpTrack, VdpTrackParams};

const QUERIES: u64 = 1000;

type Belief = JointBelief<<mdh_belief::ParticleFilter<VdpTrack> as Updater>::Belief>;

fn bmdp() -> MmPf<VdpTrack> {
    let models = VdpTrack::hypotheses(&VdpTrackParams::table1(), &PAPER_OOI_MUS).expect("valid");
    let rule = DecisionRule::new(0.2, 30).expect("valid rule");
    let reward =
        HypothesisReward::new(HypothesisRewardKind::ResolutionTime, 50.0, rule).expect("valid w");
    mm_pf(
        models,
        ParticleFilterConfig::default(),
        vec![1.0 / 3.0; 3],
        reward,
    )
    .expect("valid")
}

/// The initial belief and the belief after `steps` real steps (truth: hypothesis 0, look at 3).
fn beliefs(mdp: &MmPf<VdpTrack>, steps: usize) -> Vec<(String, Belief)> {
    let mut rng = rng_from_seed(1);
    let b0 = mdp.initial_belief(&mut rng).expect("initial belief");
    let world = mdp.updaters()[0].model();
    let mut s = world.initial_state(&mut rng);
    let mut b = b0.clone();
    for _ in 0..steps {
        let tr = world.step(&s, &2, &mut rng);
        b = mdp
            .update(&b, &2, &tr.observation, &mut rng)
            .expect("update")
            .0;
        s = tr.next_state;
    }
    vec![("t0".into(), b0), (format!("t{steps}"), b)]
}

fn pomcpow_config(k_observation: f64, alpha_observation: f64, bag_size: usize) -> MdhPomcpowConfig {
    MdhPomcpowConfig {
        search: PomcpowConfig {
            tree_queries: QUERIES,
            max_depth: 20,
            criterion: MaxUcb { c: 20.0 },
            enable_action_pw: false,
            k_observation,
            alpha_observation,
            ..PomcpowConfig::default()
        },
        bag_size,
        ..MdhPomcpowConfig::default()
    }
}

fn bench_pomcpow(
    group: &mut BenchmarkGroup<'_, WallTime>,
    mdp: &MmPf<VdpTrack>,
    bs: &[(String, Belief)],
) {
    for (k, alpha, bag) in [(10.0, 0.5, 8), (2.0, 0.1, 8), (2.0, 0.1, 32)] {
        let mut planner = MdhPomcpow::from_bmdp(
            mdp,
            pomcpow_config(k, alpha, bag),
            FoRollout(FixedPolicy(1usize)),
        )
        .expect("valid config");
        for (label, b) in bs {
            let mut rng = rng_from_seed(2);
            group.bench_function(
                format!("mdh_pomcpow_k{k}_a{alpha}_bag{bag}_{label}"),
                |bench| bench.iter(|| black_box(planner.plan(b, &mut rng).expect("plan"))),
            );
        }
    }
}

fn bench_dpw(
    group: &mut BenchmarkGroup<'_, WallTime>,
    mdp: MmPf<VdpTrack>,
    bs: &[(String, Belief)],
) {
    let config = DpwConfig {
        tree_queries: QUERIES,
        depth: 20,
        exploration_constant: 20.0,
        k_state: 2.0,
        alpha_state: 0.1,
        ..DpwConfig::default()
    };
    let mut planner = Dpw::new(mdp, config, StateRollout(FixedPolicy(1usize))).expect("valid");
    for (label, b) in bs {
        let mut rng = rng_from_seed(2);
        group.bench_function(format!("dpw_mmpf_k2_a0.1_{label}"), |bench| {
            bench.iter(|| black_box(planner.action(b, &mut rng).expect("plan")))
        });
    }
}

fn bench_planners(c: &mut Criterion) {
    let mut group = c.benchmark_group("planners_mdh_vdptrack");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(2))
        .measurement_time(Duration::from_secs(10))
        .throughput(Throughput::Elements(QUERIES));
    let mdp = bmdp();
    let bs = beliefs(&mdp, 10);
    bench_pomcpow(&mut group, &mdp, &bs);
    bench_dpw(&mut group, mdp, &bs);
    group.finish();
}

criterion_group!(benches, bench_planners);
criterion_main!(benches);
