//! The config schema: the JSON a config file holds, as serde types (unknown fields rejected at
//! every level, duplicate keys refused, type errors naming their field), and its hash. No
//! checks of values here: [`crate::spec`] resolves a parsed [`Config`] into a typed spec.

use crate::error::{ConfigError, ExperimentError};
use mdh_belief::{ParticleFilterConfig, UkfConfig};
use mdh_core::HypothesisRewardKind;
use mdh_planner::{DpwConfig, MdhPomcpowConfig};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::fmt;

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
    /// `"none"`, `"entropy"` (negative entropy) or `"resolution_time"` (an unknown name is an
    /// error naming the entry's `reward`, e.g. `sweep[1].reward`).
    #[serde(deserialize_with = "reward_name")]
    pub reward: HypothesisRewardKind,
    /// The weights `w` (finite, `>= 0`); omit for `"none"`.
    #[serde(default)]
    pub weights: Vec<f64>,
}

/// Marks an unknown reward name's error message (value and reason), so that the sweep's parse
/// can name the entry it is in.
const UNKNOWN_REWARD: char = '\u{1}';

/// A reward kind by its config name (`HypothesisRewardKind`'s `FromStr`: an unknown name is an
/// error listing the names).
fn reward_name<'de, D: serde::Deserializer<'de>>(d: D) -> Result<HypothesisRewardKind, D::Error> {
    use serde::de::Error as _;
    let name = String::deserialize(d)?;
    name.parse().map_err(|e| {
        let e = ConfigError::from_core("", mdh_core::Error::from(e));
        D::Error::custom(format!(
            "{UNKNOWN_REWARD}{}{UNKNOWN_REWARD}{}",
            e.value, e.reason
        ))
    })
}

/// The `sweep` field: as [`field`], but an unknown reward name is named by its entry
/// (`sweep[i].reward`).
fn sweep_field(
    map: &mut serde_json::Map<String, serde_json::Value>,
) -> Result<Option<Vec<SweepEntry>>, ConfigError> {
    let raw = map.get("sweep").cloned();
    field(map, "sweep").map_err(|err| {
        let unknown = |msg: &str| -> Option<(String, String)> {
            let (value, reason) = msg
                .strip_prefix(UNKNOWN_REWARD)?
                .split_once(UNKNOWN_REWARD)?;
            Some((value.to_string(), reason.to_string()))
        };
        if unknown(&err.reason).is_none() {
            return err;
        }
        let Some(serde_json::Value::Array(entries)) = raw else {
            return err;
        };
        entries
            .into_iter()
            .enumerate()
            .find_map(|(i, v)| {
                let e = serde_json::from_value::<SweepEntry>(v).err()?;
                let (value, reason) = unknown(&e.to_string())?;
                Some(ConfigError::new(
                    format!("sweep[{i}].reward"),
                    value,
                    reason,
                ))
            })
            .unwrap_or(err)
    })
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
    /// Whether run `r` of every sweep point has the same seed (default false: every point its
    /// own seeds). Common seeds pair the points run by run, so `summary.md` gives the paired
    /// differences between consecutive points of a reward kind. Left out of the JSON when false,
    /// so the hash of a config without it is what it always was.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub common_seeds: bool,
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
    "common_seeds",
];

/// Takes the top-level field `key` out of the parsed object (`null` as absent), with a type error
/// naming the field.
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
            sweep: required(sweep_field(m)?, "sweep", "a list of hypothesis rewards")?,
            planner: required(field(m, "planner")?, "planner", "the planner")?,
            runs: required(field(m, "runs")?, "runs", "runs per sweep point")?,
            seed: required(field(m, "seed")?, "seed", "the master seed")?,
            max_steps: field(m, "max_steps")?,
            output: required(field(m, "output")?, "output", "the output folder")?,
            record_trace: field(m, "record_trace")?.unwrap_or(true),
            common_seeds: field(m, "common_seeds")?.unwrap_or(false),
        })
    }

    /// Reads and parses a config file.
    pub fn from_file(path: &std::path::Path) -> Result<Self, ExperimentError> {
        crate::files::check_regular(path)?;
        let text = std::fs::read_to_string(path).map_err(|e| ExperimentError::io(path, e))?;
        Self::from_json(&text).map_err(|e| ExperimentError::ConfigFile {
            path: path.to_path_buf(),
            source: e,
        })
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
