//! How far the MM-PF hypothesis probabilities move when the sensor never looks at the object of
//! interest: observations of objects 1 and 2 carry no information about object 3's mu, so any
//! change of b_H is Monte-Carlo noise of the per-hypothesis particle filters. Run in release:
//!
//! ```sh
//! cargo run --release -p vdptrack --example drift -- [episodes]
//! ```
//!
//! For each particle count and fixed action, prints the mean over episodes of max(b_H) at the end
//! (1/3 would mean no drift) and how often the decision threshold 0.8 was crossed.

use mdh_belief::{ParticleFilterConfig, mm_pf};
use mdh_core::{
    DecisionRule, HypothesisReward, HypothesisRewardKind, Pomdp, derive_seed, rng_from_seed,
};
use vdptrack::{PAPER_OOI_MUS, VdpTrack, VdpTrackParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let episodes: u64 = std::env::args().nth(1).map_or(Ok(20), |a| a.parse())?;
    let params = VdpTrackParams::table1();
    let models = VdpTrack::hypotheses(&params, &PAPER_OOI_MUS)?;
    let rule = DecisionRule::new(0.2, 30)?;
    let reward = HypothesisReward::new(HypothesisRewardKind::None, 0.0, rule)?;
    println!("truth H1, {episodes} episodes of 75 steps with a fixed action");
    for particles in [250, 1000, 4000] {
        let config = ParticleFilterConfig {
            particles,
            ..ParticleFilterConfig::default()
        };
        let mdp = mm_pf(models.clone(), config, vec![1.0 / 3.0; 3], reward)?;
        for a in [0usize, 1, 2] {
            let (mut max_sum, mut decided, mut correct, mut t_sum) = (0.0, 0, 0, 0);
            for ep in 0..episodes {
                let model = &models[0];
                let mut rng = rng_from_seed(derive_seed(7, &[ep]));
                let mut s = model.initial_state(&mut rng);
                let mut b = mdp.initial_belief(&mut rng)?;
                while !model.is_terminal(&s) {
                    let tr = model.step(&s, &a, &mut rng);
                    b = mdp.update(&b, &a, &tr.observation, &mut rng)?.0;
                    s = tr.next_state;
                }
                let p = b.hypothesis_probs();
                max_sum += p.iter().cloned().fold(0.0, f64::max);
                if let Some(d) = b.decision() {
                    decided += 1;
                    correct += usize::from(d.hypothesis == 0);
                    t_sum += d.t;
                }
            }
            println!(
                "particles {particles:>5}, always object {}: mean final max b_H {:.2}, decided {decided}/{episodes} (correct {correct}, mean step {:.1})",
                a + 1,
                max_sum / episodes as f64,
                t_sum as f64 / decided.max(1) as f64
            );
        }
    }
    Ok(())
}
