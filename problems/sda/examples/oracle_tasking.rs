//! Oracle tasking baselines for the separability check: the GM-UKF under (a) the nominal plan (no
//! re-tasking) and (b) focused tasking (re-task, at every step, a sensor that nominally sees the
//! OOI) until the deadline, over seeded runs with the true hypothesis cycling over H0..H2.
//! Prints the decision-in-time and correct-decision rates and the plan changes.
//!
//! `cargo run --release -p sda --example oracle_tasking -- [runs_per_hypothesis]`
//! (env `SDA_B=0.022,0.55,5.5` overrides the hypothesis ballistic coefficients,
//! `SDA_NOMINAL_PLAN=greedy_max_min` the nominal-plan rule).

use mdh_belief::{UkfConfig, gm_ukf};
use mdh_core::{
    DecisionRule, HypothesisReward, HypothesisRewardKind, Pomdp, derive_seed, rng_from_seed,
};
use sda::{OOI, Sda, SdaAction, SdaParams};

fn focused(sda: &Sda, t: usize) -> SdaAction {
    (0..sda.sensor_count())
        .find(|&j| sda.nominally_visible(t + 1, j, OOI) && sda.nominal_plan()[t][j] != Some(OOI))
        .map(SdaAction::Retask)
        .unwrap_or(SdaAction::Nominal)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let runs: u64 = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(30);
    let mut params = SdaParams::default();
    // `SDA_NOMINAL_PLAN=greedy_max_min`: the informative-nominal variant's plan rule
    if let Ok(v) = std::env::var("SDA_NOMINAL_PLAN") {
        params.nominal_plan = match v.as_str() {
            "greedy_max_min" => sda::NominalPlanRule::GreedyMaxMin,
            "table1" => sda::NominalPlanRule::table1(params.objects.len()),
            other => {
                return Err(format!("SDA_NOMINAL_PLAN={other}: greedy_max_min or table1").into());
            }
        };
    }
    if let Ok(v) = std::env::var("SDA_B") {
        params.hypothesis_ballistic_coefficients = v
            .split(',')
            .map(|x| x.trim().parse())
            .collect::<Result<_, _>>()?;
    }
    let hyps = Sda::hypotheses(&params)?;
    let n = hyps.len();
    let tau = params.deadline_step();
    let rule = DecisionRule::new(1.0 - params.decision_probability, tau)?;
    let reward = HypothesisReward::new(HypothesisRewardKind::None, 0.0, rule)?;
    let bmdp = gm_ukf(
        hyps.clone(),
        UkfConfig::default(),
        vec![1.0 / n as f64; n],
        reward,
    )?;
    println!(
        "B = {:?}, {runs} runs per true hypothesis",
        params.hypothesis_ballistic_coefficients
    );
    println!("policy  | decided in time % | correct in time % | mean decision step | plan changes");
    for (name, is_focused) in [("nominal", false), ("focused", true)] {
        let (mut decided, mut correct, mut steps, mut changes, mut total) = (0, 0, 0.0, 0, 0);
        let mut per_h = vec![(0, 0); n];
        for run in 0..runs {
            for h in 0..n {
                let model = &hyps[h];
                let mut rng = rng_from_seed(derive_seed(4242, &[run, h as u64]));
                let mut truth = model.initial_state(&mut rng);
                let mut b = bmdp.initial_belief(&mut rng)?;
                for t in 0..tau {
                    let a = if is_focused {
                        focused(model, t)
                    } else {
                        SdaAction::Nominal
                    };
                    changes += model.changes_plan(t, &a) as usize;
                    let tr = model.step(&truth, &a, &mut rng);
                    b = bmdp.update(&b, &a, &tr.observation, &mut rng)?.0;
                    truth = tr.next_state;
                }
                total += 1;
                per_h[h].1 += 1;
                if let Some(d) = b.decision() {
                    decided += 1;
                    steps += d.t as f64;
                    if d.hypothesis == h {
                        correct += 1;
                        per_h[h].0 += 1;
                    }
                }
            }
        }
        println!(
            "{name} | {:.1} | {:.1} | {:.1} | {:.2} per run; correct by truth {:?}",
            100.0 * decided as f64 / total as f64,
            100.0 * correct as f64 / total as f64,
            steps / decided.max(1) as f64,
            changes as f64 / total as f64,
            per_h
        );
    }
    Ok(())
}
