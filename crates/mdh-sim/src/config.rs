//! Experiment configs: raw JSON (serde, unknown fields rejected) -> validated [`Spec`].
//!
//! Every check runs before any episode starts, and every failure is a [`ConfigError`] naming the
//! field (as a path such as `sweep[1].weights[0]`), the offending value and what is allowed.
//! The schema is documented in `docs/configs.md`.

use crate::problems::ProblemConfig;
use mdh_core::{DecisionRule, HypothesisReward, HypothesisRewardKind};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::fmt;

/// A config value that is wrong, with the field path, the value and what is allowed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("config field `{field}` = {value}: {reason}")]
pub struct ConfigError {
    /// Path of the field, e.g. `planner.tree_queries`.
    pub field: String,
    /// The offending value, as written (or a short description).
    pub value: String,
    /// What is allowed.
    pub reason: String,
}

impl ConfigError {
    /// Builds an error for `field` with `value` and the allowed range `reason`.
    pub fn new(
        field: impl Into<String>,
        value: impl fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        Self {
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// Who the true hypothesis of an episode is: an index, or `"prior"` (drawn per run from the prior
/// with the run's seed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum TrueHypothesis {
    /// A fixed hypothesis index.
    Index(usize),
    /// A rule by name; only `"prior"` is allowed.
    Rule(String),
}

impl Default for TrueHypothesis {
    fn default() -> Self {
        Self::Rule("prior".into())
    }
}

/// The belief updater of every hypothesis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum BeliefConfig {
    /// A bootstrap particle filter per hypothesis (MM-PF).
    ParticleFilter {
        /// Particles per hypothesis.
        particles: usize,
        /// Resample when the normalised effective sample size falls below this (in [0, 1]).
        #[serde(default = "default_resample_threshold")]
        resample_threshold: f64,
        /// Run every hypothesis' filter on the same random numbers (common random numbers; see
        /// `MdhBmdp::with_common_random_numbers`). Default false: independent filters, as in the
        /// paper.
        /// (Not serialised when false, so configs without it keep their hash.)
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        common_random_numbers: bool,
        /// One particle set per independent factor of the state (`mdh_belief::
        /// FactoredParticleFilter`; `particles` is then per factor) instead of one over the joint
        /// state. Only for problems with a factored model (vdptrack: one factor per object).
        /// Default false: the joint filter, as in the paper. (Not serialised when false.)
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        factored: bool,
    },
    /// An unscented Kalman filter per hypothesis (GM-UKF), scaled sigma points.
    Ukf {
        /// Sigma-point spread `alpha` in (0, 1].
        alpha: f64,
        /// Prior-knowledge parameter `beta` (2 is optimal for Gaussians), `>= 0`.
        beta: f64,
        /// Secondary scaling `kappa`.
        kappa: f64,
    },
    /// The problem's exact updater (only the toy problem has one).
    Exact,
}

fn default_resample_threshold() -> f64 {
    0.5
}

/// The decision rule: decide once `max b_H >= 1 - eps`; in time when at a step `t <= tau`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DecisionConfig {
    /// Allowed error `eps` in (0, 1).
    pub eps: f64,
    /// Deadline `tau` in steps, `>= 1`.
    pub tau: usize,
}

/// One entry of the sweep: a hypothesis reward kind and its weights (one sweep point per weight).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepEntry {
    /// `"none"`, `"entropy"` (negative entropy) or `"resolution_time"`.
    pub reward: String,
    /// The weights `w` (finite, `>= 0`); omit for `"none"`.
    #[serde(default)]
    pub weights: Vec<f64>,
}

/// The leaf value estimate of the tree search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum RolloutConfig {
    /// Roll out the sampled hypothesis' POMDP from a sampled state with uniformly random actions.
    Random,
    /// Roll out always taking the action with this index.
    Fixed {
        /// Index into the problem's action list.
        action: usize,
    },
    /// A constant leaf value.
    Constant {
        /// The value.
        value: f64,
    },
}

/// DPW (PFT-DPW) options; names and defaults as MCTS.jl's `DPWSolver`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DpwOptions {
    /// Tree queries per planning call, `>= 1`.
    pub tree_queries: usize,
    /// Optional wall-clock limit per call in seconds (makes results timing-dependent).
    pub max_time_s: Option<f64>,
    /// Search depth, `>= 1`.
    pub depth: usize,
    /// UCB exploration constant `c >= 0`.
    pub exploration_constant: f64,
    /// Action widening `k_action > 0`.
    pub k_action: f64,
    /// Action widening exponent in [0, 1].
    pub alpha_action: f64,
    /// State widening `k_state > 0`.
    pub k_state: f64,
    /// State widening exponent in [0, 1].
    pub alpha_state: f64,
    /// Progressive widening of actions (off for finite action sets).
    pub enable_action_pw: bool,
    /// Initial `Q` of a new action node.
    pub init_q: f64,
    /// Initial `N` of a new action node.
    pub init_n: u64,
    /// Reuse the subtree under the real action and observation.
    pub keep_tree: bool,
    /// Leaf value estimate.
    pub rollout: RolloutConfig,
}

