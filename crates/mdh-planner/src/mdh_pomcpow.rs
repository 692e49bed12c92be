//! POMCPOW over the MDH-BMDP: a particle is `(hypothesis, state)`, and every observation node
//! carries its own hypothesis belief `b_H`, Rao-Blackwellised over the hypothesis.
//!
//! # Design
//!
//! The search runs in the *hypothesis-augmented* POMDP whose state is `(h, x)`: `h` never
//! changes, and a particle `(h, x)` moves, is observed and is rewarded by hypothesis `h`'s model
//! (`models[h]`, values of one [`ObservationModel`] type). A query draws its root particle from
//! the real joint belief (`h ~ b_H`, `x ~ b_x[h]`, through [`HypothesisBelief`]), then proceeds
//! as POMCPOW: action and observation progressive widening, a new observation node per widening
//! step, and below it the simulation continues from a particle of the node.
//!
//! **Node belief.** The hypothesis is discrete and small, so a node does not estimate `b_H` from
//! whatever particles reached it; it carries it. When action node `a` under observation node `m`
//! is first simulated, it draws a *bag*, fixed from then on: `M = bag_size` weighted particles
//! per hypothesis from `m`'s cloud of that hypothesis (at the root: independent draws from the
//! real `b_x[h]`; below, the cloud itself with its weights, or a systematic resample of it once
//! its effective size falls below `M / 2`), each stepped by its hypothesis' model. A child `c` of
//! `a` with observation `o` then has
//!
//! `b_H(c)(h) ∝ b_H(m)(h) * L_h`, `L_h = sum_i w_i p_h(o | x_i, a, x'_i) / sum_i w_i`
//!
//! over `h`'s bag, and its per-hypothesis clouds are the bag re-weighted by `o`. The observation
//! comes from the simulation's own particle, a member of `m`'s cloud; the bag particles that
//! descend from it are left out of the sums (leave-one-out), so each `L_h` is an unbiased
//! estimate of `p(o | h, path)` from particles drawn independently of `o`. (Without it, the
//! generating particle's near copies explain `o` better than the belief does and lean the node
//! towards the hypothesis that generated it.) A hypothesis stays in every node's
//! belief whatever the particles did, an observation that every bag particle explains equally
//! leaves `b_H` as it was, and when no bag particle explains `o` the node keeps its parent's `b_H`
//! (never the root's). With known states the estimate is the exact Bayes posterior. Nothing is
//! re-scored later: a node's belief, reward and decision are fixed when it is created, so every
//! `Q` is a plain mean of its returns.
//!
//! **Repeated observations.** A widening step whose observation gives the bag the same
//! log-likelihoods as an existing child's, up to one constant (as equal observations do:
//! discrete outcomes, "no measurement"; the node's belief is then the same), goes to that child
//! instead, as POMCPOW.jl's `check_repeat_obs`; children are then picked in proportion to how
//! often their observation was generated. (The comparison is by a 64-bit hash of the relative
//! log-likelihoods.)
//!
//! **Reward and the minimum-information gate.** Moving into node `m` (at real step
//! `t0 + depth(m)`) is rewarded with the particle's base reward ([`Pomdp::reward`]) plus
//! `w rho_H(m)` = [`HypothesisReward::weighted`] of `b_H(m)`, with the decision state of the
//! path: the root's real decision, else the first node on the path from the root that counts as
//! decided. A node counts as decided only when its `b_H` passes the [`mdh_core::DecisionRule`]
//! *and* every hypothesis in play (node probability at least [`IN_PLAY`] times `eps`) has an
//! effective sample size of at least `min_ess` in its cloud (after a resample, copies of one
//! particle count once: the ESS is scaled by the parent's effective share), and the
//! leave-one-out left particles; otherwise it inherits its parent's decision state. So the
//! resolution-time reward is paid once per path, only while `t <= tau`, and never on the word of
//! one or two particles.
//!
//! **Cost.** A widening step costs `n M` likelihood evaluations, an action's first simulation
//! `n M` model steps (only a node's first simulated action when every model's transition ignores
//! the action, [`Pomdp::transition_ignores_action`]: its actions share one bag); elsewhere a
//! query moves single particles. DPW over an MM-PF pays a full `n x particles` belief update per
//! new node. `M` trades query rate for calibration (docs/experiments/planners.md).

use crate::budget::{Budget, run_queries};
use crate::tree::{Arena, best_by_q, check_action_space, check_reward, check_value, widens};
use crate::{ActionGenerator, NONE, NodeInfo, PomcpowConfig, check_finite_min};
use mdh_core::{
    BeliefWithUpdaters, Decision, Error, HypothesisBelief, HypothesisReward, JointBelief, MdhBmdp,
    ObservationModel, PlanInfo, Planner, Pomdp, Result, Updater, ValueEstimate,
};
use rand::{Rng, RngExt};
use std::marker::PhantomData;
use std::time::Instant;

/// A hypothesis is *in play* at a node when its probability there is at least this share of the
/// decision rule's `eps` (the mass `max b_H >= 1 - eps` leaves to the other hypotheses; 0.001 at
/// `eps` 0.2); only those need `min_ess` effective particles for the node to count as decided.
/// Below it a hypothesis could move the winner's probability by at most a fiftieth of `eps` if
/// its likelihood were underestimated by a factor of 5. (At 0.01 at `eps` 0.2 the
/// linear-Gaussian calibration test missed fewer decided nodes, 3.0 % against 4.6 %, but SDA's
/// nodes were falsely decided up to twice as often; docs/experiments/planners.md.)
pub const IN_PLAY: f64 = 0.005;

/// The probability from which a hypothesis is in play under a rule with this `eps` ([`IN_PLAY`]).
pub fn in_play_threshold(eps: f64) -> f64 {
    IN_PLAY * eps
}

/// Options of [`MdhPomcpow`]: POMCPOW's own ([`PomcpowConfig`], named and defaulted as
/// POMCPOW.jl's `POMCPOWSolver`; the leaf estimate is the planner's `V` argument) plus the bag
/// size `M` and the minimum-information gate.
///
/// With the `serde` feature it (de)serialises as one flat object: POMCPOW's names (`max_time` as
/// `max_time_s`, `max_cpu` as `max_cpu_s`, `criterion` as `{"c": ..}`), `bag_size` and
/// `min_ess`, every field optional with its default, unknown fields rejected.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct MdhPomcpowConfig {
    /// The POMCPOW options (budget, depth, widening, UCB).
    #[cfg_attr(feature = "serde", serde(flatten))]
    pub search: PomcpowConfig,
    /// `M`: particles per hypothesis in each action node's bag, from which its children's `b_H`
    /// and clouds come. Default 64 (docs/experiments/planners.md has the trade-off).
    pub bag_size: usize,
    /// Effective particles per hypothesis in play that a node's cloud needs for the node to count
    /// as decided (`0` turns the gate off; at most `bag_size`). Default 1.5.
    pub min_ess: f64,
    /// Merge repeated observations into one child (POMCPOW.jl's `check_repeat_obs`). Default
    /// true. A merged branch goes on below the node while a new one ends at a leaf value, so
    /// with a small budget and a large `criterion.c` the merged branch's mean return carries
    /// more exploration cost; false gives every widening step its own node (each with the
    /// parent's `b_H` when the observation is uninformative).
    pub check_repeat_obs: bool,
}

