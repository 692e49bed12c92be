//! Tunes w for two reward kinds of a synthetic problem with known curves and writes the report
//! (`tune.md`, `tune.json`, `tune-KIND.svg`) into the folder given as the first argument
//! (default `results/tune-synthetic`):
//!
//! ```sh
//! cargo run --release -p mdh-tune --example synthetic -- /tmp/tune
//! ```
//!
//! The known answers: success in time `sigmoid(2.5 ln(w / 10))` reaches 0.85 at w = 20.0 for
//! the first kind; the second needs four times the weight (w = 80.0); the base reward
//! `50 - 4 ln w` falls with w for both, so each optimum is the smallest w that reaches the
//! target, and the first kind is the better one.

use mdh_tune::synthetic::Synthetic;
use mdh_tune::{TuneReport, TuneSettings, tune, write_report};

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let folder = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "results/tune-synthetic".into());
    let settings = TuneSettings::new(0.85, 1.0, 1000.0);
    let base = |w: f64| 50.0 - 4.0 * w.ln();
    let fast = tune(
        "resolution_time",
        &settings,
        &mut Synthetic::new(|w: f64| sigmoid(2.5 * (w / 10.0).ln()), base, 4.0, 1),
    )?;
    let slow = tune(
        "entropy",
        &settings,
        &mut Synthetic::new(|w: f64| sigmoid(2.5 * (w / 40.0).ln()), base, 4.0, 1),
    )?;
    let report = TuneReport::new("synthetic", vec![fast, slow]);
    for k in &report.kinds {
        let c = k.chosen()?;
        println!(
            "{}: w = {:.1}, success {:.3} ({:.3} to {:.3}), base reward {:.2}, {} runs",
            k.kind,
            c.weight,
            c.success.estimate,
            c.success.low,
            c.success.high,
            c.base_reward.estimate,
            k.runs_used
        );
    }
    for path in write_report(std::path::Path::new(&folder), &report)? {
        println!("wrote {}", path.display());
    }
    Ok(())
}
