//! The [`Problem`] adapter trait and the [`Beliefs`] a problem declares.
//!
//! A problem crate knows only mdh-core; its adapter (a small `impl Problem`) tells this layer
//! what the config cannot: the parameters' type, how to build one model per hypothesis, which
//! beliefs the models support, and how to label actions and observations in the trace. Which
//! beliefs a problem supports is written once, in [`Problem::beliefs`]: resolving a config binds
//! the config's belief to its entry there (or names the kinds there are), and the episode is
//! built by that entry. Every `Problem` is a [`ProblemEntry`] of a [`crate::spec::Registry`].
//! Nothing here matches on a problem's name.

use crate::error::{ConfigError, ExperimentError};
use crate::record::EpisodeOutput;
use crate::reference::Reference;
use crate::run::{Job, Labels, RootReduction, run_bmdp, run_bmdp_without_likelihood};
use crate::schema::{BeliefConfig, BeliefKind, ParticleFilterOptions, ProblemConfig, short};
use crate::spec::{ProblemEntry, ProblemFacts, ResolvedProblem, Spec, unsupported_belief};
use mdh_belief::{Ukf, UkfConfig, gm_ukf, mm_factored_pf, mm_pf};
use mdh_core::{
    Actions, DecisionRule, FactoredPomdp, GaussianModel, MdhBmdp, ObservationModel, Pomdp,
    ReduceBelief, Updater,
};
use mdh_sim::EpisodeSetup;
use serde::Serialize;
use serde::de::DeserializeOwned;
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

