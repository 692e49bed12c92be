//! Results depend on seeds only: identical whatever the thread count, the shard split or the
//! order of completion (with a real tree-search planner on the toy problem).

use mdh_experiment::{RunOptions, Shard};
use mdh_tests::{scratch, spec_of, toy_dpw_config, untimed};

#[test]
fn thread_count_does_not_change_results() {
    let d1 = scratch("threads-1");
    let d2 = scratch("threads-2");
    let spec = spec_of(&toy_dpw_config("unused", 6)).unwrap();
    let run = |dir: &std::path::Path, threads| {
        mdh_experiment::run_experiment(
            &spec,
            &RunOptions {
                threads,
                output: Some(dir.to_path_buf()),
                ..Default::default()
            },
        )
        .unwrap()
    };
    let a = run(&d1, 1);
    let b = run(&d2, 2);
    assert_eq!(a.records.len(), 24);
    assert_eq!(untimed(&a.records), untimed(&b.records));
    // The planner really searched, and the runs differ from each other.
    assert!(a.records[0].trace.iter().all(|s| s.queries == 60));
    assert_ne!(
        untimed(&a.records[..1])[0].trace,
        untimed(&a.records[1..2])[0].trace
    );
    assert_eq!(
        std::fs::read_to_string(d1.join("summary.md"))
            .unwrap()
            .replace(|c: char| c.is_ascii_digit(), ""),
        std::fs::read_to_string(d2.join("summary.md"))
            .unwrap()
            .replace(|c: char| c.is_ascii_digit(), ""),
    );
    let _ = std::fs::remove_dir_all(&d1);
    let _ = std::fs::remove_dir_all(&d2);
}

#[test]
fn three_shards_merge_to_the_single_run() {
    let whole = scratch("shards-whole");
    let split = scratch("shards-split");
    let spec = spec_of(&toy_dpw_config("unused", 5)).unwrap();
    let full = mdh_experiment::run_experiment(
        &spec,
        &RunOptions {
            threads: 2,
            output: Some(whole.clone()),
            ..Default::default()
        },
    )
    .unwrap();
    let mut sizes = Vec::new();
    // Shards in a scrambled order, with different thread counts.
    for (i, threads) in [(3, 1), (1, 2), (2, 1)] {
        let out = mdh_experiment::run_experiment(
            &spec,
            &RunOptions {
                threads,
                shard: Shard { index: i, count: 3 },
                output: Some(split.clone()),
                ..Default::default()
            },
        )
        .unwrap();
        assert!(out.summary.is_none());
        assert!(split.join(format!("runs-shard-{i}-of-3.jsonl")).is_file());
        sizes.push(out.records.len());
    }
    assert_eq!(sizes.iter().sum::<usize>(), 20);
    // Merging before a shard is present fails and names what is missing.
    let tmp = split.join("runs-shard-2-of-3.jsonl");
    let saved = std::fs::read(&tmp).unwrap();
    std::fs::remove_file(&tmp).unwrap();
    let err = mdh_experiment::merge(&split, &mdh_adapters::builtin())
        .unwrap_err()
        .to_string();
    assert!(err.contains("missing"), "{err}");
    std::fs::write(&tmp, &saved).unwrap();
    // A duplicated shard file is harmless: duplicates are dropped.
    std::fs::write(split.join("runs-shard-2-of-3-copy.jsonl"), &saved).unwrap();
    let merged = mdh_experiment::merge(&split, &mdh_adapters::builtin()).unwrap();
    assert_eq!(untimed(&merged.records), untimed(&full.records));
    let strip = |s: String| {
        s.lines()
            .map(|l| {
                // plan_time_ms is the one timing column; drop it and queries/step after it.
                l.split(',').take(14).collect::<Vec<_>>().join(",")
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(
        strip(std::fs::read_to_string(whole.join("summary.csv")).unwrap()),
        strip(std::fs::read_to_string(split.join("summary.csv")).unwrap())
    );
    let _ = std::fs::remove_dir_all(&whole);
    let _ = std::fs::remove_dir_all(&split);
}

#[test]
fn seeds_do_not_depend_on_the_shard() {
    let spec = spec_of(&toy_dpw_config("unused", 7)).unwrap();
    let all = spec.units();
    for n in 1..5 {
        let mut union: Vec<_> = (1..=n)
            .flat_map(|i| Shard { index: i, count: n }.select(&spec.units()))
            .collect();
        union.sort();
        assert_eq!(union, all, "shards of {n} must partition the units");
    }
}

/// `belief.tree_particles` equal to the real belief's count is no reduction: identical records
/// (and the hash differs, so the two never share a folder); fewer tree particles plan from a
/// smaller belief, with the same real-belief stream, so the runs differ but stay valid.
#[test]
fn tree_particles_equal_to_particles_changes_nothing() {
    let run = |tree: Option<usize>, factored: bool| {
        let mut v = mdh_tests::vdptrack_tiny_config("unused");
        if let Some(n) = tree {
            v["belief"]["tree_particles"] = serde_json::json!(n);
        }
        if factored {
            v["belief"]["factored"] = serde_json::json!(true);
        }
        let spec = spec_of(&v).unwrap();
        let dir = scratch(&format!("tree-particles-{tree:?}-{factored}"));
        let out = mdh_experiment::run_experiment(
            &spec,
            &RunOptions {
                threads: 2,
                quiet: true,
                output: Some(dir.clone()),
                ..Default::default()
            },
        )
        .unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        (spec.hash.clone(), untimed(&out.records))
    };
    for factored in [false, true] {
        let (h0, plain) = run(None, factored);
        let (h1, same) = run(Some(20), factored);
        assert_ne!(h0, h1);
        let strip = |rs: Vec<mdh_experiment::RunRecord>| {
            rs.into_iter()
                .map(|mut r| {
                    r.config_hash.clear();
                    r
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(strip(plain.clone()), strip(same));
        let (_, small) = run(Some(5), factored);
        assert_eq!(small.len(), plain.len());
        assert_ne!(strip(small.clone()), strip(plain));
        assert!(
            small
                .iter()
                .all(|r| r.trace.iter().all(|s| s.queries == 15))
        );
    }
}
