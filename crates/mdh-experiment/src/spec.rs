//! One resolve: a parsed [`Config`] checked against the problems of a [`Registry`] into a
//! [`Spec`], the typed experiment the run path reads (sweep points, each a reward kind and weight,
//! prior, decision rule, step limit, the belief's and the planner's options, the problem bound to
//! its parameters and belief). Every check runs here, before any episode starts, and every
//! failure is a [`ConfigError`] naming the field.

use crate::error::{ConfigError, ExperimentError};
use crate::record::{EpisodeOutput, RunRecord};
use crate::reference::Reference;
use crate::schema::{
    BeliefConfig, BeliefKind, Config, PlannerConfig, ProblemConfig, RolloutConfig, SweepEntry,
    TrueHypothesis, config_hash,
};
use mdh_core::{DecisionRule, HypothesisReward, HypothesisRewardKind};
use mdh_sim::EpisodeSetup;
use std::fmt;
use std::sync::Arc;

/// One point of the sweep: a hypothesis reward with its weight.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepPoint {
    /// Position in the sweep (its seed coordinate).
    pub index: usize,
    /// The hypothesis reward kind.
    pub reward: HypothesisRewardKind,
    /// The weight `w` (0 for `none`).
    pub weight: f64,
}

impl SweepPoint {
    /// A label such as `resolution_time w=50`.
    pub fn label(&self) -> String {
        point_label(self.reward, self.weight)
    }

    /// The point's hypothesis reward under the decision rule `rule` (the spec's): its kind and
    /// weight are the point's, never a second copy of them. Fails only on a weight that
    /// resolve would have refused.
    pub fn hypothesis_reward(&self, rule: DecisionRule) -> mdh_core::Result<HypothesisReward> {
        Ok(HypothesisReward::new(self.reward, self.weight, rule)?)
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
/// compute the hash, and is read by nothing that runs an episode.
#[derive(Clone)]
pub struct Spec {
    /// The resolved config (for `config.json` and the hash).
    pub config: Config,
    /// The problem, its parameters parsed and checked by its adapter, with the config's belief
    /// (its options checked) bound to it.
    pub problem: Arc<dyn ResolvedProblem>,
    /// The planner's options, checked (action indices below the action count, budgets, depth).
    pub planner: PlannerConfig,
    /// The master seed.
    pub seed: u64,
    /// Whether each run's record holds its per-step trace.
    pub record_trace: bool,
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

    /// How a run's seed follows from the master seed (the config's `common_seeds`).
    pub fn seed_scheme(&self) -> mdh_sim::SeedScheme {
        if self.config.common_seeds {
            mdh_sim::SeedScheme::Common
        } else {
            mdh_sim::SeedScheme::PerPoint
        }
    }

    /// The seed of a (point, run) unit, by the config's seed scheme.
    pub fn unit_seed(&self, unit: mdh_sim::Unit) -> u64 {
        self.seed_scheme().seed(self.seed, unit)
    }

    /// Every (point, run) unit, in order.
    pub fn units(&self) -> Vec<mdh_sim::Unit> {
        mdh_sim::runner::all_units(self.points.len(), self.config.runs)
    }
}

/// A problem with its parameters parsed and checked and its belief bound: what a [`Spec`] holds
/// (type-erased, so a spec has one type whatever the problem).
pub trait ResolvedProblem: Send + Sync {
    /// The problem's name.
    fn name(&self) -> &'static str;
    /// The `problem` block as the adapter reads it (defaults filled in).
    fn canonical(&self) -> ProblemConfig;
    /// Hypothesis and action counts, horizon.
    fn facts(&self) -> ProblemFacts;
    /// The discount factor `gamma` of the problem's models (for the discounted return of a run).
    fn discount(&self) -> f64;
    /// The dimension a UKF filters, when the problem supports one.
    fn ukf_dimension(&self) -> Option<usize>;
    /// The size of one state in memory (for the particle filters' memory estimate).
    fn state_bytes(&self) -> usize;
    /// Whether the model behind the bound belief has an observation likelihood (the `pomcpow`
    /// planner needs one).
    fn has_likelihood(&self) -> bool;
    /// Checks the config's decision rule against the parameters.
    fn check_decision(&self, rule: &DecisionRule) -> Result<(), ConfigError>;
    /// Published results to compare with.
    fn reference(&self) -> Option<&'static Reference>;
    /// Runs one episode of sweep point `point` of `spec` with `setup` and the bound belief,
    /// returning its metrics, (when `trace`) its per-step records, and its action counts.
    fn run_episode(
        &self,
        spec: &Spec,
        point: usize,
        setup: EpisodeSetup,
        trace: bool,
    ) -> Result<EpisodeOutput, ExperimentError>;
}

/// The error for a belief the problem does not support, naming `belief.type` (or
/// `belief.factored`) and the kinds it does support (`kinds`, in a fixed order).
pub fn unsupported_belief(problem: &str, kinds: &[BeliefKind], b: &BeliefConfig) -> ConfigError {
    let want = b.kind();
    let list: Vec<String> = kinds.iter().map(ToString::to_string).collect();
    let supported = format!("{problem} supports {}", list.join(", "));
    match want {
        BeliefKind::FactoredParticleFilter if kinds.contains(&BeliefKind::ParticleFilter) => {
            ConfigError::new(
                "belief.factored",
                true,
                format!("{problem} has no factored model ({supported})"),
            )
        }
        _ => ConfigError::new("belief.type", want, supported),
    }
}

/// A problem adapter behind a trait object, so a [`Registry`] can hold problems of any type.
/// Every [`crate::Problem`] is one (a blanket impl); there is no other reason to implement it.
pub trait ProblemEntry: Send + Sync {
    /// The name a config's `problem.type` gives.
    fn problem_name(&self) -> &'static str;
    /// Parses and checks the `problem` block and binds the belief the config asks for (refused,
    /// naming the field, when the problem does not support it).
    fn resolve(
        &self,
        problem: &ProblemConfig,
        belief: &BeliefConfig,
    ) -> Result<Arc<dyn ResolvedProblem>, ConfigError>;
}

/// The problems a config's `problem.type` may name. The `mdh` binary's registry holds the
/// built-in problems (crate `mdh-adapters`); an outside crate builds its own and hands it to
/// `cli::main_with`.
#[derive(Clone, Default)]
pub struct Registry {
    problems: Vec<Arc<dyn ProblemEntry>>,
}

impl fmt::Debug for Registry {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.names()).finish()
    }
}

