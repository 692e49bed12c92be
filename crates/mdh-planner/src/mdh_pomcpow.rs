//! POMCPOW over the MDH-BMDP: a particle is `(hypothesis, state)`, and the hypothesis reward
//! `rho_H` is computed from the tree's own particles (rho-POMCPOW style).
//!
//! # Design
//!
//! The search runs in the *hypothesis-augmented* POMDP whose state is `(h, x)`: `h` never
//! changes, and a particle `(h, x)` moves, is observed and is rewarded by hypothesis `h`'s model
//! (`models[h]`, values of one [`ObservationModel`] type). A query draws its root particle from
//! the real joint belief (`h ~ b_H`, `x ~ b_x[h]`, through [`HypothesisBelief`]), then proceeds
//! exactly as POMCPOW: action and observation progressive widening, and each observation node
//! holds weighted particles, a particle arriving under observation `o` weighted by
//! `p_h(o | x, a, x')`. So a query costs one model step per level and one leaf rollout (plus
//! `bag_size - 1` steps at a new node), against one full `n x particles` belief update per new
//! node for DPW over the MM-PF.
//!
//! **Node belief.** `b_H` of a node is the normalised weight of its particles by hypothesis. Each
//! node keeps one log-weight sum per hypothesis, updated by a log-add at every insertion (no
//! overflow or underflow, `O(n)` per insertion, independent of the particle count); the root's
//! are the real `ln b_H`.
//!
//! **Reward.** Moving into node `m` (at real step `t0 + depth(m)`) is rewarded with the base
//! reward of the particle (POMCPOW's; [`Pomdp::reward`], the reward with the observation averaged
//! out, the quantity the MM-PF's expected reward uses) plus `w rho_H(m)`, where `rho_H` is [`HypothesisReward::weighted`] of the
//! node's `b_H`, with the decision state of the path: the root's real decision, else the first
//! node on the path from the root whose own `b_H` passes the [`mdh_core::DecisionRule`]. So
//! the resolution-time reward is paid only at the first decided node of a path, and only while
//! `t <= tau`, counted from the real step count; the rule lives in mdh-reward only.
//!
//! **Incremental values (the correction).** A node's `rho_H` changes as particles are added, so
//! returns backed up earlier used stale rewards. Every action node keeps the sum of the
//! *base* parts of its returns (base rewards and leaf values, discounted) apart from the sum of
//! their *hypothesis-reward* parts, and every observation node `m` keeps the reward `rho(m)` its
//! backups used and their number `n(m)`. When `rho(m)` changes by `delta`, the reward sum of the
//! `l`-th action node above `m` changes by `n(m) gamma^(l-1) delta` (an `O(depth)` walk up the
//! parents), and `Q = (base + reward sum) / N`. Hence, at any time, every `Q` is the mean of its
//! returns *re-scored with every node's current `rho_H`*, not with the value it had when the
//! return was backed up (rho-POMCP's "last reward" correction, applied to all ancestors as in
//! rho-POMCPOW's incremental updates). For the resolution-time reward, a node whose own decision
//! flips also changes which nodes below it are first on their paths: their rewards are refreshed
//! by a walk down to the next decided node of each branch. The base parts are never rescored
//! (they do not depend on node beliefs).
//!
//! **Small-sample bias.** A node with one particle has a one-hot `b_H` (zero entropy, decided).
//! This optimism fades as observation widening sends more particles to a node; `bag_size > 1`
//! (rho-POMCP's bag) starts every new node with that many particles (the extra ones drawn from
//! the parent node's particles, propagated and weighted by the node's observation).

use crate::tree::{
    Arena, best_by_q, check_action_space, check_budget, check_reward, check_value, check_widening,
    run_queries, widens,
};
use crate::{MaxUcb, NONE, NodeInfo, StateEstimate, check_finite_min};
use mdh_core::{
    BeliefWithUpdaters, Decision, Error, HypothesisBelief, HypothesisReward, HypothesisRewardKind,
    JointBelief, MdhBmdp, ObservationModel, PlanInfo, Planner, Pomdp, Result, Updater,
};
use rand::{Rng, RngExt};
use std::marker::PhantomData;
use std::time::{Duration, Instant};