/// One episode of a bound belief: the hypotheses' models in, the episode's output out.
type EpisodeFn<M> =
    Arc<dyn Fn(Vec<M>, &Job<'_, M>) -> Result<EpisodeOutput, ExperimentError> + Send + Sync>;

/// Binds a particle filter's options (joint or factored) to its episode.
type ParticleBinder<M> = Arc<dyn Fn(ParticleFilterOptions) -> EpisodeFn<M> + Send + Sync>;

/// Binds a UKF's options to its episode.
type UkfBinder<M> = Arc<dyn Fn(UkfConfig) -> EpisodeFn<M> + Send + Sync>;

/// The beliefs a problem's models support, each with how to build it: a builder whose methods
/// exist only where the model implements the capability the filter needs.
///
/// ```ignore
/// Beliefs::new().particle_filter().factored_particle_filter()   // a FactoredPomdp
/// Beliefs::new().ukf::<6, 3>().particle_filter()                // a GaussianModel<6, 3>
/// Beliefs::new().exact(MyExactUpdater::new)                     // the problem's own updater
/// ```
pub struct Beliefs<M: Pomdp> {
    particle_filter: Option<ParticleBinder<M>>,
    factored_particle_filter: Option<ParticleBinder<M>>,
    ukf: Option<UkfBinder<M>>,
    exact: Option<EpisodeFn<M>>,
    ukf_dimension: Option<usize>,
    /// Whether the UKF's model has an observation likelihood (every other kind needs one).
    ukf_has_likelihood: bool,
}

impl<M: Pomdp> Default for Beliefs<M> {
    fn default() -> Self {
        Self {
            particle_filter: None,
            factored_particle_filter: None,
            ukf: None,
            exact: None,
            ukf_dimension: None,
            ukf_has_likelihood: true,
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
        [
            (BeliefKind::ParticleFilter, self.particle_filter.is_some()),
            (
                BeliefKind::FactoredParticleFilter,
                self.factored_particle_filter.is_some(),
            ),
            (BeliefKind::Ukf, self.ukf.is_some()),
            (BeliefKind::Exact, self.exact.is_some()),
        ]
        .into_iter()
        .filter_map(|(k, there)| there.then_some(k))
        .collect()
    }

    /// Whether the model behind `kind` has an observation likelihood (what the `pomcpow` planner
    /// needs).
    pub fn has_likelihood(&self, kind: BeliefKind) -> bool {
        kind != BeliefKind::Ukf || self.ukf_has_likelihood
    }

    /// The episode of the belief `b` asks for, its options bound; refused, naming the field and
    /// the kinds there are, when `problem` does not support it.
    fn bind(&self, problem: &str, b: &BeliefConfig) -> Result<EpisodeFn<M>, ConfigError> {
        let bound = match b {
            BeliefConfig::ParticleFilter(o) if o.factored => {
                self.factored_particle_filter.as_ref().map(|f| f(*o))
            }
            BeliefConfig::ParticleFilter(o) => self.particle_filter.as_ref().map(|f| f(*o)),
            BeliefConfig::Ukf(u) => self.ukf.as_ref().map(|f| f(*u)),
            BeliefConfig::Exact {} => self.exact.clone(),
        };
        bound.ok_or_else(|| unsupported_belief(problem, &self.kinds(), b))
    }

    /// The problem's own updater (`{"type": "exact"}`), one per hypothesis model.
    pub fn exact<U, F>(mut self, make: F) -> Self
    where
        M: ObservationModel + Clone,
        U: Updater<Model = M> + 'static,
        F: Fn(M) -> U + Send + Sync + 'static,
    {
        self.exact = Some(Arc::new(move |models, job| {
            let updaters = models.into_iter().map(&make).collect();
            let bmdp = MdhBmdp::new(updaters, job.spec.prior.clone(), job.reward()?)?;
            run_bmdp(&bmdp, job, None)
        }));
        self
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

/// The binder of a multiple-model particle filter built by `build`, with the config's common
/// random numbers and in-tree particle budget (`tree_particles`) options.
fn particle_binder<M, U>(build: MmBuilder<M, U>) -> ParticleBinder<M>
where
    M: ObservationModel + Clone + Send + Sync + 'static,
    U: ReduceBelief<Model = M> + 'static,
{
    Arc::new(move |o: ParticleFilterOptions| -> EpisodeFn<M> {
        Arc::new(move |models, job| {
            let bmdp = build(models, o.filter, job.spec.prior.clone(), job.reward()?)?
                .with_common_random_numbers(o.common_random_numbers);
            match o.tree_particles {
                Some(n) => run_bmdp(&bmdp, job, Some(&|b| bmdp.reduced_belief(b, n))),
                None => run_bmdp(&bmdp, job, None),
            }
        })
    })
}

impl<M: ObservationModel + Clone + Send + Sync + 'static> Beliefs<M> {
    /// A bootstrap particle filter per hypothesis (MM-PF, `{"type": "particle_filter"}`).
    pub fn particle_filter(mut self) -> Self {
        self.particle_filter = Some(particle_binder(mm_pf::<M>));
        self
    }

    /// A UKF per hypothesis over the model's `N`-dimensional Gaussian part with `K`-dimensional
    /// measurements (GM-UKF, `{"type": "ukf"}`).
    pub fn ukf<const N: usize, const K: usize>(self) -> Self
    where
        M: GaussianModel<N, K>,
    {
        self.with_ukf::<N, K>(true, run_bmdp::<Ukf<M, N, K>>)
    }
}

impl<M: FactoredPomdp + ObservationModel + Clone + Send + Sync + 'static> Beliefs<M> {
    /// One particle set per state factor per hypothesis (`"factored": true`).
    pub fn factored_particle_filter(mut self) -> Self {
        self.factored_particle_filter = Some(particle_binder(mm_factored_pf::<M>));
        self
    }
}

impl<M: Pomdp + Clone + Send + Sync + 'static> Beliefs<M> {
    /// A UKF per hypothesis (`{"type": "ukf"}`) for a model that is a `GaussianModel<N, K>` but
    /// has no particle likelihood (`ObservationModel`): every planner but `pomcpow`, which
    /// weights its particles by that likelihood (a config asking for it is refused, naming
    /// `planner.type`).
    pub fn ukf_without_likelihood<const N: usize, const K: usize>(self) -> Self
    where
        M: GaussianModel<N, K>,
    {
        self.with_ukf::<N, K>(false, run_bmdp_without_likelihood::<Ukf<M, N, K>>)
    }

    /// The GM-UKF entry: a UKF with the config's options per hypothesis model, its episode run
    /// by `run` (with or without the planners that need an observation likelihood).
    fn with_ukf<const N: usize, const K: usize>(
        mut self,
        has_likelihood: bool,
        run: BmdpRun<Ukf<M, N, K>>,
    ) -> Self
    where
        M: GaussianModel<N, K>,
    {
        self.ukf_dimension = Some(N);
        self.ukf_has_likelihood = has_likelihood;
        self.ukf = Some(Arc::new(move |cfg: UkfConfig| -> EpisodeFn<M> {
            Arc::new(move |models, job| {
                let bmdp = gm_ukf::<M, N, K>(models, cfg, job.spec.prior.clone(), job.reward()?)?;
                run(&bmdp, job, None)
            })
        }));
        self
    }
}

/// How an episode of an MDH-BMDP over updaters `U` is run (`run_bmdp` or
/// `run_bmdp_without_likelihood`).
type BmdpRun<U> = for<'a, 'b> fn(
    &'a MdhBmdp<U>,
    &'a Job<'b, <U as Updater>::Model>,
    RootReduction<'a, <U as Updater>::Belief>,
) -> Result<EpisodeOutput, ExperimentError>;

/// Labels and plan-change test of a problem for one episode (hypothesis 0's model at hand).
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

struct Resolved<P: Problem> {
    problem: P,
    params: P::Params,
    facts: ProblemFacts,
    /// The models' discount factor.
    discount: f64,
    canonical: ProblemConfig,
    /// The config's belief, bound.
    episode: EpisodeFn<P::Model>,
    ukf_dimension: Option<usize>,
    has_likelihood: bool,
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
    fn discount(&self) -> f64 {
        self.discount
    }
    fn ukf_dimension(&self) -> Option<usize> {
        self.ukf_dimension
    }
    fn state_bytes(&self) -> usize {
        std::mem::size_of::<<P::Model as Pomdp>::State>()
    }
    fn has_likelihood(&self) -> bool {
        self.has_likelihood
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
        (self.episode)(models, &job)
    }
}

/// Checks the adapter's [`ProblemFacts`] against the models its parameters build: as many
/// hypotheses and (for a finite action space) as many actions, so that every index a config
/// gives is checked against what a run will see. A mismatch is the adapter's bug, named so.
fn check_facts<M: Pomdp>(
    name: &str,
    facts: &ProblemFacts,
    models: &[M],
) -> Result<(), ConfigError> {
    let wrong = |what: &str, said: usize, built: usize| {
        ConfigError::new(
            "problem",
            name,
            format!(
                "the adapter's ProblemFacts say {said} {what} but its models have {built}: fix \
                 the adapter's `check` (or build the facts with `ProblemFacts::of`)"
            ),
        )
    };
    if facts.hypotheses != models.len() {
        return Err(wrong("hypotheses", facts.hypotheses, models.len()));
    }
    if let Some(Actions::Finite(a)) = models.first().map(Pomdp::actions)
        && a.len() != facts.actions
    {
        return Err(wrong("actions", facts.actions, a.len()));
    }
    Ok(())
}

impl<P: Problem> ProblemEntry for P {
    fn problem_name(&self) -> &'static str {
        self.name()
    }

    fn resolve(
        &self,
        config: &ProblemConfig,
        belief: &BeliefConfig,
    ) -> Result<Arc<dyn ResolvedProblem>, ConfigError> {
        let raw = serde_json::Value::Object(config.params.clone());
        let params: P::Params = serde_json::from_value(raw.clone())
            .map_err(|e| ConfigError::new("problem", short(&raw), e.to_string()))?;
        let facts = self.check(&params)?;
        let models = self
            .hypotheses(&params)
            .map_err(|e| ConfigError::from_core("problem", e))?;
        check_facts(self.name(), &facts, &models)?;
        let discount = models.first().map_or(1.0, Pomdp::discount);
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
        let beliefs = self.beliefs();
        let episode = beliefs.bind(self.name(), belief)?;
        Ok(Arc::new(Resolved {
            problem: self.clone(),
            params,
            facts,
            discount,
            canonical,
            episode,
            ukf_dimension: beliefs.ukf_dimension,
            has_likelihood: beliefs.has_likelihood(belief.kind()),
        }))
    }
}
