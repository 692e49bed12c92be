//! POMCPOW (Sunberg & Kochenderfer 2018; POMCPOW.jl) for POMDPs with continuous observations.
//!
//! Action and observation progressive widening; each observation node holds a belief made of
//! weighted `(state, reward)` samples, weighted by the likelihood of the node's observation, and
//! simulations continue from a sample drawn by cumulative weight.

use crate::budget::{Budget, run_queries};
use crate::tree::{
    Arena, best_by_q, check_action_space, check_budget, check_reward, check_value, check_widening,
    widens,
};
use crate::{ActionGenerator, NodeInfo, check_finite_min};
use mdh_core::{
    Error, ObservationModel, PlanInfo, Planner, Pomdp, Result, RolloutPolicy, ValueEstimate,
    rollout,
};
use rand::{Rng, RngExt};
use std::time::{Duration, Instant};

/// The MaxUCB criterion `v + c sqrt(ln N / n)` (POMCPOW.jl's `MaxUCB(c)`).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct MaxUcb {
    /// Exploration constant `c`.
    pub c: f64,
}

/// POMCPOW options, named and defaulted as in POMCPOW.jl's `POMCPOWSolver` (repeated actions and
/// observations are not merged: `check_repeat_act = check_repeat_obs = false`, the setting for
/// continuous spaces).
///
/// With the `serde` feature it (de)serialises with POMCPOW.jl's names (`max_time` as
/// `max_time_s`, `criterion` as `{"c": ..}`), every field optional with its default, unknown
/// fields rejected.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct PomcpowConfig {
    /// Tree queries per planning call. Default 1000.
    pub tree_queries: u64,
    /// Optional wall-clock budget per planning call. Default none.
    #[cfg_attr(
        feature = "serde",
        serde(rename = "max_time_s", with = "crate::seconds")
    )]
    pub max_time: Option<Duration>,
    /// Optional budget of the planning thread's CPU time per call (Unix), which other
    /// processes' load does not stretch; the search stops at whichever budget runs out first.
    /// Default none.
    #[cfg_attr(
        feature = "serde",
        serde(
            rename = "max_cpu_s",
            with = "crate::seconds",
            // Absent when unset, so that configs written without it keep their hash.
            skip_serializing_if = "Option::is_none"
        )
    )]
    pub max_cpu: Option<Duration>,
    /// Depth cap. Default unbounded (the `eps` rule then decides).
    pub max_depth: usize,
    /// The search depth is also capped at the smallest `d` with `gamma^d < eps`. Default 0.01.
    pub eps: f64,
    /// Action selection criterion. Default `MaxUCB(1.0)`.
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
}

impl Default for PomcpowConfig {
    fn default() -> Self {
        Self {
            tree_queries: 1000,
            max_time: None,
            max_cpu: None,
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
        }
    }
}

impl PomcpowConfig {
    /// Checks every option; the error names the offending field.
    pub fn validate(&self) -> Result<()> {
        check_budget(self.tree_queries, self.max_time, self.max_cpu)?;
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
        Ok(())
    }
}

/// A weighted particle set: the root belief POMCPOW plans from (e.g. a copy of the real belief's
/// particles). Root states are drawn by cumulative weight.
#[derive(Debug, Clone, PartialEq)]
pub struct ParticleSet<S> {
    states: Vec<S>,
    /// Cumulative weights (empty for equal weights).
    cumulative: Vec<f64>,
}

impl<S> ParticleSet<S> {
    /// Equally weighted particles (at least one).
    pub fn uniform(states: Vec<S>) -> Result<Self> {
        if states.is_empty() {
            return Err(Error::invalid(
                "particles",
                "[]",
                "need at least one particle",
            ));
        }
        Ok(Self {
            states,
            cumulative: Vec::new(),
        })
    }

    /// Weighted particles: one finite, non-negative weight per state, with a positive sum.
    pub fn weighted(states: Vec<S>, weights: &[f64]) -> Result<Self> {
        if states.is_empty() {
            return Err(Error::invalid(
                "particles",
                "[]",
                "need at least one particle",
            ));
        }
        if weights.len() != states.len() {
            return Err(Error::invalid(
                "weights",
                weights.len(),
                format!("need one weight per particle ({})", states.len()),
            ));
        }
        let mut cumulative = Vec::with_capacity(weights.len());
        let mut acc = 0.0;
        for &w in weights {
            if !(w.is_finite() && w >= 0.0) {
                return Err(Error::invalid("weights", w, "must be finite and >= 0"));
            }
            acc += w;
            cumulative.push(acc);
        }
        if acc <= 0.0 {
            return Err(Error::invalid("weights", acc, "must have a positive sum"));
        }
        Ok(Self { states, cumulative })
    }

