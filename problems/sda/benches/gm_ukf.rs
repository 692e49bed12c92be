#![allow(missing_docs)]
//! One GM-UKF update on SDA (3 hypotheses, one UKF each) with one and with two radar blocks.

use criterion::{Criterion, criterion_group, criterion_main};
use mdh_belief::{UkfConfig, gm_ukf};
use mdh_core::{DecisionRule, HypothesisReward, HypothesisRewardKind, Pomdp, rng_from_seed};
use sda::{Sda, SdaAction, SdaParams};
use std::hint::black_box;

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
}

criterion_group!(benches, bench);
criterion_main!(benches);
