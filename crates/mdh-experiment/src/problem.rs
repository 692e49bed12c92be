//! The [`Problem`] adapter trait, the [`Beliefs`] a problem declares, and the [`Registry`] the
//! config layer resolves `problem.type` against.
//!
//! A problem crate knows only mdh-core; its adapter (a small `impl Problem`) tells this layer
//! what the config cannot: the parameters' type, how to build one model per hypothesis, which
//! beliefs the models support, and how to label actions and observations in the trace. Which
//! beliefs a problem supports is written once, in [`Problem::beliefs`]: validation reads the kinds
//! from it, and the episode is built by the same entry. Nothing here matches on a problem's name.

use crate::ExperimentError;
use crate::config::{BeliefConfig, BeliefKind, ConfigError, ProblemConfig, ProblemFacts, Spec};
use crate::results::Reference;
use crate::run::{EpisodeOutput, Job, run_bmdp, run_bmdp_without_likelihood};
use mdh_belief::{gm_ukf, mm_factored_pf, mm_pf};
use mdh_core::{
    DecisionRule, FactoredPomdp, GaussianModel, MdhBmdp, ObservationModel, Pomdp, ReduceBelief,
    Updater,
};
use mdh_sim::EpisodeSetup;
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::collections::BTreeMap;
use std::sync::Arc;

/// A problem as the experiment layer sees it: what a config's `problem` block holds, how to
/// build its hypotheses, which beliefs it supports, and how its actions and observations read in
/// a trace.
///
/// ```ignore
/// impl Problem for MyProblem {
///     type Params = MyParams;             // the `problem` object minus `type` (serde)
///     type Model = MyPomdp;               // one value per hypothesis
///     fn name(&self) -> &'static str { "my-problem" }
///     fn check(&self, p: &MyParams) -> Result<ProblemFacts, ConfigError> { ... }
///     fn hypotheses(&self, p: &MyParams) -> mdh_core::Result<Vec<MyPomdp>> { ... }
///     fn beliefs(&self) -> Beliefs<MyPomdp> { Beliefs::new().particle_filter() }
///     fn action_label(&self, a: &usize) -> String { a.to_string() }
///     fn observation_summary(&self, o: &f64) -> serde_json::Value { (*o).into() }
/// }
/// ```
///
/// `crates/mdh-experiment/examples/own_problem.rs` is a complete one.
pub trait Problem: Clone + Send + Sync + 'static {
    /// The parameters: every field of the config's `problem` object except `type`. Derive serde
    /// with `deny_unknown_fields` (a typo is then an error naming `problem`) and defaults where
    /// they help; the serialised form is what `config.json` holds and the hash covers.
    type Params: Serialize + DeserializeOwned + Clone + Send + Sync + 'static;
    /// The POMDP of one hypothesis (hypotheses are values of this type).
    type Model: Pomdp + Clone + Send + Sync + 'static;

    /// The config's `problem.type` (letters, digits, `-`, `_`).
    fn name(&self) -> &'static str;

    /// Checks the parameters (errors name their field, e.g. `problem.params.dt`) and reports the
    /// counts the rest of the config is checked against.
    fn check(&self, params: &Self::Params) -> Result<ProblemFacts, ConfigError>;

    /// One model per hypothesis, for checked parameters.
    fn hypotheses(&self, params: &Self::Params) -> mdh_core::Result<Vec<Self::Model>>;

    /// The beliefs the models support (one declaration, read by validation and by building).
    fn beliefs(&self) -> Beliefs<Self::Model>;

    /// Checks the config's decision rule against the parameters (for problems whose parameters
    /// fix it, e.g. a deadline in seconds). Default: any rule.
    fn check_decision(
        &self,
        _params: &Self::Params,
        _rule: &DecisionRule,
    ) -> Result<(), ConfigError> {
        Ok(())
    }

    /// A short label of an action for the trace, the root statistics and the action counts
    /// (e.g. `"2"`, `"measure"`). Default: the action's `Debug` form (`2` for an index).
    fn action_label(&self, a: &<Self::Model as Pomdp>::Action) -> String {
        format!("{a:?}")
    }

    /// A compact JSON summary of an observation for the trace. Default: its `Debug` form as a
    /// JSON string.
    fn observation_summary(&self, o: &<Self::Model as Pomdp>::Observation) -> serde_json::Value {
        serde_json::Value::String(format!("{o:?}"))
    }

    /// Whether action `a` at step `t` departs from the problem's nominal plan (`None`, the
    /// default, when the problem has no nominal plan). `world` is hypothesis 0's model.
    fn plan_change(
        &self,
        _world: &Self::Model,
        _t: usize,
        _a: &<Self::Model as Pomdp>::Action,
    ) -> Option<bool> {
        None
    }

    /// Published results to print beside ours (`mdh run --compare paper`), if any.
    fn reference(&self) -> Option<&'static Reference> {
        None
    }
}