/// Options of [`MdhPomcpow`], named and defaulted as POMCPOW.jl's `POMCPOWSolver` (the leaf
/// estimate, POMCPOW.jl's `estimate_value`, is the planner's `V` argument), plus `bag_size`.
///
/// With the `serde` feature it (de)serialises with these names (`max_time` as `max_time_s`,
/// `criterion` as `{"c": ..}`), every field optional with its default, unknown fields rejected.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct MdhPomcpowConfig {
    /// Tree queries per planning call. Default 1000.
    pub tree_queries: u64,
    /// Optional wall-clock budget per planning call. Default none.
    #[cfg_attr(
        feature = "serde",
        serde(rename = "max_time_s", with = "crate::seconds")
    )]
    pub max_time: Option<Duration>,
    /// Depth cap. Default unbounded (the `eps` rule then decides).
    pub max_depth: usize,
    /// The search depth is also capped at the smallest `d` with `gamma^d < eps`. Default 0.01.
    pub eps: f64,
    /// Action selection criterion `Q + c sqrt(ln N / n)`. Default `MaxUCB(1.0)`.
    pub criterion: MaxUcb,
    /// Action widening: a new action when `actions <= k_action N^alpha_action`. Default 10.
    pub k_action: f64,
    /// Action widening exponent. Default 0.5.
    pub alpha_action: f64,
    /// Observation widening: a new observation node when
    /// `children <= k_observation n^alpha_observation`. Default 10.
    pub k_observation: f64,
    /// Observation widening exponent. Default 0.5.
    pub alpha_observation: f64,
    /// Progressive widening on actions (default true); when false every action of a finite set
    /// is added at a node's first visit.
    pub enable_action_pw: bool,
    /// Initial value of a new action node. Default 0.
    pub init_v: f64,
    /// Initial visit count of a new action node. Default 0.
    pub init_n: u64,
    /// Particles a new observation node starts with (rho-POMCP's bag; default 1, POMCPOW).
    pub bag_size: usize,
}

impl Default for MdhPomcpowConfig {
    fn default() -> Self {
        Self {
            tree_queries: 1000,
            max_time: None,
            max_depth: usize::MAX,
            eps: 0.01,
            criterion: MaxUcb { c: 1.0 },
            k_action: 10.0,
            alpha_action: 0.5,
            k_observation: 10.0,
            alpha_observation: 0.5,
            enable_action_pw: true,
            init_v: 0.0,
            init_n: 0,
            bag_size: 1,
        }
    }
}

impl MdhPomcpowConfig {
    /// Checks every option; the error names the offending field.
    pub fn validate(&self) -> Result<()> {
        check_budget(self.tree_queries, self.max_time)?;
        if self.max_depth == 0 {
            return Err(Error::invalid("max_depth", 0, "must be at least 1"));
        }
        if !(self.eps > 0.0 && self.eps < 1.0) {
            return Err(Error::invalid("eps", self.eps, "must lie in (0, 1)"));
        }
        check_finite_min("criterion.c", self.criterion.c, 0.0)?;
        check_widening("k_action", self.k_action, "alpha_action", self.alpha_action)?;
        check_widening(
            "k_observation",
            self.k_observation,
            "alpha_observation",
            self.alpha_observation,
        )?;
        if !self.init_v.is_finite() {
            return Err(Error::invalid("init_v", self.init_v, "must be finite"));
        }
        if !(1..=1024).contains(&self.bag_size) {
            return Err(Error::invalid(
                "bag_size",
                self.bag_size,
                "must lie in 1..=1024",
            ));
        }
        Ok(())
    }
}

