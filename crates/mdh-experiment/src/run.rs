//! One unit of an experiment: the MDH-BMDP and the planner built from the spec, run through
//! mdh-sim's loop with the decision-metrics and trace observers.

use crate::ExperimentError;
use crate::config::{
    BeliefConfig, ConfigError, ParticleFilterOptions, PlannerConfig, RolloutConfig, Spec,
};
use crate::problem::Labels;
use crate::record::{ActionCounts, RunRecord, StepRecord, TraceRecorder};
use mdh_core::{
    ActionOf, Actions, ConstantValue, FixedPolicy, HypothesisReward, JointBelief, MdhBmdp,
    ObservationModel, PlanInfo, Planner, Pomdp, RandomPolicy, StateRollout, Updater,
};
use mdh_planner::{Dpw, FixedPlanner, FoRollout, MdhPomcpow, RandomPlanner};
use mdh_sim::{
    DecisionMetrics, EpisodeEnd, EpisodeMetrics, EpisodeSetup, Observer, SimError, Unit, simulate,
    unit_seed,
};

/// What one episode produced: its metrics, its per-step trace (empty when not recorded) and how
/// often it took each action.
pub type EpisodeOutput = (EpisodeMetrics, Vec<StepRecord>, ActionCounts);

/// Everything one episode needs besides the models.
pub(crate) struct Job<'a, M: Pomdp> {
    pub spec: &'a Spec,
    pub point: usize,
    pub setup: EpisodeSetup,
    pub trace: bool,
    pub labels: &'a dyn Labels<M>,
    /// The adapter's plan-change test (`labels.plan_change`), as the decision metrics take it.
    pub plan_change: mdh_sim::metrics::PlanChange<'a, M::Action>,
}

impl<M: Pomdp> Job<'_, M> {
    /// The sweep point's hypothesis reward.
    pub fn reward(&self) -> HypothesisReward {
        self.spec.points[self.point].hypothesis_reward
    }

    /// The particle filter options (validation made sure the belief is one).
    pub fn particle_filter(&self) -> Result<ParticleFilterOptions, ExperimentError> {
        match &self.spec.config.belief {
            BeliefConfig::ParticleFilter(o) => Ok(*o),
            _ => Err(self.wrong_belief("particle_filter")),
        }
    }

    /// The error for a belief entry called with another belief's config (a bug, not user input).
    pub fn wrong_belief(&self, want: &str) -> ExperimentError {
        ExperimentError::Config(ConfigError::new(
            "belief.type",
            self.spec.config.belief.kind(),
            format!("the {want:?} builder was called with another belief"),
        ))
    }
}

/// Plans from the real belief reduced by `reduce` (PFT-DPW's in-tree particle budget,
/// `belief.tree_particles`): the planner's tree starts from, and keeps, the smaller particle sets,
/// while the loop goes on updating the real belief.
struct ReducedRoot<'a, P: Planner> {
    inner: &'a mut P,
    reduce: &'a dyn Fn(&P::Belief) -> P::Belief,
}

impl<P: Planner> Planner for ReducedRoot<'_, P> {
    type Belief = P::Belief;
    type Action = P::Action;
    fn action<R: mdh_core::rand::Rng + ?Sized>(
        &mut self,
        b: &P::Belief,
        rng: &mut R,
    ) -> mdh_core::Result<(P::Action, PlanInfo<P::Action>)> {
        self.inner.action(&(self.reduce)(b), rng)
    }
}

/// [`simulate`] with `planner`, through [`ReducedRoot`] when there is a reduction.
fn episode<U, P, O>(
    world: &U::Model,
    bmdp: &MdhBmdp<U>,
    planner: &mut P,
    setup: &EpisodeSetup,
    observer: &mut O,
    reduce: RootReduction<'_, U::Belief>,
) -> Result<EpisodeEnd, SimError>
where
    U: Updater,
    P: Planner<Belief = JointBelief<U::Belief>, Action = ActionOf<U>>,
    O: Observer<U::Model, MdhBmdp<U>>,
{
    match reduce {
        Some(reduce) => simulate(
            world,
            bmdp,
            &mut ReducedRoot {
                inner: planner,
                reduce,
            },
            setup,
            observer,
        ),
        None => simulate(world, bmdp, planner, setup, observer),
    }
}