/// How one episode is built and run for one kind of belief.
type EpisodeFn<M> =
    Arc<dyn Fn(Vec<M>, &Job<'_, M>) -> Result<EpisodeOutput, ExperimentError> + Send + Sync>;

/// The beliefs a problem's models support, each with how to build it: a builder whose methods
/// exist only where the model implements the capability the filter needs.
///
/// ```ignore
/// Beliefs::new().particle_filter().factored_particle_filter()   // a FactoredPomdp
/// Beliefs::new().ukf::<6, 3>().particle_filter()                // a GaussianModel<6, 3>
/// Beliefs::new().exact(MyExactUpdater::new)                     // the problem's own updater
/// ```
pub struct Beliefs<M: Pomdp> {
    entries: BTreeMap<BeliefKind, EpisodeFn<M>>,
    ukf_dimension: Option<usize>,
    /// Kinds whose model has no observation likelihood (no `pomcpow` planner).
    without_likelihood: std::collections::BTreeSet<BeliefKind>,
}

impl<M: Pomdp> Default for Beliefs<M> {
    fn default() -> Self {
        Self {
            entries: BTreeMap::new(),
            ukf_dimension: None,
            without_likelihood: Default::default(),
        }
    }
}

impl<M: Pomdp> Beliefs<M> {
    /// No beliefs yet. (Every belief but [`Beliefs::ukf_without_likelihood`] needs the model's
    /// observation likelihood, `ObservationModel`: the particle filters weight by it, and so does
    /// the POMCPOW-style planner.)
    pub fn new() -> Self {
        Self::default()
    }

    /// The supported kinds, in a fixed order.
    pub fn kinds(&self) -> Vec<BeliefKind> {
        self.entries.keys().copied().collect()
    }

    /// Whether the model behind `kind` has an observation likelihood (what the `pomcpow` planner
    /// needs).
    pub fn has_likelihood(&self, kind: BeliefKind) -> bool {
        !self.without_likelihood.contains(&kind)
    }

    fn with(mut self, kind: BeliefKind, f: EpisodeFn<M>) -> Self {
        self.entries.insert(kind, f);
        self
    }

    /// The problem's own updater (`{"type": "exact"}`), one per hypothesis model.
    pub fn exact<U, F>(self, make: F) -> Self
    where
        M: ObservationModel + Clone,
        U: Updater<Model = M> + 'static,
        F: Fn(M) -> U + Send + Sync + 'static,
    {
        self.with(
            BeliefKind::Exact,
            Arc::new(move |models, job| {
                let updaters = models.into_iter().map(&make).collect();
                let bmdp = MdhBmdp::new(updaters, job.spec.prior.clone(), job.reward())?;
                run_bmdp(&bmdp, job, None)
            }),
        )
    }
}

/// How a multiple-model particle filter is built from the models, one filter config, the prior
/// and the hypothesis reward (`mm_pf` or `mm_factored_pf`).
type MmBuilder<M, U> = fn(
    Vec<M>,
    mdh_belief::ParticleFilterConfig,
    Vec<f64>,
    mdh_core::HypothesisReward,
) -> mdh_core::Result<MdhBmdp<U>>;

/// The episode of a multiple-model particle filter built by `build`, with the config's common
/// random numbers and in-tree particle budget (`tree_particles`) options.
fn particle_episode<M, U>(build: MmBuilder<M, U>) -> EpisodeFn<M>
where
    M: ObservationModel + Clone + Send + Sync + 'static,
    U: ReduceBelief<Model = M> + 'static,
{
    Arc::new(move |models, job| {
        let o = job.particle_filter()?;
        let bmdp = build(models, o.filter, job.spec.prior.clone(), job.reward())?
            .with_common_random_numbers(o.common_random_numbers);
        match o.tree_particles {
            Some(n) => run_bmdp(&bmdp, job, Some(&|b| bmdp.reduced_belief(b, n))),
            None => run_bmdp(&bmdp, job, None),
        }
    })
}

impl<M: ObservationModel + Clone + Send + Sync + 'static> Beliefs<M> {
    /// A bootstrap particle filter per hypothesis (MM-PF, `{"type": "particle_filter"}`).
    pub fn particle_filter(self) -> Self {
        self.with(BeliefKind::ParticleFilter, particle_episode(mm_pf::<M>))
    }
}