impl Default for MdhPomcpowConfig {
    fn default() -> Self {
        Self {
            search: PomcpowConfig::default(),
            bag_size: 64,
            min_ess: 1.5,
            check_repeat_obs: true,
        }
    }
}

/// The config's own fields on the wire (flattened beside POMCPOW's).
#[cfg(feature = "serde")]
#[derive(serde::Deserialize)]
#[serde(default)]
struct OwnFields {
    bag_size: usize,
    min_ess: f64,
    check_repeat_obs: bool,
}

#[cfg(feature = "serde")]
impl Default for OwnFields {
    fn default() -> Self {
        let d = MdhPomcpowConfig::default();
        Self {
            bag_size: d.bag_size,
            min_ess: d.min_ess,
            check_repeat_obs: d.check_repeat_obs,
        }
    }
}

/// One flat object: each flattened part takes its own fields, whatever is left is unknown
/// (`deny_unknown_fields` does not work across `flatten`).
#[cfg(feature = "serde")]
#[derive(serde::Deserialize)]
struct Wire {
    #[serde(flatten)]
    search: PomcpowConfig,
    #[serde(flatten)]
    own: OwnFields,
    #[serde(flatten)]
    unknown: std::collections::BTreeMap<String, serde::de::IgnoredAny>,
}

#[cfg(feature = "serde")]
impl<'de> serde::Deserialize<'de> for MdhPomcpowConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let w = Wire::deserialize(d)?;
        if let Some(field) = w.unknown.keys().next() {
            return Err(serde::de::Error::unknown_field(field, FIELDS));
        }
        Ok(Self {
            search: w.search,
            bag_size: w.own.bag_size,
            min_ess: w.own.min_ess,
            check_repeat_obs: w.own.check_repeat_obs,
        })
    }
}

/// The field names a config may give (for the unknown-field error).
#[cfg(feature = "serde")]
const FIELDS: &[&str] = &[
    "tree_queries",
    "max_time_s",
    "max_cpu_s",
    "max_depth",
    "eps",
    "criterion",
    "k_action",
    "alpha_action",
    "k_observation",
    "alpha_observation",
    "enable_action_pw",
    "init_v",
    "init_n",
    "bag_size",
    "min_ess",
    "check_repeat_obs",
];

impl MdhPomcpowConfig {
    /// Checks every option; the error names the offending field.
    pub fn validate(&self) -> Result<()> {
        self.search.validate()?;
        if !(1..=1024).contains(&self.bag_size) {
            return Err(Error::invalid(
                "bag_size",
                self.bag_size,
                "must lie in 1..=1024",
            ));
        }
        check_finite_min("min_ess", self.min_ess, 0.0)?;
        if self.min_ess > self.bag_size as f64 {
            return Err(Error::invalid(
                "min_ess",
                self.min_ess,
                format!(
                    "must not exceed bag_size ({}): no node could decide",
                    self.bag_size
                ),
            ));
        }
        Ok(())
    }
}

/// MdhPomcpow's default [`ActionGenerator`]: [`Pomdp::sample_action`] at a particle drawn from
/// the node (the generator is given the particle and its hypothesis' model).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SampleParticleAction;

impl<P: Pomdp> ActionGenerator<P, P::State> for SampleParticleAction {
    type Action = P::Action;

    fn next_action<R: Rng + ?Sized>(
        &mut self,
        pomdp: &P,
        s: &P::State,
        _: NodeInfo,
        rng: &mut R,
    ) -> P::Action {
        pomdp.sample_action(s, rng)
    }
}

/// One bag particle of an action node: a state of the parent node's cloud, its successor under
/// the action, its prior weight (`ln`, normalised within its hypothesis) and the index of the
/// cloud particle it descends from (`NONE` at the root). The step's base reward is computed when
/// the particle is drawn, so that one bag can serve every action of a node.
#[derive(Debug, Clone)]
struct BagParticle<S> {
    state: S,
    next: S,
    log_w: f64,
    ancestor: u32,
}

/// Bag particles are propagated in batches of this size ([`Pomdp::transitions`]), so a problem
/// that integrates a batch in lock-step does so for the bags too.
const BAG_BATCH: usize = 8;

/// What a test or a diagnostic sees of one observation node after a search.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationNodeInfo {
    /// `(observation node, action node)` above it; `None` for the root.
    pub parent: Option<(usize, usize)>,
    /// The real step count of the node's belief (`t0` at the root).
    pub t: usize,
    /// Backups whose return included this node's reward.
    pub backups: u64,
    /// How many times a simulation generated this node's observation (1 unless repeated).
    pub count: u64,
    /// The node's `b_H` (the real `b_H` at the root).
    pub hypothesis_probs: Vec<f64>,
    /// Effective sample size of each hypothesis' cloud (`(sum w)^2 / sum w^2`, 0 without
    /// weight; empty at the root).
    pub ess: Vec<f64>,
    /// The weighted reward `w rho_H` the node's backups use (0 at the root).
    pub reward: f64,
    /// Whether the node counts as decided (the rule passed and the gate held; the real decision
    /// at the root).
    pub decided: bool,
    /// Whether the minimum-information gate held: some particle explained the observation, the
    /// leave-one-out left particles, and every hypothesis in play had `min_ess` (true at the
    /// root).
    pub gate: bool,
    /// `(hypothesis, ln p_h(o | x, a, x'))` of each particle of the parent action's bag, by
    /// hypothesis (none at the root).
    pub particles: Vec<(usize, f64)>,
}

/// What a test or a diagnostic sees of one action node after a search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActionNodeInfo {
    /// The observation node it hangs under.
    pub parent: usize,
    /// Visit count `n` (including `init_n`).
    pub visits: u64,
    /// `Q = (base_sum + reward_sum) / n` (`init_v` while unvisited).
    pub q: f64,
    /// Sum of the base parts of the returns (discounted base rewards and leaf values).
    pub base_sum: f64,
    /// Sum of the hypothesis-reward parts of the returns.
    pub reward_sum: f64,
}

/// A new observation node's belief, computed from the bag before the node exists (so that a
/// repeat can be recognised): `ln b_H`, per-hypothesis cumulative cloud weights (relative to
/// the hypothesis' largest), per-hypothesis largest log-likelihood, and the gate.
#[derive(Debug, Default)]
struct Scored {
    log_b: Vec<f64>,
    cum: Vec<f64>,
    max_ll: Vec<f64>,
    gate: bool,
    hash: u64,
}

/// A simulation's particle at an observation node: `(node, hypothesis, state, base reward of
/// the step into it, its index in the node's cloud of that hypothesis (`NONE` at the root))`.
type Continue<S> = (u32, usize, S, f64, u32);

/// What a widening step did.
enum Widened {
    /// A new node: the base and hypothesis-reward parts of the return (step and leaf value).
    Leaf(f64, f64),
    /// The observation repeated that of this existing child.
    Repeat(u32),
}

