//! Experiment configs: raw JSON (serde, unknown fields rejected) -> validated [`Spec`].
//!
//! Every check runs before any episode starts, and every failure is a [`ConfigError`] naming the
//! field (as a path such as `sweep[1].weights[0]`), the offending value and what is allowed.
//! The schema is documented in `docs/configs.md`.

use crate::problem::{Registry, ResolvedProblem};
use mdh_belief::{ParticleFilterConfig, UkfConfig};
use mdh_core::{DecisionRule, HypothesisReward, HypothesisRewardKind};
use mdh_planner::{DpwConfig, MdhPomcpowConfig};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::sync::Arc;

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

    /// A library error under the config path `prefix`: an invalid parameter `f` becomes the
    /// field `prefix.f`; any other error is reported at `prefix`.
    pub fn from_core(prefix: impl Into<String>, e: mdh_core::Error) -> Self {
        let prefix = prefix.into();
        match e {
            mdh_core::Error::InvalidParameter {
                field,
                value,
                reason,
            } => Self::new(format!("{prefix}.{field}"), value, reason),
            other => Self::new(prefix, "", other.to_string()),
        }
    }
}

/// Who the true hypothesis of an episode is: an index, or `"prior"` (drawn per run from the prior
/// with the run's seed). In JSON a number or the string `"prior"`; anything else is an error
/// saying so.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TrueHypothesis {
    /// A fixed hypothesis index (checked against the number of hypotheses by validation).
    Index(usize),
    /// Drawn per run from the prior.
    #[default]
    Prior,
}

impl Serialize for TrueHypothesis {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::Index(i) => s.serialize_u64(*i as u64),
            Self::Prior => s.serialize_str("prior"),
        }
    }
}

impl<'de> Deserialize<'de> for TrueHypothesis {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error as _;
        match serde_json::Value::deserialize(d)? {
            serde_json::Value::String(r) if r == "prior" => Ok(Self::Prior),
            serde_json::Value::Number(n) if n.as_u64().is_some() => n
                .as_u64()
                .and_then(|i| usize::try_from(i).ok())
                .map(Self::Index)
                .ok_or_else(|| D::Error::custom(format!("{n} is too large an index"))),
            other => Err(D::Error::custom(format!(
                "{} is neither \"prior\" nor a hypothesis index (a number >= 0)",
                short(&other)
            ))),
        }
    }
}

/// The belief updater of every hypothesis (tagged by `type`; unknown fields are rejected at
/// every level).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum BeliefConfig {
    /// A bootstrap particle filter per hypothesis (MM-PF).
    ParticleFilter(ParticleFilterOptions),
    /// An unscented Kalman filter per hypothesis (GM-UKF), scaled sigma points.
    Ukf(UkfConfig),
    /// The problem's own exact updater (a problem declares it in [`crate::Beliefs::exact`]).
    Exact {},
}

impl BeliefConfig {
    /// The kind of belief this config asks for.
    pub fn kind(&self) -> BeliefKind {
        match self {
            Self::ParticleFilter(o) if o.factored => BeliefKind::FactoredParticleFilter,
            Self::ParticleFilter(_) => BeliefKind::ParticleFilter,
            Self::Ukf(_) => BeliefKind::Ukf,
            Self::Exact {} => BeliefKind::Exact,
        }
    }
}

/// The kinds of belief a problem can support (see [`crate::Beliefs`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum BeliefKind {
    /// `{"type": "particle_filter"}`: one particle set over the whole state per hypothesis.
    ParticleFilter,
    /// `{"type": "particle_filter", "factored": true}`: one particle set per state factor.
    FactoredParticleFilter,
    /// `{"type": "ukf"}`: a UKF per hypothesis.
    Ukf,
    /// `{"type": "exact"}`: the problem's exact updater.
    Exact,
}

impl fmt::Display for BeliefKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::ParticleFilter => "\"particle_filter\"",
            Self::FactoredParticleFilter => "\"particle_filter\" with \"factored\": true",
            Self::Ukf => "\"ukf\"",
            Self::Exact => "\"exact\"",
        })
    }
}

