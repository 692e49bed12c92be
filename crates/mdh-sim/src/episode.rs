//! One episode of the plan-act-observe-estimate loop, generic over the updater and the planner.
//!
//! The loop is the only code here: what is recorded, written or displayed is done by
//! [`StepObserver`]s (as POMDPs.jl's `HistoryRecorder` or argmin's observers), so the loop stays
//! the same whether a run is traced, streamed to JSONL or shown on a progress bar.

use mdh_core::{
    ActionOf, JointBelief, MdhBmdp, ObservationOf, Planner, Pomdp, Updater, derive_seed,
    rng_from_seed,
};
use rand::RngExt;
use serde::{Deserialize, Serialize};

/// Sub-stream indices under a run's seed: one generator per purpose, so that (e.g.) a planner
/// drawing more numbers never changes the true world's trajectory.
mod stream {
    pub const WORLD: u64 = 0;
    pub const BELIEF: u64 = 1;
    pub const PLANNER: u64 = 2;
    pub const TRUTH: u64 = 3;
}

/// What a problem tells the loop beyond the core interfaces: how to label actions, how to
/// summarise observations for the trace, and whether an action changes a nominal plan.
pub trait EpisodeHooks<A, O> {
    /// A short label of an action for the trace and the root statistics (e.g. `"2"`).
    fn action_label(&self, a: &A) -> String;
    /// A compact JSON summary of an observation.
    fn observation_summary(&self, o: &O) -> serde_json::Value;
    /// Whether action `a` at step `t` departs from the problem's nominal plan (`None` when the
    /// problem has no nominal plan).
    fn plan_change(&self, _t: usize, _a: &A) -> Option<bool> {
        None
    }
}

/// Root statistics of one action after a planning call.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RootStat {
    /// The action's label.
    pub action: String,
    /// Visit count `N(b, a)`.
    pub n: u64,
    /// Value estimate `Q(b, a)`.
    pub q: f64,
}

/// One step of an episode, as recorded in the trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Step index `t` of the belief the action was planned from (0 = initial belief).
    pub t: usize,
    /// The action taken.
    pub action: String,
    /// Summary of the observation received.
    pub observation: serde_json::Value,
    /// The base reward with the true state, `R(s_t, a, s_{t+1}, o)` (undiscounted).
    pub base_reward: f64,
    /// `b_H` after the update with this step's observation.
    pub hypothesis_probs: Vec<f64>,
    /// The planner's root statistics.
    pub root: Vec<RootStat>,
    /// Tree queries the planner performed.
    pub queries: u64,
    /// Wall-clock planning time in seconds (the only non-deterministic field).
    pub plan_time_s: f64,
    /// Whether the action changed the nominal plan (`None` when the problem has none).
    pub plan_change: Option<bool>,
    /// Number of filter recoveries in this step's update (all hypotheses).
    pub recoveries: usize,
}

/// The decision of an episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DecisionRecord {
    /// The step `t` of the belief at which `max b_H >= 1 - eps` first held.
    pub t: usize,
    /// The decided hypothesis.
    pub hypothesis: usize,
    /// `max b_H` at the decision.
    pub probability: f64,
    /// Whether the decided hypothesis is the true one.
    pub correct: bool,
    /// Whether the decision was made by the deadline `tau`.
    pub in_time: bool,
}

/// The metrics of one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    /// The true hypothesis index of this episode.
    pub true_hypothesis: usize,
    /// Steps taken (actions executed).
    pub steps: usize,
    /// Discounted cumulative base reward with the true states, `sum_t gamma^t r_t`.
    pub discounted_base_reward: f64,
    /// Undiscounted cumulative base reward.
    pub total_base_reward: f64,
    /// The decision, if one was made.
    pub decision: Option<DecisionRecord>,
    /// Correct decision by `tau`.
    pub success_in_time: bool,
    /// Correct decision by the end of the episode.
    pub success_late: bool,
    /// `b_H` at the decision.
    pub probs_at_decision: Option<Vec<f64>>,
    /// `b_H` at the end of the episode.
    pub final_probs: Vec<f64>,
    /// Steps whose action changed the nominal plan.
    pub plan_changes: usize,
    /// Mean wall-clock planning time per step in seconds (non-deterministic).
    pub mean_plan_time_s: f64,
    /// Mean tree queries per step.
    pub mean_queries: f64,
    /// Filter recoveries over the episode.
    pub recoveries: usize,
}

/// The coordinates of one episode: its seed, the true hypothesis and the step limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeSetup {
    /// The run's seed (every random stream of the episode is derived from it).
    pub seed: u64,
    /// The true hypothesis, or `None` to draw it from the prior with the run's seed.
    pub true_hypothesis: Option<usize>,
    /// At most this many steps (the problem's terminal condition may end it earlier).
    pub max_steps: usize,
}

/// Receives every step of an episode (the JSONL trace, a progress display, tracing).
pub trait StepObserver {
    /// Called after each step's update, with the step's record.
    fn on_step(&mut self, step: &StepRecord);
}

/// An observer that does nothing.
impl StepObserver for () {
    fn on_step(&mut self, _: &StepRecord) {}
}

/// Records every step (POMDPs.jl's `HistoryRecorder`).
#[derive(Debug, Clone, Default)]
pub struct TraceRecorder {
    /// The recorded steps, in order.
    pub steps: Vec<StepRecord>,
}

impl StepObserver for TraceRecorder {
    fn on_step(&mut self, step: &StepRecord) {
        self.steps.push(step.clone());
    }
}