    /// The particles.
    pub fn states(&self) -> &[S] {
        &self.states
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Always false (a particle set is never empty).
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// The (unnormalised) weight of particle `i`.
    pub fn weight(&self, i: usize) -> f64 {
        if self.cumulative.is_empty() {
            1.0
        } else if i == 0 {
            self.cumulative[0]
        } else {
            self.cumulative[i] - self.cumulative[i - 1]
        }
    }

    /// Draws a particle by weight.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> &S {
        if self.cumulative.is_empty() {
            return &self.states[rng.random_range(0..self.states.len())];
        }
        let total = self.cumulative[self.cumulative.len() - 1];
        let t = rng.random::<f64>() * total;
        let i = self.cumulative.partition_point(|&c| c <= t);
        &self.states[i.min(self.states.len() - 1)]
    }
}

/// One weighted sample of an observation node's belief.
#[derive(Debug, Clone)]
struct Sample<S> {
    state: S,
    reward: f64,
    /// Cumulative weight up to and including this sample.
    cum: f64,
}

/// What an action generator sees of a node's belief: the root particle set, or a tree node's
/// weighted samples.
#[derive(Debug)]
pub struct BeliefView<'a, S> {
    view: View<'a, S>,
}

#[derive(Debug)]
enum View<'a, S> {
    Root(&'a ParticleSet<S>),
    Node(&'a [Sample<S>]),
}

impl<S> BeliefView<'_, S> {
    /// Draws a state by weight.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> &S {
        match &self.view {
            View::Root(p) => p.sample(rng),
            View::Node(s) => &s[sample_index(s, rng)].state,
        }
    }

    /// Calls `f(state, weight)` for every state (unnormalised weights).
    pub fn for_each<F: FnMut(&S, f64)>(&self, mut f: F) {
        match &self.view {
            View::Root(p) => {
                for (i, s) in p.states().iter().enumerate() {
                    f(s, p.weight(i));
                }
            }
            View::Node(samples) => {
                let mut prev = 0.0;
                for s in samples.iter() {
                    f(&s.state, s.cum - prev);
                    prev = s.cum;
                }
            }
        }
    }
}

fn sample_index<S, R: Rng + ?Sized>(samples: &[Sample<S>], rng: &mut R) -> usize {
    let total = samples[samples.len() - 1].cum;
    if total > 0.0 {
        let t = rng.random::<f64>() * total;
        samples
            .partition_point(|s| s.cum <= t)
            .min(samples.len() - 1)
    } else {
        rng.random_range(0..samples.len())
    }
}

/// POMCPOW's default [`ActionGenerator`]: [`Pomdp::sample_action`] at a state drawn from the
/// node's belief.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SampleStateAction;

impl<P: Pomdp + ?Sized> ActionGenerator<P, BeliefView<'_, P::State>> for SampleStateAction {
    type Action = P::Action;

    fn next_action<R: Rng + ?Sized>(
        &mut self,
        pomdp: &P,
        belief: &BeliefView<'_, P::State>,
        _: NodeInfo,
        rng: &mut R,
    ) -> P::Action {
        let s = belief.sample(rng);
        pomdp.sample_action(s, rng)
    }
}

/// Rollout of a fully observable policy on the state (POMCPOW.jl's `FORollout`).
#[derive(Debug, Clone, PartialEq)]
pub struct FoRollout<Pol>(pub Pol);

impl<P: Pomdp + ?Sized, Pol: RolloutPolicy<P>> ValueEstimate<P, P::State> for FoRollout<Pol> {
    fn estimate<R: Rng + ?Sized>(
        &mut self,
        pomdp: &P,
        s: &P::State,
        depth: usize,
        rng: &mut R,
    ) -> Result<f64> {
        Ok(rollout(pomdp, &mut self.0, s, depth, rng))
    }
}

