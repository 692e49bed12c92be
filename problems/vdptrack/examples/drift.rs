//! How far the MM-PF hypothesis probabilities move when the sensor never looks at the object of
//! interest: observations of objects 1 and 2 carry no information about object 3's mu, so any
//! change of b_H is Monte-Carlo noise of the per-hypothesis particle filters. Run in release:
//!
//! ```sh
//! cargo run --release -p vdptrack --example drift -- [episodes] [table1|box05] [joint|crn|factored|factored-crn] [h1|cycle] [resample threshold]
//! ```
//!
//! For each particle count and fixed action, prints the mean over episodes of max(b_H) at the end
//! (1/3 would mean no drift) and how often the decision threshold 0.8 was crossed. `factored`
//! uses one particle filter per object (`FactoredParticleFilter`) instead of one over the joint
//! state; `crn` runs the hypotheses' filters on common random numbers. The truth is H1 in every
//! episode (`h1`, default) or H1, H2, H3 in turn (`cycle`). The resample threshold (default 0.5)
//! is the normalised ESS below which the filters resample; 1 resamples at every step, as
//! ParticleFilters.jl's bootstrap filter does.

use mdh_belief::{ParticleFilterConfig, mm_factored_pf, mm_pf};
use mdh_core::{
    DecisionRule, HypothesisReward, HypothesisRewardKind, MdhBmdp, Pomdp, Updater, derive_seed,
    rng_from_seed,
};
use vdptrack::{PAPER_OOI_MUS, VdpTrack, VdpTrackParams};

/// The fixed action rules, by index.
const POLICIES: [&str; 6] = [
    "always object 1",
    "always object 2",
    "always object 3",
    "object 1 then 3 from t 30",
    "object 1, once object 2 at t 2",
    "objects 1, 2, 3 in turn",
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let episodes: u64 = std::env::args().nth(1).map_or(Ok(20), |a| a.parse())?;
    let params = match std::env::args().nth(2).as_deref() {
        None | Some("table1") => VdpTrackParams::table1(),
        Some("box05") => VdpTrackParams::box05(),
        Some(other) => return Err(format!("preset must be table1 or box05, got {other}").into()),
    };
    let mode = std::env::args().nth(3).unwrap_or_else(|| "joint".into());
    let (factored, crn) = match mode.as_str() {
        "joint" => (false, false),
        "crn" => (false, true),
        "factored" => (true, false),
        "factored-crn" => (true, true),
        other => {
            return Err(
                format!("mode must be joint, crn, factored or factored-crn, got {other}").into(),
            );
        }
    };
    let cycle = match std::env::args().nth(4).as_deref() {
        None | Some("h1") => false,
        Some("cycle") => true,
        Some(other) => return Err(format!("truth must be h1 or cycle, got {other}").into()),
    };
    let resample_threshold: f64 = std::env::args().nth(5).map_or(Ok(0.5), |a| a.parse())?;
    let models = VdpTrack::hypotheses(&params, &PAPER_OOI_MUS)?;
    let rule = DecisionRule::new(0.2, 30)?;
    let reward = HypothesisReward::new(HypothesisRewardKind::None, 0.0, rule)?;
    println!(
        "truth {}, {episodes} episodes of 75 steps with a fixed action rule, filters {mode}, resample below ESS/n {resample_threshold}",
        if cycle { "H1, H2, H3 in turn" } else { "H1" }
    );
    for particles in [250, 1000] {
        let config = ParticleFilterConfig {
            particles,
            resample_threshold,
        };
        let prior = vec![1.0 / 3.0; 3];
        if factored {
            let mdp = mm_factored_pf(models.clone(), config, prior, reward)?
                .with_common_random_numbers(crn);
            report(&mdp, &models, particles, episodes, cycle)?;
        } else {
            let mdp = mm_pf(models.clone(), config, prior, reward)?.with_common_random_numbers(crn);
            report(&mdp, &models, particles, episodes, cycle)?;
        }
    }
    Ok(())
}

/// Runs every fixed action rule for `episodes` episodes and prints one line per rule.
fn report<U: Updater<Model = VdpTrack>>(
    mdp: &MdhBmdp<U>,
    models: &[VdpTrack],
    particles: usize,
    episodes: u64,
    cycle: bool,
) -> Result<(), Box<dyn std::error::Error>> {
    for (policy, name) in POLICIES.iter().enumerate() {
        let (mut max_sum, mut decided, mut correct, mut t_sum) = (0.0, 0, 0, 0);
        let (mut final_correct, mut depletions) = (0, 0);
        for ep in 0..episodes {
            let truth = if cycle { ep as usize % 3 } else { 0 };
            let model = &models[truth];
            let mut rng = rng_from_seed(derive_seed(7, &[ep]));
            let mut s = model.initial_state(&mut rng);
            let mut b = mdp.initial_belief(&mut rng)?;
            while !model.is_terminal(&s) {
                let a = match policy {
                    3 if s.t < 30 => 0,
                    3 => 2,
                    4 if s.t == 2 => 1,
                    4 => 0,
                    5 => s.t % 3,
                    k => k,
                };
                let tr = model.step(&s, &a, &mut rng);
                let (bn, info) = mdp.update(&b, &a, &tr.observation, &mut rng)?;
                depletions += info.recoveries.len();
                b = bn;
                s = tr.next_state;
            }
            let p = b.hypothesis_probs();
            max_sum += p.iter().cloned().fold(0.0, f64::max);
            if p[truth] >= 0.8 {
                final_correct += 1;
            }
            if let Some(d) = b.decision() {
                decided += 1;
                correct += usize::from(d.hypothesis == truth);
                t_sum += d.t;
            }
        }
        println!(
            "particles {particles:>5}, {name}: mean final max b_H {:.2}, decided {decided}/{episodes} (correct {correct}, mean step {:.1}), final b_H(truth) >= 0.8 in {final_correct}, depletions {depletions}",
            max_sum / episodes as f64,
            t_sum as f64 / decided.max(1) as f64
        );
    }
    Ok(())
}
