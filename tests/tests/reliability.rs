//! No command loses data, bad values fail before a run starts (issue 14): refused runs leave the
//! folder byte-identical, a second writer is refused, incomplete folders are reported as such,
//! values that cannot run are rejected naming their field, unknown fields are rejected at every
//! level, and messages name what they are about.

use mdh_experiment::{RunOptions, Shard};
use mdh_tests::{scratch, spec_of, toy_config, vdptrack_tiny_config};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Every file of a folder with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            let bytes = std::fs::read(&p).unwrap();
            (p, bytes)
        })
        .collect()
}

fn opts(dir: &Path, shard: Shard, fresh: bool) -> RunOptions {
    RunOptions {
        threads: 2,
        shard,
        fresh,
        output: Some(dir.to_path_buf()),
        ..Default::default()
    }
}

fn other_config() -> serde_json::Value {
    let mut c = toy_config("unused", 3);
    c["seed"] = 99.into();
    c
}

#[test]
fn fresh_with_another_config_deletes_nothing() {
    let a = spec_of(&toy_config("unused", 3)).unwrap();
    let b = spec_of(&other_config()).unwrap();
    for shard in [Shard::ALL, Shard { index: 1, count: 3 }] {
        let dir = scratch(&format!("fresh-other-{}", shard.count));
        mdh_experiment::run_experiment(&a, &opts(&dir, shard, false)).unwrap();
        let before = snapshot(&dir);
        let err = mdh_experiment::run_experiment(&b, &opts(&dir, shard, true))
            .unwrap_err()
            .to_string();
        assert!(err.contains("another config"), "{err}");
        assert_eq!(
            snapshot(&dir),
            before,
            "the refused --fresh changed the folder"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn runs_without_config_json_are_protected_and_resumable() {
    let a = spec_of(&toy_config("unused", 3)).unwrap();
    let b = spec_of(&other_config()).unwrap();
    let dir = scratch("no-config-json");
    let full = mdh_experiment::run_experiment(&a, &opts(&dir, Shard::ALL, false)).unwrap();
    std::fs::remove_file(dir.join("config.json")).unwrap();
    let before = snapshot(&dir);
    for fresh in [false, true] {
        let err = mdh_experiment::run_experiment(&b, &opts(&dir, Shard::ALL, fresh))
            .unwrap_err()
            .to_string();
        assert!(err.contains("another config"), "{err}");
        // Refused: nothing written, in particular no config.json of the wrong config.
        assert_eq!(snapshot(&dir), before);
    }
    // The config the runs belong to still resumes them (and writes its config.json).
    let again = mdh_experiment::run_experiment(&a, &opts(&dir, Shard::ALL, false)).unwrap();
    assert_eq!((again.ran, again.skipped), (0, full.records.len()));
    assert!(dir.join("config.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_second_writer_of_the_same_runs_file_is_refused() {
    let spec = spec_of(&toy_config("unused", 2)).unwrap();
    let dir = scratch("lock");
    mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, false)).unwrap();
    let before = snapshot(&dir);
    // Another writer holds the file's lock (an open file description of its own, as another
    // process would).
    let held = mdh_experiment::store::LockedRuns::open(&dir.join("runs.jsonl")).unwrap();
    let err = mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, true)).unwrap_err();
    assert!(
        matches!(err, mdh_experiment::ExperimentError::Locked(_)),
        "{err}"
    );
    assert!(err.to_string().contains("another mdh process"), "{err}");
    assert_eq!(snapshot(&dir), before);
    // Another shard's file is not locked by it.
    mdh_experiment::run_experiment(&spec, &opts(&dir, Shard { index: 1, count: 2 }, false))
        .unwrap();
    drop(held);
    mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, false)).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn report_says_when_runs_are_missing() {
    let spec = spec_of(&toy_config("unused", 3)).unwrap();
    let dir = scratch("report-incomplete");
    mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, false)).unwrap();
    let reg = mdh_adapters::builtin();
    assert!(
        mdh_experiment::report(&dir, &reg)
            .unwrap()
            .missing
            .is_empty()
    );
    let path = dir.join("runs.jsonl");
    let text = std::fs::read_to_string(&path).unwrap();
    let kept: String = text.lines().skip(1).map(|l| format!("{l}\n")).collect();
    std::fs::write(&path, kept).unwrap();
    let out = mdh_experiment::report(&dir, &reg).unwrap();
    assert_eq!(out.missing.len(), 1);
    let md = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert!(
        md.contains("**Incomplete:** 11 of the config's 12 runs"),
        "{md}"
    );
    // Only config.json: every run is missing, and said so.
    std::fs::remove_file(&path).unwrap();
    let out = mdh_experiment::report(&dir, &reg).unwrap();
    assert_eq!(out.missing.len(), 12);
    let md = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert!(md.contains("0 of the config's 12 runs"), "{md}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn values_that_cannot_run_are_rejected_before_the_run() {
    let mut c = vdptrack_tiny_config("out");
    c["belief"]["particles"] = json!(1_000_000_000u64);
    assert_eq!(spec_of(&c).unwrap_err().field, "belief.particles");
    // Within the filter's bound, but a tree of 1000 such beliefs would not fit in memory.
    let mut c = vdptrack_tiny_config("out");
    c["belief"]["particles"] = json!(5_000_000);
    c["planner"]["tree_queries"] = json!(1000);
    let err = spec_of(&c).unwrap_err();
    assert_eq!(err.field, "belief.particles");
    assert!(err.reason.contains("GiB"), "{err}");
    for dt in [1e308, 5.0] {
        let mut c = vdptrack_tiny_config("out");
        c["problem"]["params"]["dt"] = json!(dt);
        let err = spec_of(&c).unwrap_err();
        assert_eq!(err.field, "problem.params.dt", "dt {dt}: {err}");
        assert!(err.reason.contains("diverge"), "{err}");
    }
    let mut c = toy_config("out", 2);
    c["max_steps"] = json!(10_000_000_000u64);
    assert_eq!(spec_of(&c).unwrap_err().field, "max_steps");
    let mut c = toy_config("out", 2);
    c["runs"] = json!(10_000_000_000u64);
    assert_eq!(spec_of(&c).unwrap_err().field, "runs");
    // Too many worker threads is an error, not thousands of threads.
    let spec = spec_of(&toy_config("unused", 2)).unwrap();
    let dir = scratch("threads");
    let mut o = opts(&dir, Shard::ALL, false);
    o.threads = 100_000;
    let err = mdh_experiment::run_experiment(&spec, &o)
        .unwrap_err()
        .to_string();
    assert!(err.contains("100000 worker threads"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unknown_fields_are_rejected_at_every_level() {
    let cases = [
        ("/belief", json!({"type": "exact", "extra": 1}), "belief"),
        ("/planner", json!({"type": "random", "extra": 1}), "planner"),
        (
            "/planner",
            json!({"type": "fixed", "action": 0, "extra": 1}),
            "planner",
        ),
        (
            "/planner",
            json!({"type": "dpw", "rollout": {"type": "random", "extra": 1}}),
            "planner",
        ),
        (
            "/planner",
            json!({"type": "dpw", "rollout": {"type": "fixed", "action": 0, "x": 1}}),
            "planner",
        ),
        (
            "/decision",
            json!({"eps": 0.2, "tau": 6, "extra": 1}),
            "decision",
        ),
        ("/sweep/0", json!({"reward": "none", "extra": 1}), "sweep"),
    ];
    for (ptr, v, field) in cases {
        let mut c = toy_config("out", 2);
        *c.pointer_mut(ptr).unwrap() = v.clone();
        let err = spec_of(&c).expect_err(&format!("accepted {v} at {ptr}"));
        assert_eq!(err.field, field, "{v}: {err}");
        assert!(
            err.reason.contains("extra") || err.reason.contains("unknown"),
            "{err}"
        );
    }
    let mut c = vdptrack_tiny_config("out");
    c["belief"]["particls"] = json!(5);
    let err = spec_of(&c).unwrap_err();
    assert_eq!(err.field, "belief");
    assert!(err.reason.contains("particls"), "{err}");
}

#[test]
fn messages_name_what_they_are_about() {
    // A duplicate `none` entry is named by its entry (it has no weights).
    let mut c = toy_config("out", 2);
    c["sweep"] = json!([{"reward": "none"}, {"reward": "none"}]);
    let err = spec_of(&c).unwrap_err();
    assert_eq!(err.field, "sweep[1]");
    assert!(err.reason.contains("duplicate"), "{err}");
    // JSON syntax errors say where.
    let err = mdh_experiment::Config::from_json("{\n  \"name\": \"x\",\n  oops\n}").unwrap_err();
    assert!(err.value.contains("line 3"), "{err}");
    // An output path that is a file.
    let dir = scratch("output-file");
    let file = dir.join("not-a-folder");
    std::fs::write(&file, "x").unwrap();
    let spec = spec_of(&toy_config("unused", 2)).unwrap();
    let mut o = opts(&file, Shard::ALL, false);
    o.output = Some(file.clone());
    let err = mdh_experiment::run_experiment(&spec, &o)
        .unwrap_err()
        .to_string();
    assert!(err.contains("not a folder"), "{err}");
    // A merge conflict names both files.
    let split = scratch("conflict");
    for i in 1..=2 {
        mdh_experiment::run_experiment(&spec, &opts(&split, Shard { index: i, count: 2 }, false))
            .unwrap();
    }
    let a = split.join("runs-shard-1-of-2.jsonl");
    let text = std::fs::read_to_string(&a).unwrap();
    let first = text.lines().next().unwrap();
    let mut changed: serde_json::Value = serde_json::from_str(first).unwrap();
    changed["metrics"]["steps"] = json!(999);
    std::fs::write(
        split.join("runs-shard-2-of-2.jsonl"),
        format!(
            "{}{}\n",
            std::fs::read_to_string(split.join("runs-shard-2-of-2.jsonl")).unwrap(),
            changed
        ),
    )
    .unwrap();
    let err = mdh_experiment::merge(&split, &mdh_adapters::builtin())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("runs-shard-1-of-2.jsonl") && err.contains("runs-shard-2-of-2.jsonl"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&split);
}

// Second pass (issue 26): nothing finished is lost, every stored record is checked, and no
// value that `check` accepts reaches a crash.

/// The runs of a folder's `runs.jsonl`, as (point, run) pairs.
fn units_in(path: &Path) -> Vec<(usize, usize)> {
    let mut u: Vec<(usize, usize)> = mdh_experiment::store::read_runs(path, false)
        .unwrap()
        .iter()
        .map(|r| (r.point, r.run))
        .collect();
    u.sort();
    u
}

#[test]
fn merge_keeps_every_finished_run_whatever_runs_says_now() {
    let reg = mdh_adapters::builtin();
    let four = spec_of(&toy_config("unused", 4)).unwrap();
    let two = spec_of(&toy_config("unused", 2)).unwrap();
    // Whole runs: 16 finished, then a run with runs = 2 (rewrites config.json), then merge.
    let dir = scratch("merge-lower-runs");
    mdh_experiment::run_experiment(&four, &opts(&dir, Shard::ALL, false)).unwrap();
    mdh_experiment::run_experiment(&two, &opts(&dir, Shard::ALL, false)).unwrap();
    let out = mdh_experiment::merge(&dir, &reg).unwrap();
    assert_eq!(
        units_in(&dir.join("runs.jsonl")).len(),
        16,
        "merge dropped runs"
    );
    assert_eq!(out.records.len(), 8, "the summary counts runs < 2");
    assert!(
        out.notes.iter().any(|n| n.contains("8 runs beyond")),
        "{:?}",
        out.notes
    );
    // The folder still holds the larger experiment: nothing to redo.
    let again = mdh_experiment::run_experiment(&four, &opts(&dir, Shard::ALL, false)).unwrap();
    assert_eq!((again.ran, again.skipped), (0, 16));
    // Cluster recipe: shards run with 4 runs, one resubmitted without --runs (2), then merge.
    let split = scratch("merge-lower-runs-shards");
    for i in 1..=2 {
        mdh_experiment::run_experiment(&four, &opts(&split, Shard { index: i, count: 2 }, false))
            .unwrap();
    }
    mdh_experiment::run_experiment(&two, &opts(&split, Shard { index: 2, count: 2 }, false))
        .unwrap();
    mdh_experiment::merge(&split, &reg).unwrap();
    let direct = scratch("merge-lower-runs-direct");
    let whole = mdh_experiment::run_experiment(&four, &opts(&direct, Shard::ALL, false)).unwrap();
    let merged = mdh_experiment::store::read_runs(&split.join("runs.jsonl"), false).unwrap();
    let mut merged = mdh_tests::untimed(&merged);
    merged.sort_by_key(|r| (r.point, r.run));
    assert_eq!(merged, mdh_tests::untimed(&whole.records));
    for d in [dir, split, direct] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn a_runs_file_that_does_not_end_in_a_record_is_refused_not_cut() {
    let spec = spec_of(&toy_config("unused", 2)).unwrap();
    let reg = mdh_adapters::builtin();
    let dir = scratch("garbage-runs");
    mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, false)).unwrap();
    // A megabyte of garbage without a newline in place of the runs.
    let path = dir.join("runs.jsonl");
    std::fs::write(&path, vec![b'x'; 1 << 20]).unwrap();
    let before = snapshot(&dir);
    let err = mdh_experiment::report(&dir, &reg).unwrap_err().to_string();
    assert!(
        err.contains("runs.jsonl") && err.contains("does not end in a run record"),
        "{err}"
    );
    let err = mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, false))
        .unwrap_err()
        .to_string();
    assert!(err.contains("does not end in a run record"), "{err}");
    assert!(
        err.contains(&(1usize << 20).to_string()),
        "names the bytes: {err}"
    );
    assert_eq!(snapshot(&dir), before, "the refused run changed the folder");
    // Not even --fresh cuts it: what the file holds cannot be told to be this config's.
    assert!(mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, true)).is_err());
    assert_eq!(
        snapshot(&dir),
        before,
        "the refused --fresh changed the folder"
    );
    // A real torn write is still repaired, and said so with its size.
    std::fs::remove_file(&path).unwrap();
    mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, false)).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let first = text.lines().next().unwrap();
    let torn = format!("{}\n{}", first, &first[..40]);
    std::fs::write(&path, &torn).unwrap();
    let out = mdh_experiment::report(&dir, &reg).unwrap();
    assert!(
        out.notes
            .iter()
            .any(|n| n.contains("torn last line of 40 bytes")),
        "{:?}",
        out.notes
    );
    let out = mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, false)).unwrap();
    assert!(
        out.notes
            .iter()
            .any(|n| n.contains("40 bytes") && n.contains("dropped")),
        "{:?}",
        out.notes
    );
    assert_eq!(out.records.len(), 8);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn duplicate_keys_are_an_error_naming_the_key_and_its_path() {
    let text = toy_config("out", 2).to_string();
    let cases = [
        (
            text.replacen("\"seed\":11", "\"seed\":1,\"seed\":2", 1),
            "seed",
        ),
        (
            text.replacen("\"eps\":0.2", "\"eps\":0.2,\"eps\":0.3", 1),
            "decision.eps",
        ),
        (
            text.replacen(
                "\"reward\":\"none\"",
                "\"reward\":\"none\",\"reward\":\"none\"",
                1,
            ),
            "sweep[0].reward",
        ),
    ];
    for (t, field) in cases {
        assert_ne!(t, text, "the case did not apply: {field}");
        let err = mdh_experiment::Config::from_json(&t).unwrap_err();
        assert_eq!(err.field, field, "{err}");
        assert!(err.reason.contains("duplicate key"), "{err}");
    }
}