/// POMCPOW planner for the POMDP `P`, with leaf estimate `V` and action proposals `G`.
///
/// Implements [`Planner`] with `Belief = ParticleSet<P::State>`: every query starts from a root
/// state drawn by weight from that set. The chosen action has the highest value among visited root
/// actions (POMCPOW.jl's `MaxQ`).
///
/// # Example: the tiger problem with a noisy continuous "listen"
///
/// ```
/// use mdh_core::prelude::*;
/// use mdh_core::ConstantValue;
/// use mdh_planner::{MaxUcb, ParticleSet, Pomcpow, PomcpowConfig};
///
/// #[derive(Debug, Clone, Copy, PartialEq)]
/// enum A { Listen, Open(u8) }
/// struct Tiger; // state: (tiger's side, done); listening hears side + N(0, 0.5^2)
///
/// impl Pomdp for Tiger {
///     type State = (u8, bool);
///     type Action = A;
///     type Observation = f64;
///     fn discount(&self) -> f64 { 0.95 }
///     fn is_terminal(&self, s: &(u8, bool)) -> bool { s.1 }
///     fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> (u8, bool) {
///         (rng.random_range(0..2), false)
///     }
///     fn actions(&self) -> Actions<'_, A> { Actions::Finite(&[A::Listen, A::Open(0), A::Open(1)]) }
///     fn transition<R: Rng + ?Sized>(&self, s: &(u8, bool), a: &A, _: &mut R) -> (u8, bool) {
///         (s.0, matches!(a, A::Open(_)))
///     }
///     fn observation<R: Rng + ?Sized>(&self, _: &(u8, bool), a: &A, sp: &(u8, bool), rng: &mut R)
///         -> f64 {
///         match a {
///             A::Listen => f64::from(sp.0) + 0.5 * rng.sample::<f64, _>(StandardNormal),
///             A::Open(_) => 0.0,
///         }
///     }
///     fn reward(&self, s: &(u8, bool), a: &A, _: &(u8, bool)) -> f64 {
///         match a { A::Listen => -1.0, A::Open(i) if *i == s.0 => 10.0, A::Open(_) => -20.0 }
///     }
/// }
///
/// impl ObservationModel for Tiger {
///     fn observation_log_likelihood(&self, _: &(u8, bool), a: &A, sp: &(u8, bool), o: &f64) -> f64 {
///         match a {
///             A::Listen => -0.5 * ((o - f64::from(sp.0)) / 0.5).powi(2),
///             A::Open(_) => 0.0,
///         }
///     }
/// }
///
/// let config = PomcpowConfig {
///     tree_queries: 3000,
///     enable_action_pw: false, // a finite action set: every action at the first visit
///     criterion: MaxUcb { c: 20.0 },
///     k_observation: 3.0,
///     alpha_observation: 0.1,
///     max_depth: 5,
///     ..Default::default()
/// };
/// // Leaves valued 0: opening at 50/50 is worth -5 exactly, listening only costs -1 a step.
/// let mut planner = Pomcpow::new(Tiger, config, ConstantValue(0.0))?;
/// let unsure = ParticleSet::uniform(vec![(0, false), (1, false)])?;
/// let sure = ParticleSet::uniform(vec![(1, false)])?;
/// for seed in 0..5 {
///     assert_eq!(planner.action(&unsure, &mut rng_from_seed(seed))?.0, A::Listen);
///     assert_eq!(planner.action(&sure, &mut rng_from_seed(seed))?.0, A::Open(1));
/// }
/// # Ok::<(), mdh_core::Error>(())
/// ```
#[derive(Debug)]
pub struct Pomcpow<P: ObservationModel, V, G = SampleStateAction> {
    pomdp: P,
    config: PomcpowConfig,
    estimate: V,
    generator: G,
    /// Observation (belief) nodes and action nodes (action values in `a_q`); node 0 is the root.
    tree: Arena<P::Action>,
    /// Each observation node's observation (`None` at the root).
    h_obs: Vec<Option<P::Observation>>,
    /// Log-likelihood that weight 1 stands for in the node's samples.
    h_ref: Vec<f64>,
    /// Node samples; kept (cleared, not dropped) between calls so their buffers are reused.
    h_samples: Vec<Vec<Sample<P::State>>>,
    n_h: usize,
    depth_reached: usize,
}

