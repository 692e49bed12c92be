//! The tuner against synthetic evaluators with known curves (see each test for what it checks).

use mdh_tune::synthetic::Synthetic;
use mdh_tune::{KindTune, Outcome, TuneSettings, tune};

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// The smallest w in `[lo, hi]` with `p(w) >= target`, by bisection on `ln w` between `lo` and a
/// point known to be feasible (`p` rises through the target once below `feasible`).
fn threshold(p: &dyn Fn(f64) -> f64, target: f64, lo: f64, feasible: f64) -> f64 {
    let (mut a, mut b) = (lo.ln(), feasible.ln());
    assert!(p(lo) < target && p(feasible) >= target);
    for _ in 0..100 {
        let m = 0.5 * (a + b);
        if p(m.exp()) >= target { b = m } else { a = m }
    }
    b.exp()
}

fn chosen(k: &KindTune) -> f64 {
    match &k.outcome {
        Outcome::Chosen { choice } => choice.weight,
        Outcome::NotReached { .. } => f64::NAN,
    }
}

/// Runs the tuner on `seeds` seeds and returns `ln(chosen / optimum)` per seed (NaN: target not
/// reached) and the shapes of the final success models.
fn sweep(
    p: impl Fn(f64) -> f64 + Copy,
    base: impl Fn(f64) -> f64 + Copy,
    settings: &TuneSettings,
    optimum: f64,
    seeds: u64,
) -> (Vec<f64>, Vec<String>) {
    let mut errs = Vec::new();
    let mut shapes = Vec::new();
    for seed in 0..seeds {
        let mut e = Synthetic::new(p, base, 4.0, seed);
        let k = tune("resolution_time", settings, &mut e).unwrap();
        assert!(k.runs_used <= settings.budget && e.evaluations == k.runs_used);
        errs.push((chosen(&k) / optimum).ln());
        shapes.push(k.success_model.shape.clone());
    }
    (errs, shapes)
}

fn summary(errs: &[f64]) -> String {
    let mut v: Vec<f64> = errs.iter().map(|e| e.abs()).collect();
    v.sort_by(f64::total_cmp);
    format!(
        "median |ln ratio| {:.3}, 90th percentile {:.3}, not reached {}",
        v[v.len() / 2],
        v[(9 * v.len()) / 10 - 1],
        errs.iter().filter(|e| e.is_nan()).count()
    )
}
