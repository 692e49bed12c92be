//! A problem outside the mdh workspace, run through mdh's config pipeline: a sensor whose bias is
//! the question. The hypotheses differ in the observation model, not the dynamics: each one is a
//! whole POMDP, so any part of it may differ.
//!
//! A target wanders along a line from a known start. Each step the agent works (base reward 1, no
//! measurement) or measures (base reward 0, the position plus the sensor's bias plus noise). The
//! biases (one per hypothesis) are the config's `biases`. Particle filters and UKFs both apply:
//! the model implements `ObservationModel` and `GaussianModel<1, 1>`.

use mdh_core::nalgebra::{SMatrix, SVector};
use mdh_core::rand::{Rng, RngExt};
use mdh_core::rand_distr::StandardNormal;
use mdh_core::{Actions, Error, GaussianModel, ObservationModel, Pomdp};
use mdh_experiment::{Beliefs, ConfigError, Problem, ProblemFacts};
use serde::{Deserialize, Serialize};

/// The config's `problem` block (besides `"type": "biased-sensor"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorParams {
    /// The sensor's bias under each hypothesis.
    pub biases: Vec<f64>,
    /// Standard deviation of the target's step.
    pub process_sd: f64,
    /// Standard deviation of a measurement.
    pub measurement_sd: f64,
    /// Episode length in steps.
    pub horizon: usize,
}

/// The problem under one hypothesis. State: (step, position).
#[derive(Debug, Clone)]
pub struct BiasedSensor {
    bias: f64,
    p: SensorParams,
}

/// Work (0) or measure (1).
const ACTIONS: [usize; 2] = [0, 1];

impl Pomdp for BiasedSensor {
    type State = (usize, f64);
    type Action = usize;
    /// The measurement, or `None` when the agent worked.
    type Observation = Option<f64>;

    fn discount(&self) -> f64 {
        0.95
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
        (s.0 + 1, s.1 + self.p.process_sd * noise)
    }
    fn observation<R: Rng + ?Sized>(
        &self,
        _: &(usize, f64),
        a: &usize,
        sp: &(usize, f64),
        rng: &mut R,
    ) -> Option<f64> {
        let noise: f64 = rng.sample(StandardNormal);
        (*a == 1).then_some(sp.1 + self.bias + self.p.measurement_sd * noise)
    }
    fn reward(&self, _: &(usize, f64), a: &usize, _: &(usize, f64)) -> f64 {
        if *a == 0 { 1.0 } else { 0.0 }
    }
}

impl ObservationModel for BiasedSensor {
    fn observation_log_likelihood(
        &self,
        _: &(usize, f64),
        _: &usize,
        sp: &(usize, f64),
        o: &Option<f64>,
    ) -> f64 {
        o.map_or(0.0, |z| {
            let (d, sd) = (z - sp.1 - self.bias, self.p.measurement_sd);
            -0.5 * (d / sd).powi(2) - sd.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln()
        })
    }
}

/// The UKF's view: the position is the Gaussian part, the step count the known context.
impl GaussianModel<1, 1> for BiasedSensor {
    fn initial_gaussian(&self) -> (SVector<f64, 1>, SMatrix<f64, 1, 1>) {
        // The start is known; a small variance keeps the covariance positive definite.
        (SVector::zeros(), SMatrix::<f64, 1, 1>::new(1e-9))
    }
    fn initial_context(&self) -> (usize, f64) {
        (0, 0.0)
    }
    fn state_vector(&self, s: &(usize, f64)) -> SVector<f64, 1> {
        SVector::<f64, 1>::new(s.1)
    }
    fn with_state_vector(&self, s: &(usize, f64), x: &SVector<f64, 1>) -> (usize, f64) {
        (s.0, x[0])
    }
    fn mean_transition(&self, s: &(usize, f64), _: &usize) -> (usize, f64) {
        (s.0 + 1, s.1)
    }
    fn process_noise(&self, _: &(usize, f64), _: &usize) -> SMatrix<f64, 1, 1> {
        SMatrix::<f64, 1, 1>::new(self.p.process_sd.powi(2))
    }
    fn measurement_count(&self, _: &usize, o: &Option<f64>) -> usize {
        usize::from(o.is_some())
    }
    fn measurement(&self, _: &usize, o: &Option<f64>, _: usize) -> SVector<f64, 1> {
        SVector::<f64, 1>::new(o.unwrap_or(0.0))
    }
    fn measurement_function(
        &self,
        sp: &(usize, f64),
        _: &usize,
        _: &Option<f64>,
        _: usize,
    ) -> SVector<f64, 1> {
        SVector::<f64, 1>::new(sp.1 + self.bias)
    }
    fn measurement_noise(&self, _: &usize, _: &Option<f64>, _: usize) -> SMatrix<f64, 1, 1> {
        SMatrix::<f64, 1, 1>::new(self.p.measurement_sd.powi(2))
    }
}

/// The adapter: what mdh's experiment layer needs to know about the problem.
#[derive(Debug, Clone, Copy)]
pub struct BiasedSensorProblem;

impl Problem for BiasedSensorProblem {
    type Params = SensorParams;
    type Model = BiasedSensor;

    fn name(&self) -> &'static str {
        "biased-sensor"
    }

    fn check(&self, p: &SensorParams) -> Result<ProblemFacts, ConfigError> {
        for (field, x) in [
            ("process_sd", p.process_sd),
            ("measurement_sd", p.measurement_sd),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err(ConfigError::new(
                    format!("problem.{field}"),
                    x,
                    "must be finite and > 0",
                ));
            }
        }
        if p.biases.len() < 2 || p.biases.iter().any(|b| !b.is_finite()) {
            return Err(ConfigError::new(
                "problem.biases",
                format!("{:?}", p.biases),
                "needs at least two finite biases (one per hypothesis)",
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
            hypotheses: p.biases.len(),
            actions: ACTIONS.len(),
            horizon: p.horizon,
        })
    }

    fn hypotheses(&self, p: &SensorParams) -> Result<Vec<BiasedSensor>, Error> {
        Ok(p.biases
            .iter()
            .map(|&bias| BiasedSensor { bias, p: p.clone() })
            .collect())
    }

    fn beliefs(&self) -> Beliefs<BiasedSensor> {
        Beliefs::new().particle_filter().ukf::<1, 1>()
    }

    fn action_label(&self, a: &usize) -> String {
        ["work", "measure"][*a].into()
    }

    fn observation_summary(&self, o: &Option<f64>) -> serde_json::Value {
        serde_json::json!(o)
    }
}
