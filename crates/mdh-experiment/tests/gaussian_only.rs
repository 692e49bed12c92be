//! A model with a UKF view but no particle likelihood (no `ObservationModel`) runs through the
//! configs with every planner but `pomcpow`, which `check` refuses naming `planner.type`.

use mdh_core::nalgebra::{SMatrix, SVector};
use mdh_core::rand::{Rng, RngExt};
use mdh_core::rand_distr::StandardNormal;
use mdh_core::{Actions, Error, GaussianModel, Pomdp};
use mdh_experiment::{Beliefs, Config, ConfigError, Problem, ProblemFacts, Registry, RunOptions};
use serde::{Deserialize, Serialize};

/// A scalar random walk measured with a bias (the hypotheses): only a Gaussian model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    biases: Vec<f64>,
}

#[derive(Debug, Clone)]
struct Walk {
    bias: f64,
}

const ACTIONS: [usize; 2] = [0, 1];

impl Pomdp for Walk {
    type State = (usize, f64);
    type Action = usize;
    type Observation = Option<f64>;
    fn discount(&self) -> f64 {
        0.9
    }
    fn is_terminal(&self, s: &(usize, f64)) -> bool {
        s.0 >= 10
    }
    fn initial_state<R: Rng + ?Sized>(&self, _: &mut R) -> (usize, f64) {
        (0, 0.0)
    }
    fn actions(&self) -> Actions<'_, usize> {
        Actions::Finite(&ACTIONS)
    }
    fn transition<R: Rng + ?Sized>(&self, s: &(usize, f64), _: &usize, r: &mut R) -> (usize, f64) {
        let e: f64 = r.sample(StandardNormal);
        (s.0 + 1, s.1 + 0.1 * e)
    }
    fn observation<R: Rng + ?Sized>(
        &self,
        _: &(usize, f64),
        a: &usize,
        sp: &(usize, f64),
        r: &mut R,
    ) -> Option<f64> {
        let e: f64 = r.sample(StandardNormal);
        (*a == 1).then_some(sp.1 + self.bias + e)
    }
    fn reward(&self, _: &(usize, f64), a: &usize, _: &(usize, f64)) -> f64 {
        if *a == 0 { 1.0 } else { 0.0 }
    }
}

impl GaussianModel<1, 1> for Walk {
    fn initial_gaussian(&self) -> (SVector<f64, 1>, SMatrix<f64, 1, 1>) {
        (SVector::zeros(), SMatrix::<f64, 1, 1>::new(1e-6))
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
        SMatrix::<f64, 1, 1>::new(0.01)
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
        SMatrix::<f64, 1, 1>::new(1.0)
    }
}

#[derive(Debug, Clone, Copy)]
struct WalkProblem;

impl Problem for WalkProblem {
    type Params = Params;
    type Model = Walk;
    fn name(&self) -> &'static str {
        "walk"
    }
    fn check(&self, p: &Params) -> Result<ProblemFacts, ConfigError> {
        Ok(ProblemFacts {
            hypotheses: p.biases.len(),
            actions: 2,
            horizon: 10,
        })
    }
    fn hypotheses(&self, p: &Params) -> Result<Vec<Walk>, Error> {
        Ok(p.biases.iter().map(|&bias| Walk { bias }).collect())
    }
    fn beliefs(&self) -> Beliefs<Walk> {
        Beliefs::new().ukf_without_likelihood::<1, 1>()
    }
}

fn config(planner: serde_json::Value, belief: serde_json::Value) -> Config {
    Config::from_json(
        &serde_json::json!({
            "name": "walk",
            "problem": { "type": "walk", "biases": [0.0, 2.0] },
            "belief": belief,
            "decision": { "eps": 0.2, "tau": 8 },
            "sweep": [ { "reward": "resolution_time", "weights": [5] } ],
            "planner": planner,
            "runs": 3,
            "seed": 1,
            "output": "unused"
        })
        .to_string(),
    )
    .unwrap()
}

#[test]
fn a_ukf_without_likelihood_runs_every_planner_but_pomcpow() {
    let reg = Registry::new().with(WalkProblem);
    let dpw = serde_json::json!({ "type": "dpw", "tree_queries": 40, "depth": 4 });
    let spec = config(dpw, serde_json::json!({ "type": "ukf" }))
        .validate(&reg)
        .unwrap();
    let dir = std::env::temp_dir().join(format!("mdh-gaussian-only-{}", std::process::id()));
    let out = mdh_experiment::run_experiment(
        &spec,
        &RunOptions {
            output: Some(dir.clone()),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(out.records.len(), 3);
    assert!(
        out.records
            .iter()
            .all(|r| r.metrics.final_probs.iter().sum::<f64>() > 0.999)
    );
    let _ = std::fs::remove_dir_all(&dir);
    // The planner that needs the likelihood is refused by check, naming the field.
    let pomcpow = serde_json::json!({ "type": "pomcpow", "tree_queries": 40 });
    let err = config(pomcpow, serde_json::json!({ "type": "ukf" }))
        .validate(&reg)
        .unwrap_err();
    assert_eq!(err.field, "planner.type", "{err}");
    assert!(err.reason.contains("ObservationModel"), "{err}");
    // A particle filter is not declared for this model.
    let dpw = serde_json::json!({ "type": "dpw" });
    let pf = serde_json::json!({ "type": "particle_filter", "particles": 10 });
    assert_eq!(
        config(dpw, pf).validate(&reg).unwrap_err().field,
        "belief.type"
    );
}