/// POMCPOW over the MDH-BMDP (see the module documentation), for hypothesis models `P`, leaf
/// estimate `V` (from a particle's state, with its hypothesis' model) and action proposals `G`.
///
/// Plan with [`plan`](Self::plan) from any [`HypothesisBelief`]; for an [`mdh_core::Planner`]
/// use [`for_bmdp`](Self::for_bmdp) (over an MDH-BMDP's joint beliefs, any updater, as the
/// episode loop calls it) or [`into_planner`](Self::into_planner) (over a belief type of yours).
#[derive(Debug)]
pub struct MdhPomcpow<P: ObservationModel, V, G = SampleParticleAction> {
    models: Vec<P>,
    reward: HypothesisReward,
    config: MdhPomcpowConfig,
    estimate: V,
    generator: G,
    gamma: f64,
    tree: Arena<P::Action>,
    h_obs: Vec<Option<P::Observation>>,
    /// `ln b_H`, `n` per node.
    h_log_b: Vec<f64>,
    /// Cumulative cloud weights, `n M` per non-root node (node `c` at `(c - 1) n M`).
    h_cum: Vec<f64>,
    /// Largest log-likelihood per hypothesis, `n` per non-root node.
    h_max_ll: Vec<f64>,
    h_hash: Vec<u64>,
    h_gate: Vec<bool>,
    h_parent: Vec<u32>,
    h_level: Vec<u32>,
    h_reward: Vec<f64>,
    h_backups: Vec<u64>,
    h_count: Vec<u64>,
    h_decision: Vec<Option<Decision>>,
    /// The action node whose bag the node's actions share (`NONE` until one is drawn), when the
    /// models' transitions ignore the action.
    h_bag: Vec<u32>,
    a_parent: Vec<u32>,
    a_base: Vec<f64>,
    a_reward: Vec<f64>,
    /// Index of the action's bag in `bag` (`NONE` until its first simulation).
    a_bag: Vec<u32>,
    /// Observations generated under the action (the sum of its children's counts).
    a_generated: Vec<u64>,
    /// Per hypothesis, the share of the action's bag that is distinct: 1 for independent draws
    /// (the root) and for a cloud carried with its weights, the parent's effective share after a
    /// resample (copies of one particle count once). The gate scales the clouds' ESS by it.
    a_distinct: Vec<f64>,
    bag: Vec<BagParticle<P::State>>,
    /// Whether every model's transition ignores the action ([`Pomdp::transition_ignores_action`]):
    /// then the actions of a node share one bag.
    share_bags: bool,
    /// Reused buffers of a bag being drawn: `(state, ln w, ancestor)`, and the successors.
    bag_draw: Vec<(P::State, f64, u32)>,
    bag_next: Vec<P::State>,
    n_h: usize,
    depth_reached: usize,
    t0: usize,
    root_probs: Vec<f64>,
    root_cum: Vec<f64>,
    scored: Scored,
    probs: Vec<f64>,
}

impl<P: ObservationModel, V: ValueEstimate<P, P::State>> MdhPomcpow<P, V, SampleParticleAction> {
    /// Builds the planner over hypothesis models `models` (hypothesis `i` at index `i`, one
    /// discount factor) with the hypothesis reward `reward` (kind, weight `w` and decision rule:
    /// [`HypothesisReward::new`]) and the leaf estimate `estimate`, after validating `config`.
    pub fn new(
        models: Vec<P>,
        config: MdhPomcpowConfig,
        reward: HypothesisReward,
        estimate: V,
    ) -> Result<Self> {
        config.validate()?;
        let Some(first) = models.first() else {
            return Err(Error::invalid(
                "hypotheses",
                "[]",
                "at least one hypothesis model is needed",
            ));
        };
        let gamma = first.discount();
        if !(gamma > 0.0 && gamma <= 1.0) {
            return Err(Error::invalid("discount", gamma, "must lie in (0, 1]"));
        }
        if let Some((i, m)) = models
            .iter()
            .enumerate()
            .find(|(_, m)| m.discount() != gamma)
        {
            return Err(Error::invalid(
                "discount",
                m.discount(),
                format!("hypothesis {i} differs from hypothesis 0 ({gamma})"),
            ));
        }
        if models.len() * config.bag_size >= u32::MAX as usize / 4 {
            return Err(Error::invalid("hypotheses", models.len(), "too many"));
        }
        check_action_space(config.search.enable_action_pw, first.actions())?;
        let share_bags = models.iter().all(|m| m.transition_ignores_action());
        Ok(Self {
            models,
            reward,
            config,
            estimate,
            generator: SampleParticleAction,
            gamma,
            tree: Arena::default(),
            h_obs: Vec::new(),
            h_log_b: Vec::new(),
            h_cum: Vec::new(),
            h_max_ll: Vec::new(),
            h_hash: Vec::new(),
            h_gate: Vec::new(),
            h_parent: Vec::new(),
            h_level: Vec::new(),
            h_reward: Vec::new(),
            h_backups: Vec::new(),
            h_count: Vec::new(),
            h_decision: Vec::new(),
            h_bag: Vec::new(),
            a_parent: Vec::new(),
            a_base: Vec::new(),
            a_reward: Vec::new(),
            a_bag: Vec::new(),
            a_generated: Vec::new(),
            a_distinct: Vec::new(),
            bag: Vec::new(),
            share_bags,
            bag_draw: Vec::new(),
            bag_next: Vec::new(),
            n_h: 0,
            depth_reached: 0,
            t0: 0,
            root_probs: Vec::new(),
            root_cum: Vec::new(),
            scored: Scored::default(),
            probs: Vec::new(),
        })
    }

    /// Builds the planner for an MDH-BMDP: its updaters' models (cloned) and its hypothesis
    /// reward.
    pub fn from_bmdp<U: Updater<Model = P>>(
        bmdp: &MdhBmdp<U>,
        config: MdhPomcpowConfig,
        estimate: V,
    ) -> Result<Self>
    where
        P: Clone,
    {
        let models = bmdp.updaters().iter().map(|u| u.model().clone()).collect();
        Self::new(models, config, *bmdp.hypothesis_reward(), estimate)
    }
}

impl<
    P: ObservationModel,
    V: ValueEstimate<P, P::State>,
    G: ActionGenerator<P, P::State, Action = P::Action>,