/// `acc <- ln(exp(acc) + exp(x))`, exact for `-inf` entries.
#[inline]
fn log_add(acc: &mut f64, x: f64) {
    if x == f64::NEG_INFINITY {
        return;
    }
    if *acc == f64::NEG_INFINITY {
        *acc = x;
        return;
    }
    let (hi, lo) = if *acc >= x { (*acc, x) } else { (x, *acc) };
    *acc = hi + (lo - hi).exp().ln_1p();
}

/// Normalised probabilities from log-weight sums into `out`; false (and `out` untouched) when
/// there is no finite mass.
#[inline]
fn probs_from_log_sums(log_sums: &[f64], out: &mut Vec<f64>) -> bool {
    let max = log_sums.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return false;
    }
    out.clear();
    let mut z = 0.0;
    for &l in log_sums {
        let e = (l - max).exp();
        z += e;
        out.push(e);
    }
    for p in out.iter_mut() {
        *p /= z;
    }
    true
}

/// The per-hypothesis weight of a set of particles, kept as log-sums: what each tree node stores
/// (in a flat array) to know its `b_H` without rescanning its particles.
#[derive(Debug, Clone, PartialEq)]
pub struct HypothesisWeights {
    log_sums: Vec<f64>,
}

impl HypothesisWeights {
    /// No particles yet, over `n` hypotheses.
    pub fn new(n: usize) -> Self {
        Self {
            log_sums: vec![f64::NEG_INFINITY; n],
        }
    }

    /// Adds a particle of hypothesis `h` with weight `exp(log_weight)` (`-inf` adds nothing).
    /// Fails on `h` out of range, NaN or `+inf`.
    pub fn insert(&mut self, h: usize, log_weight: f64) -> Result<()> {
        if h >= self.log_sums.len() {
            return Err(Error::invalid(
                "hypothesis",
                h,
                format!("must be below {}", self.log_sums.len()),
            ));
        }
        if log_weight.is_nan() || log_weight == f64::INFINITY {
            return Err(Error::invalid(
                "log_weight",
                log_weight,
                "must be finite or -inf",
            ));
        }
        log_add(&mut self.log_sums[h], log_weight);
        Ok(())
    }

    /// `ln` of the total weight per hypothesis.
    pub fn log_sums(&self) -> &[f64] {
        &self.log_sums
    }

    /// The normalised weights `b_H` into `out`; false (and `out` untouched) while no particle
    /// has positive weight.
    pub fn probs_into(&self, out: &mut Vec<f64>) -> bool {
        probs_from_log_sums(&self.log_sums, out)
    }
}

/// Proposes actions under action progressive widening from a particle of the node.
pub trait MdhActionGenerator<P: Pomdp> {
    /// A new action for a node, given one of its particles `s` and its hypothesis' model `pomdp`.
    fn next_action<R: Rng + ?Sized>(
        &mut self,
        pomdp: &P,
        s: &P::State,
        node: NodeInfo,
        rng: &mut R,
    ) -> P::Action;
}

/// The default generator: [`Pomdp::sample_action`] at a particle drawn from the node.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SampleParticleAction;