impl Default for DpwOptions {
    fn default() -> Self {
        Self {
            tree_queries: 1000,
            max_time_s: None,
            depth: 10,
            exploration_constant: 1.0,
            k_action: 10.0,
            alpha_action: 0.5,
            k_state: 10.0,
            alpha_state: 0.5,
            enable_action_pw: false,
            init_q: 0.0,
            init_n: 0,
            keep_tree: false,
            rollout: RolloutConfig::Random,
        }
    }
}

/// The planner used in the loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum PlannerConfig {
    /// DPW sparse tree search on the MDH-BMDP (PFT-DPW).
    Dpw(DpwOptions),
    /// Uniformly random actions (a baseline).
    Random,
    /// Always the action with this index (a baseline).
    Fixed {
        /// Index into the problem's action list.
        action: usize,
    },
}

/// The whole experiment, as written in a config file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Name of the experiment (letters, digits, `-`, `_`, `.`).
    pub name: String,
    /// The problem and its parameters (including the hypotheses).
    pub problem: ProblemConfig,
    /// Prior over hypotheses (default uniform).
    #[serde(default)]
    pub prior: Option<Vec<f64>>,
    /// The true hypothesis rule (default `"prior"`).
    #[serde(default)]
    pub true_hypothesis: TrueHypothesis,
    /// The belief updater.
    pub belief: BeliefConfig,
    /// The decision rule.
    pub decision: DecisionConfig,
    /// The sweep: hypothesis rewards and weights.
    pub sweep: Vec<SweepEntry>,
    /// The planner.
    pub planner: PlannerConfig,
    /// Runs (episodes) per sweep point, `>= 1`.
    pub runs: usize,
    /// Master seed.
    pub seed: u64,
    /// Step limit per episode (default: until the problem's terminal state).
    #[serde(default)]
    pub max_steps: Option<usize>,
    /// Output folder (relative paths are relative to the working directory).
    pub output: String,
    /// Whether `runs.jsonl` holds each run's per-step trace (default true).
    #[serde(default = "yes")]
    pub record_trace: bool,
}

fn yes() -> bool {
    true
}

/// The names of the top-level fields, in order.
pub const FIELDS: &[&str] = &[
    "name",
    "problem",
    "prior",
    "true_hypothesis",
    "belief",
    "decision",
    "sweep",
    "planner",
    "runs",
    "seed",
    "max_steps",
    "output",
    "record_trace",
];

/// One point of the sweep: a hypothesis reward with its weight.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepPoint {
    /// Position in the sweep (its seed coordinate).
    pub index: usize,
    /// The reward kind's config name (`none`, `entropy`, `resolution_time`).
    pub reward: String,
    /// The weight `w` (0 for `none`).
    pub weight: f64,
    /// The hypothesis reward built from it.
    pub hypothesis_reward: HypothesisReward,
}

impl SweepPoint {
    /// A label such as `resolution_time w=50`.
    pub fn label(&self) -> String {
        point_label(&self.reward, self.weight)
    }
}

/// The label of a sweep point.
pub fn point_label(reward: &str, weight: f64) -> String {
    if reward == "none" {
        "none".into()
    } else {
        format!("{reward} w={weight}")
    }
}

/// A validated experiment: the config plus what was derived from it.
#[derive(Debug, Clone)]
pub struct Spec {
    /// The config (with defaults filled in).
    pub config: Config,
    /// Number of hypotheses.
    pub hypotheses: usize,
    /// The prior over hypotheses.
    pub prior: Vec<f64>,
    /// The fixed true hypothesis, or `None` to draw it per run.
    pub true_hypothesis: Option<usize>,
    /// The decision rule.
    pub rule: DecisionRule,
    /// The sweep points, in order.
    pub points: Vec<SweepPoint>,
    /// Step limit per episode.
    pub max_steps: usize,
    /// Hash of the config without its output folder (identifies runs in `runs.jsonl`).
    pub hash: String,
}

