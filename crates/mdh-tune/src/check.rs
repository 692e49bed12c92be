//! Checking a tune: a weight validated on fresh runs, and the paper's way of choosing w (a fixed
//! grid of weights, the same runs at each) to compare the tune with.

use crate::{Evaluator, RunOutcome, Trial, TuneError};
use serde::{Deserialize, Serialize};

/// The runs at one weight, summarised (a weight the tune tried, a validation, a grid weight).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WeightRuns {
    /// The weight's point (as the evaluator knows it).
    pub point: usize,
    /// The weight.
    pub weight: f64,
    /// Runs made.
    pub runs: usize,
    /// Of which correct in time.
    pub successes: usize,
    /// Mean base reward.
    pub base_reward_mean: f64,
    /// Its standard error (0 for fewer than two runs).
    pub base_reward_sem: f64,
}

impl WeightRuns {
    /// The observed success rate.
    pub fn success_rate(&self) -> f64 {
        self.successes as f64 / self.runs.max(1) as f64
    }

    /// The binomial standard error of the success rate, `sqrt(p (1 - p) / n)`.
    pub fn success_se(&self) -> f64 {
        let p = self.success_rate();
        (p * (1.0 - p) / self.runs.max(1) as f64).sqrt()
    }

    /// Whether the success rate meets `target` within one binomial standard error.
    pub fn meets(&self, target: f64) -> bool {
        self.success_rate() + self.success_se() >= target
    }

    /// The summary of `outcomes`, the runs at `(point, weight)`.
    pub fn of(point: usize, weight: f64, outcomes: &[RunOutcome]) -> Self {
        let n = outcomes.len() as f64;
        let mean = outcomes.iter().map(|o| o.base_reward).sum::<f64>() / n.max(1.0);
        let sem = if outcomes.len() < 2 {
            0.0
        } else {
            let var = outcomes
                .iter()
                .map(|o| (o.base_reward - mean).powi(2))
                .sum::<f64>()
                / (n - 1.0);
            (var / n).sqrt()
        };
        Self {
            point,
            weight,
            runs: outcomes.len(),
            successes: outcomes.iter().filter(|o| o.success_in_time).count(),
            base_reward_mean: mean,
            base_reward_sem: sem,
        }
    }
}

/// Runs `runs` trials at `(point, weight)` with run indices from `first_run` on (choose them
/// beyond the tune's, so the runs are fresh: other seeds) and summarises them.
pub fn validate<E: Evaluator>(
    eval: &mut E,
    point: usize,
    weight: f64,
    first_run: usize,
    runs: usize,
) -> Result<WeightRuns, TuneError> {
    let trials: Vec<Trial> = (first_run..first_run + runs)
        .map(|run| Trial { point, weight, run })
        .collect();
    let outcomes = crate::search::checked_batch(eval, &trials)?;
    Ok(WeightRuns::of(point, weight, &outcomes))
}

/// The paper's way of choosing w: the same number of runs at each weight of a fixed grid, then
/// the weight of best mean base reward among those whose observed success rate reaches the
/// target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridChoice {
    /// Every grid weight's runs.
    pub weights: Vec<WeightRuns>,
    /// The index in `weights` of the chosen one (`None`: no weight reached the target).
    pub chosen: Option<usize>,
}

/// Runs `runs` trials (run indices `0..runs`) at every `(point, weight)` of `grid` and chooses
/// as [`GridChoice`] says.
pub fn grid_choice<E: Evaluator>(
    eval: &mut E,
    grid: &[(usize, f64)],
    runs: usize,
    target: f64,
) -> Result<GridChoice, TuneError> {
    let weights = grid
        .iter()
        .map(|&(point, weight)| validate(eval, point, weight, 0, runs))
        .collect::<Result<Vec<_>, _>>()?;
    let chosen = (0..weights.len())
        .filter(|&i| weights[i].success_rate() >= target)
        .max_by(|&a, &b| {
            weights[a]
                .base_reward_mean
                .total_cmp(&weights[b].base_reward_mean)
                .then(b.cmp(&a))
        });
    Ok(GridChoice { weights, chosen })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::Synthetic;

    #[test]
    fn validation_counts_and_the_one_se_rule() {
        let v = WeightRuns::of(
            0,
            1.0,
            &[
                RunOutcome {
                    success_in_time: true,
                    base_reward: 1.0,
                },
                RunOutcome {
                    success_in_time: true,
                    base_reward: 3.0,
                },
                RunOutcome {
                    success_in_time: false,
                    base_reward: 2.0,
                },
                RunOutcome {
                    success_in_time: true,
                    base_reward: 2.0,
                },
            ],
        );
        assert_eq!((v.runs, v.successes), (4, 3));
        assert_eq!(v.base_reward_mean, 2.0);
        // sd sqrt(2/3), SEM sqrt(2/3 / 4)
        assert!((v.base_reward_sem - (1.0f64 / 6.0).sqrt()).abs() < 1e-15);
        // 0.75 + sqrt(0.75 * 0.25 / 4) = 0.9665
        assert!(v.meets(0.96) && !v.meets(0.97));
    }

    #[test]
    fn the_grid_takes_the_cheapest_weight_that_reaches_the_target() {
        // Success 1 from w = 10 up, 0 below; base reward falls with w.
        let mut e = Synthetic::new(|w| if w >= 10.0 { 1.0 } else { 0.0 }, |w| -w, 0.0, 1);
        let g = grid_choice(&mut e, &[(0, 5.0), (1, 10.0), (2, 20.0)], 4, 0.85).unwrap();
        assert_eq!(g.chosen, Some(1));
        assert_eq!(e.evaluations, 12);
        let g = grid_choice(&mut e, &[(0, 5.0), (1, 6.0)], 4, 0.85).unwrap();
        assert_eq!(g.chosen, None);
    }
}
