//! The adaptive search over the weight grid (see the crate documentation for the method).

use crate::model::{Axis, BaseModel, Binomial, SuccessModel};
use crate::report::{Choice, CurvePoint, KindTune, Outcome, RunRow, StopReason, TriedWeight};
use crate::{Evaluator, RunOutcome, Trial, TuneError, TuneSettings};

/// The runs made so far, per grid point, by run index.
struct Runs {
    grid: Vec<f64>,
    outcomes: Vec<Vec<RunOutcome>>,
    order: Vec<(usize, usize)>,
}

impl Runs {
    fn used(&self) -> usize {
        self.order.len()
    }

    /// Asks the evaluator for the runs of `batch`, `(point, count)`: `count` more runs at each
    /// `point` (run indices continuing from those made there), and records them in trial order.
    fn make<E: Evaluator>(
        &mut self,
        eval: &mut E,
        batch: &[(usize, usize)],
    ) -> Result<(), TuneError> {
        let trials: Vec<Trial> = batch
            .iter()
            .flat_map(|&(point, count)| {
                let start = self.outcomes[point].len();
                let weight = self.grid[point];
                (start..start + count).map(move |run| Trial { point, weight, run })
            })
            .collect();
        if trials.is_empty() {
            return Ok(());
        }
        let outcomes = checked_batch(eval, &trials)?;
        for (t, o) in trials.iter().zip(outcomes) {
            self.outcomes[t.point].push(o);
            self.order.push((t.point, t.run));
        }
        Ok(())
    }
}

/// The outcomes of `trials` from `eval`, in trial order: an error names the first failed trial,
/// a missing or non-finite answer is refused.
pub(crate) fn checked_batch<E: Evaluator>(
    eval: &mut E,
    trials: &[Trial],
) -> Result<Vec<RunOutcome>, TuneError> {
    let got = eval.evaluate_batch(trials);
    let mut outcomes = Vec::with_capacity(trials.len());
    for (t, r) in trials.iter().zip(got) {
        let o = r.map_err(|e| TuneError::Evaluator {
            weight: t.weight,
            run: t.run,
            source: Box::new(e),
        })?;
        if !o.base_reward.is_finite() {
            return Err(TuneError::BadOutcome {
                weight: t.weight,
                run: t.run,
                reason: format!("base_reward = {} is not finite", o.base_reward),
            });
        }
        outcomes.push(o);
    }
    if let Some(t) = trials.get(outcomes.len()) {
        return Err(TuneError::BadOutcome {
            weight: t.weight,
            run: t.run,
            reason: format!(
                "a batch of {} trials came back with {} results, without an error",
                trials.len(),
                outcomes.len()
            ),
        });
    }
    Ok(outcomes)
}

/// One fit of both models and what it says about every grid point.
struct Fit {
    success: SuccessModel,
    base: BaseModel,
    curve: Vec<CurvePoint>,
    /// `(eta - logit(target)) / se` per grid point: how many standard errors the point's fitted
    /// success is above the target.
    margin: Vec<f64>,
}

fn fit(runs: &Runs, axis: &Axis, s: &TuneSettings) -> Option<Fit> {
    let grid_x: Vec<f64> = runs.grid.iter().map(|w| axis.x(*w)).collect();
    let data: Vec<Binomial> = runs
        .outcomes
        .iter()
        .zip(&grid_x)
        .filter(|(o, _)| !o.is_empty())
        .map(|(o, x)| Binomial {
            x: *x,
            runs: o.len(),
            hits: o.iter().filter(|r| r.success_in_time).count(),
        })
        .collect();
    let points: Vec<(f64, f64)> = runs
        .outcomes
        .iter()
        .zip(&grid_x)
        .flat_map(|(o, x)| o.iter().map(move |r| (*x, r.base_reward)))
        .collect();
    let success = SuccessModel::fit(&data, s.max_degree, &grid_x)?;
    let base = BaseModel::fit(&points)?;
    let lt = crate::model::logit(s.target);
    let curve = runs
        .grid
        .iter()
        .zip(&grid_x)
        .map(|(w, x)| CurvePoint {
            weight: *w,
            success: success.at(*x, s.z),
            base_reward: base.at(*x, s.z),
        })
        .collect();
    let margin = grid_x
        .iter()
        .map(|x| {
            let (eta, se) = success.eta(*x);
            let d = eta - lt;
            if se > 0.0 {
                d / se
            } else {
                d.signum() * f64::INFINITY
            }
        })
        .collect();
    Some(Fit {
        success,
        base,
        curve,
        margin,
    })
}

impl Fit {
    /// The grid point of best fitted base reward among those whose fitted success reaches the
    /// target (ties: the smaller weight), or `None`.
    fn candidate(&self) -> Option<usize> {
        (0..self.curve.len())
            .filter(|&i| self.margin[i] >= 0.0)
            .max_by(|&a, &b| {
                self.curve[a]
                    .base_reward
                    .estimate
                    .total_cmp(&self.curve[b].base_reward.estimate)
                    .then(b.cmp(&a))
            })
    }