fn field<T: DeserializeOwned>(
    map: &mut serde_json::Map<String, serde_json::Value>,
    key: &str,
) -> Result<Option<T>, ConfigError> {
    match map.remove(key) {
        None | Some(serde_json::Value::Null) => Ok(None),
        Some(v) => {
            let shown = short(&v);
            serde_json::from_value(v)
                .map(Some)
                .map_err(|e| ConfigError::new(key, shown, e.to_string()))
        }
    }
}

fn short(v: &serde_json::Value) -> String {
    let s = v.to_string();
    if s.len() > 60 {
        let cut: String = s.chars().take(57).collect();
        format!("{cut}...")
    } else {
        s
    }
}

fn required<T>(v: Option<T>, key: &str, what: &str) -> Result<T, ConfigError> {
    v.ok_or_else(|| ConfigError::new(key, "missing", format!("required: {what}")))
}

impl Config {
    /// Parses a config from JSON text. Unknown fields are rejected; type errors name their
    /// top-level field. Call [`Config::validate`] for the value checks.
    pub fn from_json(text: &str) -> Result<Self, ConfigError> {
        let v: serde_json::Value = serde_json::from_str(text)
            .map_err(|e| ConfigError::new("(file)", "", format!("not valid JSON: {e}")))?;
        let serde_json::Value::Object(mut map) = v else {
            return Err(ConfigError::new(
                "(file)",
                short(&v),
                "must be a JSON object",
            ));
        };
        if let Some(k) = map.keys().find(|k| !FIELDS.contains(&k.as_str())) {
            return Err(ConfigError::new(
                k.clone(),
                short(&map[k]),
                format!("unknown field; allowed: {}", FIELDS.join(", ")),
            ));
        }
        let m = &mut map;
        Ok(Self {
            name: required(field(m, "name")?, "name", "a name for the experiment")?,
            problem: required(
                field(m, "problem")?,
                "problem",
                "the problem and its parameters",
            )?,
            prior: field(m, "prior")?,
            true_hypothesis: field(m, "true_hypothesis")?.unwrap_or_default(),
            belief: required(field(m, "belief")?, "belief", "the belief updater")?,
            decision: required(
                field(m, "decision")?,
                "decision",
                "{\"eps\": .., \"tau\": ..}",
            )?,
            sweep: required(field(m, "sweep")?, "sweep", "a list of hypothesis rewards")?,
            planner: required(field(m, "planner")?, "planner", "the planner")?,
            runs: required(field(m, "runs")?, "runs", "runs per sweep point")?,
            seed: required(field(m, "seed")?, "seed", "the master seed")?,
            max_steps: field(m, "max_steps")?,
            output: required(field(m, "output")?, "output", "the output folder")?,
            record_trace: field(m, "record_trace")?.unwrap_or(true),
        })
    }

    /// Reads and parses a config file.
    pub fn from_file(path: &std::path::Path) -> Result<Self, crate::SimError> {
        let text = std::fs::read_to_string(path).map_err(|e| crate::SimError::io(path, e))?;
        Ok(Self::from_json(&text)?)
    }

    /// Checks every value and derives the [`Spec`].
    pub fn validate(self) -> Result<Spec, ConfigError> {
        let c = &self;
        if c.name.is_empty()
            || !c
                .name
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || "-_.".contains(ch))
        {
            return Err(ConfigError::new(
                "name",
                format!("{:?}", c.name),
                "must be non-empty and use only letters, digits, '-', '_', '.'",
            ));
        }
        let facts = c.problem.validate()?;
        let n = facts.hypotheses;
        c.problem.check_belief(&c.belief)?;
        check_belief(&c.belief)?;

