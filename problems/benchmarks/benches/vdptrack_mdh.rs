//! Tree queries per second of DPW on the VDPTrack MDH-BMDP with MM-PF beliefs (3 hypotheses x 250
//! particles): 1,000-query searches, depth 10, entropy hypothesis reward, leaf values from a
//! state rollout of "always look at object 3" (action 2).
#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mdh_belief::{ParticleFilterConfig, mm_pf};
use mdh_core::{
    DecisionRule, FixedPolicy, HypothesisReward, HypothesisRewardKind, Planner, StateRollout,
    rng_from_seed,
};
use mdh_planner::{Dpw, DpwConfig};
use std::hint::black_box;
use vdptrack::{PAPER_OOI_MUS, VdpTrack, VdpTrackParams};

fn bench(c: &mut Criterion) {
    let models = VdpTrack::hypotheses(&VdpTrackParams::table1(), &PAPER_OOI_MUS).unwrap();
    let reward = HypothesisReward::new(
        HypothesisRewardKind::NegativeEntropy,
        50.0,
        DecisionRule::new(0.2, 30).unwrap(),
    )
    .unwrap();
    let pf = ParticleFilterConfig {
        particles: 250,
        resample_threshold: 0.5,
    };
    let bmdp = mm_pf(models, pf, vec![1.0 / 3.0; 3], reward).unwrap();
    let mut rng = rng_from_seed(7);
    let b0 = bmdp.initial_belief(&mut rng).unwrap();
    let cfg = DpwConfig {
        tree_queries: 1000,
        depth: 10,
        exploration_constant: 20.0,
        ..Default::default()
    };
    let mut planner = Dpw::new(&bmdp, cfg, StateRollout(FixedPolicy(2usize))).unwrap();
    let mut group = c.benchmark_group("vdptrack_mmpf_3x250");
    group.throughput(Throughput::Elements(1000));
    group.sample_size(10);
    group.bench_function("dpw_1000_queries", |b| {
        b.iter(|| black_box(planner.action(&b0, &mut rng).unwrap()))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
