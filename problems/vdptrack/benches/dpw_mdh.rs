//! DPW tree queries per second on the VDPTrack MDH-BMDP: MM-PF with 3 hypotheses x 250 particles,
//! 1000-query searches from the initial belief, leaf values from `StateRollout(FixedPolicy(1))`
//! ("always look at object 2"). Criterion's throughput is in tree queries. Also one MDH update of
//! the joint MM-PF against the factored one (one particle set per object), and the per-particle
//! model costs.
#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mdh_belief::{ParticleFilter, ParticleFilterConfig, mm_factored_pf, mm_pf};
use mdh_core::{
    DecisionRule, FixedPolicy, HypothesisReward, HypothesisRewardKind, MdhBmdp, ObservationModel,
    Planner, Pomdp, StateRollout, Updater, rng_from_seed,
};
use mdh_planner::{Dpw, DpwConfig};
use std::hint::black_box;
use std::time::Duration;
use vdptrack::{PAPER_OOI_MUS, VdpTrack, VdpTrackParams};

const QUERIES: u64 = 1000;

fn reward() -> HypothesisReward {
    let rule = DecisionRule::new(0.2, 30).expect("valid rule");
    HypothesisReward::new(HypothesisRewardKind::ResolutionTime, 50.0, rule).expect("valid w")
}

fn bmdp(params: &VdpTrackParams) -> MdhBmdp<ParticleFilter<VdpTrack>> {
    let models = VdpTrack::hypotheses(params, &PAPER_OOI_MUS).expect("valid params");
    let prior = vec![1.0 / 3.0; 3];
    mm_pf(models, ParticleFilterConfig::default(), prior, reward()).expect("valid")
}

/// Times one MDH update (3 hypotheses x 250 particles, Table 1 preset) looking at object 3.
fn bench_one_update<U: Updater<Model = VdpTrack>>(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    mdp: &MdhBmdp<U>,
) {
    let model = VdpTrack::new(VdpTrackParams::table1()).expect("valid params");
    let mut rng = rng_from_seed(3);
    let b = mdp.initial_belief(&mut rng).expect("initial belief");
    let s = model.initial_state(&mut rng);
    let tr = model.step(&s, &2, &mut rng);
    group.bench_function(name, |bench| {
        bench.iter(|| {
            black_box(
                mdp.update(&b, &2, &tr.observation, &mut rng)
                    .expect("update"),
            )
        })
    });
}

/// One MDH update of the joint MM-PF and of the factored one.
fn bench_updates(c: &mut Criterion) {
    let mut group = c.benchmark_group("mdh_update_vdptrack");
    let models = VdpTrack::hypotheses(&VdpTrackParams::table1(), &PAPER_OOI_MUS).expect("valid");
    let prior = vec![1.0 / 3.0; 3];
    let pf = ParticleFilterConfig::default();
    let joint = mm_pf(models.clone(), pf, prior.clone(), reward()).expect("valid");
    bench_one_update(&mut group, "joint_3x250", &joint);
    let factored = mm_factored_pf(models, pf, prior, reward()).expect("valid");
    bench_one_update(&mut group, "factored_3x250", &factored);
    group.finish();
}

/// Times 1000-query DPW searches from the initial belief of `mdp`.
fn bench_search<U: Updater<Model = VdpTrack>>(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    mdp: MdhBmdp<U>,
    depth: usize,
    k_state: f64,
    alpha_state: f64,
) {
    let mut rng = rng_from_seed(1);
    let b = mdp.initial_belief(&mut rng).expect("initial belief");
    let config = DpwConfig {
        tree_queries: QUERIES,
        depth,
        exploration_constant: 20.0,
        k_state,
        alpha_state,
        ..DpwConfig::default()
    };
    let mut planner =
        Dpw::new(mdp, config, StateRollout(FixedPolicy(1usize))).expect("valid config");
    group.bench_function(name, |bench| {
        bench.iter(|| black_box(planner.action(&b, &mut rng).expect("plan")))
    });
}

fn bench_dpw(c: &mut Criterion) {
    let mut group = c.benchmark_group("dpw_mdh_vdptrack");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(2))
        .measurement_time(Duration::from_secs(15))
        .throughput(Throughput::Elements(QUERIES));
    for (name, params, depth, k_state, alpha_state) in [
        (
            "table1_depth20_k10_a0.5",
            VdpTrackParams::table1(),
            20,
            10.0,
            0.5,
        ),
        (
            "table1_depth20_k2_a0.1",
            VdpTrackParams::table1(),
            20,
            2.0,
            0.1,
        ),
        (
            "box05_depth20_k2_a0.1",
            VdpTrackParams::box05(),
            20,
            2.0,
            0.1,
        ),
    ] {
        bench_search(&mut group, name, bmdp(&params), depth, k_state, alpha_state);
    }
    let models = VdpTrack::hypotheses(&VdpTrackParams::table1(), &PAPER_OOI_MUS).expect("valid");
    let prior = vec![1.0 / 3.0; 3];
    let factored =
        mm_factored_pf(models, ParticleFilterConfig::default(), prior, reward()).expect("valid");
    bench_search(
        &mut group,
        "table1_factored_depth20_k2_a0.1",
        factored,
        20,
        2.0,
        0.1,
    );
    group.finish();
}

/// The per-particle costs inside a belief update: one transition (3 objects x substeps RK4 steps
/// plus noise) and one observation log-likelihood.
fn bench_model(c: &mut Criterion) {
    let mut group = c.benchmark_group("vdptrack_model");
    for (name, params) in [
        ("table1", VdpTrackParams::table1()),
        ("box05", VdpTrackParams::box05()),
    ] {
        let model = VdpTrack::new(params).expect("valid params");
        let mut rng = rng_from_seed(2);
        let s = model.initial_state(&mut rng);
        let sp = model.transition(&s, &1, &mut rng);
        let o = model.observation(&s, &1, &sp, &mut rng);
        group.bench_function(format!("{name}_transition"), |bench| {
            bench.iter(|| black_box(model.transition(black_box(&s), &1, &mut rng)))
        });
        group.bench_function(format!("{name}_log_likelihood"), |bench| {
            bench.iter(|| {
                black_box(model.observation_log_likelihood(&s, &1, black_box(&sp), black_box(&o)))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_model, bench_updates, bench_dpw);
criterion_main!(benches);