> MdhPomcpow<P, V, G>
{
    /// Replaces the action generator.
    pub fn with_action_generator<G2: ActionGenerator<P, P::State, Action = P::Action>>(
        self,
        generator: G2,
    ) -> MdhPomcpow<P, V, G2> {
        MdhPomcpow {
            models: self.models,
            reward: self.reward,
            config: self.config,
            estimate: self.estimate,
            generator,
            gamma: self.gamma,
            tree: self.tree,
            h_obs: self.h_obs,
            h_log_b: self.h_log_b,
            h_cum: self.h_cum,
            h_max_ll: self.h_max_ll,
            h_hash: self.h_hash,
            h_gate: self.h_gate,
            h_parent: self.h_parent,
            h_level: self.h_level,
            h_reward: self.h_reward,
            h_backups: self.h_backups,
            h_count: self.h_count,
            h_decision: self.h_decision,
            h_bag: self.h_bag,
            a_parent: self.a_parent,
            a_base: self.a_base,
            a_reward: self.a_reward,
            a_bag: self.a_bag,
            a_generated: self.a_generated,
            a_distinct: self.a_distinct,
            bag: self.bag,
            share_bags: self.share_bags,
            bag_draw: self.bag_draw,
            bag_next: self.bag_next,
            n_h: 0,
            depth_reached: 0,
            t0: 0,
            root_probs: self.root_probs,
            root_cum: self.root_cum,
            scored: self.scored,
            probs: self.probs,
        }
    }

    /// Wraps the planner as an [`mdh_core::Planner`] over `bmdp`'s own joint beliefs
    /// (`JointBelief<U::Belief>`, what the episode loop passes), drawing root states with
    /// `bmdp`'s updaters: works for every updater, UKFs included. `bmdp`'s models should be the
    /// planner's (as [`from_bmdp`](MdhPomcpow::from_bmdp) makes them).
    pub fn for_bmdp<U: Updater<Model = P>>(
        self,
        bmdp: &MdhBmdp<U>,
    ) -> MdhPomcpowBmdpPlanner<'_, U, V, G> {
        MdhPomcpowBmdpPlanner { inner: self, bmdp }
    }

    /// Wraps the planner as an [`mdh_core::Planner`] whose belief type is `B` (e.g. the episode
    /// loop's `JointBelief<ParticleBelief<S>>`).
    pub fn into_planner<B: HypothesisBelief<P>>(self) -> MdhPomcpowPlanner<B, P, V, G> {
        MdhPomcpowPlanner {
            inner: self,
            _belief: PhantomData,
        }
    }
}

/// `ln sum exp(x)` of a slice (`-inf` when every entry is `-inf`).
#[inline]
fn log_sum_exp(xs: &[f64]) -> f64 {
    let max = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return max;
    }
    max + xs.iter().map(|x| (x - max).exp()).sum::<f64>().ln()
}

/// Effective sample size `(sum w)^2 / sum w^2` of a cumulative weight segment (0 without
/// weight).
fn ess_of(cum: &[f64]) -> f64 {
    let (mut s, mut s2, mut prev) = (0.0, 0.0, 0.0);
    for &c in cum {
        let w = c - prev;
        prev = c;
        s += w;
        s2 += w * w;
    }
    if s2 > 0.0 { s * s / s2 } else { 0.0 }
}

/// An index drawn by weight from a cumulative weight segment (uniform when it has no weight).
fn draw_cum<R: Rng + ?Sized>(cum: &[f64], rng: &mut R) -> usize {
    let total = cum[cum.len() - 1];
    if total > 0.0 && total.is_finite() {
        let t = rng.random::<f64>() * total;
        cum.partition_point(|&c| c <= t).min(cum.len() - 1)
    } else {
        rng.random_range(0..cum.len())
    }
}

/// A hypothesis drawn from normalised `ln b_H` (the last one with mass on rounding).
fn draw_hypothesis<R: Rng + ?Sized>(log_b: &[f64], rng: &mut R) -> usize {
    let u = rng.random::<f64>();
    let mut acc = 0.0;
    let mut last = 0;
    for (h, l) in log_b.iter().enumerate() {
        if *l == f64::NEG_INFINITY {
            continue;
        }
        acc += l.exp();
        last = h;
        if u < acc {
            return h;
        }
    }
    last
}

impl<P: ObservationModel, V, G> MdhPomcpow<P, V, G> {
    /// The hypothesis models.
    pub fn models(&self) -> &[P] {
        &self.models
    }

    /// The options.
    pub fn config(&self) -> &MdhPomcpowConfig {
        &self.config
    }

    /// The hypothesis reward.
    pub fn hypothesis_reward(&self) -> &HypothesisReward {
        &self.reward
    }

    /// The search depth actually used: `min(max_depth, ceil(ln eps / ln gamma))`.
    pub fn effective_depth(&self) -> usize {
        let max_depth = self.config.search.max_depth;
        if self.gamma >= 1.0 {
            return max_depth;
        }
        let d = (self.config.search.eps.ln() / self.gamma.ln())
            .ceil()
            .max(1.0);
        (d as usize).min(max_depth)
    }

    /// Number of observation nodes (the root included) after the last search.
    pub fn observation_node_count(&self) -> usize {
        self.n_h
    }

    /// Number of action nodes after the last search.
    pub fn action_node_count(&self) -> usize {
        self.tree.n_actions()
    }

    /// The action of action node `id` after the last search (`None` out of range).
    pub fn action_of(&self, id: usize) -> Option<&P::Action> {
        self.tree.a_action.get(id)
    }

    /// The observation of observation node `id` after the last search (`None` at the root or out
    /// of range).
    pub fn observation_of(&self, id: usize) -> Option<&P::Observation> {
        self.h_obs.get(id).and_then(Option::as_ref)
    }

    fn nm(&self) -> usize {
        self.models.len() * self.config.bag_size
    }

    /// Observation node `id` after the last search (`None` out of range).
    pub fn observation_node(&self, id: usize) -> Option<ObservationNodeInfo> {
        if id >= self.n_h {
            return None;
        }
        let (n, m) = (self.models.len(), self.config.bag_size);
        let parent = (self.h_parent[id] != NONE).then(|| {
            let a = self.h_parent[id] as usize;
            (self.a_parent[a] as usize, a)
        });
        let probs = self.h_log_b[id * n..(id + 1) * n]
            .iter()
            .map(|l| l.exp())
            .collect();
        let (mut ess, mut particles) = (Vec::new(), Vec::new());
        if id > 0 {
            let cum = &self.h_cum[(id - 1) * self.nm()..id * self.nm()];
            for h in 0..n {
                let seg = &cum[h * m..(h + 1) * m];
                let a = self.h_parent[id] as usize;
                ess.push(ess_of(seg) * self.a_distinct[a * n + h]);
                let mut prev = 0.0;
                for &c in seg {
                    particles.push((h, (c - prev).ln() + self.h_max_ll[(id - 1) * n + h]));
                    prev = c;
                }
            }
        }
        Some(ObservationNodeInfo {
            parent,
            t: self.t0 + self.h_level[id] as usize,
            backups: self.h_backups[id],
            count: self.h_count[id],
            hypothesis_probs: probs,
            ess,
            reward: self.h_reward[id],
            decided: self.h_decision[id].is_some(),
            gate: self.h_gate[id],
            particles,
        })
    }

    /// Action node `id` after the last search (`None` out of range).
    pub fn action_node(&self, id: usize) -> Option<ActionNodeInfo> {
        (id < self.tree.n_actions()).then(|| ActionNodeInfo {
            parent: self.a_parent[id] as usize,
            visits: self.tree.a_n[id],
            q: self.tree.a_q[id],
            base_sum: self.a_base[id],
            reward_sum: self.a_reward[id],
        })
    }
}

impl<
    P: ObservationModel,
    V: ValueEstimate<P, P::State>,
    G: ActionGenerator<P, P::State, Action = P::Action>,
