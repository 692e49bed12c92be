//! The outside crate end to end: its config runs with a UKF and with a particle filter per
//! hypothesis; the hypotheses on the observation model are resolved only when the hypothesis
//! reward pays for measuring; its binary draws the sweep panels of a folder and compares the two
//! folders.

use biased_sensor::BiasedSensorProblem;
use mdh_experiment::{Config, Registry, RunOptions};
use std::path::{Path, PathBuf};
use std::process::Command;

fn config(belief: &str, name: &str) -> Config {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config.json");
    let text = std::fs::read_to_string(path).unwrap();
    let mut c = Config::from_json(&text.replace(r#"{ "type": "ukf" }"#, belief)).unwrap();
    c.name = name.into();
    c
}

/// Runs `c` into a fresh scratch folder and returns the folder and the outcome.
fn run(c: Config) -> (PathBuf, mdh_experiment::Outcome) {
    let out = std::env::temp_dir().join(format!("{}-{}", c.name, std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let spec = c
        .validate(&Registry::new().with(BiasedSensorProblem))
        .unwrap();
    let opts = RunOptions {
        threads: 2,
        output: Some(out.clone()),
        ..Default::default()
    };
    let o = mdh_experiment::run_experiment(&spec, &opts).unwrap();
    (out, o)
}

fn svg_ok(path: &Path) {
    let svg = std::fs::read_to_string(path).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
        "{}",
        path.display()
    );
    assert!(
        !svg.contains("NaN") && !svg.contains("inf"),
        "{}",
        path.display()
    );
}

#[test]
fn hypotheses_on_the_sensor_are_resolved_when_w_pays_and_the_binary_draws_and_compares() {
    let (ukf_dir, ukf) = run(config(r#"{ "type": "ukf" }"#, "biased-sensor-ukf"));
    let (pf_dir, pf) = run(config(
        r#"{ "type": "particle_filter", "particles": 200 }"#,
        "biased-sensor-pf",
    ));
    for out in [&ukf, &pf] {
        let rows = out.summary.as_ref().unwrap();
        let (none, rt) = (&rows[0], &rows[1]);
        // w = 0 only works (it never pays to measure), so it cannot tell the biases apart.
        assert!(
            none.runs_with_decision < rt.runs_with_decision,
            "w = 0 decided in {} runs, w = 10 in {}",
            none.runs_with_decision,
            rt.runs_with_decision
        );
        assert!(rt.actions_per_run.get("measure").copied().unwrap_or(0.0) > 0.0);
        assert!(rt.success_in_time_pct >= 50.0, "{}", rt.success_in_time_pct);
    }

    // `figures`: the sweep panels for this problem, from the stored runs.
    let bin = env!("CARGO_BIN_EXE_biased-sensor");
    let o = Command::new(bin)
        .args(["figures", ukf_dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "sweep-resolution_time.svg",
        "mean-probability-w=10.svg",
        "modes-0.svg",
        "modes-1.svg",
    ] {
        svg_ok(&ukf_dir.join("figures").join(f));
    }

    // `compare`: one table across the two folders, rows labelled by config name, the values
    // those of each folder's own summary.
    let cmp = ukf_dir.join("compare");
    let o = Command::new(bin)
        .args([
            "compare",
            ukf_dir.to_str().unwrap(),
            pf_dir.to_str().unwrap(),
        ])
        .args(["--out", cmp.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(cmp.join("compare.md")).unwrap();
    assert!(md.contains("| biased-sensor-ukf: none |"), "{md}");
    assert!(
        md.contains("| biased-sensor-pf: resolution_time w=10 |"),
        "{md}"
    );
    let text = std::fs::read_to_string(cmp.join("compare.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 1 + 4);
    for (k, (name, out)) in [("biased-sensor-ukf", &ukf), ("biased-sensor-pf", &pf)]
        .into_iter()
        .enumerate()
    {
        for (j, row) in out.summary.as_ref().unwrap().iter().enumerate() {
            let line = lines[1 + 2 * k + j];
            assert!(line.contains(&format!("{name}: {}", row.label)), "{line}");
            assert!(
                line.contains(&format!(",{},", row.success_in_time_pct)),
                "{line}"
            );
        }
    }
    svg_ok(&cmp.join("compare-success.svg"));
    svg_ok(&cmp.join("compare-base-reward.svg"));
    let _ = std::fs::remove_dir_all(&ukf_dir);
    let _ = std::fs::remove_dir_all(&pf_dir);
}
