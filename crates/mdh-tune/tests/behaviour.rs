//! The tuner's contract besides its accuracy: clear errors, decisions that depend only on
//! outcomes (not on completion order), resumption from stored runs, the report files.

use mdh_tune::synthetic::Synthetic;
use mdh_tune::{
    Evaluator, Outcome, RunOutcome, Trial, TuneError, TuneReport, TuneSettings, tune, write_report,
};
use std::collections::BTreeMap;

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn curve(w: f64) -> f64 {
    sigmoid(2.5 * (w / 10.0).ln())
}

fn base(w: f64) -> f64 {
    50.0 - 4.0 * w.ln()
}

fn settings() -> TuneSettings {
    TuneSettings::new(0.85, 1.0, 1000.0)
}

fn setting_error(s: &TuneSettings) -> String {
    let mut e = Synthetic::new(curve, base, 4.0, 1);
    let err = tune("resolution_time", s, &mut e).unwrap_err();
    assert_eq!(
        e.evaluations, 0,
        "no run is made before the settings are checked"
    );
    err.to_string()
}

#[test]
fn a_target_outside_zero_one_is_refused_naming_it() {
    for t in [0.0, 1.0, -0.2, 1.5, f64::NAN, f64::INFINITY] {
        let msg = setting_error(&TuneSettings {
            target: t,
            ..settings()
        });
        assert!(
            msg.starts_with("invalid target = ") && msg.contains("strictly between 0 and 1"),
            "{msg}"
        );
    }
}

#[test]
fn an_empty_weight_range_is_refused() {
    for (lo, hi) in [(100.0, 10.0), (10.0, 10.0)] {
        let msg = setting_error(&TuneSettings {
            min_weight: lo,
            max_weight: hi,
            ..settings()
        });
        assert!(msg.starts_with("the weight range is empty"), "{msg}");
    }
    for lo in [0.0, -1.0, f64::NAN] {
        let msg = setting_error(&TuneSettings {
            min_weight: lo,
            ..settings()
        });
        assert!(msg.starts_with("invalid min_weight"), "{msg}");
    }
    let msg = setting_error(&TuneSettings {
        max_weight: f64::INFINITY,
        ..settings()
    });
    assert!(msg.starts_with("invalid max_weight"), "{msg}");
}

#[test]
fn other_bad_settings_name_their_field() {
    let cases: [(&str, TuneSettings); 8] = [
        (
            "budget",
            TuneSettings {
                budget: 39,
                ..settings()
            },
        ),
        (
            "grid_points",
            TuneSettings {
                grid_points: 2,
                ..settings()
            },
        ),
        (
            "initial_weights",
            TuneSettings {
                initial_weights: 50,
                ..settings()
            },
        ),
        (
            "batch_runs",
            TuneSettings {
                batch_runs: 0,
                ..settings()
            },
        ),
        (
            "z",
            TuneSettings {
                z: f64::NAN,
                ..settings()
            },
        ),
        (
            "max_degree",
            TuneSettings {
                max_degree: 0,
                ..settings()
            },
        ),
        (
            "support_runs",
            TuneSettings {
                support_runs: 0,
                ..settings()
            },
        ),
        (
            "support_runs",
            TuneSettings {
                support_runs: 121,
                ..settings()
            },
        ),
    ];
    for (field, s) in cases {
        let msg = setting_error(&s);
        assert!(msg.starts_with(&format!("invalid {field} = ")), "{msg}");
    }
}

/// Success never above 0.6: the tune says the target is not reached, spends its whole budget,
/// and names the best weight found, which is where the success is highest (the large weights).
#[test]
fn an_unreachable_target_says_so_and_gives_the_best_found() {
    let low = |w: f64| 0.6 * curve(w);
    let mut e = Synthetic::new(low, base, 4.0, 3);
    let k = tune("entropy", &settings(), &mut e).unwrap();
    assert!(k.runs_used <= 120);
    let Outcome::NotReached { best } = &k.outcome else {
        panic!("{:?}", k.outcome)
    };
    assert!(best.weight > 100.0, "{best:?}");
    let msg = k.chosen().unwrap_err().to_string();
    assert!(
        msg.starts_with("entropy: no weight in [1, 1000] reaches success in time >= 0.85")
            && msg.contains(&format!("after {} runs (budget 120)", k.runs_used))
            && msg.contains(&format!("the best found is w = {}", best.weight)),
        "{msg}"
    );
    let report = TuneReport::new("t", vec![k]);
    assert!(report.recommendation.is_none());
    assert!(report.to_markdown().contains("not reached (best found)"));
}