impl<M: FactoredPomdp + ObservationModel + Clone + Send + Sync + 'static> Beliefs<M> {
    /// One particle set per state factor per hypothesis (`"factored": true`).
    pub fn factored_particle_filter(self) -> Self {
        self.with(
            BeliefKind::FactoredParticleFilter,
            particle_episode(mm_factored_pf::<M>),
        )
    }
}

impl<M: ObservationModel + Clone + Send + Sync + 'static> Beliefs<M> {
    /// A UKF per hypothesis over the model's `N`-dimensional Gaussian part with `K`-dimensional
    /// measurements (GM-UKF, `{"type": "ukf"}`).
    pub fn ukf<const N: usize, const K: usize>(mut self) -> Self
    where
        M: GaussianModel<N, K>,
    {
        self.ukf_dimension = Some(N);
        self.with(
            BeliefKind::Ukf,
            Arc::new(|models, job| run_bmdp(&gm_ukf_of::<M, N, K>(models, job)?, job, None)),
        )
    }
}

impl<M: Pomdp + Clone + Send + Sync + 'static> Beliefs<M> {
    /// A UKF per hypothesis (`{"type": "ukf"}`) for a model that is a `GaussianModel<N, K>` but
    /// has no particle likelihood (`ObservationModel`): every planner but `pomcpow`, which
    /// weights its particles by that likelihood (a config asking for it is refused, naming
    /// `planner.type`).
    pub fn ukf_without_likelihood<const N: usize, const K: usize>(mut self) -> Self
    where
        M: GaussianModel<N, K>,
    {
        self.ukf_dimension = Some(N);
        self.without_likelihood.insert(BeliefKind::Ukf);
        self.with(
            BeliefKind::Ukf,
            Arc::new(|models, job| {
                run_bmdp_without_likelihood(&gm_ukf_of::<M, N, K>(models, job)?, job, None)
            }),
        )
    }
}

/// The GM-UKF of an episode: a UKF with the config's options per hypothesis model.
fn gm_ukf_of<M: GaussianModel<N, K>, const N: usize, const K: usize>(
    models: Vec<M>,
    job: &Job<'_, M>,
) -> Result<mdh_belief::GmUkf<M, N, K>, ExperimentError> {
    let BeliefConfig::Ukf(cfg) = &job.spec.config.belief else {
        return Err(job.wrong_belief("ukf"));
    };
    Ok(gm_ukf::<M, N, K>(
        models,
        *cfg,
        job.spec.prior.clone(),
        job.reward(),
    )?)
}

/// Labels and plan-change test of a problem for one episode (hypothesis 0's model at hand).
pub(crate) trait Labels<M: Pomdp>: Sync {
    fn action_label(&self, a: &M::Action) -> String;
    fn observation_summary(&self, o: &M::Observation) -> serde_json::Value;
    fn plan_change(&self, t: usize, a: &M::Action) -> Option<bool>;
}