        let prior = match &c.prior {
            None => vec![1.0 / n as f64; n],
            Some(p) => {
                if p.len() != n {
                    return Err(ConfigError::new(
                        "prior",
                        format!("{p:?}"),
                        format!("needs one probability per hypothesis ({n})"),
                    ));
                }
                if let Some((i, x)) = p
                    .iter()
                    .enumerate()
                    .find(|(_, x)| !(x.is_finite() && **x >= 0.0))
                {
                    return Err(ConfigError::new(
                        format!("prior[{i}]"),
                        x,
                        "must be finite and >= 0",
                    ));
                }
                let sum: f64 = p.iter().sum();
                if (sum - 1.0).abs() > 1e-9 {
                    return Err(ConfigError::new(
                        "prior",
                        format!("{p:?}"),
                        format!("must sum to 1 within 1e-9 (sums to {sum})"),
                    ));
                }
                p.clone()
            }
        };
        let true_hypothesis = match &c.true_hypothesis {
            TrueHypothesis::Index(i) if *i < n => Some(*i),
            TrueHypothesis::Index(i) => {
                return Err(ConfigError::new(
                    "true_hypothesis",
                    i,
                    format!("must be a hypothesis index below {n}, or \"prior\""),
                ));
            }
            TrueHypothesis::Rule(r) if r == "prior" => None,
            TrueHypothesis::Rule(r) => {
                return Err(ConfigError::new(
                    "true_hypothesis",
                    format!("{r:?}"),
                    format!("must be \"prior\" or a hypothesis index below {n}"),
                ));
            }
        };
        let rule = DecisionRule::new(c.decision.eps, c.decision.tau).map_err(|e| {
            match mdh_core::Error::from(e) {
                mdh_core::Error::InvalidParameter {
                    field,
                    value,
                    reason,
                } => ConfigError::new(format!("decision.{field}"), value, reason),
                other => ConfigError::new("decision", "", other.to_string()),
            }
        })?;

        crate::problems::check_decision(&c.problem, c.decision.eps, c.decision.tau)?;
        if c.sweep.is_empty() {
            return Err(ConfigError::new("sweep", "[]", "needs at least one entry"));
        }
        let mut points = Vec::new();
        for (i, e) in c.sweep.iter().enumerate() {
            let kind = match e.reward.as_str() {
                "none" => HypothesisRewardKind::None,
                "entropy" => HypothesisRewardKind::NegativeEntropy,
                "resolution_time" => HypothesisRewardKind::ResolutionTime,
                other => {
                    return Err(ConfigError::new(
                        format!("sweep[{i}].reward"),
                        format!("{other:?}"),
                        "must be \"none\", \"entropy\" or \"resolution_time\"",
                    ));
                }
            };
            let weights = if kind == HypothesisRewardKind::None {
                if e.weights.iter().any(|w| *w != 0.0) {
                    return Err(ConfigError::new(
                        format!("sweep[{i}].weights"),
                        format!("{:?}", e.weights),
                        "reward \"none\" takes no weights (omit the field)",
                    ));
                }
                vec![0.0]
            } else {
                if e.weights.is_empty() {
                    return Err(ConfigError::new(
                        format!("sweep[{i}].weights"),
                        "[]",
                        "needs at least one weight w",
                    ));
                }
                e.weights.clone()
            };
            for (j, w) in weights.iter().enumerate() {
                if !(w.is_finite() && *w >= 0.0) {
                    return Err(ConfigError::new(
                        format!("sweep[{i}].weights[{j}]"),
                        w,
                        "must be finite and >= 0",
                    ));
                }
                let hypothesis_reward = HypothesisReward::new(kind, *w, rule).map_err(|e| {
                    ConfigError::new(format!("sweep[{i}].weights[{j}]"), w, e.to_string())
                })?;
                let index = points.len();
                let p = SweepPoint {
                    index,
                    reward: e.reward.clone(),
                    weight: *w,
                    hypothesis_reward,
                };
                if points
                    .iter()
                    .any(|q: &SweepPoint| q.reward == p.reward && q.weight == p.weight)
                {
                    return Err(ConfigError::new(
                        format!("sweep[{i}].weights[{j}]"),
                        w,
                        format!("duplicate sweep point {}", p.label()),
                    ));
                }
                points.push(p);
            }
        }
        check_planner(&c.planner, facts.actions)?;
        if c.runs < 1 {
            return Err(ConfigError::new("runs", c.runs, "must be at least 1"));
        }
        let max_steps = match c.max_steps {
            Some(0) => {
                return Err(ConfigError::new(
                    "max_steps",
                    0,
                    "must be at least 1 (or omitted)",
                ));
            }
            Some(m) => m,
            None => facts.horizon,
        };
        if c.output.trim().is_empty() {
            return Err(ConfigError::new("output", "\"\"", "must name a folder"));
        }
        let hash = config_hash(c);
        Ok(Spec {
            config: self.clone(),
            hypotheses: n,
            prior,
            true_hypothesis,
            rule,
            points,
            max_steps,
            hash,
        })
    }
}

/// What the config layer needs to know about a problem after validating its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProblemFacts {
    /// Number of hypotheses.
    pub hypotheses: usize,
    /// Number of (finite) actions.
    pub actions: usize,
    /// Steps until the problem is terminal (the default step limit).
    pub horizon: usize,
}