/// The particle filter options: the filter's own config (`mdh_belief::ParticleFilterConfig`:
/// `particles`, `resample_threshold`) and the multiple-model options.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ParticleFilterOptions {
    /// Particles per hypothesis (per factor when factored) and the resampling threshold.
    #[serde(flatten)]
    pub filter: ParticleFilterConfig,
    /// Run every hypothesis' filter on the same random numbers (common random numbers; see
    /// `MdhBmdp::with_common_random_numbers`). Default false: independent filters, as in the
    /// paper. (Not serialised when false, so configs without it keep their hash.)
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub common_random_numbers: bool,
    /// One particle set per independent factor of the state (`mdh_belief::
    /// FactoredParticleFilter`; `particles` is then per factor) instead of one over the joint
    /// state. Only for problems with a factored model. Default false: the joint filter, as in
    /// the paper. (Not serialised when false.)
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub factored: bool,
    /// Particles per hypothesis (per factor when factored) that the planner's belief nodes
    /// carry: PFT-DPW's in-tree particle budget. At every plan step the root is reduced
    /// deterministically from the real belief (`mdh_core::ReduceBelief`), and the real belief
    /// keeps `particles`. In `1..=particles`; default: the same as the real belief (no
    /// reduction, the paper's setting). (Not serialised when absent.)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tree_particles: Option<usize>,
}

/// Takes the multiple-model fields out of the object and hands the rest to
/// `ParticleFilterConfig`, which rejects unknown fields (serde's `flatten` cannot).
impl<'de> Deserialize<'de> for ParticleFilterOptions {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error as _;
        let mut map = serde_json::Map::deserialize(d)?;
        let mut flag = |key: &str| -> Result<bool, D::Error> {
            match map.remove(key) {
                None => Ok(false),
                Some(v) => {
                    bool::deserialize(v).map_err(|e| D::Error::custom(format!("{key}: {e}")))
                }
            }
        };
        let common_random_numbers = flag("common_random_numbers")?;
        let factored = flag("factored")?;
        let tree_particles = match map.remove("tree_particles") {
            None => None,
            Some(v) => Some(
                usize::deserialize(v)
                    .map_err(|e| D::Error::custom(format!("tree_particles: {e}")))?,
            ),
        };
        let filter = ParticleFilterConfig::deserialize(serde_json::Value::Object(map))
            .map_err(D::Error::custom)?;
        Ok(Self {
            filter,
            common_random_numbers,
            factored,
            tree_particles,
        })
    }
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
    /// `"none"`, `"entropy"` (negative entropy) or `"resolution_time"` (checked by
    /// [`Config::validate`], which names the entry).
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
    Random {},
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

impl Default for RolloutConfig {
    fn default() -> Self {
        Self::Random {}
    }
}

/// A tree search's options: the planner's own config (`mdh_planner::DpwConfig`, named as
/// MCTS.jl's `DPWSolver`, or `mdh_planner::MdhPomcpowConfig`, named as POMCPOW.jl's
/// `POMCPOWSolver`) and the leaf value estimate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SearchOptions<C> {
    /// The search options.
    #[serde(flatten)]
    pub search: C,
    /// Leaf value estimate (default a random rollout).
    pub rollout: RolloutConfig,
}

/// DPW's options in a config.
pub type DpwOptions = SearchOptions<DpwConfig>;

/// The POMCPOW-style planner's options in a config.
pub type PomcpowOptions = SearchOptions<MdhPomcpowConfig>;

/// Takes `rollout` out of the object and hands the rest to the planner's config, which rejects
/// unknown fields (serde's `flatten` cannot).
impl<'de, C: DeserializeOwned> Deserialize<'de> for SearchOptions<C> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error as _;
        let mut map = serde_json::Map::deserialize(d)?;
        let rollout = match map.remove("rollout") {
            None => RolloutConfig::default(),
            Some(v) => RolloutConfig::deserialize(v)
                .map_err(|e| D::Error::custom(format!("rollout: {e}")))?,
        };
        let search = C::deserialize(serde_json::Value::Object(map)).map_err(D::Error::custom)?;
        Ok(Self { search, rollout })
    }
}