struct AdapterLabels<'a, P: Problem> {
    problem: &'a P,
    world: &'a P::Model,
}

impl<P: Problem> Labels<P::Model> for AdapterLabels<'_, P> {
    fn action_label(&self, a: &<P::Model as Pomdp>::Action) -> String {
        self.problem.action_label(a)
    }
    fn observation_summary(&self, o: &<P::Model as Pomdp>::Observation) -> serde_json::Value {
        self.problem.observation_summary(o)
    }
    fn plan_change(&self, t: usize, a: &<P::Model as Pomdp>::Action) -> Option<bool> {
        self.problem.plan_change(self.world, t, a)
    }
}

/// A problem with its parameters parsed and checked: what a [`Spec`] holds (type-erased, so a
/// spec has one type whatever the problem).
pub trait ResolvedProblem: Send + Sync {
    /// The problem's name.
    fn name(&self) -> &'static str;
    /// The `problem` block as the adapter reads it (defaults filled in).
    fn canonical(&self) -> ProblemConfig;
    /// Hypothesis and action counts, horizon.
    fn facts(&self) -> ProblemFacts;
    /// The belief kinds the problem supports.
    fn belief_kinds(&self) -> Vec<BeliefKind>;
    /// The dimension a UKF filters, when the problem supports one.
    fn ukf_dimension(&self) -> Option<usize>;
    /// The size of one state in memory (for the particle filters' memory estimate).
    fn state_bytes(&self) -> usize;
    /// Whether the model behind belief `kind` has an observation likelihood (the `pomcpow`
    /// planner needs one).
    fn has_likelihood(&self, kind: BeliefKind) -> bool;
    /// Checks the config's decision rule against the parameters.
    fn check_decision(&self, rule: &DecisionRule) -> Result<(), ConfigError>;
    /// Published results to compare with.
    fn reference(&self) -> Option<&'static Reference>;
    /// Runs one episode of sweep point `point` of `spec` with `setup`, returning its metrics,
    /// (when `trace`) its per-step records, and its action counts.
    fn run_episode(
        &self,
        spec: &Spec,
        point: usize,
        setup: EpisodeSetup,
        trace: bool,
    ) -> Result<EpisodeOutput, ExperimentError>;

    /// Checks that the problem supports the configured belief, naming `belief.type` (or
    /// `belief.factored`) and the kinds it does support.
    fn check_belief(&self, b: &BeliefConfig) -> Result<(), ConfigError> {
        let kinds = self.belief_kinds();
        let want = b.kind();
        if kinds.contains(&want) {
            return Ok(());
        }
        let list: Vec<String> = kinds.iter().map(ToString::to_string).collect();
        let supported = format!("{} supports {}", self.name(), list.join(", "));
        Err(match (b, want) {
            (BeliefConfig::ParticleFilter(_), BeliefKind::FactoredParticleFilter)
                if kinds.contains(&BeliefKind::ParticleFilter) =>
            {
                ConfigError::new(
                    "belief.factored",
                    true,
                    format!("{} has no factored model ({supported})", self.name()),
                )
            }
            _ => ConfigError::new("belief.type", want, supported),
        })
    }
}

struct Resolved<P: Problem> {
    problem: P,
    params: P::Params,
    facts: ProblemFacts,
    beliefs: Beliefs<P::Model>,
    canonical: ProblemConfig,
}