    /// The grid point of highest fitted success (ties: the smaller weight).
    fn most_successful(&self) -> usize {
        (0..self.curve.len())
            .max_by(|&a, &b| self.margin[a].total_cmp(&self.margin[b]).then(b.cmp(&a)))
            .unwrap_or(0)
    }

    /// The points whose side of the target decides the choice and is uncertain at `z`: the
    /// candidate if its success is not yet above the target by `z` standard errors, and every
    /// point of better fitted base reward whose success is not yet below it by `z` (without a
    /// candidate: every point not yet below).
    fn undecided(&self, candidate: Option<usize>, z: f64) -> Vec<usize> {
        let n = self.curve.len();
        match candidate {
            Some(c) => (0..n)
                .filter(|&i| {
                    if i == c {
                        self.margin[i] < z
                    } else {
                        self.curve[i].base_reward.estimate > self.curve[c].base_reward.estimate
                            && self.margin[i] > -z
                    }
                })
                .collect(),
            None => (0..n).filter(|&i| self.margin[i] > -z).collect(),
        }
    }
}

/// Tunes the weight of one reward kind (`kind` names it in the report) with runs from `eval`.
///
/// The opening design makes [`TuneSettings::initial_runs`] runs at each of
/// [`TuneSettings::initial_points`]; then, while the budget lasts, each round fits both models,
/// takes the candidate (best fitted base reward among the weights whose fitted success reaches
/// the target) and makes [`TuneSettings::batch_runs`] runs at the undecided weight whose fitted
/// success is fewest standard errors from the target (ties: the smaller weight). It stops when
/// no weight is undecided or the budget is spent. The result says whether the target was
/// reached ([`KindTune::chosen`] turns a miss into [`TuneError::TargetNotReached`]).
pub fn tune<E: Evaluator>(
    kind: &str,
    settings: &TuneSettings,
    eval: &mut E,
) -> Result<KindTune, TuneError> {
    settings.validate()?;
    let grid = settings.grid();
    let axis = Axis::new(settings.min_weight, settings.max_weight);
    let mut runs = Runs {
        outcomes: vec![Vec::new(); grid.len()],
        grid,
        order: Vec::new(),
    };
    let opening: Vec<(usize, usize)> = settings
        .initial_points()
        .into_iter()
        .map(|p| (p, settings.initial_runs))
        .collect();
    runs.make(eval, &opening)?;
    let (f, stopped) = loop {
        let f = fit(&runs, &axis, settings).ok_or_else(|| {
            TuneError::Fit(format!(
                "after {} runs, neither model could be fitted (singular information, or Newton's \
                 method did not converge)",
                runs.used()
            ))
        })?;
        let candidate = f.candidate();
        let undecided = f.undecided(candidate, settings.z);
        if undecided.is_empty() {
            break (f, StopReason::Converged);
        }
        let left = settings.budget - runs.used();
        if left == 0 {
            break (f, StopReason::BudgetSpent);
        }
        let next = undecided
            .iter()
            .copied()
            .min_by(|&a, &b| {
                f.margin[a]
                    .abs()
                    .total_cmp(&f.margin[b].abs())
                    .then(a.cmp(&b))
            })
            .unwrap_or(undecided[0]);
        runs.make(eval, &[(next, settings.batch_runs.min(left))])?;
    };
    let choice = |point: usize| {
        let o = &runs.outcomes[point];
        let c = &f.curve[point];
        Choice {
            point,
            weight: runs.grid[point],
            success: c.success,
            base_reward: c.base_reward,
            p_reaches_target: f
                .success
                .p_reaches(axis.x(runs.grid[point]), settings.target),
            runs: o.len(),
            successes: o.iter().filter(|r| r.success_in_time).count(),
            base_reward_mean: if o.is_empty() {
                0.0
            } else {
                o.iter().map(|r| r.base_reward).sum::<f64>() / o.len() as f64
            },
        }
    };
    let outcome = match f.candidate() {
        Some(c) => Outcome::Chosen { choice: choice(c) },
        None => Outcome::NotReached {
            best: choice(f.most_successful()),
        },
    };
    let tried = runs
        .outcomes
        .iter()
        .enumerate()
        .filter(|(_, o)| !o.is_empty())
        .map(|(point, o)| TriedWeight {
            summary: crate::WeightRuns::of(point, runs.grid[point], o),
            outcomes: o
                .iter()
                .enumerate()
                .map(|(run, r)| RunRow {
                    run,
                    success_in_time: r.success_in_time,
                    base_reward: r.base_reward,
                })
                .collect(),
        })
        .collect();
    Ok(KindTune {
        kind: kind.to_string(),
        settings: settings.clone(),
        outcome,
        stopped,
        runs_used: runs.used(),
        tried,
        success_model: f.success,
        base_model: f.base,
        curve: f.curve,
        order: runs.order,
    })
}