/// The planner used in the loop (tagged by `type`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum PlannerConfig {
    /// DPW sparse tree search on the MDH-BMDP (PFT-DPW).
    Dpw(DpwOptions),
    /// POMCPOW-style search over `(hypothesis, state)` particles (`mdh_planner::MdhPomcpow`):
    /// node beliefs and hypothesis rewards from the tree's own particles.
    Pomcpow(PomcpowOptions),
    /// Uniformly random actions (a baseline).
    Random {},
    /// Always the action with this index (a baseline).
    Fixed {
        /// Index into the problem's action list.
        action: usize,
    },
}

/// The problem of an experiment: `type` names a registered [`crate::Problem`], the other fields
/// are its parameters (parsed and checked by the problem's adapter in [`Config::validate`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ProblemConfig {
    /// The problem's name (`problem.type`).
    pub kind: String,
    /// The problem's parameters: every field of the `problem` object but `type`.
    pub params: serde_json::Map<String, serde_json::Value>,
}

impl Serialize for ProblemConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(self.params.len() + 1))?;
        m.serialize_entry("type", &self.kind)?;
        for (k, v) in &self.params {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

impl<'de> Deserialize<'de> for ProblemConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error as _;
        let mut params = serde_json::Map::deserialize(d)?;
        match params.shift_remove("type") {
            Some(serde_json::Value::String(kind)) => Ok(Self { kind, params }),
            Some(other) => Err(D::Error::custom(format!(
                "`type` must be a problem name, not {other}"
            ))),
            None => Err(D::Error::custom("missing `type`: the problem's name")),
        }
    }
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
    /// The hypothesis reward kind.
    pub reward: HypothesisRewardKind,
    /// The weight `w` (0 for `none`).
    pub weight: f64,
    /// The hypothesis reward built from it.
    pub hypothesis_reward: HypothesisReward,
}

impl SweepPoint {
    /// A label such as `resolution_time w=50`.
    pub fn label(&self) -> String {
        point_label(self.reward, self.weight)
    }
}

/// The label of a sweep point: `none`, or the reward's name and its weight.
pub fn point_label(reward: HypothesisRewardKind, weight: f64) -> String {
    if reward == HypothesisRewardKind::None {
        "none".into()
    } else {
        format!("{reward} w={weight}")
    }
}

/// A validated experiment: what was derived from the config, resolved once.
///
/// The run path reads only these typed fields; `config` (with defaults filled in and the
/// problem's parameters as its adapter serialises them) is kept to write `config.json` and to
/// compute the hash.
#[derive(Clone)]
pub struct Spec {
    /// The resolved config (for `config.json` and the hash).
    pub config: Config,
    /// The problem, its parameters parsed and checked by its adapter.
    pub problem: Arc<dyn ResolvedProblem>,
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
    /// Hash of the config without its output folder and run count (identifies runs in
    /// `runs.jsonl`).
    pub hash: String,
}

impl fmt::Debug for Spec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Spec")
            .field("name", &self.config.name)
            .field("problem", &self.problem.name())
            .field("points", &self.points.len())
            .field("runs", &self.config.runs)
            .field("hash", &self.hash)
            .finish()
    }
}

impl Spec {
    /// The experiment's name.
    pub fn name(&self) -> &str {
        &self.config.name
    }

    /// Runs per sweep point.
    pub fn runs(&self) -> usize {
        self.config.runs
    }

