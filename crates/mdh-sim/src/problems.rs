//! Per-problem adapters: build the hypothesis models, updaters and planner of one run from the
//! validated config, and tell the loop how to label actions, summarise observations and detect
//! plan changes. Everything algorithmic lives in the other crates; this is glue.

use crate::config::{BeliefConfig, ConfigError, PlannerConfig, ProblemFacts, Spec};
use crate::episode::{EpisodeHooks, EpisodeMetrics, EpisodeSetup, StepObserver, StepRecord};
use crate::planners::{FixedPlanner, RandomPlanner};
use crate::toy::{ToyModel, ToyParams, ToyUpdater};
use crate::{SimError, episode::TraceRecorder, run_episode};
use mdh_core::{ActionOf, Actions, MdhBmdp, Pomdp, Updater};
use serde::{Deserialize, Serialize};

/// The problem of an experiment and its parameters (tagged by `type`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ProblemConfig {
    /// The built-in toy problem (exact belief), for tests and demonstrations.
    Toy(ToyParams),
}

impl ProblemConfig {
    /// Validates the problem's parameters and reports what the rest of the config is checked
    /// against (hypothesis and action counts, horizon).
    pub fn validate(&self) -> Result<ProblemFacts, ConfigError> {
        match self {
            Self::Toy(p) => validate_toy(p),
        }
    }

    /// Checks that the problem supports the configured belief.
    pub fn check_belief(&self, b: &BeliefConfig) -> Result<(), ConfigError> {
        match (self, b) {
            (Self::Toy(_), BeliefConfig::Exact) => Ok(()),
            (Self::Toy(_), other) => Err(ConfigError::new(
                "belief.type",
                belief_name(other),
                "the toy problem supports only \"exact\"",
            )),
        }
    }
}

/// The config name of a belief type.
pub fn belief_name(b: &BeliefConfig) -> &'static str {
    match b {
        BeliefConfig::ParticleFilter { .. } => "\"particle_filter\"",
        BeliefConfig::Ukf { .. } => "\"ukf\"",
        BeliefConfig::Exact => "\"exact\"",
    }
}

fn validate_toy(p: &ToyParams) -> Result<ProblemFacts, ConfigError> {
    if p.horizon < 1 {
        return Err(ConfigError::new("problem.horizon", p.horizon, "must be at least 1"));
    }
    if !(p.discount > 0.0 && p.discount <= 1.0) {
        return Err(ConfigError::new("problem.discount", p.discount, "must lie in (0, 1]"));
    }
    if p.rewards.is_empty() {
        return Err(ConfigError::new("problem.rewards", "[]", "needs one reward per action (at least one)"));
    }
    if let Some((i, r)) = p.rewards.iter().enumerate().find(|(_, r)| !r.is_finite()) {
        return Err(ConfigError::new(format!("problem.rewards[{i}]"), r, "must be finite"));
    }
    if p.p_one.is_empty() {
        return Err(ConfigError::new("problem.p_one", "[]", "needs one row per hypothesis (at least one)"));
    }
    for (i, row) in p.p_one.iter().enumerate() {
        if row.len() != p.rewards.len() {
            return Err(ConfigError::new(
                format!("problem.p_one[{i}]"),
                format!("{row:?}"),
                format!("needs one probability per action ({})", p.rewards.len()),
            ));
        }
        if let Some((j, x)) = row.iter().enumerate().find(|(_, x)| !(**x > 0.0 && **x < 1.0)) {
            return Err(ConfigError::new(
                format!("problem.p_one[{i}][{j}]"),
                x,
                "must lie in the open interval (0, 1)",
            ));
        }
    }
    Ok(ProblemFacts {
        hypotheses: p.p_one.len(),
        actions: p.rewards.len(),
        horizon: p.horizon,
    })
}

struct ToyHooks;

impl EpisodeHooks<usize, bool> for ToyHooks {
    fn action_label(&self, a: &usize) -> String {
        a.to_string()
    }
    fn observation_summary(&self, o: &bool) -> serde_json::Value {
        serde_json::Value::Bool(*o)
    }
}

/// Runs one episode of sweep point `point` with the run's `setup`, returning its metrics and (when
/// `trace`) its per-step records.
pub fn run_problem_episode(
    spec: &Spec,
    point: usize,
    setup: &EpisodeSetup,
    trace: bool,
) -> Result<(EpisodeMetrics, Vec<StepRecord>), SimError> {
    let reward = spec.points[point].hypothesis_reward;
    match &spec.config.problem {
        ProblemConfig::Toy(p) => {
            let updaters = (0..p.p_one.len())
                .map(|i| ToyUpdater::new(ToyModel::new(p, i)))
                .collect();
            let bmdp = MdhBmdp::new(updaters, spec.prior.clone(), reward)?;
            Ok(episode(&bmdp, &spec.config.planner, &ToyHooks, setup, trace)?)
        }
    }
}

/// Dispatches the configured planner and runs the generic loop.
fn episode<U, H>(
    bmdp: &MdhBmdp<U>,
    planner: &PlannerConfig,
    hooks: &H,
    setup: &EpisodeSetup,
    trace: bool,
) -> mdh_core::Result<(EpisodeMetrics, Vec<StepRecord>)>
where
    U: Updater,
    H: EpisodeHooks<ActionOf<U>, mdh_core::ObservationOf<U>>,
{
    let mut rec = TraceRecorder::default();
    let mut none = ();
    let obs: &mut dyn StepObserver = if trace { &mut rec } else { &mut none };
    let metrics = match planner {
        PlannerConfig::Random => run_episode(bmdp, &mut RandomPlanner::new(bmdp), hooks, setup, obs)?,
        PlannerConfig::Fixed { action } => {
            let a = nth_action(bmdp.updaters()[0].model(), *action)?;
            run_episode(bmdp, &mut FixedPlanner::new(a), hooks, setup, obs)?
        }
        PlannerConfig::Dpw(_) => {
            return Err(mdh_core::Error::Planner(
                "the DPW planner is not available in this build".into(),
            ));
        }
    };
    Ok((metrics, rec.steps))
}

/// The action with index `i` of a finite action space.
fn nth_action<P: Pomdp>(p: &P, i: usize) -> mdh_core::Result<P::Action> {
    match p.actions() {
        Actions::Finite(a) if i < a.len() => Ok(a[i].clone()),
        Actions::Finite(a) => Err(mdh_core::Error::invalid(
            "action",
            i,
            format!("must be an action index below {}", a.len()),
        )),
        Actions::Continuous => Err(mdh_core::Error::invalid(
            "action",
            i,
            "the problem's action space is continuous",
        )),
    }
}