> MdhPomcpow<P, V, G>
{
    /// Plans from the real joint belief `b` (one entry of `ln b_H` per model) and returns the
    /// action with the highest `Q` among visited root actions, with the search statistics.
    pub fn plan<B: HypothesisBelief<P> + ?Sized, R: Rng + ?Sized>(
        &mut self,
        b: &B,
        rng: &mut R,
    ) -> Result<(P::Action, PlanInfo<P::Action>)> {
        let start = Instant::now();
        let budget = Budget::new(
            self.config.search.tree_queries,
            self.config.search.max_time,
            self.config.search.max_cpu,
            start,
        );
        self.clear();
        self.set_root(b)?;
        let reserve = (self.config.search.tree_queries as usize).min(crate::MAX_RESERVE) + 1;
        self.reserve(reserve);
        let root_decision = b.decision();
        self.push_root(root_decision);
        let depth = self.effective_depth();
        let queries = match run_queries(budget, || {
            let (h, s) = self.sample_root(b, rng);
            if !self.models[h].is_terminal(&s) {
                self.simulate(b, (0, h, s, 0.0, NONE), depth, root_decision, rng)?;
            }
            Ok(())
        }) {
            Ok(q) => q,
            Err(e) => {
                self.clear();
                return Err(e);
            }
        };
        let info = self
            .tree
            .plan_info(self.depth_reached, queries, start.elapsed());
        let action = best_by_q(&info.root).ok_or_else(|| {
            Error::Planner("no root action was tried: every root sample is terminal".into())
        })?;
        Ok((action, info))
    }

    fn clear(&mut self) {
        self.tree.clear();
        self.h_obs.clear();
        self.h_log_b.clear();
        self.h_cum.clear();
        self.h_max_ll.clear();
        self.h_hash.clear();
        self.h_gate.clear();
        self.h_parent.clear();
        self.h_level.clear();
        self.h_reward.clear();
        self.h_backups.clear();
        self.h_count.clear();
        self.h_decision.clear();
        self.h_bag.clear();
        self.a_parent.clear();
        self.a_base.clear();
        self.a_reward.clear();
        self.a_bag.clear();
        self.a_generated.clear();
        self.a_distinct.clear();
        self.bag.clear();
        self.n_h = 0;
        self.depth_reached = 0;
    }

    fn reserve(&mut self, n: usize) {
        let per_node = self.models.len();
        self.tree.reserve(n, n);
        let h = n.saturating_sub(self.h_obs.len());
        self.h_obs.reserve(h);
        self.h_log_b.reserve(h * per_node);
        self.h_max_ll.reserve(h * per_node);
        self.h_hash.reserve(h);
        self.h_gate.reserve(h);
        self.h_parent.reserve(h);
        self.h_level.reserve(h);
        self.h_reward.reserve(h);
        self.h_backups.reserve(h);
        self.h_count.reserve(h);
        self.h_decision.reserve(h);
        self.h_bag.reserve(h);
        let a = n.saturating_sub(self.a_parent.len());
        self.a_parent.reserve(a);
        self.a_base.reserve(a);
        self.a_reward.reserve(a);
        self.a_bag.reserve(a);
        self.a_generated.reserve(a);
    }

    /// Reads `b_H`, `t` from the root belief (checked against the models).
    fn set_root<B: HypothesisBelief<P> + ?Sized>(&mut self, b: &B) -> Result<()> {
        let n = self.models.len();
        let logs = b.log_hypothesis_probs();
        if logs.len() != n {
            return Err(Error::invalid(
                "belief",
                logs.len(),
                format!("needs one hypothesis probability per model ({n})"),
            ));
        }
        if logs.iter().any(|l| l.is_nan() || *l == f64::INFINITY) {
            return Err(Error::invalid(
                "belief",
                format!("{logs:?}"),
                "ln b_H must be finite or -inf",
            ));
        }
        let z = log_sum_exp(logs);
        if !z.is_finite() {
            return Err(Error::invalid(
                "belief",
                format!("{logs:?}"),
                "b_H has no mass",
            ));
        }
        self.root_probs.clear();
        self.root_probs.extend(logs.iter().map(|l| (l - z).exp()));
        self.root_cum.clear();
        let mut acc = 0.0;
        for p in &self.root_probs {
            acc += p;
            self.root_cum.push(acc);
        }
        self.t0 = b.t();
        Ok(())
    }

    /// `h ~ b_H`, `x ~ b_x[h]`.
    fn sample_root<B: HypothesisBelief<P> + ?Sized, R: Rng + ?Sized>(
        &self,
        b: &B,
        rng: &mut R,
    ) -> (usize, P::State) {
        let h = self.sample_root_hypothesis(rng);
        (h, b.sample_state(h, &self.models[h], rng))
    }

    /// The root node: the real `b_H`, no cloud of its own (its particles come from the belief).
    fn push_root(&mut self, decision: Option<Decision>) {
        self.tree.push_state();
        self.h_obs.push(None);
        for p in &self.root_probs {
            self.h_log_b.push(p.ln());
        }
        self.h_hash.push(0);
        self.h_gate.push(true);
        self.h_parent.push(NONE);
        self.h_level.push(0);
        self.h_reward.push(0.0);
        self.h_backups.push(0);
        self.h_count.push(1);
        self.h_decision.push(decision);
        self.h_bag.push(NONE);
        self.n_h = 1;
    }

    /// A new observation node under action `anode` with the belief in `self.scored`.
    fn push_child(
        &mut self,
        anode: u32,
        obs: P::Observation,
        level: usize,
        rho: f64,
        decision: Option<Decision>,
    ) -> u32 {
        let id = self.n_h as u32;
        self.tree.push_state();
        self.h_obs.push(Some(obs));
        self.h_log_b.extend_from_slice(&self.scored.log_b);
        self.h_cum.extend_from_slice(&self.scored.cum);
        self.h_max_ll.extend_from_slice(&self.scored.max_ll);
        self.h_hash.push(self.scored.hash);
        self.h_gate.push(self.scored.gate);
        self.h_parent.push(anode);
        self.h_level.push(level as u32);
        self.h_reward.push(rho);
        self.h_backups.push(0);
        self.h_count.push(1);
        self.h_decision.push(decision);
        self.h_bag.push(NONE);
        self.tree.link_child(anode, id);
        self.n_h += 1;
        id
    }

    fn push_action(&mut self, h: u32, a: P::Action) {
        let (n, v) = (self.config.search.init_n, self.config.search.init_v);
        self.tree.add_action(h, a, n, v);
        self.a_parent.push(h);
        self.a_base.push(n as f64 * v);
        self.a_reward.push(0.0);
        self.a_bag.push(NONE);
        self.a_generated.push(0);
        self.a_distinct
            .extend(std::iter::repeat_n(1.0, self.models.len()));
    }

    /// Draws a particle of hypothesis `k` from node `node`'s cloud by weight (the root: from
    /// the real belief): `(state, base reward of the step into the node, cloud index)`.
    fn draw_from_cloud<B: HypothesisBelief<P> + ?Sized, R: Rng + ?Sized>(
        &self,
        root: &B,
        node: usize,
        k: usize,
        rng: &mut R,
    ) -> Result<(P::State, f64, u32)> {
        let model = &self.models[k];
        if node == 0 {
            return Ok((root.sample_state(k, model, rng), 0.0, NONE));
        }
        let m = self.config.bag_size;
        let base = (node - 1) * self.nm() + k * m;
        let i = draw_cum(&self.h_cum[base..base + m], rng);
        let anode = self.h_parent[node] as usize;
        let p = &self.bag[self.a_bag[anode] as usize + k * m + i];
        let reward = if model.is_terminal(&p.state) {
            0.0
        } else {
            model.reward(&p.state, &self.tree.a_action[anode], &p.next)
        };
        check_reward(reward)?;
        Ok((p.next.clone(), reward, i as u32))
    }

    /// Draws a simulation particle at node `node`: `h ~ b_H(node)`, the state from its cloud
    /// of `h`.
    fn draw_particle<B: HypothesisBelief<P> + ?Sized, R: Rng + ?Sized>(
        &self,
        root: &B,
        node: u32,
        rng: &mut R,
    ) -> Result<Continue<P::State>> {
        let (n, c) = (self.models.len(), node as usize);
        let k = draw_hypothesis(&self.h_log_b[c * n..(c + 1) * n], rng);
        let (s, r, i) = self.draw_from_cloud(root, c, k, rng)?;
        Ok((node, k, s, r, i))
    }

    /// `h ~ b_H` of the real belief.
    fn sample_root_hypothesis<R: Rng + ?Sized>(&self, rng: &mut R) -> usize {
        let u = rng.random::<f64>() * self.root_cum[self.root_cum.len() - 1];
        let h = self
            .root_cum
            .partition_point(|&c| c <= u)
            .min(self.models.len() - 1);
        // Rounding could land on a zero-mass tail: take the last hypothesis with mass.
        if self.root_probs[h] > 0.0 {
            h
        } else {
            self.root_probs.iter().rposition(|p| *p > 0.0).unwrap_or(0)
        }
    }

    fn expand_actions<R: Rng + ?Sized>(
        &mut self,
        h: u32,
        k: usize,
        s: &P::State,
        level: usize,
        rng: &mut R,
    ) {
        let hi = h as usize;
        let cfg = &self.config.search;
        if cfg.enable_action_pw {
            let n_act = self.tree.s_n_actions[hi];
            let total = self.tree.s_total_n[hi];
            if widens(n_act, total, cfg.k_action, cfg.alpha_action) {
                let info = NodeInfo {
                    is_root: h == 0,
                    children: n_act as usize,
                    visits: total,
                    depth: level,
                };
                let a = self.generator.next_action(&self.models[k], s, info, rng);
                self.push_action(h, a);
            }
        } else if self.tree.s_n_actions[hi] == 0 {
            let n = self.models[0].actions().as_slice().map_or(0, <[_]>::len);
            for i in 0..n {
                let a = self.models[0]
                    .actions()
                    .as_slice()
                    .and_then(|x| x.get(i))
                    .cloned();
                if let Some(a) = a {
                    self.push_action(h, a);
                }
            }
        }
    }

    /// Draws action node `anode`'s bag at its first simulation: `M` particles per hypothesis
    /// from its parent node's clouds, each stepped by its model. At the root they are `M`
    /// independent draws from the real `b_x[h]`; below, the parent's cloud of `h` itself with its
    /// weights while its effective size is at least `M / 2`, else a systematic resample of it
    /// (equal weights), as a particle filter does. Each bag particle remembers the cloud
    /// particle it descends from, for the leave-one-out of [`score`](Self::score). The particles
    /// are stepped in batches of [`BAG_BATCH`]; when the models' transitions ignore the action,
    /// the node's actions share the bag of the first one drawn.
    fn ensure_bag<B: HypothesisBelief<P> + ?Sized, R: Rng + ?Sized>(
        &mut self,
        root: &B,
        anode: u32,
        rng: &mut R,
    ) -> Result<()> {
        let ai = anode as usize;
        if self.a_bag[ai] != NONE {
            return Ok(());
        }
        let parent = self.a_parent[ai] as usize;
        let (n, m) = (self.models.len(), self.config.bag_size);
        if self.share_bags {
            let owner = self.h_bag[parent] as usize;
            if owner != NONE as usize {
                self.a_bag[ai] = self.a_bag[owner];
                self.a_distinct
                    .copy_within(owner * n..(owner + 1) * n, ai * n);
                return Ok(());
            }
            self.h_bag[parent] = anode;
        }
        let equal = -(m as f64).ln();
        self.a_bag[ai] = self.bag.len() as u32;
        for k in 0..n {
            let (cloud, parent_bag, ess) = if parent == 0 {
                (None, 0, m as f64)
            } else {
                let base = (parent - 1) * self.nm() + k * m;
                let up = self.h_parent[parent] as usize;
                (
                    Some(base..base + m),
                    self.a_bag[up] as usize + k * m,
                    ess_of(&self.h_cum[base..base + m]),
                )
            };
            let carry = cloud.is_some() && ess >= 0.5 * m as f64;
            if cloud.is_some() {
                let up = self.h_parent[parent] as usize * n + k;
                self.a_distinct[ai * n + k] = if carry {
                    self.a_distinct[up]
                } else {
                    (ess * self.a_distinct[up] / m as f64).min(1.0)
                };
            }
            let model = &self.models[k];
            let u0 = rng.random::<f64>();
            self.bag_draw.clear();
            for j in 0..m {
                self.bag_draw.push(match &cloud {
                    None => (root.sample_state(k, model, rng), equal, NONE),
                    Some(c) => {
                        let cum = &self.h_cum[c.clone()];
                        let total = cum[m - 1];
                        let (i, log_w) = if carry {
                            let prev = if j == 0 { 0.0 } else { cum[j - 1] };
                            (j, ((cum[j] - prev) / total).ln())
                        } else if total > 0.0 {
                            let t = (u0 + j as f64) / m as f64 * total;
                            (cum.partition_point(|&x| x <= t).min(m - 1), equal)
                        } else {
                            (j, equal)
                        };
                        (self.bag[parent_bag + i].next.clone(), log_w, i as u32)
                    }
                });
            }
            let a = &self.tree.a_action[ai];
            self.bag_next.clear();
            for chunk in self.bag_draw.chunks(BAG_BATCH) {
                if chunk.len() == BAG_BATCH && !chunk.iter().any(|p| model.is_terminal(&p.0)) {
                    let states: [&P::State; BAG_BATCH] = std::array::from_fn(|i| &chunk[i].0);
                    self.bag_next.extend(model.transitions(states, a, rng));
                } else {
                    for (state, _, _) in chunk {
                        self.bag_next.push(if model.is_terminal(state) {
                            state.clone()
                        } else {
                            model.transition(state, a, rng)
                        });
                    }
                }
            }
            let particles = self.bag_draw.drain(..).zip(self.bag_next.drain(..));
            self.bag.extend(
                particles.map(|((state, log_w, ancestor), next)| BagParticle {
                    state,
                    next,
                    log_w,
                    ancestor,
                }),
            );
        }
        Ok(())
    }

    /// Scores observation `o`, generated by the descendant of cloud particle `generator`
    /// (`(hypothesis, index)`; `NONE` when drawn from the real belief) against action node
    /// `anode`'s bag into `self.scored`: the child's `ln b_H` (parent's `ln b_H` plus the
    /// per-hypothesis log likelihood estimate, normalised; the parent's when no particle explains
    /// `o`), its cloud weights, the gate and the repeat key.
    ///
    /// The bag particles that descend from the generating particle are left out of the
    /// estimate and the cloud (leave-one-out): `o` was drawn from that particle, so it would
    /// explain `o` far better than the belief does, an overconfidence that grows as
    /// observations sharpen. The others were drawn independently of `o`, so each `L_k` is an
    /// unbiased estimate of `p(o | k, path)`.
    fn score(&mut self, anode: u32, o: &P::Observation, generator: (usize, u32)) -> Result<()> {
        let (n, m) = (self.models.len(), self.config.bag_size);
        let ai = anode as usize;
        let parent = self.a_parent[ai] as usize;
        let bag = self.a_bag[ai] as usize;
        let mut sc = std::mem::take(&mut self.scored);
        sc.log_b.clear();
        sc.cum.clear();
        sc.max_ll.clear();
        sc.gate = true;
        let a = &self.tree.a_action[ai];
        // Repeat key: the log-likelihoods relative to the first finite one (equal observations,
        // or any two the bag cannot tell apart, give the same key).
        let mut key = 0xcbf2_9ce4_8422_2325_u64;
        let mut reference = None;
        for k in 0..n {
            let prior_k = self.h_log_b[parent * n + k];
            let seg = sc.cum.len();
            let particles = &self.bag[bag + k * m..bag + (k + 1) * m];
            let left_out = |p: &BagParticle<P::State>| {
                generator.0 == k && generator.1 != NONE && p.ancestor == generator.1
            };
            // Leaving every particle out would leave nothing: keep them all, decide nothing.
            let all_out = particles.iter().all(left_out);
            let included = |p: &BagParticle<P::State>| all_out || !left_out(p);
            sc.gate &= !all_out || prior_k == f64::NEG_INFINITY;
            let (mut max, mut max_w) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
            for p in particles {
                let ll = if prior_k == f64::NEG_INFINITY {
                    f64::NEG_INFINITY
                } else {
                    self.models[k].observation_log_likelihood(&p.state, a, &p.next, o)
                };
                if ll.is_nan() || ll == f64::INFINITY {
                    self.scored = sc;
                    return Err(Error::Model(format!(
                        "observation_log_likelihood returned {ll} (hypothesis {k})"
                    )));
                }
                let rel = match reference {
                    None if ll.is_finite() => {
                        reference = Some(ll);
                        0.0
                    }
                    Some(r) if ll.is_finite() => ll - r,
                    _ => ll,
                };
                key = (key ^ rel.to_bits()).wrapping_mul(0x0100_0000_01b3);
                let x = if included(p) {
                    max_w = max_w.max(p.log_w);
                    ll + p.log_w
                } else {
                    f64::NEG_INFINITY
                };
                max = max.max(x);
                sc.cum.push(x);
            }
            // ln of the included prior weight, in the same arithmetic as the weighted sum (so
            // that an observation every particle explains equally gives ln L_k = 0 exactly).
            let mut norm = 0.0;
            for p in particles.iter().filter(|p| included(p)) {
                norm += (p.log_w - max_w).exp();
            }
            let log_norm = max_w + norm.ln();
            // Log weights to cumulative weights relative to the hypothesis' largest.
            let mut acc = 0.0;
            for x in &mut sc.cum[seg..] {
                acc += if max.is_finite() {
                    (*x - max).exp()
                } else {
                    0.0
                };
                *x = acc;
            }
            // Particle `i`'s normalised log weight is `ln(cum_i - cum_{i-1}) + max_ll`.
            sc.max_ll.push(max - log_norm);
            // ln L_k = ln (sum_i w_i p_k(o | particle i) / sum_i w_i) over the included.
            sc.log_b.push(if max.is_finite() {
                (max + acc.ln()) - log_norm
            } else {
                f64::NEG_INFINITY
            });
        }
        sc.hash = key;
        // ln b_H(c) = ln b_H(parent) + ln L_k - max_k ln L_k, normalised: an observation every
        // particle explains equally leaves the parent's ln b_H (to rounding in the normaliser).
        let max_l = sc.log_b.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let prior = &self.h_log_b[parent * n..(parent + 1) * n];
        if max_l.is_finite() {
            for (l, p) in sc.log_b.iter_mut().zip(prior) {
                *l = if *l == f64::NEG_INFINITY {
                    f64::NEG_INFINITY
                } else {
                    p + (*l - max_l)
                };
            }
            let z = log_sum_exp(&sc.log_b);
            for l in &mut sc.log_b {
                *l -= z;
            }
            let min_ess = self.config.min_ess;
            let in_play = in_play_threshold(self.reward.rule().eps());
            for k in 0..n {
                let ess = ess_of(&sc.cum[k * m..(k + 1) * m]) * self.a_distinct[ai * n + k];
                if sc.log_b[k].exp() >= in_play && ess < min_ess {
                    sc.gate = false;
                }
            }
        } else {
            // No particle explains `o`: keep the parent's belief, decide nothing.
            sc.gate = false;
            sc.log_b.clear();
            sc.log_b.extend_from_slice(prior);
        }
        self.scored = sc;
        Ok(())
    }

    /// The existing child of `anode` with the repeat key of `self.scored` (a repeated
    /// observation: the same bag log-likelihoods up to one constant, hence the same belief).
    fn find_repeat(&self, anode: u32) -> Option<u32> {
        let mut c = self.tree.a_first_child[anode as usize];
        while c != NONE {
            let ci = c as usize;
            if self.h_hash[ci] == self.scored.hash {
                return Some(c);
            }
            c = self.tree.s_next_sibling[ci];
        }
        None
    }

    /// `(w rho_H, decision)` of a new node at `level` with the belief in `self.scored`, below
    /// path decision `before`: it counts as decided only when the gate held.
    fn evaluate(&mut self, level: usize, before: Option<Decision>) -> (f64, Option<Decision>) {
        if self.reward.weight() <= 0.0 {
            return (0.0, None);
        }
        let t = self.t0 + level;
        self.probs.clear();
        self.probs.extend(self.scored.log_b.iter().map(|l| l.exp()));
        let own = if self.scored.gate {
            self.reward.rule().test(&self.probs, t)
        } else {
            None
        };
        let rho = self.reward.weighted(&self.probs, t, before, before.or(own));
        (rho, own)
    }

    /// An existing child of `anode`, drawn in proportion to how often its observation was
    /// generated (uniformly while none repeated).
    fn pick_child<R: Rng + ?Sized>(&self, anode: u32, rng: &mut R) -> u32 {
        let ai = anode as usize;
        let n_children = self.tree.a_n_children[ai];
        if self.a_generated[ai] == u64::from(n_children) {
            return self.tree.nth_child(anode, rng.random_range(0..n_children));
        }
        let mut t = rng.random_range(0..self.a_generated[ai]);
        let mut c = self.tree.a_first_child[ai];
        loop {
            let next = self.tree.s_next_sibling[c as usize];
            if t < self.h_count[c as usize] || next == NONE {
                return c;
            }
            t -= self.h_count[c as usize];
            c = next;
        }
    }

    /// The widening step from the simulation's particle `at` under `anode`: a fresh step and
    /// observation; a new observation makes a node and ends the query with the leaf value
    /// ([`Widened::Leaf`]), a repeated one continues in its existing child
    /// ([`Widened::Repeat`]).
    fn widen<R: Rng + ?Sized>(
        &mut self,
        anode: u32,
        at: &Continue<P::State>,
        d: usize,
        before: Option<Decision>,
        rng: &mut R,
    ) -> Result<Widened> {
        let (_, k, s, _, i) = at;
        let (k, i) = (*k, *i);
        let ai = anode as usize;
        let level = self.h_level[self.a_parent[ai] as usize] as usize;
        let (sp, o, r) = {
            let (m, a) = (&self.models[k], &self.tree.a_action[ai]);
            let sp = m.transition(s, a, rng);
            let o = m.observation(s, a, &sp, rng);
            let r = m.reward(s, a, &sp);
            (sp, o, r)
        };
        check_reward(r)?;
        self.score(anode, &o, (k, i))?;
        self.a_generated[ai] += 1;
        if let Some(c) = self
            .config
            .check_repeat_obs
            .then(|| self.find_repeat(anode))
            .flatten()
        {
            self.h_count[c as usize] += 1;
            return Ok(Widened::Repeat(c));
        }
        let v = if d <= 1 || self.models[k].is_terminal(&sp) {
            0.0
        } else {
            self.estimate.estimate(&self.models[k], &sp, d - 1, rng)?
        };
        check_value(v)?;
        let (rho, own) = self.evaluate(level + 1, before);
        let c = self.push_child(anode, o, level + 1, rho, own);
        self.h_backups[c as usize] = 1;
        self.depth_reached = self.depth_reached.max(level + 1);
        Ok(Widened::Leaf(r + self.gamma * v, rho))
    }

    /// Adds one return `(base, rho)` to action node `anode` under node `h`.
    fn backup(&mut self, h: u32, anode: u32, base: f64, rho: f64) {
        let ai = anode as usize;
        self.tree.a_n[ai] += 1;
        self.tree.s_total_n[h as usize] += 1;
        self.a_base[ai] += base;
        self.a_reward[ai] += rho;
        self.tree.a_q[ai] = (self.a_base[ai] + self.a_reward[ai]) / self.tree.a_n[ai] as f64;
    }

    /// One simulation of particle `(k, s)` at node `h` (`at = (h, k, s, _)`) with `d` steps to
    /// go below path decision `before`; returns the base and hypothesis-reward parts of the
    /// discounted return.
    fn simulate<B: HypothesisBelief<P> + ?Sized, R: Rng + ?Sized>(
        &mut self,
        root: &B,
        at: Continue<P::State>,
        d: usize,
        before: Option<Decision>,
        rng: &mut R,
    ) -> Result<(f64, f64)> {
        let (h, k) = (at.0, at.1);
        let level = self.h_level[h as usize] as usize;
        self.depth_reached = self.depth_reached.max(level);
        if d == 0 || self.models[k].is_terminal(&at.2) {
            return Ok((0.0, 0.0));
        }
        self.expand_actions(h, k, &at.2, level, rng);
        let c = self.config.search.criterion.c;
        let anode = self.tree.select_ucb(h, c, false, "v", rng)?;
        self.ensure_bag(root, anode, rng)?;
        let cfg = &self.config.search;
        let ai = anode as usize;
        let n_children = self.tree.a_n_children[ai];
        let widen = n_children == 0
            || widens(
                n_children,
                self.tree.a_n[ai],
                cfg.k_observation,
                cfg.alpha_observation,
            );
        let c = if widen {
            match self.widen(anode, &at, d, before, rng)? {
                Widened::Leaf(base, rho) => {
                    self.backup(h, anode, base, rho);
                    return Ok((base, rho));
                }
                Widened::Repeat(c) => c,
            }
        } else {
            self.pick_child(anode, rng)
        };
        let next = self.draw_particle(root, c, rng)?;
        let (c, r) = (next.0 as usize, next.3);
        let below = before.or(self.h_decision[c]);
        let (gb, gr) = self.simulate(root, next, d - 1, below, rng)?;
        self.h_backups[c] += 1;
        let (base, rho) = (r + self.gamma * gb, self.h_reward[c] + self.gamma * gr);
        self.backup(h, anode, base, rho);
        Ok((base, rho))
    }
}

