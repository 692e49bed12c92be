//! What a researcher reads per run and per action: the action counts in every record and the
//! summary, `runs.csv` (one row per run), UKF configs with defaults for omitted fields.

use mdh_experiment::{RunOptions, Shard};
use mdh_tests::{scratch, spec_of, toy_config};
use serde_json::json;
use std::path::Path;

fn run(dir: &Path, runs: usize, trace: bool) -> mdh_experiment::Outcome {
    let mut c = toy_config("unused", runs);
    c["record_trace"] = json!(trace);
    let spec = spec_of(&c).unwrap();
    mdh_experiment::run_experiment(
        &spec,
        &RunOptions {
            threads: 2,
            shard: Shard::ALL,
            output: Some(dir.to_path_buf()),
            ..Default::default()
        },
    )
    .unwrap()
}

#[test]
fn every_record_counts_its_actions_and_runs_csv_has_one_row_per_run() {
    let dir = scratch("per-run");
    let out = run(&dir, 5, true);
    for r in &out.records {
        // The counts agree with the trace, counted independently, and add up to the steps.
        let mut from_trace = std::collections::BTreeMap::new();
        for s in &r.trace {
            *from_trace.entry(s.action.clone()).or_insert(0usize) += 1;
        }
        assert_eq!(r.action_counts, from_trace);
        assert_eq!(r.action_counts.values().sum::<usize>(), r.metrics.steps);
    }
    // runs.csv: a header and one row per run, sorted; its action columns are the counts.
    let text = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
    let mut rows = csv::Reader::from_reader(text.as_bytes());
    let header = rows.headers().unwrap().clone();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (a0, a1, steps, point, run_i) = (
        col("action:0"),
        col("action:1"),
        col("steps"),
        col("point"),
        col("run"),
    );
    let rows: Vec<csv::StringRecord> = rows.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), out.records.len());
    for (row, r) in rows.iter().zip(&out.records) {
        assert_eq!(row[point].parse::<usize>().unwrap(), r.point);
        assert_eq!(row[run_i].parse::<usize>().unwrap(), r.run);
        let (n0, n1): (usize, usize) = (row[a0].parse().unwrap(), row[a1].parse().unwrap());
        assert_eq!(n0 + n1, row[steps].parse::<usize>().unwrap());
        assert_eq!(Some(&n0), r.action_counts.get("0").or(Some(&0)));
    }
    // The summary's mean counts per run, against the rows.
    let summary = out.summary.unwrap();
    for s in &summary {
        let of: Vec<&csv::StringRecord> = rows
            .iter()
            .filter(|row| row[point].parse::<usize>().unwrap() == s.point)
            .collect();
        let mean0 = of
            .iter()
            .map(|r| r[a0].parse::<f64>().unwrap())
            .sum::<f64>()
            / of.len() as f64;
        assert!((s.actions_per_run.get("0").copied().unwrap_or(0.0) - mean0).abs() < 1e-12);
    }
    let md = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert!(md.contains("Actions taken per run (mean)"), "{md}");
    let csv_text = std::fs::read_to_string(dir.join("summary.csv")).unwrap();
    assert!(
        csv_text
            .lines()
            .next()
            .unwrap()
            .ends_with("actions_per_run:0,actions_per_run:1")
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn actions_are_counted_without_a_trace() {
    let dir = scratch("per-run-no-trace");
    let out = run(&dir, 3, false);
    assert!(out.records.iter().all(|r| r.trace.is_empty()));
    assert!(
        out.records
            .iter()
            .all(|r| r.action_counts.values().sum::<usize>() == r.metrics.steps)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ukf_configs_take_the_documented_defaults_for_omitted_fields() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/sda-quick.json"),
    )
    .unwrap();
    let mut c: serde_json::Value = serde_json::from_str(&text).unwrap();
    let given = spec_of(&c).unwrap();
    c["belief"] = json!({"type": "ukf"});
    let bare = spec_of(&c).expect("{\"type\": \"ukf\"} takes the defaults");
    let defaults = mdh_belief::UkfConfig::default();
    assert_eq!(
        bare.config.belief,
        mdh_experiment::BeliefConfig::Ukf(defaults)
    );
    c["belief"] = json!({"type": "ukf", "alpha": 0.5});
    let some = spec_of(&c).unwrap();
    assert_eq!(
        some.config.belief,
        mdh_experiment::BeliefConfig::Ukf(mdh_belief::UkfConfig {
            alpha: 0.5,
            ..defaults
        })
    );
    // The shipped config spells out the defaults: the same spec and hash either way.
    if given.config.belief == bare.config.belief {
        assert_eq!(given.hash, bare.hash);
    }
    c["belief"] = json!({"type": "ukf", "alpah": 0.5});
    assert!(spec_of(&c).unwrap_err().reason.contains("alpah"));
}