/// An evaluator that fails, or returns a non-finite base reward, stops the tune with an error
/// naming the run.
#[test]
fn evaluator_failures_name_the_run() {
    struct Failing;
    #[derive(Debug, thiserror::Error)]
    #[error("the planner broke")]
    struct Broke;
    impl Evaluator for Failing {
        type Error = Broke;
        fn evaluate(&mut self, t: Trial) -> Result<RunOutcome, Broke> {
            if t.point == 12 && t.run == 3 {
                Err(Broke)
            } else {
                Ok(RunOutcome {
                    success_in_time: true,
                    base_reward: 1.0,
                })
            }
        }
    }
    let err = tune("resolution_time", &settings(), &mut Failing).unwrap_err();
    assert_eq!(
        err.to_string(),
        "run 3 at w = 5.623 failed: the planner broke"
    );
    struct NotFinite;
    impl Evaluator for NotFinite {
        type Error = Broke;
        fn evaluate(&mut self, t: Trial) -> Result<RunOutcome, Broke> {
            Ok(RunOutcome {
                success_in_time: true,
                base_reward: if t.run == 5 { f64::NAN } else { 1.0 },
            })
        }
    }
    let err = tune("resolution_time", &settings(), &mut NotFinite).unwrap_err();
    assert!(
        matches!(err, TuneError::BadOutcome { run: 5, .. })
            && err.to_string().contains("base_reward = NaN is not finite"),
        "{err}"
    );
    struct FailsAt(usize);
    impl Evaluator for FailsAt {
        type Error = std::io::Error;
        fn evaluate(&mut self, t: Trial) -> Result<RunOutcome, std::io::Error> {
            if t.run == self.0 {
                Err(std::io::Error::other("disk full"))
            } else {
                Ok(RunOutcome {
                    success_in_time: t.run.is_multiple_of(2),
                    base_reward: 1.0,
                })
            }
        }
    }
    let err = tune("resolution_time", &settings(), &mut FailsAt(0)).unwrap_err();
    assert_eq!(err.to_string(), "run 0 at w = 1 failed: disk full");
}

/// Finishes each batch in reverse order (as a parallel pool might) but returns the outcomes in
/// trial order.
struct Reversed<E>(E);

impl<E: Evaluator> Evaluator for Reversed<E> {
    type Error = E::Error;
    fn evaluate(&mut self, t: Trial) -> Result<RunOutcome, E::Error> {
        self.0.evaluate(t)
    }
    fn evaluate_batch(&mut self, trials: &[Trial]) -> Vec<Result<RunOutcome, E::Error>> {
        let mut out: Vec<(usize, Result<RunOutcome, E::Error>)> = Vec::new();
        for (i, t) in trials.iter().enumerate().rev() {
            out.push((i, self.0.evaluate(*t)));
        }
        out.sort_by_key(|(i, _)| *i);
        out.into_iter().map(|(_, o)| o).collect()
    }
}

#[test]
fn the_tune_does_not_depend_on_completion_order() {
    for seed in 0..5 {
        let a = tune(
            "resolution_time",
            &settings(),
            &mut Synthetic::new(curve, base, 4.0, seed),
        )
        .unwrap();
        let b = tune(
            "resolution_time",
            &settings(),
            &mut Reversed(Synthetic::new(curve, base, 4.0, seed)),
        )
        .unwrap();
        assert_eq!(a, b);
    }
}

