#![allow(missing_docs)]
//! One GM-UKF update on SDA (3 hypotheses, one UKF each) with one radar block and with none;
//! one generative step; and the propagation of 13 sigma points over one decision step, one at a
//! time (as the UKF's prediction does: the cost a batched sigma-point hook would attack); and one
//! DPW plan step at Table 1's settings (1,000 queries, depth 10, "keep the nominal plan" rollout),
//! with the rollout's closed-form leaf value and with the rollout simulated, in the same binary.

use criterion::{Criterion, criterion_group, criterion_main};
use mdh_belief::{UkfConfig, gm_ukf};
use mdh_core::{
    DecisionRule, FixedPolicy, HypothesisReward, HypothesisRewardKind, Planner, Pomdp,
    RolloutPolicy, StateRollout, rng_from_seed,
};
use mdh_planner::{Dpw, DpwConfig};
use sda::{Sda, SdaAction, SdaParams, SdaState};
use std::hint::black_box;
use std::time::Duration;

/// "Keep the nominal plan" without its closed form: the rollout simulates the orbit.
struct SimulatedNominal;

impl RolloutPolicy<Sda> for SimulatedNominal {
    fn action<R: rand::Rng + ?Sized>(&mut self, _: &Sda, _: &SdaState, _: &mut R) -> SdaAction {
        SdaAction::Nominal
    }
}

fn bench(c: &mut Criterion) {
    let params = SdaParams::default();
    let hyps = Sda::hypotheses(&params).unwrap();
    let rule = DecisionRule::new(0.2, params.deadline_step()).unwrap();
    let reward = HypothesisReward::new(HypothesisRewardKind::ResolutionTime, 150.0, rule).unwrap();
    let bmdp = gm_ukf(
        hyps.clone(),
        UkfConfig::default(),
        vec![1.0 / 3.0; 3],
        reward,
    )
    .unwrap();
    let mut rng = rng_from_seed(1);
    let b0 = bmdp.initial_belief(&mut rng).unwrap();
    // advance the belief to step 3, where sensor 0 sees the OOI at the next measurement
    let mut b = b0;
    let mut truth = hyps[1].initial_state(&mut rng);
    for _ in 0..3 {
        let tr = hyps[1].step(&truth, &SdaAction::Nominal, &mut rng);
        b = bmdp
            .update(&b, &SdaAction::Nominal, &tr.observation, &mut rng)
            .unwrap()
            .0;
        truth = tr.next_state;
    }
    let a = SdaAction::Retask(0);
    let tr = hyps[1].step(&truth, &a, &mut rng);
    assert_eq!(tr.observation.len(), 1);
    c.bench_function("sda_gm_ukf_update_3_hypotheses_1_block", |bench| {
        bench.iter(|| {
            black_box(
                bmdp.update(&b, &a, black_box(&tr.observation), &mut rng)
                    .unwrap(),
            )
        })
    });
    let empty = sda::SdaObservation::empty();
    c.bench_function("sda_gm_ukf_update_3_hypotheses_prediction_only", |bench| {
        bench.iter(|| {
            black_box(
                bmdp.update(&b, &SdaAction::Nominal, black_box(&empty), &mut rng)
                    .unwrap(),
            )
        })
    });
    c.bench_function("sda_generative_step", |bench| {
        bench.iter(|| black_box(hyps[1].step(black_box(&truth), &a, &mut rng)))
    });
    let x0 = truth.x;
    let points: [sda::OrbitState; 13] = std::array::from_fn(|i| {
        let mut x = x0;
        x[i % 6] += (i as f64 - 6.0) * if i % 6 < 3 { 100.0 } else { 0.1 };
        x
    });
    let (dt, h, bc, forces) = (
        params.step_s,
        params.max_substep_s,
        hyps[1].ooi_ballistic_coefficient(),
        params.forces,
    );
    c.bench_function("sda_propagate_13_sigma_points_one_by_one", |bench| {
        bench.iter(|| {
            black_box(black_box(&points).map(|x| sda::physics::propagate(&x, dt, h, bc, forces)))
        })
    });
}

/// One DPW plan from the initial belief, Table 1's search settings.
fn bench_plan(c: &mut Criterion) {
    let params = SdaParams::default();
    let hyps = Sda::hypotheses(&params).unwrap();
    let rule = DecisionRule::new(0.2, params.deadline_step()).unwrap();
    let reward = HypothesisReward::new(HypothesisRewardKind::ResolutionTime, 150.0, rule).unwrap();
    let bmdp = gm_ukf(hyps, UkfConfig::default(), vec![1.0 / 3.0; 3], reward).unwrap();
    let mut rng = rng_from_seed(1);
    let b = bmdp.initial_belief(&mut rng).unwrap();
    let config = DpwConfig {
        tree_queries: 1000,
        depth: 10,
        exploration_constant: 20.0,
        k_state: 10.0,
        alpha_state: 0.5,
        ..DpwConfig::default()
    };
    let mut group = c.benchmark_group("sda_dpw_plan_1000_queries");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(2))
        .measurement_time(Duration::from_secs(10));
    let mut closed = Dpw::new(
        &bmdp,
        config.clone(),
        StateRollout(FixedPolicy(SdaAction::Nominal)),
    )
    .unwrap();
    group.bench_function("nominal_rollout_closed_form", |bench| {
        bench.iter(|| black_box(closed.action(&b, &mut rng).unwrap()))
    });
    let mut simulated = Dpw::new(&bmdp, config, StateRollout(SimulatedNominal)).unwrap();
    group.bench_function("nominal_rollout_simulated", |bench| {
        bench.iter(|| black_box(simulated.action(&b, &mut rng).unwrap()))
    });
    group.finish();
}

criterion_group!(benches, bench, bench_plan);
criterion_main!(benches);
