//! `mdh tune` through the library: its runs are ordinary run records of the derived config (the
//! folder reads back like any other, and `mdh report` on it does not call the untried weights
//! missing), a second tune over the folder runs nothing and writes the
//! same report, the thread count changes nothing, and bad input is refused naming the setting.

use mdh_experiment::tune::{TuneOptions, derived_config, tune};
use mdh_experiment::{Config, RunOptions};
use mdh_tests::{scratch, toy_config};

fn options(target: f64, dir: &std::path::Path, threads: usize) -> TuneOptions {
    TuneOptions {
        budget: Some(40),
        grid_points: Some(9),
        max_weight: Some(20.0),
        run: RunOptions {
            threads,
            output: Some(dir.to_path_buf()),
            ..Default::default()
        },
        ..TuneOptions::new(target)
    }
}

fn config() -> Config {
    Config::from_json(&toy_config("unused", 1).to_string()).unwrap()
}

#[test]
fn a_tune_is_ordinary_runs_resumes_and_ignores_threads() {
    let registry = mdh_adapters::builtin();
    let (one, two) = (scratch("tune-1"), scratch("tune-2"));
    let first = tune(&config(), &registry, &options(0.2, &one, 1)).unwrap();
    assert_eq!(first.report.kinds.len(), 2, "resolution_time and entropy");
    for k in &first.report.kinds {
        assert!(k.runs_used <= 40, "{}: {} runs", k.kind, k.runs_used);
    }
    // Every run is an ordinary, checked record of the derived config.
    let (spec, records, notes) = mdh_experiment::load_folder(&one, &registry).unwrap();
    assert!(notes.is_empty(), "{notes:?}");
    assert_eq!(spec.name(), "toy-test-tune");
    assert_eq!(records.len(), first.ran);
    let used: usize = first.report.kinds.iter().map(|k| k.runs_used).sum();
    assert_eq!(records.len(), used);
    let json = std::fs::read_to_string(one.join("tune.json")).unwrap();
    for f in ["tune.md", "tune-resolution_time.svg", "tune-entropy.svg"] {
        assert!(one.join(f).is_file(), "{f}");
    }

    // `mdh report` over the tune's folder: the weights the tuner never tried are not missing
    // runs, and the summary has a row per tried weight only.
    let rep = mdh_experiment::report(&one, &registry).unwrap();
    assert!(rep.missing.is_empty(), "{} missing", rep.missing.len());
    let tried: usize = first.report.kinds.iter().map(|k| k.tried.len()).sum();
    assert_eq!(rep.summary.as_ref().unwrap().len(), tried);
    let md = std::fs::read_to_string(one.join("summary.md")).unwrap();
    assert!(
        !md.contains("Incomplete") && md.contains("A tune's folder"),
        "{md}"
    );

    // Again over the same folder: nothing to run, the same report.
    let again = tune(&config(), &registry, &options(0.2, &one, 2)).unwrap();
    assert_eq!(again.ran, 0);
    assert_eq!(
        std::fs::read_to_string(one.join("tune.json")).unwrap(),
        json
    );

    // Another folder with two threads: the same report and the same records.
    let other = tune(&config(), &registry, &options(0.2, &two, 2)).unwrap();
    assert_eq!(other.ran, first.ran);
    assert_eq!(
        std::fs::read_to_string(two.join("tune.json")).unwrap(),
        json
    );
    let (_, records2, _) = mdh_experiment::load_folder(&two, &registry).unwrap();
    let untimed = |rs: &[mdh_experiment::RunRecord]| mdh_tests::untimed(rs);
    assert_eq!(untimed(&records2), untimed(&records));
}

#[test]
fn the_derived_config_holds_the_grid_and_bad_input_is_refused() {
    let dir = scratch("tune-bad");
    let (derived, kinds) = derived_config(&config(), &options(0.5, &dir, 1)).unwrap();
    assert_eq!(kinds.len(), 2);
    assert_eq!(derived.sweep.len(), 2);
    assert_eq!(derived.runs, 40);
    for (entry, (kind, settings)) in derived.sweep.iter().zip(&kinds) {
        assert_eq!(entry.reward, *kind);
        assert_eq!(entry.weights, settings.grid());
        assert_eq!(entry.weights.len(), 9);
        assert_eq!(entry.weights[0], 1.0);
        assert_eq!(*entry.weights.last().unwrap(), 20.0);
    }
    let registry = mdh_adapters::builtin();
    for (target, field) in [(1.5, "target"), (0.0, "target"), (f64::NAN, "target")] {
        let e = tune(&config(), &registry, &options(target, &dir, 1)).unwrap_err();
        assert!(e.to_string().contains(field), "{e}");
    }
    let mut empty = options(0.5, &dir, 1);
    empty.min_weight = Some(30.0);
    let e = tune(&config(), &registry, &empty).unwrap_err();
    assert!(e.to_string().contains("weight range is empty"), "{e}");
    let mut only_none = config();
    only_none.sweep.retain(|e| e.weights.is_empty());
    let e = tune(&only_none, &registry, &options(0.5, &dir, 1)).unwrap_err();
    assert!(
        e.to_string().contains("no hypothesis reward to tune"),
        "{e}"
    );
    // Nothing was run for the refused tunes.
    assert!(!dir.join("runs.jsonl").exists());
}