/// A store of finished runs in front of an evaluator, as `mdh tune` keeps them in `runs.jsonl`:
/// a stored trial costs nothing; `fail_after` makes the evaluator fail after that many fresh
/// runs (a killed tune).
struct Stored<'a, E> {
    inner: E,
    store: &'a mut BTreeMap<(usize, usize), RunOutcome>,
    fresh: usize,
    fail_after: Option<usize>,
}

impl<E: Evaluator> Evaluator for Stored<'_, E> {
    type Error = std::io::Error;
    fn evaluate(&mut self, t: Trial) -> Result<RunOutcome, std::io::Error> {
        if let Some(o) = self.store.get(&(t.point, t.run)) {
            return Ok(*o);
        }
        if self.fail_after == Some(self.fresh) {
            return Err(std::io::Error::other("killed"));
        }
        let o = self
            .inner
            .evaluate(t)
            .map_err(|e| std::io::Error::other(e.to_string()))?;
        self.fresh += 1;
        self.store.insert((t.point, t.run), o);
        Ok(o)
    }
}

/// A tune killed after 50 runs and started again over the store of its finished runs asks for
/// the same trials, makes only the runs not stored, and ends with the uninterrupted tune's
/// report.
#[test]
fn an_interrupted_tune_resumes_from_its_stored_runs() {
    let whole = tune(
        "resolution_time",
        &settings(),
        &mut Synthetic::new(curve, base, 4.0, 11),
    )
    .unwrap();
    assert!(whole.runs_used > 50);
    let mut store = BTreeMap::new();
    let mut first = Stored {
        inner: Synthetic::new(curve, base, 4.0, 11),
        store: &mut store,
        fresh: 0,
        fail_after: Some(50),
    };
    assert!(tune("resolution_time", &settings(), &mut first).is_err());
    assert_eq!(store.len(), 50);
    let mut second = Stored {
        inner: Synthetic::new(curve, base, 4.0, 11),
        store: &mut store,
        fresh: 0,
        fail_after: None,
    };
    let resumed = tune("resolution_time", &settings(), &mut second).unwrap();
    assert_eq!(second.fresh, whole.runs_used - 50);
    assert_eq!(resumed, whole);
    // The stored runs are exactly the first 50 trials of the search's path.
    let stored_first: Vec<(usize, usize)> = whole.order[..50].to_vec();
    assert!(stored_first.iter().all(|k| store.contains_key(k)));
}

