//! One unit of an experiment: the MDH-BMDP a problem's belief builds, the planner the spec
//! names, run through mdh-sim's loop with the decision-metrics and trace observers.
//!
//! `plan_episode` is the one place that turns a planner config into a planner: one arm per
//! planner, each with one leaf value estimate (`Leaf`) whatever the rollout config.

use crate::error::{ConfigError, ExperimentError};
use crate::record::{ActionCounts, EpisodeOutput, RootStat, RunRecord, StepRecord};
use crate::schema::{PlannerConfig, PomcpowOptions, RolloutConfig};
use crate::spec::{Spec, check_record};
use mdh_core::{
    ActionOf, Actions, ConstantValue, FixedPolicy, HypothesisReward, JointBelief, MdhBmdp,
    ObservationModel, PlanInfo, Planner, Pomdp, RandomPolicy, RolloutPolicy, StateRollout, Updater,
    ValueEstimate,
};
use mdh_planner::{Dpw, FixedPlanner, FoRollout, MdhPomcpow, RandomPlanner};
use mdh_sim::{
    DecisionMetrics, EpisodeEnd, EpisodeSetup, Observer, SimError, Step, Unit, simulate,
};

/// Labels and plan-change test of a problem for one episode (hypothesis 0's model at hand).
pub(crate) trait Labels<M: Pomdp>: Sync {
    fn action_label(&self, a: &M::Action) -> String;
    fn observation_summary(&self, o: &M::Observation) -> serde_json::Value;
    fn plan_change(&self, t: usize, a: &M::Action) -> Option<bool>;
}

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
    /// The sweep point's hypothesis reward (under the spec's decision rule).
    pub fn reward(&self) -> mdh_core::Result<HypothesisReward> {
        self.spec.points[self.point].hypothesis_reward(self.spec.rule)
    }
}

/// Records every step of an episode of the MDH-BMDP (POMDPs.jl's `HistoryRecorder`), with the
/// problem's labels, when enabled; counts the actions taken in any case.
pub(crate) struct TraceRecorder<'a, M: Pomdp> {
    labels: &'a dyn Labels<M>,
    enabled: bool,
    steps: Vec<StepRecord>,
    counts: ActionCounts,
}

impl<'a, M: Pomdp> TraceRecorder<'a, M> {
    pub fn new(labels: &'a dyn Labels<M>, enabled: bool) -> Self {
        Self {
            labels,
            enabled,
            steps: Vec::new(),
            counts: ActionCounts::new(),
        }
    }

    /// The recorded steps and the action counts.
    pub fn into_parts(self) -> (Vec<StepRecord>, ActionCounts) {
        (self.steps, self.counts)
    }
}