/// How an episode's planner sees the real belief: as it is, or reduced for the tree.
pub(crate) type RootReduction<'a, B> = Option<&'a dyn Fn(&JointBelief<B>) -> JointBelief<B>>;

/// Runs one episode of `bmdp` with the spec's planner: the true world is the true hypothesis'
/// model (fixed by the config or drawn from the prior with the episode's seed). With `reduce`,
/// every plan starts from the reduced real belief.
pub(crate) fn run_bmdp<U: Updater>(
    bmdp: &MdhBmdp<U>,
    job: &Job<'_, U::Model>,
    reduce: RootReduction<'_, U::Belief>,
) -> Result<EpisodeOutput, ExperimentError>
where
    U::Model: ObservationModel + Clone,
{
    let PlannerConfig::Pomcpow(o) = &job.spec.config.planner else {
        return run_bmdp_without_likelihood(bmdp, job, reduce);
    };
    let cfg = o.search.clone();
    let mut episode = Episode::new(bmdp, job)?;
    match &o.rollout {
        RolloutConfig::Random {} => {
            let p = MdhPomcpow::from_bmdp(bmdp, cfg, FoRollout(RandomPolicy))?;
            episode.run(&mut p.for_bmdp(bmdp), reduce)?
        }
        RolloutConfig::Fixed { action } => {
            let a = nth_action(episode.world, *action)?;
            let p = MdhPomcpow::from_bmdp(bmdp, cfg, FoRollout(FixedPolicy(a)))?;
            episode.run(&mut p.for_bmdp(bmdp), reduce)?
        }
        RolloutConfig::Constant { value } => {
            let p = MdhPomcpow::from_bmdp(bmdp, cfg, ConstantValue(*value))?;
            episode.run(&mut p.for_bmdp(bmdp), reduce)?
        }
    };
    episode.finish()
}

/// [`run_bmdp`] for models without an observation likelihood (`ObservationModel`): every planner
/// but the POMCPOW-style one, which weights its particles by that likelihood (validation names
/// `planner.type` before a run starts; this error is the guard behind it).
pub(crate) fn run_bmdp_without_likelihood<U: Updater>(
    bmdp: &MdhBmdp<U>,
    job: &Job<'_, U::Model>,
    reduce: RootReduction<'_, U::Belief>,
) -> Result<EpisodeOutput, ExperimentError>
where
    U::Model: Clone,
{
    let mut episode = Episode::new(bmdp, job)?;
    let world = episode.world;
    match &job.spec.config.planner {
        PlannerConfig::Random {} => episode.run(&mut RandomPlanner::new(bmdp), reduce)?,
        PlannerConfig::Fixed { action } => {
            episode.run(&mut FixedPlanner::new(nth_action(world, *action)?), reduce)?
        }
        PlannerConfig::Dpw(o) => {
            let cfg = o.search.clone();
            match &o.rollout {
                RolloutConfig::Random {} => episode.run(
                    &mut Dpw::new(bmdp, cfg, StateRollout(RandomPolicy))?,
                    reduce,
                )?,
                RolloutConfig::Fixed { action } => {
                    let a = nth_action(world, *action)?;
                    episode.run(
                        &mut Dpw::new(bmdp, cfg, StateRollout(FixedPolicy(a)))?,
                        reduce,
                    )?
                }
                RolloutConfig::Constant { value } => {
                    episode.run(&mut Dpw::new(bmdp, cfg, ConstantValue(*value))?, reduce)?
                }
            }
        }
        PlannerConfig::Pomcpow(_) => {
            return Err(ConfigError::new(
                "planner.type",
                "\"pomcpow\"",
                "needs the problem's observation likelihood (ObservationModel), which this \
                 belief's model does not provide",
            )
            .into());
        }
    };
    episode.finish()
}