fn check_belief(b: &BeliefConfig) -> Result<(), ConfigError> {
    match b {
        BeliefConfig::ParticleFilter {
            particles,
            resample_threshold,
            ..
        } => {
            if *particles < 1 {
                return Err(ConfigError::new(
                    "belief.particles",
                    particles,
                    "must be at least 1",
                ));
            }
            if !(0.0..=1.0).contains(resample_threshold) {
                return Err(ConfigError::new(
                    "belief.resample_threshold",
                    resample_threshold,
                    "must lie in [0, 1] (fraction of the particle count)",
                ));
            }
        }
        BeliefConfig::Ukf { alpha, beta, kappa } => {
            if !(*alpha > 0.0 && *alpha <= 1.0) {
                return Err(ConfigError::new(
                    "belief.alpha",
                    alpha,
                    "must lie in (0, 1]",
                ));
            }
            if !(beta.is_finite() && *beta >= 0.0) {
                return Err(ConfigError::new(
                    "belief.beta",
                    beta,
                    "must be finite and >= 0",
                ));
            }
            if !kappa.is_finite() {
                return Err(ConfigError::new("belief.kappa", kappa, "must be finite"));
            }
        }
        BeliefConfig::Exact => {}
    }
    Ok(())
}

fn check_rollout(r: &RolloutConfig, actions: usize) -> Result<(), ConfigError> {
    match r {
        RolloutConfig::Fixed { action } if *action >= actions => Err(ConfigError::new(
            "planner.rollout.action",
            action,
            format!("must be an action index below {actions}"),
        )),
        RolloutConfig::Constant { value } if !value.is_finite() => Err(ConfigError::new(
            "planner.rollout.value",
            value,
            "must be finite",
        )),
        _ => Ok(()),
    }
}

fn check_planner(p: &PlannerConfig, actions: usize) -> Result<(), ConfigError> {
    match p {
        PlannerConfig::Random => Ok(()),
        PlannerConfig::Fixed { action } if *action >= actions => Err(ConfigError::new(
            "planner.action",
            action,
            format!("must be an action index below {actions}"),
        )),
        PlannerConfig::Fixed { .. } => Ok(()),
        PlannerConfig::Dpw(o) => {
            let pos = |f: &str, x: f64| {
                if x.is_finite() && x > 0.0 {
                    Ok(())
                } else {
                    Err(ConfigError::new(
                        format!("planner.{f}"),
                        x,
                        "must be finite and > 0",
                    ))
                }
            };
            let unit = |f: &str, x: f64| {
                if (0.0..=1.0).contains(&x) {
                    Ok(())
                } else {
                    Err(ConfigError::new(
                        format!("planner.{f}"),
                        x,
                        "must lie in [0, 1]",
                    ))
                }
            };
            if o.tree_queries < 1 {
                return Err(ConfigError::new(
                    "planner.tree_queries",
                    o.tree_queries,
                    "must be at least 1",
                ));
            }
            if let Some(t) = o.max_time_s {
                pos("max_time_s", t)?;
            }
            if o.depth < 1 {
                return Err(ConfigError::new(
                    "planner.depth",
                    o.depth,
                    "must be at least 1",
                ));
            }
            if !(o.exploration_constant.is_finite() && o.exploration_constant >= 0.0) {
                return Err(ConfigError::new(
                    "planner.exploration_constant",
                    o.exploration_constant,
                    "must be finite and >= 0",
                ));
            }
            pos("k_action", o.k_action)?;
            unit("alpha_action", o.alpha_action)?;
            pos("k_state", o.k_state)?;
            unit("alpha_state", o.alpha_state)?;
            if !o.init_q.is_finite() {
                return Err(ConfigError::new(
                    "planner.init_q",
                    o.init_q,
                    "must be finite",
                ));
            }
            if o.keep_tree {
                return Err(ConfigError::new(
                    "planner.keep_tree",
                    true,
                    "tree reuse is not wired into the loop (with continuous observations the real \
                     next belief never matches a tree child); use false",
                ));
            }
            if o.tree_queries >= (1 << 30) {
                return Err(ConfigError::new(
                    "planner.tree_queries",
                    o.tree_queries,
                    "must be below 2^30",
                ));
            }
            check_rollout(&o.rollout, actions)
        }
    }
}

/// FNV-1a (64 bit) of the config's JSON without its output folder and run count: two configs with
/// the same hash produce the same run for the same (point, run), so a folder can be grown by
/// raising `runs`.
pub fn config_hash(c: &Config) -> String {
    let mut c = c.clone();
    c.output.clear();
    c.runs = 0;
    let text = serde_json::to_string(&c).unwrap_or_default();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}