    /// Every (point, run) unit, in order.
    pub fn units(&self) -> Vec<mdh_sim::Unit> {
        mdh_sim::runner::all_units(self.points.len(), self.config.runs)
    }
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

pub(crate) fn short(v: &serde_json::Value) -> String {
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

/// Walks a JSON document and fails at the first object that holds a key twice, naming the key by
/// its path (`decision.eps`, `sweep[1].weights`): a plain parse would keep the last value
/// silently.
struct UniqueKeys<'a>(&'a str);

/// The path of a child of the node at `parent`: `parent.key`, or `key` at the top.
fn child_path(parent: &str, key: &str) -> String {
    if parent.is_empty() {
        key.to_string()
    } else {
        format!("{parent}.{key}")
    }
}

impl<'de> serde::de::DeserializeSeed<'de> for UniqueKeys<'_> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> serde::de::Visitor<'de> for UniqueKeys<'_> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E>(self, _: bool) -> Result<(), E> {
        Ok(())
    }
    fn visit_i64<E>(self, _: i64) -> Result<(), E> {
        Ok(())
    }
    fn visit_u64<E>(self, _: u64) -> Result<(), E> {
        Ok(())
    }
    fn visit_f64<E>(self, _: f64) -> Result<(), E> {
        Ok(())
    }
    fn visit_str<E>(self, _: &str) -> Result<(), E> {
        Ok(())
    }
    fn visit_unit<E>(self) -> Result<(), E> {
        Ok(())
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        let mut i = 0usize;
        while seq
            .next_element_seed(UniqueKeys(&format!("{}[{i}]", self.0)))?
            .is_some()
        {
            i += 1;
        }
        Ok(())
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        use serde::de::Error as _;
        let mut keys = std::collections::HashSet::new();
        while let Some(key) = map.next_key::<String>()? {
            let path = child_path(self.0, &key);
            if !keys.insert(key) {
                return Err(A::Error::custom(format!("\u{0}{path}")));
            }
            map.next_value_seed(UniqueKeys(&path))?;
        }
        Ok(())
    }
}

/// Fails when an object of the JSON text holds a key twice, naming the key's path.
pub fn check_unique_keys(text: &str) -> Result<(), ConfigError> {
    let mut de = serde_json::Deserializer::from_str(text);
    match serde::de::DeserializeSeed::deserialize(UniqueKeys(""), &mut de) {
        Ok(()) => Ok(()),
        Err(e) => {
            let msg = e.to_string();
            match msg.strip_prefix('\u{0}') {
                // serde_json appends " at line L column C" to a custom message.
                Some(rest) => {
                    let (path, at) = rest.split_once(" at line ").unwrap_or((rest, ""));
                    Err(ConfigError::new(
                        path,
                        if at.is_empty() {
                            "(repeated)".to_string()
                        } else {
                            format!("repeated at line {at}")
                        },
                        "duplicate key: the same field is given twice in one object (JSON \
                         parsers keep only one of the two values); give it once",
                    ))
                }
                // Syntax errors are reported by the parse that follows.
                None => Ok(()),
            }
        }
    }
}