impl Registry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a problem (any [`crate::Problem`]); one with the same name is replaced (so a crate
    /// can override a built-in).
    pub fn with<P: ProblemEntry + 'static>(mut self, problem: P) -> Self {
        self.problems
            .retain(|p| p.problem_name() != problem.problem_name());
        self.problems.push(Arc::new(problem));
        self
    }

    /// The registered names, in registration order.
    pub fn names(&self) -> Vec<&'static str> {
        self.problems.iter().map(|p| p.problem_name()).collect()
    }

    /// Parses and checks a config's `problem` block with the adapter its `type` names, and binds
    /// the config's belief.
    pub fn resolve(
        &self,
        problem: &ProblemConfig,
        belief: &BeliefConfig,
    ) -> Result<Arc<dyn ResolvedProblem>, ConfigError> {
        match self
            .problems
            .iter()
            .find(|p| p.problem_name() == problem.kind)
        {
            Some(p) => p.resolve(problem, belief),
            None => Err(ConfigError::new(
                "problem.type",
                format!("{:?}", problem.kind),
                format!("unknown problem; registered: {}", self.names().join(", ")),
            )),
        }
    }
}

impl Config {
    /// Checks every value against the problems of `registry` and derives the [`Spec`]: one named
    /// check per value, in the order below (the first failure is the one reported).
    pub fn validate(mut self, registry: &Registry) -> Result<Spec, ConfigError> {
        let c = &self;
        check_name(&c.name)?;
        // The kind first (does the problem support it? `resolve` binds it), then the kind's own
        // values.
        let problem = registry.resolve(&c.problem, &c.belief)?;
        let facts = problem.facts();
        let n = facts.hypotheses;
        check_belief_values(&c.belief, problem.as_ref())?;
        let prior = resolve_prior(c.prior.as_deref(), n)?;
        let true_hypothesis = resolve_true_hypothesis(&c.true_hypothesis, n)?;
        let rule = DecisionRule::new(c.decision.eps, c.decision.tau)
            .map_err(|e| ConfigError::from_core("decision", e.into()))?;
        problem.check_decision(&rule)?;
        let points = sweep_points(&c.sweep, rule)?;
        check_planner(&c.planner, facts.actions)?;
        check_likelihood(c, problem.as_ref())?;
        check_memory(c, problem.as_ref())?;
        check_runs(c.runs)?;
        let max_steps = resolve_max_steps(c.max_steps, facts.horizon)?;
        check_units(points.len(), c.runs)?;
        check_depth(&c.planner, facts.horizon)?;
        check_output(&c.output)?;
        // The problem block as its adapter reads it (defaults filled in): what config.json holds
        // and the hash covers.
        self.problem = problem.canonical();
        let hash = config_hash(&self)?;
        Ok(Spec {
            planner: self.planner.clone(),
            seed: self.seed,
            record_trace: self.record_trace,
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

/// `name`: non-empty, letters, digits, `-`, `_` and `.` only (it names files and folders).
fn check_name(name: &str) -> Result<(), ConfigError> {
    if name.is_empty()
        || !name
            .chars()
            .all(|ch| ch.is_ascii_alphanumeric() || "-_.".contains(ch))
    {
        return Err(ConfigError::new(
            "name",
            format!("{name:?}"),
            "must be non-empty and use only letters, digits, '-', '_', '.'",
        ));
    }
    Ok(())
}

/// `prior`: one finite, non-negative probability per hypothesis summing to 1 (uniform when
/// omitted).
fn resolve_prior(prior: Option<&[f64]>, n: usize) -> Result<Vec<f64>, ConfigError> {
    let Some(p) = prior else {
        return Ok(vec![1.0 / n as f64; n]);
    };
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
    Ok(p.to_vec())
}

/// `true_hypothesis`: an index below `n` (`None`: drawn from the prior per run).
fn resolve_true_hypothesis(t: &TrueHypothesis, n: usize) -> Result<Option<usize>, ConfigError> {
    match t {
        TrueHypothesis::Index(i) if *i < n => Ok(Some(*i)),
        TrueHypothesis::Index(i) => Err(ConfigError::new(
            "true_hypothesis",
            i,
            format!("must be a hypothesis index below {n}, or \"prior\""),
        )),
        TrueHypothesis::Prior => Ok(None),
    }
}

/// `sweep`: at least one entry; the points in order (one per weight, one for `none`), each
/// weight valid for its hypothesis reward under `rule`, no point twice.
fn sweep_points(sweep: &[SweepEntry], rule: DecisionRule) -> Result<Vec<SweepPoint>, ConfigError> {
    if sweep.is_empty() {
        return Err(ConfigError::new("sweep", "[]", "needs at least one entry"));
    }
    let mut points: Vec<SweepPoint> = Vec::new();
    // (kind, weight) -> sweep point index, so that the duplicate test stays linear.
    let mut index: std::collections::HashMap<(HypothesisRewardKind, u64), usize> =
        std::collections::HashMap::new();
    for (i, e) in sweep.iter().enumerate() {
        let kind = e.reward;
        for (j, w) in entry_weights(i, e)?.iter().enumerate() {
            // `none` has no weights field: its entry is the place to name.
            let at = if kind == HypothesisRewardKind::None {
                format!("sweep[{i}]")
            } else {
                format!("sweep[{i}].weights[{j}]")
            };
            let p = sweep_point(&at, points.len(), kind, *w, rule)?;
            // `+ 0.0` makes -0 and 0 one key, as `==` does.
            if let Some(q) = index.get(&(kind, (*w + 0.0).to_bits())) {
                return Err(ConfigError::new(
                    at,
                    if kind == HypothesisRewardKind::None {
                        format!("{:?}", kind.name())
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
    Ok(points)
}

/// The weights of sweep entry `i`: none for `none` (its one point has weight 0), at least one
/// otherwise.
fn entry_weights(i: usize, e: &SweepEntry) -> Result<Vec<f64>, ConfigError> {
    if e.reward == HypothesisRewardKind::None {
        if e.weights.iter().any(|w| *w != 0.0) {
            return Err(ConfigError::new(
                format!("sweep[{i}].weights"),
                format!("{:?}", e.weights),
                "reward \"none\" takes no weights (omit the field)",
            ));
        }
        Ok(vec![0.0])
    } else {
        if e.weights.is_empty() {
            return Err(ConfigError::new(
                format!("sweep[{i}].weights"),
                "[]",
                "needs at least one weight w",
            ));
        }
        Ok(e.weights.clone())
    }
}

/// Sweep point `index` of reward `kind` and weight `w` (named `at` in the config): `|w|` at most
/// [`MAX_WEIGHT`] and a weight its hypothesis reward accepts.
fn sweep_point(
    at: &str,
    index: usize,
    kind: HypothesisRewardKind,
    w: f64,
    rule: DecisionRule,
) -> Result<SweepPoint, ConfigError> {
    if w.abs() > MAX_WEIGHT {
        return Err(ConfigError::new(
            at,
            w,
            format!(
                "must be at most {MAX_WEIGHT:e}: larger weights make the tree's values overflow"
            ),
        ));
    }
    let p = SweepPoint {
        index,
        reward: kind,
        weight: w,
    };
    p.hypothesis_reward(rule)
        .map_err(|err| ConfigError::new(at, w, err.to_string()))?;
    Ok(p)
}

/// `planner.type`: POMCPOW weights particles by the observation likelihood, so the problem's
/// belief must offer one.
fn check_likelihood(c: &Config, problem: &dyn ResolvedProblem) -> Result<(), ConfigError> {
    if matches!(c.planner, PlannerConfig::Pomcpow(_)) && !problem.has_likelihood() {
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
    Ok(())
}

/// `runs`: between 1 and [`MAX_RUNS`] per sweep point.
fn check_runs(runs: usize) -> Result<(), ConfigError> {
    if runs < 1 {
        return Err(ConfigError::new("runs", runs, "must be at least 1"));
    }
    if runs > MAX_RUNS {
        return Err(ConfigError::new(
            "runs",
            runs,
            format!("must be at most {MAX_RUNS} per sweep point"),
        ));
    }
    Ok(())
}

/// `max_steps`: between 1 and [`MAX_STEPS`]; when omitted, the problem's horizon, which must then
/// be within the limit.
fn resolve_max_steps(max_steps: Option<usize>, horizon: usize) -> Result<usize, ConfigError> {
    match max_steps {
        Some(0) => Err(ConfigError::new(
            "max_steps",
            0,
            "must be at least 1 (or omitted)",
        )),
        Some(m) if m > MAX_STEPS => Err(ConfigError::new(
            "max_steps",
            m,
            format!("must be at most {MAX_STEPS}"),
        )),
        Some(m) => Ok(m),
        None if horizon > MAX_STEPS => Err(ConfigError::new(
            "max_steps",
            format!("omitted (the problem's horizon, {horizon})"),
            format!(
                "the step limit must be at most {MAX_STEPS}: set max_steps or a shorter horizon"
            ),
        )),
        None => Ok(horizon),
    }
}

/// `runs` again: the experiment's units (points times runs) at most [`MAX_UNITS`].
fn check_units(points: usize, runs: usize) -> Result<(), ConfigError> {
    let units = points as u128 * runs as u128;
    if units > MAX_UNITS as u128 {
        return Err(ConfigError::new(
            "runs",
            runs,
            format!(
                "{points} sweep points x {runs} runs = {units} runs, more than the {MAX_UNITS} \
                 one experiment may hold: split it into several configs"
            ),
        ));
    }
    Ok(())
}

/// `output`: names a folder.
fn check_output(output: &str) -> Result<(), ConfigError> {
    if output.trim().is_empty() {
        return Err(ConfigError::new("output", "\"\"", "must name a folder"));
    }
    Ok(())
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

impl ProblemFacts {
    /// The facts of a problem whose hypotheses are `models`: their number, the first model's
    /// action count (0 for a continuous action space), and `horizon`. What an adapter that
    /// builds its models in `check` writes, so that no count is written by hand.
    pub fn of<M: mdh_core::Pomdp>(models: &[M], horizon: usize) -> Self {
        let actions = models
            .first()
            .and_then(|m| m.actions().as_slice().map(<[M::Action]>::len))
            .unwrap_or(0);
        Self {
            hypotheses: models.len(),
            actions,
            horizon,
        }
    }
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

/// Checks a record's content against the spec it claims to belong to (by its hash): its sweep
/// point, label, reward, weight and seed; the true hypothesis and every hypothesis index and
/// probability vector against the number of hypotheses; the step counts against the step limit
/// and the trace; every number finite. Returns the first problem found, naming the field.
pub fn check_record(spec: &Spec, r: &RunRecord) -> Result<(), String> {
    let n = spec.hypotheses;
    let Some(p) = spec.points.get(r.point) else {
        return Err(format!(
            "point = {} is outside the config's {} sweep points",
            r.point,
            spec.points.len()
        ));
    };
    if r.reward != p.reward || r.weight.to_bits() != p.weight.to_bits() || r.label != p.label() {
        return Err(format!(
            "reward {} w={} (label {:?}) is not sweep point {}'s ({})",
            r.reward,
            r.weight,
            r.label,
            r.point,
            p.label()
        ));
    }
    let seed = spec.unit_seed(r.unit());
    if r.seed != seed {
        return Err(format!(
            "seed = {} is not the unit's seed {seed} (from the config's seed)",
            r.seed
        ));
    }
    let m = &r.metrics;
    if m.true_hypothesis >= n {
        return Err(format!(
            "metrics.true_hypothesis = {} must be below the number of hypotheses ({n})",
            m.true_hypothesis
        ));
    }
    if let Some(h) = spec.true_hypothesis
        && m.true_hypothesis != h
    {
        return Err(format!(
            "metrics.true_hypothesis = {} but the config fixes it to {h}",
            m.true_hypothesis
        ));
    }
    if m.steps > spec.max_steps {
        return Err(format!(
            "metrics.steps = {} is beyond the config's step limit {}",
            m.steps, spec.max_steps
        ));
    }
    if m.plan_changes > m.steps {
        return Err(format!(
            "metrics.plan_changes = {} is more than its {} steps",
            m.plan_changes, m.steps
        ));
    }
    let probs = |field: &str, v: &[f64]| -> Result<(), String> {
        if v.len() != n {
            return Err(format!(
                "{field} has {} probabilities, the config {n} hypotheses",
                v.len()
            ));
        }
        match v
            .iter()
            .position(|x| !(x.is_finite() && (0.0..=1.0 + 1e-9).contains(x)))
        {
            Some(i) => Err(format!("{field}[{i}] = {} is not a probability", v[i])),
            None => Ok(()),
        }
    };
    let finite = |field: &str, x: f64| -> Result<(), String> {
        if x.is_finite() {
            Ok(())
        } else {
            Err(format!("{field} = {x} is not finite"))
        }
    };
    probs("metrics.final_probs", &m.final_probs)?;
    if let Some(v) = &m.probs_at_decision {
        probs("metrics.probs_at_decision", v)?;
    }
    finite("metrics.discounted_base_reward", m.discounted_base_reward)?;
    finite("metrics.total_base_reward", m.total_base_reward)?;
    finite("metrics.mean_queries", m.mean_queries)?;
    finite("metrics.mean_plan_time_s", m.mean_plan_time_s)?;
    if let Some(d) = &m.decision {
        if d.hypothesis >= n {
            return Err(format!(
                "metrics.decision.hypothesis = {} must be below the number of hypotheses ({n})",
                d.hypothesis
            ));
        }
        if d.t > m.steps {
            return Err(format!(
                "metrics.decision.t = {} is after the episode's {} steps",
                d.t, m.steps
            ));
        }
        finite("metrics.decision.probability", d.probability)?;
    }
    let want = if spec.record_trace { m.steps } else { 0 };
    if r.trace.len() != want {
        return Err(format!(
            "trace has {} steps, expected {want} (metrics.steps {}, record_trace {})",
            r.trace.len(),
            m.steps,
            spec.record_trace
        ));
    }
    for (k, s) in r.trace.iter().enumerate() {
        probs(&format!("trace[{k}].hypothesis_probs"), &s.hypothesis_probs)?;
        finite(&format!("trace[{k}].base_reward"), s.base_reward)?;
        finite(&format!("trace[{k}].plan_time_s"), s.plan_time_s)?;
        if let Some(q) = s.root.iter().find(|q| !q.q.is_finite()) {
            return Err(format!("trace[{k}].root: q = {} is not finite", q.q));
        }
    }
    let taken: usize = r.action_counts.values().sum();
    if !r.action_counts.is_empty() && taken != m.steps {
        return Err(format!(
            "action_counts add up to {taken} actions, but the episode took {} steps",
            m.steps
        ));
    }
    finite("wall_time_s", r.wall_time_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rule() -> DecisionRule {
        DecisionRule::new(0.2, 10).unwrap()
    }

    fn entry(reward: HypothesisRewardKind, weights: &[f64]) -> SweepEntry {
        SweepEntry {
            reward,
            weights: weights.to_vec(),
        }
    }

    #[test]
    fn sweep_points_are_numbered_in_order_and_none_has_weight_zero() {
        use HypothesisRewardKind as K;
        let sweep = [
            entry(K::None, &[]),
            entry(K::ResolutionTime, &[5.0, 20.0]),
            entry(K::NegativeEntropy, &[5.0]),
        ];
        let points = sweep_points(&sweep, rule()).unwrap();
        let got: Vec<(usize, K, f64)> = points
            .iter()
            .map(|p| (p.index, p.reward, p.weight))
            .collect();
        assert_eq!(
            got,
            [
                (0, K::None, 0.0),
                (1, K::ResolutionTime, 5.0),
                (2, K::ResolutionTime, 20.0),
                (3, K::NegativeEntropy, 5.0)
            ]
        );
        // The hypothesis reward is derived from the point, with the rule given.
        let h = points[2].hypothesis_reward(rule()).unwrap();
        assert_eq!((h.kind(), h.weight()), (K::ResolutionTime, 20.0));
    }

    #[test]
    fn each_sweep_check_names_its_place() {
        use HypothesisRewardKind as K;
        let field = |sweep: &[SweepEntry]| sweep_points(sweep, rule()).unwrap_err().field;
        assert_eq!(field(&[]), "sweep");
        assert_eq!(field(&[entry(K::None, &[1.0])]), "sweep[0].weights");
        assert_eq!(field(&[entry(K::NegativeEntropy, &[])]), "sweep[0].weights");
        let negative = [entry(K::None, &[]), entry(K::ResolutionTime, &[1.0, -1.0])];
        assert_eq!(field(&negative), "sweep[1].weights[1]");
        let huge = [entry(K::NegativeEntropy, &[2.0 * MAX_WEIGHT])];
        assert_eq!(field(&huge), "sweep[0].weights[0]");
        // -0 and 0 are one point.
        let twice = [entry(K::NegativeEntropy, &[0.0, -0.0])];
        let e = sweep_points(&twice, rule()).unwrap_err();
        assert_eq!(e.field, "sweep[0].weights[1]");
        assert!(e.reason.contains("already sweep point 0"), "{e}");
    }

    #[test]
    fn step_limit_runs_and_units_are_bounded() {
        assert_eq!(resolve_max_steps(None, 30).unwrap(), 30);
        assert_eq!(resolve_max_steps(Some(7), 30).unwrap(), 7);
        assert_eq!(
            resolve_max_steps(Some(0), 30).unwrap_err().field,
            "max_steps"
        );
        assert!(resolve_max_steps(Some(MAX_STEPS + 1), 30).is_err());
        assert!(resolve_max_steps(None, MAX_STEPS + 1).is_err());
        assert!(check_runs(0).is_err() && check_runs(MAX_RUNS + 1).is_err());
        assert!(check_runs(1).is_ok() && check_runs(MAX_RUNS).is_ok());
        assert!(check_units(1, MAX_UNITS).is_ok());
        assert_eq!(check_units(2, MAX_UNITS / 2 + 1).unwrap_err().field, "runs");
    }

    #[test]
    fn prior_and_true_hypothesis() {
        assert_eq!(resolve_prior(None, 4).unwrap(), vec![0.25; 4]);
        assert_eq!(
            resolve_prior(Some(&[0.5, 0.5]), 3).unwrap_err().field,
            "prior"
        );
        assert_eq!(
            resolve_prior(Some(&[1.5, -0.5]), 2).unwrap_err().field,
            "prior[1]"
        );
        assert_eq!(
            resolve_prior(Some(&[0.5, 0.4]), 2).unwrap_err().field,
            "prior"
        );
        assert_eq!(
            resolve_true_hypothesis(&TrueHypothesis::Index(2), 3).unwrap(),
            Some(2)
        );
        assert!(resolve_true_hypothesis(&TrueHypothesis::Index(3), 3).is_err());
        assert_eq!(
            resolve_true_hypothesis(&TrueHypothesis::Prior, 3).unwrap(),
            None
        );
        assert!(check_name("a-b_c.1").is_ok() && check_name("").is_err());
        assert!(check_name("a/b").is_err() && check_output(" ").is_err());
    }
}