impl<M: Pomdp, U: Updater<Model = M>> Observer<M, MdhBmdp<U>> for TraceRecorder<'_, M> {
    fn on_step(&mut self, step: &Step<'_, M, MdhBmdp<U>>) -> Result<(), SimError> {
        *self
            .counts
            .entry(self.labels.action_label(step.action))
            .or_default() += 1;
        if !self.enabled {
            return Ok(());
        }
        let t = step.belief.t();
        let root = step
            .plan
            .root
            .iter()
            .map(|r| RootStat {
                action: self.labels.action_label(&r.action),
                n: r.visits,
                // An unvisited action's Q may be the planner's -inf/NaN sentinel: record it as 0
                // with its visit count 0 so the trace stays valid JSON.
                q: if r.q.is_finite() { r.q } else { 0.0 },
            })
            .collect();
        self.steps.push(StepRecord {
            t,
            action: self.labels.action_label(step.action),
            observation: self.labels.observation_summary(step.observation),
            base_reward: step.reward,
            hypothesis_probs: step.next_belief.hypothesis_probs(),
            root,
            queries: step.plan.queries,
            plan_time_s: step.plan.elapsed.as_secs_f64(),
            plan_change: self.labels.plan_change(t, step.action),
            recoveries: step.update.recoveries.len(),
        });
        Ok(())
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

/// The rollout policy of a config's `rollout`: uniformly random or one fixed action.
#[derive(Debug, Clone)]
pub(crate) enum LeafPolicy<A> {
    /// `{"type": "random"}`.
    Random(RandomPolicy),
    /// `{"type": "fixed", "action": i}`.
    Fixed(FixedPolicy<A>),
}

impl<P: Pomdp + ?Sized> RolloutPolicy<P> for LeafPolicy<P::Action>
where
    P::Action: Clone,
{
    fn action<R: mdh_core::rand::Rng + ?Sized>(
        &mut self,
        pomdp: &P,
        s: &P::State,
        rng: &mut R,
    ) -> P::Action {
        match self {
            Self::Random(p) => p.action(pomdp, s, rng),
            Self::Fixed(p) => p.action(pomdp, s, rng),
        }
    }

    fn closed_form_value(&self, pomdp: &P, s: &P::State, depth: usize) -> Option<f64> {
        match self {
            Self::Random(p) => p.closed_form_value(pomdp, s, depth),
            Self::Fixed(p) => p.closed_form_value(pomdp, s, depth),
        }
    }
}

/// The leaf value estimate of a config's `rollout`, for any tree search: a rollout `R` (DPW's
/// `StateRollout`, POMCPOW's `FoRollout`, over a [`LeafPolicy`]) or a constant. Each arm does
/// exactly what the type it wraps does, so a search's random draws are those of that type.
#[derive(Debug, Clone)]
pub(crate) enum Leaf<R> {
    /// A rollout with the config's policy.
    Rollout(R),
    /// `{"type": "constant", "value": v}`.
    Constant(ConstantValue),
}

impl<R> Leaf<R> {
    /// The leaf value of `rollout` for the problem `world`, with `wrap` turning the policy into
    /// the search's rollout.
    fn new<P: Pomdp>(
        world: &P,
        rollout: &RolloutConfig,
        wrap: impl FnOnce(LeafPolicy<P::Action>) -> R,
    ) -> mdh_core::Result<Self> {
        Ok(match rollout {
            RolloutConfig::Random {} => Self::Rollout(wrap(LeafPolicy::Random(RandomPolicy))),
            RolloutConfig::Fixed { action } => Self::Rollout(wrap(LeafPolicy::Fixed(FixedPolicy(
                nth_action(world, *action)?,
            )))),
            RolloutConfig::Constant { value } => Self::Constant(ConstantValue(*value)),
        })
    }
}

impl<M: ?Sized, S: ?Sized, R: ValueEstimate<M, S>> ValueEstimate<M, S> for Leaf<R> {
    fn estimate<G: mdh_core::rand::Rng + ?Sized>(
        &mut self,
        model: &M,
        s: &S,
        depth: usize,
        rng: &mut G,
    ) -> mdh_core::Result<f64> {
        match self {
            Self::Rollout(r) => r.estimate(model, s, depth, rng),
            Self::Constant(c) => ValueEstimate::<M, S>::estimate(c, model, s, depth, rng),
        }
    }
}

/// The POMCPOW-style planner's arm of [`plan_episode`]: only for models with an observation
/// likelihood (`ObservationModel`), which it weights its particles by.
type PomcpowArm<U> = fn(
    &mut Episode<'_, U>,
    &MdhBmdp<U>,
    &PomcpowOptions,
    RootReduction<'_, <U as Updater>::Belief>,
) -> Result<(), ExperimentError>;

/// Runs one episode of `bmdp` with the spec's planner, for models with an observation
/// likelihood (every planner).
pub(crate) fn run_bmdp<U: Updater>(
    bmdp: &MdhBmdp<U>,
    job: &Job<'_, U::Model>,
    reduce: RootReduction<'_, U::Belief>,
) -> Result<EpisodeOutput, ExperimentError>
where
    U::Model: ObservationModel + Clone,
{
    plan_episode(bmdp, job, reduce, Some(pomcpow_arm::<U>))
}

/// [`run_bmdp`] for models without an observation likelihood: every planner but the
/// POMCPOW-style one (validation names `planner.type` before a run starts; the error here is the
/// guard behind it).
pub(crate) fn run_bmdp_without_likelihood<U: Updater>(
    bmdp: &MdhBmdp<U>,
    job: &Job<'_, U::Model>,
    reduce: RootReduction<'_, U::Belief>,
) -> Result<EpisodeOutput, ExperimentError>
where
    U::Model: Clone,
{
    plan_episode(bmdp, job, reduce, None)
}

fn pomcpow_arm<U: Updater>(
    episode: &mut Episode<'_, U>,
    bmdp: &MdhBmdp<U>,
    o: &PomcpowOptions,
    reduce: RootReduction<'_, U::Belief>,
) -> Result<(), ExperimentError>
where
    U::Model: ObservationModel + Clone,
{
    let leaf = Leaf::new(episode.world, &o.rollout, FoRollout)?;
    let p = MdhPomcpow::from_bmdp(bmdp, o.search.clone(), leaf)?;
    episode.run(&mut p.for_bmdp(bmdp), reduce)
}

/// The one place that turns the spec's planner config into a planner of `bmdp` and runs the
/// episode with it (the true world is the true hypothesis' model, fixed by the config or drawn
/// from the prior with the episode's seed; with `reduce`, every plan starts from the reduced real
/// belief). Adding a planner is one arm here.
fn plan_episode<U: Updater>(
    bmdp: &MdhBmdp<U>,
    job: &Job<'_, U::Model>,
    reduce: RootReduction<'_, U::Belief>,
    pomcpow: Option<PomcpowArm<U>>,
) -> Result<EpisodeOutput, ExperimentError>
where
    U::Model: Clone,
{
    let mut episode = Episode::new(bmdp, job)?;
    let world = episode.world;
    match &job.spec.planner {
        PlannerConfig::Random {} => episode.run(&mut RandomPlanner::new(bmdp), reduce)?,
        PlannerConfig::Fixed { action } => {
            episode.run(&mut FixedPlanner::new(nth_action(world, *action)?), reduce)?
        }
        PlannerConfig::Dpw(o) => {
            let leaf = Leaf::new(world, &o.rollout, StateRollout)?;
            episode.run(&mut Dpw::new(bmdp, o.search.clone(), leaf)?, reduce)?
        }
        PlannerConfig::Pomcpow(o) => match pomcpow {
            Some(arm) => arm(&mut episode, bmdp, o, reduce)?,
            None => {
                return Err(ConfigError::new(
                    "planner.type",
                    "\"pomcpow\"",
                    "needs the problem's observation likelihood (ObservationModel), which this \
                     belief's model does not provide",
                )
                .into());
            }
        },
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
    let seed = spec.unit_seed(unit);
    let setup = EpisodeSetup {
        seed,
        max_steps: spec.max_steps,
    };
    let p = &spec.points[unit.point];
    let start = std::time::Instant::now();
    let (metrics, trace, action_counts) = spec
        .problem
        .run_episode(spec, unit.point, setup, spec.record_trace)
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
    check_record(spec, &record).map_err(|why| ExperimentError::Run {
        point: unit.point,
        run: unit.run,
        source: Box::new(ExperimentError::Mismatch(format!(
            "the run's record cannot be stored: {why}"
        ))),
    })?;
    Ok(record)
}