impl Config {
    /// Parses a config from JSON text. Unknown fields and duplicate keys are rejected; type
    /// errors name their top-level field. Call [`Config::validate`] for the value checks.
    pub fn from_json(text: &str) -> Result<Self, ConfigError> {
        let v: serde_json::Value = serde_json::from_str(text).map_err(|e| {
            ConfigError::new(
                "(file)",
                format!("line {}, column {}", e.line(), e.column()),
                format!("not valid JSON: {e}"),
            )
        })?;
        check_unique_keys(text)?;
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
    pub fn from_file(path: &std::path::Path) -> Result<Self, crate::ExperimentError> {
        crate::store::check_regular(path)?;
        let text =
            std::fs::read_to_string(path).map_err(|e| crate::ExperimentError::io(path, e))?;
        Self::from_json(&text).map_err(|e| crate::ExperimentError::ConfigFile {
            path: path.to_path_buf(),
            source: e,
        })
    }

    /// Checks every value against the problems of `registry` and derives the [`Spec`].
    pub fn validate(mut self, registry: &Registry) -> Result<Spec, ConfigError> {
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
        let problem = registry.resolve(&c.problem)?;
        let facts = problem.facts();
        let n = facts.hypotheses;
        // The kind first (does the problem support it?), then the kind's own values.
        problem.check_belief(&c.belief)?;
        check_belief_values(&c.belief, problem.as_ref())?;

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
            TrueHypothesis::Prior => None,
        };
        let rule = DecisionRule::new(c.decision.eps, c.decision.tau)
            .map_err(|e| ConfigError::from_core("decision", e.into()))?;
        problem.check_decision(&rule)?;

        if c.sweep.is_empty() {
            return Err(ConfigError::new("sweep", "[]", "needs at least one entry"));
        }
        let mut points: Vec<SweepPoint> = Vec::new();
        // (kind, weight) -> sweep point index, so that the duplicate test stays linear.
        let mut index: std::collections::HashMap<(HypothesisRewardKind, u64), usize> =
            std::collections::HashMap::new();
        for (i, e) in c.sweep.iter().enumerate() {
            let kind: HypothesisRewardKind = e.reward.parse().map_err(|err| {
                ConfigError::from_core(format!("sweep[{i}]"), mdh_core::Error::from(err))
            })?;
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
                // `none` has no weights field: its entry is the place to name.
                let at = if kind == HypothesisRewardKind::None {
                    format!("sweep[{i}]")
                } else {
                    format!("sweep[{i}].weights[{j}]")
                };
                if w.abs() > MAX_WEIGHT {
                    return Err(ConfigError::new(
                        at,
                        w,
                        format!(
                            "must be at most {MAX_WEIGHT:e}: larger weights make the tree's \
                             values overflow"
                        ),
                    ));
                }
                let hypothesis_reward = HypothesisReward::new(kind, *w, rule)
                    .map_err(|err| ConfigError::new(at.clone(), w, err.to_string()))?;
                let p = SweepPoint {
                    index: points.len(),
                    reward: kind,
                    weight: *w,
                    hypothesis_reward,
                };
                // `+ 0.0` makes -0 and 0 one key, as `==` does.
                if let Some(q) = index.get(&(kind, (*w + 0.0).to_bits())) {
                    return Err(ConfigError::new(
                        at,
                        if kind == HypothesisRewardKind::None {
                            format!("{:?}", e.reward)
                        } else {
                            w.to_string()
                        },
                        format!(
                            "duplicate sweep point {} (already sweep point {q})",
                            p.label()
                        ),
                    ));
                }
                index.insert((kind, (*w + 0.0).to_bits()), p.index);
                points.push(p);
            }
        }
        check_planner(&c.planner, facts.actions)?;
        if matches!(c.planner, PlannerConfig::Pomcpow(_))
            && !problem.has_likelihood(c.belief.kind())
        {
            return Err(ConfigError::new(
                "planner.type",
                "\"pomcpow\"",
                format!(
                    "needs the problem's observation likelihood (ObservationModel), which {}'s {} \
                     belief does not have: use \"dpw\"",
                    problem.name(),
                    c.belief.kind()
                ),
            ));
        }
        check_memory(c, problem.as_ref())?;
        if c.runs < 1 {
            return Err(ConfigError::new("runs", c.runs, "must be at least 1"));
        }
        if c.runs > MAX_RUNS {
            return Err(ConfigError::new(
                "runs",
                c.runs,
                format!("must be at most {MAX_RUNS} per sweep point"),
            ));
        }
        let max_steps = match c.max_steps {
            Some(0) => {
                return Err(ConfigError::new(
                    "max_steps",
                    0,
                    "must be at least 1 (or omitted)",
                ));
            }
            Some(m) if m > MAX_STEPS => {
                return Err(ConfigError::new(
                    "max_steps",
                    m,
                    format!("must be at most {MAX_STEPS}"),
                ));
            }
            Some(m) => m,
            None if facts.horizon > MAX_STEPS => {
                return Err(ConfigError::new(
                    "max_steps",
                    format!("omitted (the problem's horizon, {})", facts.horizon),
                    format!(
                        "the step limit must be at most {MAX_STEPS}: set max_steps or a shorter \
                         horizon"
                    ),
                ));
            }
            None => facts.horizon,
        };
        let units = points.len() as u128 * c.runs as u128;
        if units > MAX_UNITS as u128 {
            return Err(ConfigError::new(
                "runs",
                c.runs,
                format!(
                    "{} sweep points x {} runs = {units} runs, more than the {MAX_UNITS} one \
                     experiment may hold: split it into several configs",
                    points.len(),
                    c.runs
                ),
            ));
        }
        check_depth(&c.planner, facts.horizon)?;
        if c.output.trim().is_empty() {
            return Err(ConfigError::new("output", "\"\"", "must name a folder"));
        }
        // The problem block as its adapter reads it (defaults filled in): what config.json holds
        // and the hash covers.
        self.problem = problem.canonical();
        let hash = config_hash(&self)?;
        Ok(Spec {
            config: self,
            problem,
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

/// The most runs per sweep point a config may ask for.
pub const MAX_RUNS: usize = 1_000_000;

/// The most steps per episode a config may ask for.
pub const MAX_STEPS: usize = 1_000_000;

/// The most (sweep point, run) units one experiment may hold (its unit list is built up front).
pub const MAX_UNITS: usize = 10_000_000;

/// The largest weight `w` a sweep may use: with rewards per step of at most `w ln n` (negative
/// entropy) or `w` (resolution time) over at most [`MAX_STEPS`] steps, every value stays finite.
pub const MAX_WEIGHT: f64 = 1e9;

/// The deepest tree search a config may ask for: the searches recurse once per level, on worker
/// threads with [`mdh_sim::runner::WORKER_STACK_BYTES`] of stack.
pub const MAX_SEARCH_DEPTH: usize = 10_000;

/// Rejects a tree search that could recurse deeper than [`MAX_SEARCH_DEPTH`]: its depth cap, or,
/// where the cap is unbounded, the problem's horizon (no search goes past a terminal state).
fn check_depth(p: &PlannerConfig, horizon: usize) -> Result<(), ConfigError> {
    let (field, depth) = match p {
        PlannerConfig::Dpw(o) => ("planner.depth", o.search.depth),
        PlannerConfig::Pomcpow(o) => ("planner.max_depth", o.search.search.max_depth),
        _ => return Ok(()),
    };
    let effective = depth.min(horizon);
    if effective > MAX_SEARCH_DEPTH {
        return Err(ConfigError::new(
            field,
            if depth == usize::MAX {
                format!("unbounded (the problem's horizon, {horizon})")
            } else {
                depth.to_string()
            },
            format!(
                "the search may recurse at most {MAX_SEARCH_DEPTH} levels deep; set a smaller depth"
            ),
        ));
    }
    Ok(())
}

/// The most memory the particle beliefs of one worker's planning call may take (the real belief
/// and one belief per tree node): 8 GiB, so that two workers fit a 24 GiB machine.
pub const MAX_BELIEF_BYTES: f64 = 8.0 * 1024.0 * 1024.0 * 1024.0;

/// Rejects a particle count that the planner's tree cannot hold: DPW keeps one joint belief per
/// node it adds (at most one per tree query), each `hypotheses x particles` states with their
/// weights.
fn check_memory(c: &Config, problem: &dyn ResolvedProblem) -> Result<(), ConfigError> {
    let BeliefConfig::ParticleFilter(o) = &c.belief else {
        return Ok(());
    };
    let beliefs = match &c.planner {
        PlannerConfig::Dpw(d) => d.search.tree_queries as f64 + 2.0,
        _ => 2.0,
    };
    // A factored filter keeps `particles` per factor; counting whole states bounds it above.
    let per_particle = (problem.state_bytes() + 2 * std::mem::size_of::<f64>()) as f64;
    let tree_particles = o.tree_particles.unwrap_or(o.filter.particles);
    let bytes = problem.facts().hypotheses as f64
        * per_particle
        * (2.0 * o.filter.particles as f64 + (beliefs - 2.0) * tree_particles as f64);
    if bytes > MAX_BELIEF_BYTES {
        return Err(ConfigError::new(
            "belief.particles",
            o.filter.particles,
            format!(
                "the planner's beliefs would need about {:.1} GiB per worker ({} hypotheses x \
                 particles x {per_particle} bytes x {beliefs} tree beliefs), more than the {:.0} GiB \
                 allowed: use fewer particles, tree_particles or tree queries",
                bytes / 1024f64.powi(3),
                problem.facts().hypotheses,
                MAX_BELIEF_BYTES / 1024f64.powi(3)
            ),
        ));
    }
    Ok(())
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

/// The belief's own values, checked by the library's `validate` (one rule per field).
fn check_belief_values(b: &BeliefConfig, problem: &dyn ResolvedProblem) -> Result<(), ConfigError> {
    match b {
        BeliefConfig::ParticleFilter(o) => {
            o.filter
                .validate()
                .map_err(|e| ConfigError::from_core("belief", e))?;
            match o.tree_particles {
                Some(n) if n == 0 || n > o.filter.particles => Err(ConfigError::new(
                    "belief.tree_particles",
                    n,
                    format!(
                        "must lie in 1..={} (the real belief's particles)",
                        o.filter.particles
                    ),
                )),
                _ => Ok(()),
            }
        }
        BeliefConfig::Ukf(u) => u
            .validate(problem.ukf_dimension().unwrap_or(0))
            .map_err(|e| ConfigError::from_core("belief", e)),
        BeliefConfig::Exact {} => Ok(()),
    }
}

fn check_action(field: &str, action: usize, actions: usize) -> Result<(), ConfigError> {
    if action >= actions {
        return Err(ConfigError::new(
            field,
            action,
            format!("must be an action index below {actions}"),
        ));
    }
    Ok(())
}

fn check_planner(p: &PlannerConfig, actions: usize) -> Result<(), ConfigError> {
    match p {
        PlannerConfig::Random {} => Ok(()),
        PlannerConfig::Fixed { action } => check_action("planner.action", *action, actions),
        PlannerConfig::Pomcpow(o) => {
            o.search.validate().map_err(planner_error)?;
            check_rollout(&o.rollout, actions)
        }
        PlannerConfig::Dpw(o) => {
            o.search.validate().map_err(planner_error)?;
            if o.search.keep_tree {
                return Err(ConfigError::new(
                    "planner.keep_tree",
                    true,
                    "tree reuse is not wired into the loop (with continuous observations the real \
                     next belief never matches a tree child); use false",
                ));
            }
            check_rollout(&o.rollout, actions)
        }
    }
}

/// A planner library error under `planner` (the library names its time budgets `max_time` and
/// `max_cpu`; configs give them in seconds as `max_time_s` and `max_cpu_s`).
fn planner_error(e: mdh_core::Error) -> ConfigError {
    match ConfigError::from_core("planner", e) {
        err if err.field == "planner.max_time" || err.field == "planner.max_cpu" => ConfigError {
            field: format!("{}_s", err.field),
            ..err
        },
        err => err,
    }
}

fn check_rollout(r: &RolloutConfig, actions: usize) -> Result<(), ConfigError> {
    match r {
        RolloutConfig::Fixed { action } => check_action("planner.rollout.action", *action, actions),
        RolloutConfig::Constant { value } if !value.is_finite() => Err(ConfigError::new(
            "planner.rollout.value",
            value,
            "must be finite",
        )),
        _ => Ok(()),
    }
}

/// FNV-1a (64 bit) of the config's JSON without its output folder and run count: two configs with
/// the same hash produce the same run for the same (point, run), so a folder can be grown by
/// raising `runs`.
pub fn config_hash(c: &Config) -> Result<String, ConfigError> {
    let mut c = c.clone();
    c.output.clear();
    c.runs = 0;
    // A config that cannot be serialised has no hash: an error, never the hash of "".
    let text = serde_json::to_string(&c)
        .map_err(|e| ConfigError::new("(config)", "", format!("cannot be serialised: {e}")))?;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    Ok(format!("{h:016x}"))
}