/// The report over two kinds recommends the one whose chosen weight has the higher fitted base
/// reward, and its files are written and read back.
#[test]
fn the_report_recommends_and_is_written() {
    // The second kind needs a four times larger w for the same success, so it costs more base
    // reward at the target.
    let slower = |w: f64| curve(w / 4.0);
    let a = tune(
        "resolution_time",
        &settings(),
        &mut Synthetic::new(curve, base, 4.0, 5),
    )
    .unwrap();
    let b = tune(
        "entropy",
        &settings(),
        &mut Synthetic::new(slower, base, 4.0, 5),
    )
    .unwrap();
    let (wa, wb) = (a.chosen().unwrap().weight, b.chosen().unwrap().weight);
    assert!(wb > 2.0 * wa, "{wa} {wb}");
    let report = TuneReport::new("synthetic", vec![a, b]);
    let r = report.recommendation.as_ref().unwrap();
    assert_eq!((r.kind.as_str(), r.weight), ("resolution_time", wa));
    let dir = std::env::temp_dir().join(format!("mdh-tune-report-{}", std::process::id()));
    let files = write_report(&dir, &report).unwrap();
    let names: Vec<String> = files
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "tune.md",
            "tune.json",
            "tune-resolution_time.svg",
            "tune-entropy.svg"
        ]
    );
    let back: TuneReport =
        serde_json::from_str(&std::fs::read_to_string(dir.join("tune.json")).unwrap()).unwrap();
    assert_eq!(back.kinds.len(), 2);
    assert_eq!(
        back.recommendation.as_ref().unwrap().kind,
        "resolution_time"
    );
    // (serde_json reads a float back to within an ulp, so compare what is not a float.)
    let counts = |r: &TuneReport| -> Vec<(usize, usize, usize)> {
        r.kinds[1]
            .tried
            .iter()
            .map(|t| (t.summary.point, t.summary.runs, t.summary.successes))
            .collect()
    };
    assert_eq!(counts(&back), counts(&report));
    assert_eq!(back.kinds[1].order, report.kinds[1].order);
    let md = std::fs::read_to_string(dir.join("tune.md")).unwrap();
    assert!(
        md.contains("**Recommended:** resolution_time with w = "),
        "{md}"
    );
    let svg = std::fs::read_to_string(dir.join("tune-entropy.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"));
    assert!(svg.contains(&format!(
        "chosen w = {}",
        md.split("| entropy | chosen | ").nth(1).unwrap().split(' ').next().unwrap()
    )));
    assert!(!svg.contains("NaN"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// With a base reward that does not depend on w (every run pays 3.0), every feasible weight is
/// as good as any other: the tie goes to the smallest feasible grid weight (one with runs at or
/// next to it that support the target), and nothing is NaN.
#[test]
fn a_flat_base_reward_takes_the_smallest_feasible_weight() {
    let mut e = Synthetic::new(curve, |_| 3.0, 0.0, 2);
    let k = tune("resolution_time", &settings(), &mut e).unwrap();
    let c = k.chosen().unwrap();
    assert_eq!(k.base_model.degree, 0);
    assert_eq!(c.base_reward.estimate, 3.0);
    let feasible: Vec<usize> = (0..k.curve.len())
        .filter(|&i| k.curve[i].feasible)
        .collect();
    assert_eq!(Some(&c.point), feasible.first());
    assert!(c.nearby_runs >= settings().support_runs);
    assert!(c.nearby_successes as f64 >= 0.7 * c.nearby_runs as f64);
    assert!(!TuneReport::new("flat", vec![k]).to_json().contains("NaN"));
}

/// A success that falls with w (the hypothesis reward hurts) while the base reward rises with
/// it: the fit is decreasing and the chosen weight is at the upper end of the feasible weights,
/// below the true crossing `w = 10 exp(-logit(0.85) / 2.5) = 5.0`.
#[test]
fn a_decreasing_success_is_fitted_as_such() {
    let falling = |w: f64| curve(100.0 / w);
    let crossing = 10.0 * (-(0.85f64 / 0.15).ln() / 2.5).exp();
    let mut e = Synthetic::new(falling, |w: f64| w.ln(), 1.0, 4);
    let k = tune("resolution_time", &settings(), &mut e).unwrap();
    assert_eq!(k.success_model.shape, "decreasing");
    let w = k.chosen().unwrap().weight;
    assert!(
        w <= crossing * 1.5 && w >= crossing / 1.5,
        "{w} vs {crossing}"
    );
}

/// The grid's weights are short decimals that read back bit for bit (as a config's sweep
/// weights must: the runs store compares them by their bits), increasing, with exact ends, also
/// for a range too narrow for four digits.
#[test]
fn grid_weights_are_short_and_survive_json() {
    for (lo, hi, n) in [
        (1.0, 1000.0, 49),
        (25.0, 300.0, 25),
        (10.0, 10.01, 49),
        (0.5, 7.0, 3),
    ] {
        let s = TuneSettings {
            grid_points: n,
            initial_weights: 3,
            ..TuneSettings::new(0.85, lo, hi)
        };
        let g = s.grid();
        assert_eq!(g.len(), n);
        assert_eq!((g[0], g[n - 1]), (lo, hi));
        assert!(g.windows(2).all(|w| w[0] < w[1]), "{g:?}");
        let text = serde_json::to_string(&g).unwrap();
        let back: Vec<f64> = serde_json::from_str(&text).unwrap();
        assert!(back.iter().zip(&g).all(|(a, b)| a.to_bits() == b.to_bits()));
        if lo == 1.0 {
            assert!(g.iter().all(|w| format!("{w}").len() <= 5), "{g:?}");
            // log-spaced: successive ratios equal to within the rounding
            let r = 1000f64.powf(1.0 / 48.0);
            assert!(g.windows(2).all(|w| (w[1] / w[0] / r - 1.0).abs() < 2e-3));
        }
    }
}
