//! The outside crate end to end: its config runs with a UKF and with a particle filter per
//! hypothesis, and the hypotheses on the observation model are resolved only when the hypothesis
//! reward pays for measuring.

use biased_sensor::BiasedSensorProblem;
use mdh_experiment::{Config, Registry, RunOptions};
use std::path::Path;

fn config() -> Config {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config.json");
    Config::from_file(&path).unwrap()
}

fn run(c: Config, dir: &str) -> mdh_experiment::Outcome {
    let spec = c
        .validate(&Registry::new().with(BiasedSensorProblem))
        .unwrap();
    let out = std::env::temp_dir().join(format!("{dir}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = mdh_experiment::run_experiment(
        &spec,
        &RunOptions {
            threads: 2,
            fresh: true,
            output: Some(out.clone()),
            ..Default::default()
        },
    )
    .unwrap();
    let _ = std::fs::remove_dir_all(&out);
    o
}

#[test]
fn a_positive_weight_decides_in_more_runs_than_w_0_with_either_filter() {
    let ukf = run(config(), "biased-sensor-ukf");
    let mut c = config();
    c.belief = Config::from_json(
        &std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("config.json"))
            .unwrap()
            .replace(
                r#"{ "type": "ukf" }"#,
                r#"{ "type": "particle_filter", "particles": 200 }"#,
            ),
    )
    .unwrap()
    .belief;
    let pf = run(c, "biased-sensor-pf");
    for out in [ukf, pf] {
        let rows = out.summary.unwrap();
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
}