impl<P: ObservationModel, V: ValueEstimate<P, P::State>> Pomcpow<P, V, SampleStateAction> {
    /// Builds the planner after validating `config`. Fails when the action space is continuous
    /// but `enable_action_pw` is false.
    pub fn new(pomdp: P, config: PomcpowConfig, estimate: V) -> Result<Self> {
        config.validate()?;
        check_action_space(config.enable_action_pw, pomdp.actions())?;
        Ok(Self {
            pomdp,
            config,
            estimate,
            generator: SampleStateAction,
            tree: Arena::default(),
            h_obs: Vec::new(),
            h_ref: Vec::new(),
            h_samples: Vec::new(),
            n_h: 0,
            depth_reached: 0,
        })
    }
}

impl<
    P: ObservationModel,
    V: ValueEstimate<P, P::State>,
    G: for<'b> ActionGenerator<P, BeliefView<'b, P::State>, Action = P::Action>,
> Pomcpow<P, V, G>
{
    /// Replaces the action generator.
    pub fn with_action_generator<
        G2: for<'b> ActionGenerator<P, BeliefView<'b, P::State>, Action = P::Action>,
    >(
        self,
        generator: G2,
    ) -> Pomcpow<P, V, G2> {
        Pomcpow {
            pomdp: self.pomdp,
            config: self.config,
            estimate: self.estimate,
            generator,
            tree: self.tree,
            h_obs: self.h_obs,
            h_ref: self.h_ref,
            h_samples: self.h_samples,
            n_h: 0,
            depth_reached: 0,
        }
    }

    /// The POMDP planned in.
    pub fn pomdp(&self) -> &P {
        &self.pomdp
    }

    /// The options.
    pub fn config(&self) -> &PomcpowConfig {
        &self.config
    }

    /// The search depth actually used: `min(max_depth, ceil(ln eps / ln gamma))`.
    pub fn effective_depth(&self) -> usize {
        let g = self.pomdp.discount();
        if g >= 1.0 {
            return self.config.max_depth;
        }
        let d = (self.config.eps.ln() / g.ln()).ceil().max(1.0);
        (d as usize).min(self.config.max_depth)
    }

    /// `(n, observation children)` of every action node after the last search.
    pub fn action_node_counts(&self) -> Vec<(u64, usize)> {
        (0..self.tree.a_n.len())
            .map(|a| (self.tree.a_n[a], self.tree.a_n_children[a] as usize))
            .collect()
    }

    /// `(N, actions, belief samples)` of every observation node after the last search.
    pub fn observation_node_counts(&self) -> Vec<(u64, usize, usize)> {
        (0..self.n_h)
            .map(|h| {
                (
                    self.tree.s_total_n[h],
                    self.tree.s_n_actions[h] as usize,
                    self.h_samples[h].len(),
                )
            })
            .collect()
    }

    /// Preallocates room for `n` observation and action nodes (capacity is kept between calls).
    fn reserve(&mut self, n: usize) {
        self.tree.reserve(n, n);
        let h = n.saturating_sub(self.h_obs.len());
        self.h_obs.reserve(h);
        self.h_ref.reserve(h);
    }

    fn clear(&mut self) {
        self.tree.clear();
        self.h_obs.clear();
        self.h_ref.clear();
        self.n_h = 0;
    }

    fn push_h(&mut self, obs: Option<P::Observation>, ll_ref: f64) -> u32 {
        let id = self.n_h;
        self.tree.push_state();
        self.h_obs.push(obs);
        self.h_ref.push(ll_ref);
        if id < self.h_samples.len() {
            self.h_samples[id].clear();
        } else {
            self.h_samples.push(Vec::with_capacity(4));
        }
        self.n_h += 1;
        id as u32
    }

    fn push_action(&mut self, h: u32, a: P::Action) -> u32 {
        self.tree
            .add_action(h, a, self.config.init_n, self.config.init_v)
    }

    /// Adds `(sp, r)` with weight `exp(ll - ref)` to node `h`'s belief, rescaling the node's
    /// weights when a sample is far more likely than the reference (no overflow, no NaN).
    fn push_weighted(&mut self, h: usize, sp: P::State, r: f64, ll: f64) {
        let mut w = (ll - self.h_ref[h]).exp();
        let samples = &mut self.h_samples[h];
        if w > 1e200 {
            let scale = (self.h_ref[h] - ll).exp();
            for s in samples.iter_mut() {
                s.cum *= scale;
            }
            self.h_ref[h] = ll;
            w = 1.0;
        }
        let prev = samples.last().map_or(0.0, |s| s.cum);
        samples.push(Sample {
            state: sp,
            reward: r,
            cum: prev + w,
        });
    }

    fn select<R: Rng + ?Sized>(&self, h: u32, rng: &mut R) -> Result<u32> {
        self.tree
            .select_ucb(h, self.config.criterion.c, false, "v", rng)
    }

    fn expand_actions<R: Rng + ?Sized>(
        &mut self,
        root: &ParticleSet<P::State>,
        h: u32,
        level: usize,
        rng: &mut R,
    ) {
        let hi = h as usize;
        if self.config.enable_action_pw {
            let n_act = self.tree.s_n_actions[hi];
            let total = self.tree.s_total_n[hi];
            if widens(n_act, total, self.config.k_action, self.config.alpha_action) {
                let view = if h == 0 {
                    View::Root(root)
                } else {
                    View::Node(&self.h_samples[hi])
                };
                let info = NodeInfo {
                    is_root: h == 0,
                    children: n_act as usize,
                    visits: total,
                    depth: level,
                };
                let a = self
                    .generator
                    .next_action(&self.pomdp, &BeliefView { view }, info, rng);
                self.push_action(h, a);
            }
        } else if self.tree.s_n_actions[hi] == 0 {
            let n = self.pomdp.actions().as_slice().map_or(0, <[_]>::len);
            for i in 0..n {
                let a = self
                    .pomdp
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

    fn simulate<R: Rng + ?Sized>(
        &mut self,
        root: &ParticleSet<P::State>,
        h: u32,
        s: &P::State,
        d: usize,
        level: usize,
        rng: &mut R,
    ) -> Result<f64> {
        self.depth_reached = self.depth_reached.max(level);
        if d == 0 || self.pomdp.is_terminal(s) {
            return Ok(0.0);
        }
        self.expand_actions(root, h, level, rng);
        let anode = self.select(h, rng)?;
        let ai = anode as usize;
        let gamma = self.pomdp.discount();
        let n_children = self.tree.a_n_children[ai];
        let t = self.pomdp.step(s, &self.tree.a_action[ai], rng);
        check_reward(t.reward)?;
        let widen = n_children == 0
            || widens(
                n_children,
                self.tree.a_n[ai],
                self.config.k_observation,
                self.config.alpha_observation,
            );
        let big_r = if widen {
            let ll = self.likelihood(s, ai, &t.next_state, &t.observation)?;
            let v = if d <= 1 || self.pomdp.is_terminal(&t.next_state) {
                0.0
            } else {
                self.estimate
                    .estimate(&self.pomdp, &t.next_state, d - 1, rng)?
            };
            check_value(v)?;
            let hao = self.push_h(Some(t.observation), if ll.is_finite() { ll } else { 0.0 });
            self.push_weighted(hao as usize, t.next_state, t.reward, ll);
            self.tree.link_child(anode, hao);
            self.depth_reached = self.depth_reached.max(level + 1);
            t.reward + gamma * v
        } else {
            let k = rng.random_range(0..n_children);
            let hao = self.tree.nth_child(anode, k);
            let hi = hao as usize;
            let ll = {
                let o = self.h_obs[hi]
                    .as_ref()
                    .ok_or_else(|| Error::Planner("observation node without observation".into()))?;
                self.likelihood(s, ai, &t.next_state, o)?
            };
            self.push_weighted(hi, t.next_state, t.reward, ll);
            let j = sample_index(&self.h_samples[hi], rng);
            let sample = &self.h_samples[hi][j];
            let (sp, r) = (sample.state.clone(), sample.reward);
            r + gamma * self.simulate(root, hao, &sp, d - 1, level + 1, rng)?
        };
        self.tree.a_n[ai] += 1;
        self.tree.s_total_n[h as usize] += 1;
        if self.tree.a_q[ai] != f64::NEG_INFINITY {
            let n = self.tree.a_n[ai] as f64;
            self.tree.a_q[ai] += (big_r - self.tree.a_q[ai]) / n;
        }
        Ok(big_r)
    }

    fn likelihood(
        &self,
        s: &P::State,
        ai: usize,
        sp: &P::State,
        o: &P::Observation,
    ) -> Result<f64> {
        let ll = self
            .pomdp
            .observation_log_likelihood(s, &self.tree.a_action[ai], sp, o);
        if ll.is_nan() {
            return Err(Error::Model(
                "observation_log_likelihood returned NaN".into(),
            ));
        }
        Ok(ll)
    }

    fn info(&self, queries: u64, elapsed: Duration) -> PlanInfo<P::Action> {
        self.tree.plan_info(self.depth_reached, queries, elapsed)
    }
}

impl<
    P: ObservationModel,
    V: ValueEstimate<P, P::State>,
    G: for<'b> ActionGenerator<P, BeliefView<'b, P::State>, Action = P::Action>,
> Planner for Pomcpow<P, V, G>
{
    type Belief = ParticleSet<P::State>;
    type Action = P::Action;

    fn action<R: Rng + ?Sized>(
        &mut self,
        b: &ParticleSet<P::State>,
        rng: &mut R,
    ) -> Result<(P::Action, PlanInfo<P::Action>)> {
        let start = Instant::now();
        self.clear();
        self.reserve((self.config.tree_queries as usize).min(crate::MAX_RESERVE) + 1);
        self.push_h(None, 0.0);
        self.depth_reached = 0;
        let depth = self.effective_depth();
        let c = &self.config;
        let budget = Budget::new(c.tree_queries, c.max_time, c.max_cpu, start);
        let queries = match run_queries(budget, || {
            let s = b.sample(rng);
            if !self.pomdp.is_terminal(s) {
                self.simulate(b, 0, s, depth, 0, rng)?;
            }
            Ok(())
        }) {
            Ok(q) => q,
            Err(e) => {
                self.clear();
                return Err(e);
            }
        };
        let info = self.info(queries, start.elapsed());
        let action = best_by_q(&info.root).ok_or_else(|| {
            Error::Planner("no root action was tried: every root sample is terminal".into())
        })?;
        Ok((action, info))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mdh_core::{Actions, ConstantValue, RandomPolicy, Transition, rng_from_seed};

    /// A two-state "tiger-like" problem with a continuous observation: the hidden side is 0 or 1;
    /// `Listen` (cost 1) observes N(side, 0.5); `Open(i)` pays +10 if i is the side, else -20, and
    /// ends the episode. From an even belief, listening first is optimal for a deep enough search.
    #[derive(Debug, Clone)]
    struct Tiger;

    #[derive(Debug, Clone, Copy, PartialEq)]
    enum TAct {
        Listen,
        Open(u8),
    }
    const TIGER_ACTIONS: [TAct; 3] = [TAct::Listen, TAct::Open(0), TAct::Open(1)];

    impl Pomdp for Tiger {
        type State = (u8, bool); // (side, done)
        type Action = TAct;
        type Observation = f64;
        fn discount(&self) -> f64 {
            0.95
        }
        fn is_terminal(&self, s: &(u8, bool)) -> bool {
            s.1
        }
        fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> (u8, bool) {
            (rng.random_range(0..2), false)
        }
        fn actions(&self) -> Actions<'_, TAct> {
            Actions::Finite(&TIGER_ACTIONS)
        }
        fn transition<R: Rng + ?Sized>(&self, s: &(u8, bool), a: &TAct, _: &mut R) -> (u8, bool) {
            (s.0, matches!(a, TAct::Open(_)))
        }
        fn observation<R: Rng + ?Sized>(
            &self,
            _: &(u8, bool),
            a: &TAct,
            sp: &(u8, bool),
            rng: &mut R,
        ) -> f64 {
            match a {
                TAct::Listen => f64::from(sp.0) + 0.5 * rng.sample::<f64, _>(rand_distr_normal()),
                TAct::Open(_) => 0.0,
            }
        }
        fn reward(&self, s: &(u8, bool), a: &TAct, _: &(u8, bool)) -> f64 {
            match a {
                TAct::Listen => -1.0,
                TAct::Open(i) if *i == s.0 => 10.0,
                TAct::Open(_) => -20.0,
            }
        }
    }

    /// Standard normal via Box-Muller on two uniforms (keeps the test free of rand_distr).
    fn rand_distr_normal() -> impl rand::distr::Distribution<f64> {
        struct N;
        impl rand::distr::Distribution<f64> for N {
            fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
                let u1: f64 = 1.0 - rng.random::<f64>();
                let u2: f64 = rng.random::<f64>();
                (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
            }
        }
        N
    }

    impl ObservationModel for Tiger {
        fn observation_log_likelihood(
            &self,
            _: &(u8, bool),
            a: &TAct,
            sp: &(u8, bool),
            o: &f64,
        ) -> f64 {
            match a {
                TAct::Listen => {
                    let z = (o - f64::from(sp.0)) / 0.5;
                    -0.5 * z * z
                }
                TAct::Open(_) => 0.0,
            }
        }
    }

    fn even_belief() -> ParticleSet<(u8, bool)> {
        ParticleSet::uniform(vec![(0, false), (1, false)]).unwrap()
    }

    #[test]
    fn listens_under_uncertainty_and_opens_when_sure() {
        let cfg = PomcpowConfig {
            tree_queries: 3000,
            enable_action_pw: false,
            criterion: MaxUcb { c: 20.0 },
            k_observation: 3.0,
            alpha_observation: 0.1,
            max_depth: 5,
            ..Default::default()
        };
        let mut p = Pomcpow::new(Tiger, cfg, FoRollout(RandomPolicy)).unwrap();
        let (a, info) = p.action(&even_belief(), &mut rng_from_seed(1)).unwrap();
        assert_eq!(a, TAct::Listen, "{info:?}");
        // With the side known, opening the right door (+10) beats listening.
        let sure = ParticleSet::uniform(vec![(1, false)]).unwrap();
        let (a, info) = p.action(&sure, &mut rng_from_seed(1)).unwrap();
        assert_eq!(a, TAct::Open(1));
        let q_open = info
            .root
            .iter()
            .find(|s| s.action == TAct::Open(1))
            .unwrap()
            .q;
        assert!((q_open - 10.0).abs() < 1e-12);
    }

    #[test]
    fn node_beliefs_are_weighted_by_the_likelihood() {
        // After a Listen that observed o close to 1, the node's samples with side 1 carry weight
        // exp(-2 (o - 1)^2) against exp(-2 o^2) for side 0: check the stored weights exactly.
        let cfg = PomcpowConfig {
            tree_queries: 400,
            enable_action_pw: false,
            k_observation: 0.5,
            alpha_observation: 0.0,
            max_depth: 3,
            ..Default::default()
        };
        let mut p = Pomcpow::new(Tiger, cfg, ConstantValue(0.0)).unwrap();
        p.action(&even_belief(), &mut rng_from_seed(3)).unwrap();
        let mut checked = 0;
        for h in 1..p.n_h {
            let Some(o) = p.h_obs[h] else { continue };
            let samples = &p.h_samples[h];
            if samples.len() < 5 {
                continue;
            }
            let mut prev = 0.0;
            let r = p.h_ref[h];
            for s in samples {
                let w = s.cum - prev;
                prev = s.cum;
                let z = (o - f64::from(s.state.0)) / 0.5;
                // Open-door nodes have likelihood 1 for every sample.
                let expect = if s.reward == -1.0 {
                    (-0.5 * z * z - r).exp()
                } else {
                    1.0
                };
                assert!(
                    (w - expect).abs() < 1e-9 * expect.max(1.0),
                    "{w} vs {expect}"
                );
                checked += 1;
            }
        }
        assert!(checked > 50);
        // Observation widening with k = 0.5, alpha = 0: exactly one child per visited action.
        for (n, children) in p.action_node_counts() {
            assert_eq!(children, usize::from(n > 0), "n = {n}");
        }
    }

    #[derive(Debug, Clone)]
    struct Cont;
    impl Pomdp for Cont {
        type State = f64;
        type Action = f64;
        type Observation = f64;
        fn discount(&self) -> f64 {
            0.9
        }
        fn is_terminal(&self, _: &f64) -> bool {
            false
        }
        fn initial_state<R: Rng + ?Sized>(&self, _: &mut R) -> f64 {
            0.0
        }
        fn actions(&self) -> Actions<'_, f64> {
            Actions::Continuous
        }
        fn sample_action<R: Rng + ?Sized>(&self, _: &f64, rng: &mut R) -> f64 {
            rng.random::<f64>()
        }
        fn transition<R: Rng + ?Sized>(&self, s: &f64, a: &f64, rng: &mut R) -> f64 {
            s + a + 0.1 * rng.random::<f64>()
        }
        fn observation<R: Rng + ?Sized>(&self, _: &f64, _: &f64, sp: &f64, rng: &mut R) -> f64 {
            sp + rng.random::<f64>()
        }
        fn reward(&self, _: &f64, a: &f64, _: &f64) -> f64 {
            -(a - 0.3).abs()
        }
        fn step<R: Rng + ?Sized>(&self, s: &f64, a: &f64, rng: &mut R) -> Transition<f64, f64> {
            let next_state = self.transition(s, a, rng);
            let observation = self.observation(s, a, &next_state, rng);
            Transition {
                reward: self.sampled_reward(s, a, &next_state, &observation),
                next_state,
                observation,
            }
        }
    }
    impl ObservationModel for Cont {
        fn observation_log_likelihood(&self, _: &f64, _: &f64, sp: &f64, o: &f64) -> f64 {
            if (0.0..1.0).contains(&(o - sp)) {
                0.0
            } else {
                f64::NEG_INFINITY
            }
        }
    }

    /// The widening rule `children <= k n^alpha` replayed over `n` visits.
    fn widened(n: u64, k: f64, alpha: f64) -> usize {
        let mut c = 0usize;
        for visits in 0..n {
            if c == 0 || c as f64 <= k * (visits as f64).powf(alpha) {
                c += 1;
            }
        }
        c
    }

    #[test]
    fn widening_counts_follow_the_formula_and_seeds_repeat() {
        let cfg = PomcpowConfig {
            tree_queries: 2000,
            k_action: 3.0,
            alpha_action: 0.3,
            k_observation: 2.0,
            alpha_observation: 0.25,
            max_depth: 4,
            ..Default::default()
        };
        let mut p = Pomcpow::new(Cont, cfg.clone(), FoRollout(RandomPolicy)).unwrap();
        let b = ParticleSet::uniform(vec![0.0, 0.5]).unwrap();
        let (_, info) = p.action(&b, &mut rng_from_seed(8)).unwrap();
        for (n, children) in p.action_node_counts() {
            if n > 0 {
                assert_eq!(
                    children,
                    widened(n, cfg.k_observation, cfg.alpha_observation)
                );
            }
        }
        for (total, actions, _) in p.observation_node_counts() {
            if total > 0 {
                assert_eq!(actions, widened(total, cfg.k_action, cfg.alpha_action));
            }
        }
        assert_eq!(info.root.iter().map(|a| a.visits).sum::<u64>(), 2000);
        assert!(
            (2..=4).contains(&info.depth_reached),
            "{}",
            info.depth_reached
        );
        let mut info2 = p.action(&b, &mut rng_from_seed(8)).unwrap().1;
        let mut info1 = info;
        info1.elapsed = Duration::ZERO;
        info2.elapsed = Duration::ZERO;
        assert_eq!(info1, info2);
    }

    #[test]
    fn depth_follows_the_eps_rule() {
        let p = Pomcpow::new(Cont, PomcpowConfig::default(), ConstantValue(0.0)).unwrap();
        // ln 0.01 / ln 0.9 = 43.7.
        assert_eq!(p.effective_depth(), 44);
        let cfg = PomcpowConfig {
            max_depth: 10,
            ..Default::default()
        };
        let p = Pomcpow::new(Cont, cfg, ConstantValue(0.0)).unwrap();
        assert_eq!(p.effective_depth(), 10);
    }

    #[test]
    fn invalid_input_is_reported() {
        let mut c = PomcpowConfig::default();
        c.criterion.c = -1.0;
        assert!(
            matches!(c.validate(), Err(Error::InvalidParameter { field, .. }) if field == "criterion.c")
        );
        c = PomcpowConfig {
            eps: 0.0,
            ..Default::default()
        };
        assert!(
            matches!(c.validate(), Err(Error::InvalidParameter { field, .. }) if field == "eps")
        );
        assert!(ParticleSet::<f64>::uniform(vec![]).is_err());
        assert!(ParticleSet::weighted(vec![1.0, 2.0], &[0.5, f64::NAN]).is_err());
        assert!(ParticleSet::weighted(vec![1.0, 2.0], &[0.0, 0.0]).is_err());
        let w = ParticleSet::weighted(vec![1.0, 2.0], &[0.0, 3.0]).unwrap();
        let mut rng = rng_from_seed(1);
        assert!((0..100).all(|_| *w.sample(&mut rng) == 2.0));
        let cfg = PomcpowConfig {
            enable_action_pw: false,
            ..Default::default()
        };
        assert!(Pomcpow::new(Cont, cfg, ConstantValue(0.0)).is_err());
    }
}