/// [`MdhPomcpow`] as an [`mdh_core::Planner`] over root beliefs of type `B` (from
/// [`MdhPomcpow::into_planner`]).
#[derive(Debug)]
pub struct MdhPomcpowPlanner<B, P: ObservationModel, V, G = SampleParticleAction> {
    inner: MdhPomcpow<P, V, G>,
    _belief: PhantomData<fn(&B)>,
}

impl<B, P: ObservationModel, V, G> MdhPomcpowPlanner<B, P, V, G> {
    /// The planner.
    pub fn inner(&self) -> &MdhPomcpow<P, V, G> {
        &self.inner
    }

    /// The planner, mutably.
    pub fn inner_mut(&mut self) -> &mut MdhPomcpow<P, V, G> {
        &mut self.inner
    }
}

impl<B, P, V, G> Planner for MdhPomcpowPlanner<B, P, V, G>
where
    B: HypothesisBelief<P>,
    P: ObservationModel,
    V: ValueEstimate<P, P::State>,
    G: ActionGenerator<P, P::State, Action = P::Action>,
{
    type Belief = B;
    type Action = P::Action;

    fn action<R: Rng + ?Sized>(
        &mut self,
        b: &B,
        rng: &mut R,
    ) -> Result<(P::Action, PlanInfo<P::Action>)> {
        self.inner.plan(b, rng)
    }
}