/// One episode's world, observers and setup, for any planner.
struct Episode<'a, U: Updater> {
    bmdp: &'a MdhBmdp<U>,
    world: &'a U::Model,
    setup: &'a EpisodeSetup,
    observer: (
        DecisionMetrics<'a, ActionOf<U>>,
        TraceRecorder<'a, U::Model>,
    ),
}

impl<'a, U: Updater> Episode<'a, U> {
    /// The true hypothesis (fixed by the config or drawn from the prior with the episode's seed)
    /// and the observers.
    fn new(bmdp: &'a MdhBmdp<U>, job: &'a Job<'a, U::Model>) -> Result<Self, ExperimentError> {
        let n = bmdp.updaters().len();
        let truth = match job.spec.true_hypothesis {
            Some(h) if h < n => h,
            Some(h) => {
                return Err(ConfigError::new(
                    "true_hypothesis",
                    h,
                    format!("must be below the number of hypotheses ({n})"),
                )
                .into());
            }
            None => mdh_sim::draw_true_hypothesis(bmdp.prior(), job.setup.seed),
        };
        let labels = job.labels;
        Ok(Self {
            bmdp,
            world: bmdp.updaters()[truth].model(),
            setup: &job.setup,
            observer: (
                DecisionMetrics::new(truth, *bmdp.decision_rule(), Some(job.plan_change)),
                TraceRecorder::new(labels, job.trace),
            ),
        })
    }

    fn run<P>(
        &mut self,
        planner: &mut P,
        reduce: RootReduction<'_, U::Belief>,
    ) -> Result<(), ExperimentError>
    where
        P: Planner<Belief = JointBelief<U::Belief>, Action = ActionOf<U>>,
    {
        episode(
            self.world,
            self.bmdp,
            planner,
            self.setup,
            &mut self.observer,
            reduce,
        )?;
        Ok(())
    }

    fn finish(self) -> Result<EpisodeOutput, ExperimentError> {
        let (metrics, trace) = self.observer;
        let metrics = metrics.into_metrics().ok_or_else(|| {
            ExperimentError::Mismatch("the episode ended without its metrics".into())
        })?;
        let (steps, counts) = trace.into_parts();
        Ok((metrics, steps, counts))
    }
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

/// Runs one unit of `spec` and returns its record.
pub fn run_unit(spec: &Spec, unit: Unit) -> Result<RunRecord, ExperimentError> {
    let seed = unit_seed(spec.config.seed, unit);
    let setup = EpisodeSetup {
        seed,
        max_steps: spec.max_steps,
    };
    let p = &spec.points[unit.point];
    let start = std::time::Instant::now();
    let (metrics, trace, action_counts) = spec
        .problem
        .run_episode(spec, unit.point, setup, spec.config.record_trace)
        .map_err(|e| ExperimentError::Run {
            point: unit.point,
            run: unit.run,
            source: Box::new(e),
        })?;
    let record = RunRecord {
        config_hash: spec.hash.clone(),
        point: unit.point,
        label: p.label(),
        reward: p.reward,
        weight: p.weight,
        run: unit.run,
        seed,
        metrics,
        trace,
        action_counts,
        wall_time_s: start.elapsed().as_secs_f64(),
    };
    // What is stored must read back: a value that overflowed (JSON writes it as null) or an
    // impossible index fails the run here, naming the field, instead of reaching runs.jsonl.
    crate::store::check_record(spec, &record).map_err(|why| ExperimentError::Run {
        point: unit.point,
        run: unit.run,
        source: Box::new(ExperimentError::Mismatch(format!(
            "the run's record cannot be stored: {why}"
        ))),
    })?;
    Ok(record)
}
