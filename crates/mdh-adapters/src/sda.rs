//! SDA (experiment 2 of the paper): hypotheses on the OOI's ballistic coefficient, GM-UKF (or an
//! MM-PF), a nominal tasking plan whose changes are counted.

use mdh_core::{DecisionRule, HypothesisRewardKind as Kind};
use mdh_experiment::{Beliefs, ConfigError, Problem, ProblemFacts, Reference, ReferenceRow};
use sda::{Sda, SdaAction, SdaObservation, SdaParams};
use serde::{Deserialize, Serialize};

/// `{"type": "sda", "params": {..}}`.
#[derive(Debug, Clone, Copy, Default)]
pub struct SdaProblem;

/// SDA's config: the scenario's numbers (`sda::SdaParams`; default the paper scenario). The
/// hypotheses are `params.hypothesis_ballistic_coefficients`; the config's `decision` must agree
/// with `params.decision_probability` and `params.decision_deadline_s`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SdaConfig {
    /// The scenario.
    #[serde(default)]
    pub params: SdaParams,
}

/// The paper's Table 1, SDA rows (mean (SEM) over 50 runs).
const PAPER: &[ReferenceRow] = &[
    ReferenceRow {
        reward: Kind::None,
        weight: 0.0,
        base_reward: (0.0, 0.0),
        steps_to_decide: None,
        success_in_time_pct: 0.0,
        success_late_pct: 0.0,
    },
    ReferenceRow {
        reward: Kind::ResolutionTime,
        weight: 150.0,
        base_reward: (-8.2, 0.27),
        steps_to_decide: Some((14.3, 0.93)),
        success_in_time_pct: 90.0,
        success_late_pct: 90.0,
    },
    ReferenceRow {
        reward: Kind::NegativeEntropy,
        weight: 150.0,
        base_reward: (-13.6, 0.23),
        steps_to_decide: Some((13.2, 1.18)),
        success_in_time_pct: 80.0,
        success_late_pct: 80.0,
    },
];

static REFERENCE: Reference = Reference {
    source: "the paper's Table 1",
    rows: PAPER,
};

impl Problem for SdaProblem {
    type Params = SdaConfig;
    type Model = Sda;

    fn name(&self) -> &'static str {
        "sda"
    }

    fn check(&self, c: &SdaConfig) -> Result<ProblemFacts, ConfigError> {
        c.params
            .validate()
            .map_err(|e| crate::param_error("problem.params", e))?;
        let models =
            Sda::hypotheses(&c.params).map_err(|e| crate::param_error("problem.params", e))?;
        Ok(ProblemFacts::of(&models, c.params.horizon_steps))
    }

    fn hypotheses(&self, c: &SdaConfig) -> mdh_core::Result<Vec<Sda>> {
        Sda::hypotheses(&c.params)
    }

    fn beliefs(&self) -> Beliefs<Sda> {
        Beliefs::new().ukf::<6, 3>().particle_filter()
    }

    /// SDA's decision rule lives in its params too: the config's `decision` must agree.
    fn check_decision(&self, c: &SdaConfig, rule: &DecisionRule) -> Result<(), ConfigError> {
        let eps = rule.eps();
        let p_eps = 1.0 - c.params.decision_probability;
        if (p_eps - eps).abs() > 1e-9 {
            return Err(ConfigError::new(
                "decision.eps",
                eps,
                format!("must equal 1 - problem.params.decision_probability = {p_eps}"),
            ));
        }
        let steps = c.params.deadline_step();
        if steps != rule.tau() {
            return Err(ConfigError::new(
                "decision.tau",
                rule.tau(),
                format!("must equal the steps within problem.params.decision_deadline_s ({steps})"),
            ));
        }
        Ok(())
    }

    fn action_label(&self, a: &SdaAction) -> String {
        match a {
            SdaAction::Nominal => "nominal".into(),
            SdaAction::Retask(j) => format!("retask{j}"),
        }
    }

    fn observation_summary(&self, o: &SdaObservation) -> serde_json::Value {
        let sensors: Vec<usize> = o.iter().map(|(j, _)| j).collect();
        serde_json::json!({ "sensors": sensors })
    }

    fn plan_change(&self, world: &Sda, t: usize, a: &SdaAction) -> Option<bool> {
        Some(world.changes_plan(t, a))
    }

    fn reference(&self) -> Option<&'static Reference> {
        Some(&REFERENCE)
    }
}