impl<P: Pomdp> MdhActionGenerator<P> for SampleParticleAction {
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

/// One weighted `(hypothesis, state)` particle of an observation node.
#[derive(Debug, Clone)]
struct Particle<S> {
    h: u32,
    state: S,
    reward: f64,
    /// Cumulative weight (relative to the node's reference log-likelihood) up to this particle.
    cum: f64,
}

fn sample_index<S, R: Rng + ?Sized>(ps: &[Particle<S>], rng: &mut R) -> usize {
    let total = ps[ps.len() - 1].cum;
    if total > 0.0 {
        let t = rng.random::<f64>() * total;
        ps.partition_point(|p| p.cum <= t).min(ps.len() - 1)
    } else {
        rng.random_range(0..ps.len())
    }
}

/// What a test or a diagnostic sees of one observation node after a search.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservationNodeInfo {
    /// `(observation node, action node)` above it; `None` for the root.
    pub parent: Option<(usize, usize)>,
    /// The real step count of the node's belief (`t0` at the root).
    pub t: usize,
    /// Backups whose return included this node's reward.
    pub backups: u64,
    /// The node's `b_H` from its incremental per-hypothesis weights (the real `b_H` at the root).
    pub hypothesis_probs: Vec<f64>,
    /// The weighted reward `w rho_H` the node's backups currently use (0 at the root).
    pub reward: f64,
    /// Whether the node's own `b_H` passes the decision rule (the real decision at the root).
    pub decided: bool,
    /// `(hypothesis, unnormalised weight)` of each particle, in insertion order (none at the root).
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
    /// Sum of the hypothesis-reward parts of the returns, with every node's current reward.
    pub reward_sum: f64,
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
    h_ref: Vec<f64>,
    h_particles: Vec<Vec<Particle<P::State>>>,
    /// Per-hypothesis log-weight sums, `n` per node.
    h_log_w: Vec<f64>,
    h_parent: Vec<u32>,
    h_level: Vec<u32>,
    h_reward: Vec<f64>,
    h_backups: Vec<u64>,
    h_decision: Vec<Option<Decision>>,
    a_parent: Vec<u32>,
    a_base: Vec<f64>,
    a_reward: Vec<f64>,
    n_h: usize,
    depth_reached: usize,
    t0: usize,
    root_probs: Vec<f64>,
    root_cum: Vec<f64>,
    scratch: Vec<f64>,
    stack: Vec<u32>,
}

