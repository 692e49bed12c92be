//! Per-problem adapters: build the hypothesis models, updaters and planner of one run from the
//! validated config, and tell the loop how to label actions, summarise observations and detect
//! plan changes. Everything algorithmic lives in the other crates; this is glue.

use crate::config::RolloutConfig;
use crate::config::{BeliefConfig, ConfigError, PlannerConfig, ProblemFacts, Spec};
use crate::episode::{EpisodeHooks, EpisodeMetrics, EpisodeSetup, StepObserver, StepRecord};
use crate::planners::{FixedPlanner, RandomPlanner};
use crate::toy::{ToyModel, ToyParams, ToyUpdater};
use crate::{SimError, episode::TraceRecorder, run_episode};
use mdh_belief::{ParticleFilterConfig, UkfConfig, gm_ukf, mm_factored_pf, mm_pf};
use mdh_core::{
    ActionOf, Actions, ConstantValue, FixedPolicy, MdhBmdp, Pomdp, RandomPolicy, StateRollout,
    Updater,
};
use mdh_planner::{Dpw, DpwConfig};
use sda::{Sda, SdaAction, SdaObservation, SdaParams};
use serde::{Deserialize, Serialize};
use std::time::Duration;
use vdptrack::{VdpObservation, VdpTrack, VdpTrackParams};

/// The problem of an experiment and its parameters (tagged by `type`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ProblemConfig {
    /// The built-in toy problem (exact belief), for tests and demonstrations.
    Toy(ToyParams),
    /// VDPTrack (experiment 1 of the paper): MM-PF over hypotheses on object 3's mu.
    Vdptrack(VdpTrackConfig),
    /// SDA (experiment 2 of the paper): GM-UKF over hypotheses on the OOI's ballistic
    /// coefficient.
    Sda(SdaConfig),
}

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

/// VDPTrack's config: the problem's parameters (missing fields take the Table 1 preset's values)
/// and one hypothesis per value of object 3's mu.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VdpTrackConfig {
    /// The POMDP's numbers (`vdptrack::VdpTrackParams`; `mu[2]` is replaced by each hypothesis).
    #[serde(default)]
    pub params: VdpTrackParams,
    /// Object 3's mu under each hypothesis (default the paper's `[1.4, 3.0, 0.75]`).
    #[serde(default = "paper_mus")]
    pub ooi_mus: Vec<f64>,
}

fn paper_mus() -> Vec<f64> {
    vdptrack::PAPER_OOI_MUS.to_vec()
}