/// Draws the true hypothesis from the prior with the run's seed (its own sub-stream).
pub fn draw_true_hypothesis(prior: &[f64], seed: u64) -> usize {
    let mut rng = rng_from_seed(derive_seed(seed, &[stream::TRUTH]));
    let u: f64 = rng.random();
    let mut acc = 0.0;
    for (i, p) in prior.iter().enumerate() {
        acc += p;
        if u < acc {
            return i;
        }
    }
    prior.iter().rposition(|p| *p > 0.0).unwrap_or(0)
}

fn check_finite(what: &str, t: usize, x: f64) -> mdh_core::Result<()> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(mdh_core::Error::Model(format!(
            "{what} is {x} at step {t}: non-finite values are not recorded"
        )))
    }
}

/// Runs one episode: from a true initial state of the true hypothesis' POMDP and the MDH-BMDP's
/// initial joint belief, repeat plan, act, observe, estimate until the true state is terminal or
/// `max_steps` actions were taken.
///
/// The true world is the true hypothesis' POMDP, `bmdp.updaters()[h].model()`. Each step's
/// planner generator is derived from `(seed, step)`, so a planner's randomness does not depend on
/// how many numbers earlier steps drew.
pub fn run_episode<U, P, H, Obs>(
    bmdp: &MdhBmdp<U>,
    planner: &mut P,
    hooks: &H,
    setup: &EpisodeSetup,
    observer: &mut Obs,
) -> mdh_core::Result<EpisodeMetrics>
where
    U: Updater,
    P: Planner<Belief = JointBelief<U::Belief>, Action = ActionOf<U>>,
    H: EpisodeHooks<ActionOf<U>, ObservationOf<U>> + ?Sized,
    Obs: StepObserver + ?Sized,
{
    let n = bmdp.updaters().len();
    let truth = match setup.true_hypothesis {
        Some(h) if h < n => h,
        Some(h) => {
            return Err(mdh_core::Error::invalid(
                "true_hypothesis",
                h,
                format!("must be below the number of hypotheses ({n})"),
            ));
        }
        None => draw_true_hypothesis(bmdp.prior(), setup.seed),
    };
    let world = bmdp.updaters()[truth].model();
    let gamma = world.discount();
    let rule = *bmdp.decision_rule();
    let mut world_rng = rng_from_seed(derive_seed(setup.seed, &[stream::WORLD]));
    let mut belief_rng = rng_from_seed(derive_seed(setup.seed, &[stream::BELIEF]));

    let mut s = world.initial_state(&mut world_rng);
    let mut b = bmdp.initial_belief(&mut belief_rng)?;
    let mut probs_at_decision = b.decision().map(|_| b.hypothesis_probs());

    let (mut disc, mut total, mut discount) = (0.0, 0.0, 1.0);
    let (mut plan_changes, mut plan_time, mut queries, mut recoveries) =
        (0usize, 0.0, 0u64, 0usize);
    let mut steps = 0usize;
    while steps < setup.max_steps && !world.is_terminal(&s) {
        let t = b.t();
        let mut plan_rng = rng_from_seed(derive_seed(setup.seed, &[stream::PLANNER, steps as u64]));
        let (a, info) = planner.action(&b, &mut plan_rng)?;
        let tr = world.step(&s, &a, &mut world_rng);
        check_finite("base reward", t, tr.reward)?;
        disc += discount * tr.reward;
        total += tr.reward;
        discount *= gamma;
        let (b_next, up) = bmdp.update(&b, &a, &tr.observation, &mut belief_rng)?;
        let probs = b_next.hypothesis_probs();
        for p in &probs {
            check_finite("hypothesis probability", t, *p)?;
        }
        if b.decision().is_none() && b_next.decision().is_some() {
            probs_at_decision = Some(probs.clone());
        }
        let plan_change = hooks.plan_change(t, &a);
        if plan_change == Some(true) {
            plan_changes += 1;
        }
        let elapsed = info.elapsed.as_secs_f64();
        plan_time += elapsed;
        queries += info.queries;
        recoveries += up.recoveries.len();
        let root = info
            .root
            .iter()
            .map(|r| RootStat {
                action: hooks.action_label(&r.action),
                n: r.visits,
                // An unvisited action's Q may be the planner's -inf/NaN sentinel: record it as 0
                // with its visit count 0 so the trace stays valid JSON.
                q: if r.q.is_finite() { r.q } else { 0.0 },
            })
            .collect();
        observer.on_step(&StepRecord {
            t,
            action: hooks.action_label(&a),
            observation: hooks.observation_summary(&tr.observation),
            base_reward: tr.reward,
            hypothesis_probs: probs,
            root,
            queries: info.queries,
            plan_time_s: elapsed,
            plan_change,
            recoveries: up.recoveries.len(),
        });
        s = tr.next_state;
        b = b_next;
        steps += 1;
    }

    let decision = b.decision().map(|d| DecisionRecord {
        t: d.t,
        hypothesis: d.hypothesis,
        probability: d.probability,
        correct: d.hypothesis == truth,
        in_time: rule.in_time(&d),
    });
    let success_late = decision.as_ref().is_some_and(|d| d.correct);
    let success_in_time = decision.as_ref().is_some_and(|d| d.correct && d.in_time);
    let per_step = |x: f64| if steps == 0 { 0.0 } else { x / steps as f64 };
    Ok(EpisodeMetrics {
        true_hypothesis: truth,
        steps,
        discounted_base_reward: disc,
        total_base_reward: total,
        decision,
        success_in_time,
        success_late,
        probs_at_decision,
        final_probs: b.hypothesis_probs(),
        plan_changes,
        mean_plan_time_s: per_step(plan_time),
        mean_queries: per_step(queries as f64),
        recoveries,
    })
}
