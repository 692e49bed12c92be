//! Oracle-greedy reference base reward for the VDPTrack presets and the variants the issue's
//! discrepancy note discusses. Run in release:
//!
//! ```sh
//! cargo run --release -p vdptrack --example oracle -- [episodes]
//! ```
//!
//! Seeds are `0..episodes` (default 200); prints mean, standard deviation, SEM and the SEM a
//! 50-run experiment would have; then, for the Table 1 preset under each OOI hypothesis, how often
//! the oracle looks at each object (how much a pure base-reward policy would observe the OOI),
//! and what it costs the oracle in base reward to look at the OOI in its first `k` steps.

use mdh_core::{Pomdp, rng_from_seed};
use vdptrack::{
    NoiseRule, PAPER_OOI_MUS, VdpTrack, VdpTrackParams, oracle_greedy_action, oracle_greedy_return,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let episodes: u64 = match std::env::args().nth(1) {
        Some(a) => a
            .parse()
            .map_err(|e| format!("episodes must be a positive integer, got {a:?}: {e}"))?,
        None => 200,
    };
    if episodes < 2 {
        return Err("episodes must be at least 2".into());
    }
    let table1 = VdpTrackParams::table1();
    let box05 = VdpTrackParams::box05();
    let variants: Vec<(&str, VdpTrackParams)> = vec![
        ("table1: box [-4,4], dt 0.1 x 5 (step 0.5)", table1.clone()),
        ("box05: box [-0.5,0), dt 0.05 x 2 (step 0.1)", box05.clone()),
        (
            "box [-0.5,0), dt 0.1 x 10 (step 1.0)",
            VdpTrackParams {
                dt: 0.1,
                substeps: 10,
                ..box05.clone()
            },
        ),
        (
            "box [-4,4], dt 0.05 x 2 (step 0.1)",
            VdpTrackParams {
                dt: 0.05,
                substeps: 2,
                ..table1.clone()
            },
        ),
        (
            "table1 with noise per RK4 substep",
            VdpTrackParams {
                noise_rule: NoiseRule::PerSubstep,
                ..table1.clone()
            },
        ),
        (
            "box05 with noise per RK4 substep",
            VdpTrackParams {
                noise_rule: NoiseRule::PerSubstep,
                ..box05.clone()
            },
        ),
    ];
    println!("oracle-greedy discounted base reward, {episodes} episodes (seeds 0..{episodes})");
    println!(
        "{:<46} {:>7} {:>7} {:>7} {:>9}",
        "variant", "mean", "sd", "sem", "sem@50"
    );
    for (name, params) in variants {
        let model = VdpTrack::new(params)?;
        let r: Vec<f64> = (0..episodes)
            .map(|seed| oracle_greedy_return(&model, seed))
            .collect();
        let n = r.len() as f64;
        let mean = r.iter().sum::<f64>() / n;
        let sd = (r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        println!(
            "{name:<46} {mean:>7.2} {sd:>7.2} {:>7.2} {:>9.2}",
            sd / n.sqrt(),
            sd / 50f64.sqrt()
        );
    }
    println!(
        "table1: share of steps the oracle looks at objects 1 / 2 / 3, and episodes with >= 5 looks at object 3"
    );
    for (i, model) in VdpTrack::hypotheses(&table1, &PAPER_OOI_MUS)?
        .iter()
        .enumerate()
    {
        let (mut looks, mut many) = ([0usize; 3], 0);
        for seed in 0..episodes {
            let mut rng = rng_from_seed(seed);
            let mut s = model.initial_state(&mut rng);
            let mut ooi = 0;
            while !model.is_terminal(&s) {
                let a = oracle_greedy_action(model, &s);
                looks[a] += 1;
                ooi += usize::from(a == 2);
                s = model.step(&s, &a, &mut rng).next_state;
            }
            many += usize::from(ooi >= 5);
        }
        let total = looks.iter().sum::<usize>() as f64;
        println!(
            "  H{} (mu_3 = {}): {:.1} % / {:.1} % / {:.1} %; {many} of {episodes} episodes",
            i + 1,
            PAPER_OOI_MUS[i],
            100.0 * looks[0] as f64 / total,
            100.0 * looks[1] as f64 / total,
            100.0 * looks[2] as f64 / total
        );
    }
    println!(
        "table1: oracle base reward when it must look at object 3 in steps 0..k (truth drawn per seed)"
    );
    let hyps = VdpTrack::hypotheses(&table1, &PAPER_OOI_MUS)?;
    let mut base = 0.0;
    for k in [0usize, 2, 4, 6, 8, 10, 12] {
        let mut sum = 0.0;
        for seed in 0..episodes {
            let model = &hyps[seed as usize % 3];
            let mut rng = rng_from_seed(seed);
            let mut s = model.initial_state(&mut rng);
            let (mut total, mut discount) = (0.0, 1.0);
            while !model.is_terminal(&s) {
                let a = if s.t < k {
                    2
                } else {
                    oracle_greedy_action(model, &s)
                };
                let tr = model.step(&s, &a, &mut rng);
                total += discount * tr.reward;
                discount *= model.discount();
                s = tr.next_state;
            }
            sum += total;
        }
        let mean = sum / episodes as f64;
        if k == 0 {
            base = mean;
        }
        println!("  k = {k:>2}: {mean:.2} (cost {:.2})", base - mean);
    }
    Ok(())
}
