//! `common_seeds`: run `r` of every sweep point gets the same seed, so two points are compared run
//! by run. With a planner that ignores `w` (the random one) two weights of one kind then make the
//! very same runs, and their paired differences are exactly zero; with a DPW planner, whose plans
//! depend on `w`, the paired mean is the difference of the means and the paired SEM is the one
//! the two points' SEMs and their correlation give. A config without the field keeps its hash,
//! `mdh tune` refuses a config that pairs its runs, and two experiments of one master seed pair
//! run by run while another master seed pairs nothing.

use mdh_experiment::reports::results::{MeanSem, paired_differences};
use mdh_experiment::schema::config_hash;
use mdh_experiment::{Config, RunOptions, Shard};
use mdh_tests::{scratch, spec_of, toy_config, toy_dpw_config};
use serde_json::{Value, json};

fn run(mut c: Value, name: &str, common: bool) -> (mdh_experiment::Spec, mdh_experiment::Outcome) {
    c["common_seeds"] = json!(common);
    let spec = spec_of(&c).unwrap();
    let out = mdh_experiment::run_experiment(
        &spec,
        &RunOptions {
            threads: 2,
            shard: Shard::ALL,
            output: Some(scratch(name)),
            ..Default::default()
        },
    )
    .unwrap();
    (spec, out)
}

#[test]
fn a_planner_that_ignores_w_makes_the_same_runs_at_every_weight() {
    let (spec, out) = run(toy_config("unused", 12), "common-random", true);
    let at = |point: usize| out.records.iter().filter(move |r| r.point == point);
    // Points 1 and 2 are resolution_time w = 2 and w = 8.
    for (a, b) in at(1).zip(at(2)) {
        assert_eq!((a.run, a.seed), (b.run, b.seed));
        assert_eq!(
            a.metrics.discounted_base_reward,
            b.metrics.discounted_base_reward
        );
        assert_eq!(a.metrics.success_in_time, b.metrics.success_in_time);
        assert_eq!(a.trace.len(), b.trace.len());
    }
    // The none point (0) and the entropy point (3) share the seeds too.
    assert!(at(0).zip(at(3)).all(|(a, b)| a.seed == b.seed));
    let paired = paired_differences(&spec, &out.records);
    assert_eq!(paired.len(), 1, "one kind with two points: {paired:?}");
    let p = &paired[0];
    assert_eq!(
        (p.from.as_str(), p.to.as_str()),
        ("resolution_time w=2", "resolution_time w=8")
    );
    let zero = MeanSem {
        mean: 0.0,
        sem: 0.0,
        n: 12,
    };
    assert_eq!(p.base_reward, zero);
    assert_eq!(p.success_in_time_pp, zero);
    assert!(
        (p.base_correlation - 1.0).abs() < 1e-12 || p.base_correlation == 0.0,
        "{}",
        p.base_correlation
    );
    let md = std::fs::read_to_string(out.folder.join("summary.md")).unwrap();
    assert!(md.contains("Paired differences on common seeds"), "{md}");

    // Without the field, every point has its own seeds, and nothing is paired.
    let (spec, out) = run(toy_config("unused", 12), "common-random-off", false);
    let seeds = |p: usize| -> Vec<u64> {
        out.records
            .iter()
            .filter(|r| r.point == p)
            .map(|r| r.seed)
            .collect()
    };
    assert!(seeds(1).iter().zip(seeds(2)).all(|(a, b)| *a != b));
    assert!(paired_differences(&spec, &out.records).is_empty());
}

#[test]
fn pairs_of_a_planner_that_uses_w_are_differences_run_by_run() {
    let (spec, out) = run(toy_dpw_config("unused", 16), "common-dpw", true);
    let paired = paired_differences(&spec, &out.records);
    assert_eq!(paired.len(), 1);
    let p = &paired[0];
    // The same means as the unpaired difference (every run is in both), computed independently.
    let mean = |point: usize| -> f64 {
        let v: Vec<f64> = out
            .records
            .iter()
            .filter(|r| r.point == point)
            .map(|r| r.metrics.discounted_base_reward)
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    assert_eq!(p.base_reward.n, 16);
    assert!((p.base_reward.mean - (mean(2) - mean(1))).abs() < 1e-12);
    assert!(p.base_reward.sem.is_finite() && p.base_correlation.abs() <= 1.0 + 1e-12);
    // Var(b - a) = Var(a) + Var(b) - 2 cov(a, b): the paired SEM follows from the correlation.
    let rows = mdh_experiment::reports::results::summarise(&spec, &out.records);
    let (sa, sb) = (rows[1].base_reward.sem, rows[2].base_reward.sem);
    let from_corr = (sa * sa + sb * sb - 2.0 * p.base_correlation * sa * sb)
        .max(0.0)
        .sqrt();
    assert!(
        (p.base_reward.sem - from_corr).abs() < 1e-9 * (1.0 + from_corr),
        "{} vs {from_corr}",
        p.base_reward.sem
    );
}

#[test]
fn the_field_is_off_by_default_keeps_the_hash_and_is_refused_by_tune() {
    let plain = Config::from_json(&toy_config("unused", 3).to_string()).unwrap();
    let mut c = toy_config("unused", 3);
    c["common_seeds"] = json!(false);
    let off = Config::from_json(&c.to_string()).unwrap();
    assert!(!plain.common_seeds);
    assert_eq!(config_hash(&plain).unwrap(), config_hash(&off).unwrap());
    c["common_seeds"] = json!(true);
    let on = Config::from_json(&c.to_string()).unwrap();
    assert_ne!(config_hash(&on).unwrap(), config_hash(&plain).unwrap());
    c["common_seeds"] = json!("yes");
    let e = Config::from_json(&c.to_string()).unwrap_err().to_string();
    assert!(e.contains("common_seeds"), "{e}");

    let opts = mdh_experiment::tune::TuneOptions::new(0.8);
    let e = mdh_experiment::tune::derived_config(&on, &opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("common_seeds"), "{e}");
}

#[test]
fn two_experiments_of_one_seed_pair_run_by_run_and_other_seeds_do_not() {
    use mdh_experiment::reports::results::paired_between;
    let (sa, a) = run(toy_config("unused", 10), "between-random", false);
    let (sb, b) = run(toy_dpw_config("unused", 10), "between-dpw", false);
    let rows = paired_between(("random", &sa, &a.records), ("dpw", &sb, &b.records));
    // Every sweep point label of the toy config, each over all ten runs.
    assert_eq!(rows.len(), sa.points.len());
    for (row, p) in rows.iter().zip(&sa.points) {
        assert_eq!(row.from, format!("random: {}", p.label()));
        assert_eq!(row.to, format!("dpw: {}", p.label()));
        assert_eq!(row.base_reward.n, 10);
        let mean = |rs: &[mdh_experiment::RunRecord]| {
            rs.iter()
                .filter(|r| r.point == p.index)
                .map(|r| r.metrics.discounted_base_reward)
                .sum::<f64>()
                / 10.0
        };
        let unpaired = mean(&b.records) - mean(&a.records);
        assert!((row.base_reward.mean - unpaired).abs() < 1e-12);
    }
    // Another master seed: no run shares its seed, so nothing is paired.
    let mut other = toy_dpw_config("unused", 10);
    other["seed"] = json!(12);
    let (so, o) = run(other, "between-other", false);
    assert!(paired_between(("random", &sa, &a.records), ("other", &so, &o.records)).is_empty());
}