/// [`MdhPomcpow`] as an [`mdh_core::Planner`] over an MDH-BMDP's joint beliefs, sampling root
/// states with its updaters (from [`MdhPomcpow::for_bmdp`]).
#[derive(Debug)]
pub struct MdhPomcpowBmdpPlanner<'a, U, V, G = SampleParticleAction>
where
    U: Updater,
    U::Model: ObservationModel,
{
    inner: MdhPomcpow<U::Model, V, G>,
    bmdp: &'a MdhBmdp<U>,
}

impl<U, V, G> MdhPomcpowBmdpPlanner<'_, U, V, G>
where
    U: Updater,
    U::Model: ObservationModel,
{
    /// The planner.
    pub fn inner(&self) -> &MdhPomcpow<U::Model, V, G> {
        &self.inner
    }
}

impl<U, V, G> Planner for MdhPomcpowBmdpPlanner<'_, U, V, G>
where
    U: Updater,
    U::Model: ObservationModel,
    V: ValueEstimate<U::Model, <U::Model as Pomdp>::State>,
    G: ActionGenerator<U::Model, <U::Model as Pomdp>::State, Action = <U::Model as Pomdp>::Action>,
{
    type Belief = JointBelief<U::Belief>;
    type Action = <U::Model as Pomdp>::Action;

    fn action<R: Rng + ?Sized>(
        &mut self,
        b: &JointBelief<U::Belief>,
        rng: &mut R,
    ) -> Result<(Self::Action, PlanInfo<Self::Action>)> {
        self.inner.plan(&BeliefWithUpdaters::new(self.bmdp, b), rng)
    }
}