impl ProblemConfig {
    /// Validates the problem's parameters and reports what the rest of the config is checked
    /// against (hypothesis and action counts, horizon).
    pub fn validate(&self) -> Result<ProblemFacts, ConfigError> {
        match self {
            Self::Toy(p) => validate_toy(p),
            Self::Vdptrack(c) => validate_vdptrack(c),
            Self::Sda(c) => validate_sda(c),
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
            (Self::Vdptrack(_), BeliefConfig::ParticleFilter { .. }) => Ok(()),
            (Self::Vdptrack(_), other) => Err(ConfigError::new(
                "belief.type",
                belief_name(other),
                "vdptrack supports only \"particle_filter\" (MM-PF)",
            )),
            (Self::Sda(_), BeliefConfig::ParticleFilter { factored: true, .. }) => {
                Err(ConfigError::new(
                    "belief.factored",
                    true,
                    "sda has no factored model (its belief is over one object's orbit)",
                ))
            }
            (Self::Sda(_), BeliefConfig::Ukf { .. } | BeliefConfig::ParticleFilter { .. }) => {
                Ok(())
            }
            (Self::Sda(_), other) => Err(ConfigError::new(
                "belief.type",
                belief_name(other),
                "sda supports \"ukf\" (GM-UKF) and \"particle_filter\"",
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
        return Err(ConfigError::new(
            "problem.horizon",
            p.horizon,
            "must be at least 1",
        ));
    }
    if !(p.discount > 0.0 && p.discount <= 1.0) {
        return Err(ConfigError::new(
            "problem.discount",
            p.discount,
            "must lie in (0, 1]",
        ));
    }
    if p.rewards.is_empty() {
        return Err(ConfigError::new(
            "problem.rewards",
            "[]",
            "needs one reward per action (at least one)",
        ));
    }
    if let Some((i, r)) = p.rewards.iter().enumerate().find(|(_, r)| !r.is_finite()) {
        return Err(ConfigError::new(
            format!("problem.rewards[{i}]"),
            r,
            "must be finite",
        ));
    }
    if p.p_one.is_empty() {
        return Err(ConfigError::new(
            "problem.p_one",
            "[]",
            "needs one row per hypothesis (at least one)",
        ));
    }
    for (i, row) in p.p_one.iter().enumerate() {
        if row.len() != p.rewards.len() {
            return Err(ConfigError::new(
                format!("problem.p_one[{i}]"),
                format!("{row:?}"),
                format!("needs one probability per action ({})", p.rewards.len()),
            ));
        }
        if let Some((j, x)) = row
            .iter()
            .enumerate()
            .find(|(_, x)| !(**x > 0.0 && **x < 1.0))
        {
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

/// Maps a problem crate's parameter error to a config error under `prefix`.
fn core_to_config(prefix: &str, e: mdh_core::Error) -> ConfigError {
    match e {
        mdh_core::Error::InvalidParameter {
            field,
            value,
            reason,
        } => ConfigError::new(format!("{prefix}.{field}"), value, reason),
        other => ConfigError::new(prefix, "", other.to_string()),
    }
}

fn validate_vdptrack(c: &VdpTrackConfig) -> Result<ProblemFacts, ConfigError> {
    c.params
        .validate()
        .map_err(|e| core_to_config("problem.params", e))?;
    if c.ooi_mus.is_empty() {
        return Err(ConfigError::new(
            "problem.ooi_mus",
            "[]",
            "needs at least one hypothesis (a mu of object 3)",
        ));
    }
    for (i, m) in c.ooi_mus.iter().enumerate() {
        if !(m.is_finite() && *m > 0.0) {
            return Err(ConfigError::new(
                format!("problem.ooi_mus[{i}]"),
                m,
                "must be finite and > 0",
            ));
        }
    }
    VdpTrack::hypotheses(&c.params, &c.ooi_mus).map_err(|e| core_to_config("problem", e))?;
    Ok(ProblemFacts {
        hypotheses: c.ooi_mus.len(),
        actions: 3,
        horizon: c.params.horizon,
    })
}

fn validate_sda(c: &SdaConfig) -> Result<ProblemFacts, ConfigError> {
    c.params
        .validate()
        .map_err(|e| core_to_config("problem.params", e))?;
    let models = Sda::hypotheses(&c.params).map_err(|e| core_to_config("problem.params", e))?;
    let actions = models[0].actions().as_slice().map_or(0, <[SdaAction]>::len);
    Ok(ProblemFacts {
        hypotheses: models.len(),
        actions,
        horizon: c.params.horizon_steps,
    })
}

/// SDA's decision rule lives in its params too: the config's `decision` must agree.
pub fn check_decision(problem: &ProblemConfig, eps: f64, tau: usize) -> Result<(), ConfigError> {
    if let ProblemConfig::Sda(c) = problem {
        let p_eps = 1.0 - c.params.decision_probability;
        if (p_eps - eps).abs() > 1e-9 {
            return Err(ConfigError::new(
                "decision.eps",
                eps,
                format!("must equal 1 - problem.params.decision_probability = {p_eps}"),
            ));
        }
        let steps = c.params.deadline_step();
        if steps != tau {
            return Err(ConfigError::new(
                "decision.tau",
                tau,
                format!("must equal the steps within problem.params.decision_deadline_s ({steps})"),
            ));
        }
    }
    Ok(())
}

struct SdaHooks<'a>(&'a Sda);

impl EpisodeHooks<SdaAction, SdaObservation> for SdaHooks<'_> {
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
    fn plan_change(&self, t: usize, a: &SdaAction) -> Option<bool> {
        Some(self.0.changes_plan(t, a))
    }
}

struct VdpHooks;

impl EpisodeHooks<usize, VdpObservation> for VdpHooks {
    fn action_label(&self, a: &usize) -> String {
        a.to_string()
    }
    fn observation_summary(&self, o: &VdpObservation) -> serde_json::Value {
        serde_json::json!({ "detected": o.detected, "ranges": o.ranges })
    }
}

/// Whether the configured particle filters share random numbers across hypotheses.
fn common_random_numbers(b: &BeliefConfig) -> bool {
    matches!(
        b,
        BeliefConfig::ParticleFilter {
            common_random_numbers: true,
            ..
        }
    )
}

/// Whether the configured particle filter is factored (one particle set per state factor).
fn factored(b: &BeliefConfig) -> bool {
    matches!(b, BeliefConfig::ParticleFilter { factored: true, .. })
}

fn particle_config(b: &BeliefConfig) -> mdh_core::Result<ParticleFilterConfig> {
    match b {
        BeliefConfig::ParticleFilter {
            particles,
            resample_threshold,
            ..
        } => Ok(ParticleFilterConfig {
            particles: *particles,
            resample_threshold: *resample_threshold,
        }),
        other => Err(mdh_core::Error::invalid(
            "belief.type",
            belief_name(other),
            "a particle filter is needed",
        )),
    }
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
            Ok(episode(
                &bmdp,
                &spec.config.planner,
                &ToyHooks,
                setup,
                trace,
            )?)
        }
        ProblemConfig::Vdptrack(c) => {
            let models = VdpTrack::hypotheses(&c.params, &c.ooi_mus)?;
            let pf = particle_config(&spec.config.belief)?;
            let crn = common_random_numbers(&spec.config.belief);
            let (prior, planner) = (spec.prior.clone(), &spec.config.planner);
            if factored(&spec.config.belief) {
                let bmdp = mm_factored_pf(models, pf, prior, reward)?;
                let bmdp = bmdp.with_common_random_numbers(crn);
                Ok(episode(&bmdp, planner, &VdpHooks, setup, trace)?)
            } else {
                let bmdp = mm_pf(models, pf, prior, reward)?.with_common_random_numbers(crn);
                Ok(episode(&bmdp, planner, &VdpHooks, setup, trace)?)
            }
        }
        ProblemConfig::Sda(c) => {
            let models = Sda::hypotheses(&c.params)?;
            let hooks_model = models[0].clone();
            let hooks = SdaHooks(&hooks_model);
            match &spec.config.belief {
                BeliefConfig::Ukf { alpha, beta, kappa } => {
                    let cfg = UkfConfig {
                        alpha: *alpha,
                        beta: *beta,
                        kappa: *kappa,
                    };
                    let bmdp = gm_ukf::<Sda, 6, 3>(models, cfg, spec.prior.clone(), reward)?;
                    Ok(episode(&bmdp, &spec.config.planner, &hooks, setup, trace)?)
                }
                other => {
                    let pf = particle_config(other)?;
                    let bmdp = mm_pf(models, pf, spec.prior.clone(), reward)?
                        .with_common_random_numbers(common_random_numbers(other));
                    Ok(episode(&bmdp, &spec.config.planner, &hooks, setup, trace)?)
                }
            }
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
        PlannerConfig::Random => {
            run_episode(bmdp, &mut RandomPlanner::new(bmdp), hooks, setup, obs)?
        }
        PlannerConfig::Fixed { action } => {
            let a = nth_action(bmdp.updaters()[0].model(), *action)?;
            run_episode(bmdp, &mut FixedPlanner::new(a), hooks, setup, obs)?
        }
        PlannerConfig::Dpw(o) => {
            let cfg = DpwConfig {
                tree_queries: o.tree_queries as u64,
                max_time: o.max_time_s.map(Duration::from_secs_f64),
                depth: o.depth,
                exploration_constant: o.exploration_constant,
                k_action: o.k_action,
                alpha_action: o.alpha_action,
                k_state: o.k_state,
                alpha_state: o.alpha_state,
                enable_action_pw: o.enable_action_pw,
                init_q: o.init_q,
                init_n: o.init_n,
                keep_tree: false,
            };
            match &o.rollout {
                RolloutConfig::Random => {
                    let mut p = Dpw::new(bmdp, cfg, StateRollout(RandomPolicy))?;
                    run_episode(bmdp, &mut p, hooks, setup, obs)?
                }
                RolloutConfig::Fixed { action } => {
                    let a = nth_action(bmdp.updaters()[0].model(), *action)?;
                    let mut p = Dpw::new(bmdp, cfg, StateRollout(FixedPolicy(a)))?;
                    run_episode(bmdp, &mut p, hooks, setup, obs)?
                }
                RolloutConfig::Constant { value } => {
                    let mut p = Dpw::new(bmdp, cfg, ConstantValue(*value))?;
                    run_episode(bmdp, &mut p, hooks, setup, obs)?
                }
            }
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
