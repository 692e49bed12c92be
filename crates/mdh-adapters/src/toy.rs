//! The toy problem (`mdh_toy`): exact belief, binary observations.

use mdh_experiment::{Beliefs, ConfigError, Problem, ProblemFacts};
use mdh_toy::{ToyModel, ToyParams, ToyUpdater};

/// `{"type": "toy", "horizon": .., "discount": .., "rewards": [..], "p_one": [[..], ..]}`.
#[derive(Debug, Clone, Copy, Default)]
pub struct ToyProblem;

impl Problem for ToyProblem {
    type Params = ToyParams;
    type Model = ToyModel;

    fn name(&self) -> &'static str {
        "toy"
    }

    fn check(&self, p: &ToyParams) -> Result<ProblemFacts, ConfigError> {
        p.validate().map_err(|e| crate::param_error("problem", e))?;
        Ok(ProblemFacts {
            hypotheses: p.p_one.len(),
            actions: p.rewards.len(),
            horizon: p.horizon,
        })
    }

    fn hypotheses(&self, p: &ToyParams) -> mdh_core::Result<Vec<ToyModel>> {
        p.hypotheses()
    }

    fn beliefs(&self) -> Beliefs<ToyModel> {
        Beliefs::new().exact(ToyUpdater::new)
    }

    fn observation_summary(&self, o: &bool) -> serde_json::Value {
        serde_json::Value::Bool(*o)
    }
}