/// A change to one stored record.
type Edit = fn(&mut serde_json::Value);

#[test]
fn a_record_with_the_right_hash_but_impossible_content_is_refused_before_any_rewrite() {
    let spec = spec_of(&toy_config("unused", 2)).unwrap();
    let reg = mdh_adapters::builtin();
    let dir = scratch("impossible-record");
    mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, false)).unwrap();
    let path = dir.join("runs.jsonl");
    let good = std::fs::read_to_string(&path).unwrap();
    let edits: [(&str, Edit); 4] = [
        ("true_hypothesis", |v| {
            v["metrics"]["true_hypothesis"] = json!(7)
        }),
        ("hypothesis_probs", |v| {
            v["trace"][0]["hypothesis_probs"] = json!([1.0])
        }),
        ("final_probs", |v| {
            v["metrics"]["final_probs"] = json!([0.5, 0.5])
        }),
        ("seed", |v| v["seed"] = json!(3)),
    ];
    for (what, edit) in edits {
        let mut lines: Vec<String> = good.lines().map(String::from).collect();
        let mut v: serde_json::Value = serde_json::from_str(&lines[3]).unwrap();
        edit(&mut v);
        lines[3] = v.to_string();
        std::fs::write(&path, lines.join("\n") + "\n").unwrap();
        let before = snapshot(&dir);
        let err = mdh_experiment::report(&dir, &reg).unwrap_err().to_string();
        assert!(
            err.contains("line 4") && err.contains(what),
            "{what}: {err}"
        );
        assert_eq!(
            snapshot(&dir),
            before,
            "{what}: report rewrote files before refusing"
        );
        let err = mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, false))
            .unwrap_err()
            .to_string();
        assert!(err.contains("line 4"), "{what}: {err}");
        assert_eq!(
            snapshot(&dir),
            before,
            "{what}: run rewrote files before refusing"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[cfg(unix)]
#[test]
fn runs_files_that_are_not_regular_files_are_refused() {
    let spec = spec_of(&toy_config("unused", 2)).unwrap();
    let reg = mdh_adapters::builtin();
    let dir = scratch("not-regular");
    mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, false)).unwrap();
    let path = dir.join("runs.jsonl");
    // A link to an endless device: read until memory ran out before.
    std::fs::remove_file(&path).unwrap();
    std::os::unix::fs::symlink("/dev/zero", &path).unwrap();
    for err in [
        mdh_experiment::report(&dir, &reg).unwrap_err().to_string(),
        mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, false))
            .unwrap_err()
            .to_string(),
        mdh_experiment::merge(&dir, &reg).unwrap_err().to_string(),
    ] {
        assert!(err.contains("not a regular file"), "{err}");
    }
    // A FIFO: `run` hung on opening it before.
    std::fs::remove_file(&path).unwrap();
    let made = std::process::Command::new("mkfifo")
        .arg(&path)
        .status()
        .unwrap();
    assert!(made.success());
    let err = mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, false))
        .unwrap_err()
        .to_string();
    assert!(err.contains("not a regular file"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn values_that_would_overflow_are_rejected_or_computed_stably() {
    // Rewards that sum to infinity were stored as null.
    let mut c = toy_config("out", 2);
    c["problem"]["rewards"] = json!([1e308, 0.4]);
    c["problem"]["discount"] = json!(1.0);
    let err = spec_of(&c).unwrap_err();
    assert_eq!(err.field, "problem.rewards[0]", "{err}");
    // A weight of 1e308 passed check and failed as "UCB is NaN", naming no field.
    let mut c = toy_config("out", 2);
    c["sweep"][1]["weights"] = json!([1e308]);
    let err = spec_of(&c).unwrap_err();
    assert_eq!(err.field, "sweep[1].weights[0]", "{err}");
    // The SEM of values near 1e155 overflowed to inf (squared deviations).
    let xs = [1e155, 3e155, 2e155, 4e155];
    let m = mdh_experiment::MeanSem::of(&xs);
    assert!(m.sem.is_finite() && m.mean.is_finite(), "{m:?}");
    let expect = mdh_experiment::MeanSem::of(&[1.0, 3.0, 2.0, 4.0]);
    assert!((m.mean / 1e155 - expect.mean).abs() < 1e-12, "{m:?}");
    assert!((m.sem / 1e155 - expect.sem).abs() < 1e-12, "{m:?}");
    // Every base reward equal at about 1e17: tradeoff.svg never finished before. The toy's
    // rewards are bounded at 1e12, so build the folder's records by hand from a real run.
    let spec = spec_of(&toy_config("unused", 2)).unwrap();
    let dir = scratch("huge-equal-rewards");
    let out = mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, false)).unwrap();
    let mut recs = out.records.clone();
    for r in &mut recs {
        r.metrics.discounted_base_reward = 1.2345e17;
    }
    let (rows, files) = mdh_experiment::finalize(&dir, &spec, &recs).unwrap();
    assert!(rows.iter().all(|r| r.base_reward.sem == 0.0));
    let svg = std::fs::read_to_string(dir.join("tradeoff.svg")).unwrap();
    assert!(files.iter().any(|f| f.ends_with("tradeoff.svg")));
    assert!(
        !svg.contains("NaN") && !svg.contains("inf"),
        "non-finite coordinates"
    );
    assert!(svg.len() < 100_000, "{} bytes", svg.len());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn check_bounds_the_effective_values() {
    // 3,000 sweep points x 10^6 runs: aborted on allocating every unit up front.
    let mut c = toy_config("out", 1_000_000);
    let weights: Vec<f64> = (1..=3000).map(f64::from).collect();
    c["sweep"] = json!([{ "reward": "entropy", "weights": weights }]);
    let err = spec_of(&c).unwrap_err();
    assert_eq!(err.field, "runs", "{err}");
    assert!(err.reason.contains("3000 sweep points"), "{err}");
    // A horizon of 10^9 with max_steps omitted passed, though an explicit 10^9 is rejected.
    let mut c = toy_config("out", 2);
    c["problem"]["horizon"] = json!(1_000_000_000u64);
    let err = spec_of(&c).unwrap_err();
    assert_eq!(err.field, "max_steps", "{err}");
    assert!(err.value.contains("horizon"), "{err}");
    // A search that would recurse too deep is named by its depth field.
    let mut c = mdh_tests::toy_dpw_config("out", 1);
    c["problem"]["horizon"] = json!(50_000);
    c["max_steps"] = json!(2);
    c["planner"]["depth"] = json!(20_000);
    assert_eq!(spec_of(&c).unwrap_err().field, "planner.depth");
    // About 200,000 weights: check was quadratic in the sweep points (minutes).
    let mut c = toy_config("out", 1);
    let weights: Vec<f64> = (1..=200_000).map(f64::from).collect();
    c["sweep"] = json!([{ "reward": "entropy", "weights": weights }]);
    assert_eq!(spec_of(&c).unwrap().points.len(), 200_000);
}

#[test]
fn a_deep_search_that_check_accepts_runs_without_overflowing_the_stack() {
    // DPW 10,000 levels deep, the most check allows (a chain: one action, one observation child
    // per node, no rollout); 5,000 overflowed a worker thread's stack before.
    let mut c = mdh_tests::toy_dpw_config("out", 1);
    c["problem"]["horizon"] = json!(12_000);
    c["problem"]["rewards"] = json!([1.0]);
    c["problem"]["p_one"] = json!([[0.5], [0.5], [0.5]]);
    c["sweep"] = json!([{ "reward": "none" }]);
    c["max_steps"] = json!(1);
    c["planner"] = json!({
        "type": "dpw", "tree_queries": 10_000, "depth": 10_000, "k_state": 0.5,
        "alpha_state": 0.0, "rollout": { "type": "constant", "value": 0.0 }
    });
    let spec = spec_of(&c).unwrap();
    let dir = scratch("deep-search");
    let out = mdh_experiment::run_experiment(&spec, &opts(&dir, Shard::ALL, false)).unwrap();
    assert_eq!(out.records.len(), 1);
    assert!(out.records[0].trace[0].queries >= 10_000);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unset_cpu_budget_is_not_written_so_existing_folders_keep_their_hash() {
    // A config written before `max_cpu_s` existed must hash as it did, or its output folder
    // would be refused as another config's.
    for c in [mdh_tests::toy_dpw_config("out", 2), toy_config("out", 2)] {
        let spec = spec_of(&c).unwrap();
        let text = serde_json::to_string(&spec.config).unwrap();
        assert!(!text.contains("max_cpu_s"), "{text}");
    }
    let mut c = mdh_tests::toy_dpw_config("out", 2);
    c["planner"]["max_cpu_s"] = json!(0.5);
    let text = serde_json::to_string(&spec_of(&c).unwrap().config).unwrap();
    assert!(text.contains("\"max_cpu_s\":0.5"), "{text}");
}

#[test]
fn a_last_record_without_its_newline_is_terminated_before_new_runs_are_appended() {
    let dir = scratch("unterminated");
    let two = spec_of(&toy_config("unused", 2)).unwrap();
    let three = spec_of(&toy_config("unused", 3)).unwrap();
    mdh_experiment::run_experiment(&two, &opts(&dir, Shard::ALL, false)).unwrap();
    let path = dir.join("runs.jsonl");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, text.trim_end()).unwrap();
    let out = mdh_experiment::run_experiment(&three, &opts(&dir, Shard::ALL, false)).unwrap();
    assert_eq!((out.ran, out.skipped), (4, 8));
    // Every line is one record: the first new one did not run into the unterminated last one.
    assert_eq!(units_in(&path).len(), 12);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_record_written_before_action_counts_is_the_same_run_as_one_with_them() {
    // A shard merged by an older binary (no action counts) and the same units run again now must
    // merge as duplicates, not as a conflict.
    let spec = spec_of(&toy_config("unused", 2)).unwrap();
    let dir = scratch("old-records");
    for i in 1..=2 {
        mdh_experiment::run_experiment(&spec, &opts(&dir, Shard { index: i, count: 2 }, false))
            .unwrap();
    }
    let path = dir.join("runs-shard-1-of-2.jsonl");
    let old: String = std::fs::read_to_string(&path)
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("action_counts");
            format!("{v}\n")
        })
        .collect();
    std::fs::write(dir.join("runs.jsonl"), old).unwrap();
    let out = mdh_experiment::merge(&dir, &mdh_adapters::builtin()).unwrap();
    assert_eq!(out.records.len(), 8);
    let _ = std::fs::remove_dir_all(&dir);
}