impl<P: Problem> ResolvedProblem for Resolved<P> {
    fn name(&self) -> &'static str {
        self.problem.name()
    }
    fn canonical(&self) -> ProblemConfig {
        self.canonical.clone()
    }
    fn facts(&self) -> ProblemFacts {
        self.facts
    }
    fn belief_kinds(&self) -> Vec<BeliefKind> {
        self.beliefs.kinds()
    }
    fn ukf_dimension(&self) -> Option<usize> {
        self.beliefs.ukf_dimension
    }
    fn state_bytes(&self) -> usize {
        std::mem::size_of::<<P::Model as Pomdp>::State>()
    }
    fn has_likelihood(&self, kind: BeliefKind) -> bool {
        self.beliefs.has_likelihood(kind)
    }
    fn check_decision(&self, rule: &DecisionRule) -> Result<(), ConfigError> {
        self.problem.check_decision(&self.params, rule)
    }
    fn reference(&self) -> Option<&'static Reference> {
        self.problem.reference()
    }
    fn run_episode(
        &self,
        spec: &Spec,
        point: usize,
        setup: EpisodeSetup,
        trace: bool,
    ) -> Result<EpisodeOutput, ExperimentError> {
        let kind = spec.config.belief.kind();
        let build = self.beliefs.entries.get(&kind).ok_or_else(|| {
            ExperimentError::Config(ConfigError::new(
                "belief.type",
                kind,
                format!("{} does not support it", self.name()),
            ))
        })?;
        let models = self.problem.hypotheses(&self.params)?;
        let world = models.first().cloned().ok_or_else(|| {
            ExperimentError::Config(ConfigError::new(
                "problem",
                self.name(),
                "built no hypothesis",
            ))
        })?;
        let labels = AdapterLabels {
            problem: &self.problem,
            world: &world,
        };
        let plan_change = |t: usize, a: &_| labels.plan_change(t, a);
        let job = Job {
            spec,
            point,
            setup,
            trace,
            labels: &labels,
            plan_change: &plan_change,
        };
        build(models, &job)
    }
}

/// A problem adapter behind a trait object, so a [`Registry`] can hold problems of any type.
trait ProblemEntry: Send + Sync {
    fn name(&self) -> &'static str;
    fn resolve(&self, config: &ProblemConfig) -> Result<Arc<dyn ResolvedProblem>, ConfigError>;
}

impl<P: Problem> ProblemEntry for P {
    fn name(&self) -> &'static str {
        Problem::name(self)
    }

    fn resolve(&self, config: &ProblemConfig) -> Result<Arc<dyn ResolvedProblem>, ConfigError> {
        let raw = serde_json::Value::Object(config.params.clone());
        let params: P::Params = serde_json::from_value(raw.clone())
            .map_err(|e| ConfigError::new("problem", crate::config::short(&raw), e.to_string()))?;
        let facts = self.check(&params)?;
        let canonical = match serde_json::to_value(&params) {
            Ok(serde_json::Value::Object(params)) => ProblemConfig {
                kind: config.kind.clone(),
                params,
            },
            Ok(_) | Err(_) => {
                return Err(ConfigError::new(
                    "problem",
                    config.kind.as_str(),
                    "the problem's parameters must serialise to a JSON object",
                ));
            }
        };
        Ok(Arc::new(Resolved {
            problem: self.clone(),
            params,
            facts,
            beliefs: self.beliefs(),
            canonical,
        }))
    }
}

/// The problems a config's `problem.type` may name. The `mdh` binary's registry holds the
/// built-in problems (crate `mdh-adapters`); an outside crate builds its own and hands it to
/// [`crate::cli::main_with`].
#[derive(Clone, Default)]
pub struct Registry {
    problems: Vec<Arc<dyn ProblemEntry>>,
}

impl std::fmt::Debug for Registry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.names()).finish()
    }
}

impl Registry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a problem; one with the same name is replaced (so a crate can override a built-in).
    pub fn with<P: Problem>(mut self, problem: P) -> Self {
        self.problems.retain(|p| p.name() != problem.name());
        self.problems.push(Arc::new(problem));
        self
    }

    /// The registered names, in registration order.
    pub fn names(&self) -> Vec<&'static str> {
        self.problems.iter().map(|p| p.name()).collect()
    }

    /// Parses and checks a config's `problem` block with the adapter its `type` names.
    pub fn resolve(&self, config: &ProblemConfig) -> Result<Arc<dyn ResolvedProblem>, ConfigError> {
        match self.problems.iter().find(|p| p.name() == config.kind) {
            Some(p) => p.resolve(config),
            None => Err(ConfigError::new(
                "problem.type",
                format!("{:?}", config.kind),
                format!("unknown problem; registered: {}", self.names().join(", ")),
            )),
        }
    }
}