impl<P: ObservationModel, V: StateEstimate<P>> MdhPomcpow<P, V, SampleParticleAction> {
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
        if models.len() >= u32::MAX as usize {
            return Err(Error::invalid("hypotheses", models.len(), "too many"));
        }
        check_action_space(config.enable_action_pw, first.actions())?;
        Ok(Self {
            models,
            reward,
            config,
            estimate,
            generator: SampleParticleAction,
            gamma,
            tree: Arena::default(),
            h_obs: Vec::new(),
            h_ref: Vec::new(),
            h_particles: Vec::new(),
            h_log_w: Vec::new(),
            h_parent: Vec::new(),
            h_level: Vec::new(),
            h_reward: Vec::new(),
            h_backups: Vec::new(),
            h_decision: Vec::new(),
            a_parent: Vec::new(),
            a_base: Vec::new(),
            a_reward: Vec::new(),
            n_h: 0,
            depth_reached: 0,
            t0: 0,
            root_probs: Vec::new(),
            root_cum: Vec::new(),
            scratch: Vec::new(),
            stack: Vec::new(),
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

impl<P: ObservationModel, V: StateEstimate<P>, G: MdhActionGenerator<P>> MdhPomcpow<P, V, G> {
    /// Replaces the action generator.
    pub fn with_action_generator<G2: MdhActionGenerator<P>>(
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
            h_ref: self.h_ref,
            h_particles: self.h_particles,
            h_log_w: self.h_log_w,
            h_parent: self.h_parent,
            h_level: self.h_level,
            h_reward: self.h_reward,
            h_backups: self.h_backups,
            h_decision: self.h_decision,
            a_parent: self.a_parent,
            a_base: self.a_base,
            a_reward: self.a_reward,
            n_h: 0,
            depth_reached: 0,
            t0: 0,
            root_probs: self.root_probs,
            root_cum: self.root_cum,
            scratch: self.scratch,
            stack: self.stack,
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
        if self.gamma >= 1.0 {
            return self.config.max_depth;
        }
        let d = (self.config.eps.ln() / self.gamma.ln()).ceil().max(1.0);
        (d as usize).min(self.config.max_depth)
    }

    /// Number of observation nodes (the root included) after the last search.
    pub fn observation_node_count(&self) -> usize {
        self.n_h
    }

    /// Number of action nodes after the last search.
    pub fn action_node_count(&self) -> usize {
        self.tree.n_actions()
    }

    /// Observation node `id` after the last search (`None` out of range).
    pub fn observation_node(&self, id: usize) -> Option<ObservationNodeInfo> {
        if id >= self.n_h {
            return None;
        }
        let n = self.models.len();
        let parent = (self.h_parent[id] != NONE).then(|| {
            let a = self.h_parent[id] as usize;
            (self.a_parent[a] as usize, a)
        });
        let mut probs = Vec::with_capacity(n);
        if !probs_from_log_sums(&self.h_log_w[id * n..(id + 1) * n], &mut probs) {
            probs.clone_from(&self.root_probs);
        }
        let mut prev = 0.0;
        let particles = self.h_particles[id]
            .iter()
            .map(|p| {
                let w = p.cum - prev;
                prev = p.cum;
                (p.h as usize, w)
            })
            .collect();
        Some(ObservationNodeInfo {
            parent,
            t: self.t0 + self.h_level[id] as usize,
            backups: self.h_backups[id],
            hypothesis_probs: probs,
            reward: self.h_reward[id],
            decided: self.h_decision[id].is_some(),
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

impl<P: ObservationModel, V: StateEstimate<P>, G: MdhActionGenerator<P>> MdhPomcpow<P, V, G> {
    /// Plans from the real joint belief `b` (one entry of `ln b_H` per model) and returns the
    /// action with the highest `Q` among visited root actions, with the search statistics.
    pub fn plan<B: HypothesisBelief<P> + ?Sized, R: Rng + ?Sized>(
        &mut self,
        b: &B,
        rng: &mut R,
    ) -> Result<(P::Action, PlanInfo<P::Action>)> {
        let start = Instant::now();
        self.clear();
        self.set_root(b)?;
        let reserve = (self.config.tree_queries as usize).min(crate::MAX_RESERVE) + 1;
        self.reserve(reserve);
        let root_decision = b.decision();
        self.push_h(None, 0.0, NONE, 0, root_decision);
        let depth = self.effective_depth();
        let (tree_queries, max_time) = (self.config.tree_queries, self.config.max_time);
        let queries = match run_queries(tree_queries, max_time, start, || {
            let (h, s) = self.sample_root(b, rng);
            if !self.models[h].is_terminal(&s) {
                self.simulate(b, 0, h, &s, depth, 0, root_decision, rng)?;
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
        self.h_ref.clear();
        self.h_log_w.clear();
        self.h_parent.clear();
        self.h_level.clear();
        self.h_reward.clear();
        self.h_backups.clear();
        self.h_decision.clear();
        self.a_parent.clear();
        self.a_base.clear();
        self.a_reward.clear();
        self.n_h = 0;
        self.depth_reached = 0;
    }

    fn reserve(&mut self, n: usize) {
        self.tree.reserve(n, n);
        let h = n.saturating_sub(self.h_obs.len());
        self.h_obs.reserve(h);
        self.h_ref.reserve(h);
        self.h_log_w.reserve(h * self.models.len());
        self.h_parent.reserve(h);
        self.h_level.reserve(h);
        self.h_reward.reserve(h);
        self.h_backups.reserve(h);
        self.h_decision.reserve(h);
        let a = n.saturating_sub(self.a_parent.len());
        self.a_parent.reserve(a);
        self.a_base.reserve(a);
        self.a_reward.reserve(a);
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
        let mut probs = std::mem::take(&mut self.root_probs);
        if !probs_from_log_sums(logs, &mut probs) {
            return Err(Error::invalid(
                "belief",
                format!("{logs:?}"),
                "b_H has no mass",
            ));
        }
        self.root_cum.clear();
        let mut acc = 0.0;
        for p in &probs {
            acc += p;
            self.root_cum.push(acc);
        }
        self.root_probs = probs;
        self.t0 = b.t();
        Ok(())
    }

    /// `h ~ b_H`, `x ~ b_x[h]`.
    fn sample_root<B: HypothesisBelief<P> + ?Sized, R: Rng + ?Sized>(
        &self,
        b: &B,
        rng: &mut R,
    ) -> (usize, P::State) {
        let u = rng.random::<f64>() * self.root_cum[self.root_cum.len() - 1];
        let h = self
            .root_cum
            .partition_point(|&c| c <= u)
            .min(self.models.len() - 1);
        // Rounding could land on a zero-mass tail: take the last hypothesis with mass.
        let h = if self.root_probs[h] > 0.0 {
            h
        } else {
            self.root_probs.iter().rposition(|p| *p > 0.0).unwrap_or(0)
        };
        (h, b.sample_state(h, &self.models[h], rng))
    }

    fn push_h(
        &mut self,
        obs: Option<P::Observation>,
        ll_ref: f64,
        parent: u32,
        level: usize,
        decision: Option<Decision>,
    ) -> u32 {
        let id = self.n_h;
        self.tree.push_state();
        self.h_obs.push(obs);
        self.h_ref.push(ll_ref);
        if id < self.h_particles.len() {
            self.h_particles[id].clear();
        } else {
            self.h_particles.push(Vec::with_capacity(4));
        }
        if id == 0 {
            for p in &self.root_probs {
                self.h_log_w.push(p.ln());
            }
        } else {
            self.h_log_w
                .extend(std::iter::repeat_n(f64::NEG_INFINITY, self.models.len()));
        }
        self.h_parent.push(parent);
        self.h_level.push(level as u32);
        self.h_reward.push(0.0);
        self.h_backups.push(0);
        self.h_decision.push(decision);
        self.n_h += 1;
        id as u32
    }

    fn push_action(&mut self, h: u32, a: P::Action) {
        let (n, v) = (self.config.init_n, self.config.init_v);
        self.tree.add_action(h, a, n, v);
        self.a_parent.push(h);
        self.a_base.push(n as f64 * v);
        self.a_reward.push(0.0);
    }

    /// Adds particle `(k, sp)` with base reward `r` and log weight `ll` to node `c`.
    fn insert(&mut self, c: usize, k: usize, sp: P::State, r: f64, ll: f64) {
        let n = self.models.len();
        log_add(&mut self.h_log_w[c * n + k], ll);
        let mut w = (ll - self.h_ref[c]).exp();
        let ps = &mut self.h_particles[c];
        if w > 1e200 {
            let scale = (self.h_ref[c] - ll).exp();
            for p in ps.iter_mut() {
                p.cum *= scale;
            }
            self.h_ref[c] = ll;
            w = 1.0;
        }
        let prev = ps.last().map_or(0.0, |p| p.cum);
        ps.push(Particle {
            h: k as u32,
            state: sp,
            reward: r,
            cum: prev + w,
        });
    }

    /// `(w rho_H, own decision)` of node `c` whose path decision (before it) is `before`.
    fn evaluate(&mut self, c: usize, before: Option<Decision>) -> (f64, Option<Decision>) {
        let n = self.models.len();
        let mut probs = std::mem::take(&mut self.scratch);
        if !probs_from_log_sums(&self.h_log_w[c * n..(c + 1) * n], &mut probs) {
            probs.clone_from(&self.root_probs);
        }
        let t = self.t0 + self.h_level[c] as usize;
        let own = self.reward.rule().test(&probs, t);
        let rho = self.reward.weighted(&probs, t, before, before.or(own));
        self.scratch = probs;
        (rho, own)
    }

    /// Sets node `m`'s reward, rescoring the returns of its ancestors that used the old one.
    fn set_reward(&mut self, m: usize, new: f64) {
        let old = self.h_reward[m];
        self.h_reward[m] = new;
        let n = self.h_backups[m];
        if n == 0 || new == old {
            return;
        }
        let mut coef = n as f64 * (new - old);
        let mut a = self.h_parent[m];
        while a != NONE {
            let ai = a as usize;
            self.a_reward[ai] += coef;
            self.tree.a_q[ai] = (self.a_base[ai] + self.a_reward[ai]) / self.tree.a_n[ai] as f64;
            coef *= self.gamma;
            a = self.h_parent[self.a_parent[ai] as usize];
        }
    }

    /// Re-evaluates node `c` after an insertion (path decision `before`), and, for the
    /// resolution-time reward, the first decided nodes below it when its own decision flipped.
    fn refresh(&mut self, c: usize, before: Option<Decision>) {
        let was_decided = self.h_decision[c].is_some();
        let (rho, own) = self.evaluate(c, before);
        self.set_reward(c, rho);
        self.h_decision[c] = own;
        if self.reward.kind() == HypothesisRewardKind::ResolutionTime
            && before.is_none()
            && was_decided != own.is_some()
        {
            self.refresh_below(c, own);
        }
    }

    /// Re-evaluates the nodes below `c` down to (and including) the first decided node of each
    /// branch, with path decision `before` (which changed).
    fn refresh_below(&mut self, c: usize, before: Option<Decision>) {
        let mut stack = std::mem::take(&mut self.stack);
        stack.clear();
        stack.push(c as u32);
        while let Some(x) = stack.pop() {
            let mut a = self.tree.s_first_action[x as usize];
            while a != NONE {
                let mut m = self.tree.a_first_child[a as usize];
                while m != NONE {
                    let mi = m as usize;
                    let (rho, own) = self.evaluate(mi, before);
                    self.set_reward(mi, rho);
                    self.h_decision[mi] = own;
                    if own.is_none() {
                        stack.push(m);
                    }
                    m = self.tree.s_next_sibling[mi];
                }
                a = self.tree.a_next_sibling[a as usize];
            }
        }
        self.stack = stack;
    }

    /// Draws a particle `(h, state)` of node `h_node` (the root: from the real belief).
    fn draw_particle<B: HypothesisBelief<P> + ?Sized, R: Rng + ?Sized>(
        &self,
        root: &B,
        h_node: usize,
        rng: &mut R,
    ) -> (usize, P::State) {
        let ps = &self.h_particles[h_node];
        if h_node == 0 || ps.is_empty() {
            self.sample_root(root, rng)
        } else {
            let p = &ps[sample_index(ps, rng)];
            (p.h as usize, p.state.clone())
        }
    }

    fn expand_actions<B: HypothesisBelief<P> + ?Sized, R: Rng + ?Sized>(
        &mut self,
        root: &B,
        h: u32,
        level: usize,
        rng: &mut R,
    ) {
        let hi = h as usize;
        if self.config.enable_action_pw {
            let n_act = self.tree.s_n_actions[hi];
            let total = self.tree.s_total_n[hi];
            if widens(n_act, total, self.config.k_action, self.config.alpha_action) {
                let (k, s) = self.draw_particle(root, hi, rng);
                let info = NodeInfo {
                    is_root: h == 0,
                    children: n_act as usize,
                    visits: total,
                    depth: level,
                };
                let a = self.generator.next_action(&self.models[k], &s, info, rng);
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

    fn likelihood(
        &self,
        k: usize,
        s: &P::State,
        ai: usize,
        sp: &P::State,
        o: &P::Observation,
    ) -> Result<f64> {
        let ll = self.models[k].observation_log_likelihood(s, &self.tree.a_action[ai], sp, o);
        if ll.is_nan() || ll == f64::INFINITY {
            return Err(Error::Model(format!(
                "observation_log_likelihood returned {ll} (hypothesis {k})"
            )));
        }
        Ok(ll)
    }

    /// One simulation of particle `(k, s)` from node `h` with `d` steps to go; returns the base and
    /// hypothesis-reward parts of the discounted return.
    #[allow(clippy::too_many_arguments)]
    fn simulate<B: HypothesisBelief<P> + ?Sized, R: Rng + ?Sized>(
        &mut self,
        root: &B,
        h: u32,
        k: usize,
        s: &P::State,
        d: usize,
        level: usize,
        before: Option<Decision>,
        rng: &mut R,
    ) -> Result<(f64, f64)> {
        self.depth_reached = self.depth_reached.max(level);
        if d == 0 || self.models[k].is_terminal(s) {
            return Ok((0.0, 0.0));
        }
        self.expand_actions(root, h, level, rng);
        let anode = self
            .tree
            .select_ucb(h, self.config.criterion.c, false, "v", rng)?;
        let ai = anode as usize;
        let gamma = self.gamma;
        let with_rho = self.reward.weight() > 0.0;
        let (sp, o, r) = {
            let (m, a) = (&self.models[k], &self.tree.a_action[ai]);
            let sp = m.transition(s, a, rng);
            let o = m.observation(s, a, &sp, rng);
            let r = m.reward(s, a, &sp);
            (sp, o, r)
        };
        check_reward(r)?;
        let n_children = self.tree.a_n_children[ai];
        let widen = n_children == 0
            || widens(
                n_children,
                self.tree.a_n[ai],
                self.config.k_observation,
                self.config.alpha_observation,
            );
        let (base, rho) = if widen {
            let ll = self.likelihood(k, s, ai, &sp, &o)?;
            let v = if d <= 1 || self.models[k].is_terminal(&sp) {
                0.0
            } else {
                self.estimate.estimate(&self.models[k], &sp, d - 1, rng)?
            };
            check_value(v)?;
            let c = self.push_h(
                None,
                if ll.is_finite() { ll } else { 0.0 },
                anode,
                level + 1,
                None,
            ) as usize;
            self.insert(c, k, sp, r, ll);
            for _ in 1..self.config.bag_size {
                let (k2, s2) = self.draw_particle(root, h as usize, rng);
                if self.models[k2].is_terminal(&s2) {
                    continue;
                }
                let (sp2, r2) = {
                    let (m, a) = (&self.models[k2], &self.tree.a_action[ai]);
                    let sp2 = m.transition(&s2, a, rng);
                    let r2 = m.reward(&s2, a, &sp2);
                    (sp2, r2)
                };
                check_reward(r2)?;
                let ll2 = self.likelihood(k2, &s2, ai, &sp2, &o)?;
                self.insert(c, k2, sp2, r2, ll2);
            }
            self.h_obs[c] = Some(o);
            self.tree.link_child(anode, c as u32);
            self.depth_reached = self.depth_reached.max(level + 1);
            let rho = if with_rho {
                let (rho, own) = self.evaluate(c, before);
                self.h_reward[c] = rho;
                self.h_decision[c] = own;
                rho
            } else {
                0.0
            };
            self.h_backups[c] = 1;
            (r + gamma * v, rho)
        } else {
            let c = self.tree.nth_child(anode, rng.random_range(0..n_children)) as usize;
            let ll = {
                let oc = self.h_obs[c]
                    .as_ref()
                    .ok_or_else(|| Error::Planner("observation node without observation".into()))?;
                self.likelihood(k, s, ai, &sp, oc)?
            };
            self.insert(c, k, sp, r, ll);
            if with_rho {
                self.refresh(c, before);
            }
            let (k2, s2, r2) = {
                let ps = &self.h_particles[c];
                let p = &ps[sample_index(ps, rng)];
                (p.h as usize, p.state.clone(), p.reward)
            };
            let below = before.or(self.h_decision[c]);
            let (gb, gr) = self.simulate(root, c as u32, k2, &s2, d - 1, level + 1, below, rng)?;
            self.h_backups[c] += 1;
            (r2 + gamma * gb, self.h_reward[c] + gamma * gr)
        };
        self.tree.a_n[ai] += 1;
        self.tree.s_total_n[h as usize] += 1;
        self.a_base[ai] += base;
        self.a_reward[ai] += rho;
        self.tree.a_q[ai] = (self.a_base[ai] + self.a_reward[ai]) / self.tree.a_n[ai] as f64;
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
    V: StateEstimate<P>,
    G: MdhActionGenerator<P>,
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
    V: StateEstimate<U::Model>,
    G: MdhActionGenerator<U::Model>,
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
