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

/// One fit of both models, what it says about every grid point, and the runs at and next to
/// each point.
struct Fit {
    success: SuccessModel,
    base: BaseModel,
    curve: Vec<CurvePoint>,
    /// `(eta - logit(target)) / se` per grid point: how many standard errors the point's fitted
    /// success is above the target.
    margin: Vec<f64>,
    /// Per grid point, the larger of [`Fit::margin`] and the margin by the asymptote model (a
    /// logistic between a fitted floor and ceiling, when it is not the selected model): a weight
    /// is closed to further runs only when neither model gives it a chance.
    open_margin: Vec<f64>,
    /// Per grid point, `(runs, successes)` at it and at its two grid neighbours.
    nearby: Vec<(usize, usize)>,
    /// The grid on the standardised axis.
    x: Vec<f64>,
}

/// The most runs the fit counts for in [`Fit::local`], in multiples of `support_runs`: beyond
/// `2 support_runs` runs near a weight, they outweigh the fit there.
const FIT_WEIGHT_CAP: f64 = 2.0;

/// How far (in standard errors of the fit) below the target a weight's fitted success may be
/// and the weight still be chosen on its nearby runs.
const FIT_SLACK: f64 = 1.0;

fn fit(runs: &Runs, axis: &Axis, s: &TuneSettings) -> Option<Fit> {
    let grid_x: Vec<f64> = runs.grid.iter().map(|w| axis.x(*w)).collect();
    let counts: Vec<(usize, usize)> = runs
        .outcomes
        .iter()
        .map(|o| (o.len(), o.iter().filter(|r| r.success_in_time).count()))
        .collect();
    let data: Vec<Binomial> = counts
        .iter()
        .zip(&grid_x)
        .filter(|((n, _), _)| *n > 0)
        .map(|(&(runs, hits), x)| Binomial { x: *x, runs, hits })
        .collect();
    let points: Vec<(f64, f64)> = runs
        .outcomes
        .iter()
        .zip(&grid_x)
        .flat_map(|(o, x)| o.iter().map(move |r| (*x, r.base_reward)))
        .collect();
    let (success, alternative) = SuccessModel::fit(&data, s.max_degree, &grid_x)?;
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
            feasible: false,
        })
        .collect();
    let margin_of = |m: &SuccessModel| -> Vec<f64> {
        grid_x
            .iter()
            .map(|x| {
                let (eta, se) = m.eta(*x);
                let d = eta - lt;
                if se > 0.0 {
                    d / se
                } else {
                    d.signum() * f64::INFINITY
                }
            })
            .collect()
    };
    let margin = margin_of(&success);
    let open_margin = match alternative {
        Some(a) => margin
            .iter()
            .zip(margin_of(&a))
            .map(|(m, a)| m.max(a))
            .collect(),
        None => margin.clone(),
    };
    let nearby = (0..counts.len())
        .map(|i| {
            counts[i.saturating_sub(1)..(i + 2).min(counts.len())]
                .iter()
                .fold((0, 0), |(n, h), &(a, b)| (n + a, h + b))
        })
        .collect();
    let mut f = Fit {
        success,
        base,
        curve,
        margin,
        open_margin,
        nearby,
        x: grid_x,
    };
    for i in 0..f.curve.len() {
        f.curve[i].feasible = f.supported(i, s);
    }
    Some(f)
}

impl Fit {
    fn base(&self, i: usize) -> f64 {
        self.curve[i].base_reward.estimate
    }

    /// The success at point `i` by its nearby runs shrunk towards the fit: the fit counts as
    /// `n0` runs at its fitted rate, `n0` the fit's own precision there (`1 / (p (1 - p) se^2)`,
    /// `se` on the logit scale) but at most [`FIT_WEIGHT_CAP`] x `support_runs`, so that the
    /// runs near a weight outweigh a fit of the whole range once there are enough of them.
    /// Returns the estimate and its standard error `sqrt(p (1 - p) / (n0 + n))`.
    fn local(&self, i: usize, s: &TuneSettings) -> (f64, f64) {
        let m = self.curve[i].success.estimate;
        let (_, se) = self.success.eta(self.x[i]);
        let precision = 1.0 / (m * (1.0 - m) * se * se);
        let n0 = if precision.is_finite() {
            precision.min(FIT_WEIGHT_CAP * s.support_runs as f64)
        } else {
            FIT_WEIGHT_CAP * s.support_runs as f64
        };
        let (n, h) = self.nearby[i];
        let p = (n0 * m + h as f64) / (n0 + n as f64);
        (p, (p * (1.0 - p) / (n0 + n as f64)).sqrt())
    }

    /// The probability that point `i` reaches the target by [`Fit::local`] (normal
    /// approximation).
    fn p_local(&self, i: usize, s: &TuneSettings) -> f64 {
        let (p, se) = self.local(i, s);
        if se > 0.0 {
            crate::model::normal_cdf((p - s.target) / se)
        } else {
            f64::from(p >= s.target)
        }
    }

    /// The probability that one more batch of `batch_runs` runs at point `i` leaves its
    /// [`Fit::local`] success at or above the target (the batch's successes drawn at the
    /// current estimate, normal approximation). Small for a point whose many runs sit just below
    /// the target: another batch there would hardly change the decision.
    fn p_flip(&self, i: usize, s: &TuneSettings) -> f64 {
        let (p, se) = self.local(i, s);
        let b = s.batch_runs as f64;
        let var = b * p * (1.0 - p);
        if !(se > 0.0 && var > 0.0) {
            return f64::from(p >= s.target);
        }
        // Runs behind the estimate, n0 + n, from se^2 = p (1 - p) / (n0 + n).
        let behind = p * (1.0 - p) / (se * se);
        crate::model::normal_cdf((p - s.target) * (behind + b) / var.sqrt())
    }

