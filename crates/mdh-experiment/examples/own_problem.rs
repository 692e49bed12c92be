//! A problem that is not in the workspace, run through the whole config pipeline.
//!
//! A target drifts along a line; which way it drifts is the question (hypotheses: three drift
//! velocities). Each step the agent either works (base reward 1, no measurement) or measures the
//! target's position (base reward 0, a noisy position). An MM-PF tracks the position under each
//! drift hypothesis; DPW plans in the MDH-BMDP. The program is the `mdh` command line over a
//! registry holding only this problem:
//!
//! ```sh
//! cargo run --release -p mdh-experiment --example own_problem -- run configs/own-problem.json
//! ```
//!
//! It uses only the public API of mdh-core and mdh-experiment: a model (`Pomdp` and
//! `ObservationModel`), its adapter (`Problem`), a `Registry`, and `cli::main_with`.

use mdh_core::{Actions, Error, ObservationModel, Pomdp};
use mdh_experiment::{Beliefs, ConfigError, Problem, ProblemFacts, Registry};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// The config's `problem` block (besides `"type": "drifting-target"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriftParams {
    /// Drift velocity under each hypothesis (position units per step).
    drifts: Vec<f64>,
    /// Standard deviation of the per-step position noise.
    process_sd: f64,
    /// Standard deviation of a position measurement.
    measurement_sd: f64,
    /// Episode length in steps.
    horizon: usize,
    /// Discount factor in (0, 1].
    discount: f64,
}

/// The drifting target under one hypothesis. State: (step, position).
#[derive(Debug, Clone)]
pub struct DriftingTarget {
    drift: f64,
    p: DriftParams,
}

/// Work (0) or measure (1).
const ACTIONS: [usize; 2] = [0, 1];

impl Pomdp for DriftingTarget {
    type State = (usize, f64);
    type Action = usize;
    /// The measured position, or `None` when the agent worked.
    type Observation = Option<f64>;

    fn discount(&self) -> f64 {
        self.p.discount
    }
    fn is_terminal(&self, s: &(usize, f64)) -> bool {
        s.0 >= self.p.horizon
    }
    fn initial_state<R: Rng + ?Sized>(&self, _: &mut R) -> (usize, f64) {
        (0, 0.0)
    }
    fn actions(&self) -> Actions<'_, usize> {
        Actions::Finite(&ACTIONS)
    }
    fn transition<R: Rng + ?Sized>(
        &self,
        s: &(usize, f64),
        _: &usize,
        rng: &mut R,
    ) -> (usize, f64) {
        let noise: f64 = rng.sample(StandardNormal);
        (s.0 + 1, s.1 + self.drift + self.p.process_sd * noise)
    }
    fn observation<R: Rng + ?Sized>(
        &self,
        _: &(usize, f64),
        a: &usize,
        sp: &(usize, f64),
        rng: &mut R,
    ) -> Option<f64> {
        let noise: f64 = rng.sample(StandardNormal);
        (*a == 1).then_some(sp.1 + self.p.measurement_sd * noise)
    }
    fn reward(&self, _: &(usize, f64), a: &usize, _: &(usize, f64)) -> f64 {
        if *a == 0 { 1.0 } else { 0.0 }
    }
}

impl ObservationModel for DriftingTarget {
    fn observation_log_likelihood(
        &self,
        _: &(usize, f64),
        _: &usize,
        sp: &(usize, f64),
        o: &Option<f64>,
    ) -> f64 {
        match o {
            None => 0.0,
            Some(z) => {
                let (d, sd) = (z - sp.1, self.p.measurement_sd);
                -0.5 * (d / sd).powi(2) - sd.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln()
            }
        }
    }
}

/// The adapter: what the experiment layer needs to know about the problem.
#[derive(Debug, Clone, Copy)]
pub struct DriftingTargetProblem;

impl Problem for DriftingTargetProblem {
    type Params = DriftParams;
    type Model = DriftingTarget;

    fn name(&self) -> &'static str {
        "drifting-target"
    }

    fn check(&self, p: &DriftParams) -> Result<ProblemFacts, ConfigError> {
        let positive = |field: &str, x: f64| {
            if x.is_finite() && x > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::new(
                    format!("problem.{field}"),
                    x,
                    "must be finite and > 0",
                ))
            }
        };
        positive("process_sd", p.process_sd)?;
        positive("measurement_sd", p.measurement_sd)?;
        if p.drifts.len() < 2 {
            return Err(ConfigError::new(
                "problem.drifts",
                format!("{:?}", p.drifts),
                "needs at least two hypotheses",
            ));
        }
        if let Some((i, d)) = p.drifts.iter().enumerate().find(|(_, d)| !d.is_finite()) {
            return Err(ConfigError::new(
                format!("problem.drifts[{i}]"),
                d,
                "must be finite",
            ));
        }
        if !(p.discount > 0.0 && p.discount <= 1.0) {
            return Err(ConfigError::new(
                "problem.discount",
                p.discount,
                "must lie in (0, 1]",
            ));
        }
        if !(1..=10_000).contains(&p.horizon) {
            return Err(ConfigError::new(
                "problem.horizon",
                p.horizon,
                "must lie in 1..=10000",
            ));
        }
        Ok(ProblemFacts {
            hypotheses: p.drifts.len(),
            actions: ACTIONS.len(),
            horizon: p.horizon,
        })
    }

    fn hypotheses(&self, p: &DriftParams) -> Result<Vec<DriftingTarget>, Error> {
        Ok(p.drifts
            .iter()
            .map(|&drift| DriftingTarget {
                drift,
                p: p.clone(),
            })
            .collect())
    }

    fn beliefs(&self) -> Beliefs<DriftingTarget> {
        Beliefs::new().particle_filter()
    }

    fn action_label(&self, a: &usize) -> String {
        ["work", "measure"][*a].into()
    }

    fn observation_summary(&self, o: &Option<f64>) -> serde_json::Value {
        serde_json::json!(o)
    }
}

fn main() -> std::process::ExitCode {
    mdh_experiment::cli::main_with(Registry::new().with(DriftingTargetProblem))
}