    /// Whether point `i` has enough runs at and next to it (at least `support_runs`) and they,
    /// shrunk towards the fit, miss the target by more than one standard error: the point is out
    /// on its own evidence.
    fn ruled_out_nearby(&self, i: usize, s: &TuneSettings) -> bool {
        let (p, se) = self.local(i, s);
        self.nearby[i].0 >= s.support_runs && p + se < s.target
    }

    /// Whether point `i` may be chosen (computed once per fit into its curve point's
    /// `feasible`): it has at least `support_runs` runs at it or at its grid
    /// neighbours, their success shrunk towards the fit ([`Fit::local`]) reaches the target, and
    /// the fit does not put it below the target by more than [`FIT_SLACK`] standard errors. A
    /// weight without runs of its own is never chosen on the fit alone; where the fit is flat and
    /// noisy about the target, the runs near a weight decide.
    fn supported(&self, i: usize, s: &TuneSettings) -> bool {
        self.nearby[i].0 >= s.support_runs
            && self.margin[i] > -FIT_SLACK
            && self.local(i, s).0 >= s.target
    }

    /// The feasible grid point of best fitted base reward (ties: the smaller weight), or `None`.
    fn candidate(&self) -> Option<usize> {
        (0..self.curve.len())
            .filter(|&i| self.curve[i].feasible)
            .max_by(|&a, &b| self.base(a).total_cmp(&self.base(b)).then(b.cmp(&a)))
    }

    /// The grid point of highest fitted success (ties: the larger margin over the target, then
    /// the smaller weight). Not the largest margin alone: where the fit is imprecise (a point
    /// far below a fitted ceiling, with wide intervals on the log-odds scale) the margin can be
    /// largest at a weight whose fitted success is near 0.
    fn most_successful(&self) -> usize {
        let p = |i: usize| self.curve[i].success.estimate;
        (0..self.curve.len())
            .max_by(|&a, &b| {
                p(a).total_cmp(&p(b))
                    .then(self.margin[a].total_cmp(&self.margin[b]))
                    .then(b.cmp(&a))
            })
            .unwrap_or(0)
    }

    /// Where the next batch goes, or `None` when the choice is decided. Open points are those
    /// that would beat the candidate (better fitted base reward; every point without a
    /// candidate) and are not yet feasible but may be: neither success model (the selected one,
    /// nor the best of the other family: the plain logistic or the one with a floor and a
    /// ceiling) puts them below the target by `z` standard errors ([`Fit::open_margin`]), and
    /// their nearby runs do not rule them out. The open point
    /// of highest value gets the batch: the probability that a batch makes it feasible
    /// ([`Fit::p_flip`]) times the fitted base reward it would gain over the candidate (without
    /// one, over the worst fitted base reward on the grid); ties, as when the base reward is
    /// flat, go to the higher probability, then to the smaller weight. Without an open point,
    /// the candidate itself gets the batch while its success is not above the target at
    /// confidence `z`.
    fn next(&self, candidate: Option<usize>, s: &TuneSettings) -> Option<usize> {
        let n = self.curve.len();
        let reference = match candidate {
            Some(c) => self.base(c),
            None => (0..n).map(|i| self.base(i)).fold(f64::INFINITY, f64::min),
        };
        let value = |i: usize| {
            let p = self.p_flip(i, s);
            (p * (self.base(i) - reference), p)
        };
        // `max_by` keeps the last of equals; iterating in reverse makes ties go to the smaller
        // weight.
        (0..n)
            .rev()
            .filter(|&i| {
                candidate.is_none_or(|c| self.base(i) > self.base(c))
                    && !self.curve[i].feasible
                    && self.open_margin[i] > -s.z
                    && !self.ruled_out_nearby(i, s)
            })
            .map(|i| (i, value(i)))
            .max_by(|(_, a), (_, b)| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)))
            .map(|(i, _)| i)
            .or(candidate.filter(|&c| self.p_local(c, s) < crate::model::normal_cdf(s.z)))
    }
}

/// Tunes the weight of one reward kind (`kind` names it in the report) with runs from `eval`.
///
/// The opening design makes [`TuneSettings::initial_runs`] runs at each of
/// [`TuneSettings::initial_points`]; then, while the budget lasts, each round fits both models,
/// takes the candidate (best fitted base reward among the feasible weights: those with
/// [`TuneSettings::support_runs`] runs at or next to them that, with the fit, support the target)
/// and makes [`TuneSettings::batch_runs`] runs where they are worth most: at the open weight
/// (cheaper than the candidate, not ruled out) of highest probability of becoming feasible times
/// base reward gained, else at the candidate while it is not certain. It stops when nothing is
/// open and the candidate is certain at `z`, or when the budget is spent. The result says whether the target was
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
        let Some(next) = f.next(f.candidate(), settings) else {
            break (f, StopReason::Converged);
        };
        let left = settings.budget - runs.used();
        if left == 0 {
            break (f, StopReason::BudgetSpent);
        }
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
            nearby_runs: f.nearby[point].0,
            nearby_successes: f.nearby[point].1,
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
