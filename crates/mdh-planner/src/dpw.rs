//! DPW: Monte-Carlo tree search with double progressive widening (MCTS.jl's `DPWSolver`).
//!
//! On a belief MDP (e.g. `MdhBmdp<ParticleFilter<P>>`) every tree state is a belief and this is
//! PFT-DPW. Each node's state is stored exactly once in the arena (moved in from the generative
//! model, never cloned); the root state is borrowed from the caller.

use crate::budget::{Budget, run_queries};
use crate::tree::{
    Arena, best_by_q, check_action_space, check_budget, check_reward, check_value, check_widening,
    widens,
};
use crate::{NONE, check_finite_min};
use mdh_core::{Actions, Error, Mdp, PlanInfo, Planner, Result, ValueEstimate};
use rand::{Rng, RngExt};
use std::time::{Duration, Instant};

/// DPW options, named and defaulted as in MCTS.jl's `DPWSolver`.
///
/// With the `serde` feature it (de)serialises with these names (`max_time` as `max_time_s`, in
/// seconds), every field optional with its default, unknown fields rejected.
///
/// ```
/// use mdh_planner::DpwConfig;
/// // The VDPTrack Table 1 settings: 1,000 queries, depth 20, c = 20, narrow state widening.
/// let cfg = DpwConfig {
///     depth: 20,
///     exploration_constant: 20.0,
///     k_state: 2.0,
///     alpha_state: 0.1,
///     ..DpwConfig::default()
/// };
/// assert_eq!(cfg.tree_queries, 1000);
/// assert!(cfg.validate().is_ok());
/// let bad = DpwConfig { alpha_state: 1.5, ..cfg };
/// assert!(bad.validate().unwrap_err().to_string().contains("alpha_state"));
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct DpwConfig {
    /// Number of tree queries (simulations) per planning call (`n_iterations`). Default 1000.
    pub tree_queries: u64,
    /// Optional wall-clock budget per planning call; the search stops at whichever of
    /// `tree_queries` and `max_time` comes first. Default none.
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
    /// Maximum search depth (steps). Default 10.
    pub depth: usize,
    /// UCB exploration constant `c`. Default 1.0.
    pub exploration_constant: f64,
    /// Action widening: a new action when `children <= k_action * N^alpha_action`. Default 10.
    pub k_action: f64,
    /// Action widening exponent. Default 0.5.
    pub alpha_action: f64,
    /// State widening: a new child when `children <= k_state * n^alpha_state`. Default 10.
    pub k_state: f64,
    /// State widening exponent. Default 0.5.
    pub alpha_state: f64,
    /// Progressive widening on actions. When false (the default, for finite action sets) every
    /// action is added at a node's first visit; must be true for continuous action spaces.
    pub enable_action_pw: bool,
    /// Initial `Q` of a new action node. Default 0.
    pub init_q: f64,
    /// Initial visit count of a new action node (also added to its parent's count). Default 0.
    pub init_n: u64,
    /// Keep the tree after planning so that [`Dpw::reroot`] can reuse the subtree under the real
    /// action and next state. Default false.
    pub keep_tree: bool,
}

impl Default for DpwConfig {
    fn default() -> Self {
        Self {
            tree_queries: 1000,
            max_time: None,
            max_cpu: None,
            depth: 10,
            exploration_constant: 1.0,
            k_action: 10.0,
            alpha_action: 0.5,
            k_state: 10.0,
            alpha_state: 0.5,
            enable_action_pw: false,
            init_q: 0.0,
            init_n: 0,
            keep_tree: false,
        }
    }
}

impl DpwConfig {
    /// Checks every option; the error names the offending field.
    pub fn validate(&self) -> Result<()> {
        check_budget(self.tree_queries, self.max_time, self.max_cpu)?;
        if self.depth == 0 {
            return Err(Error::invalid("depth", 0, "must be at least 1"));
        }
        check_finite_min("exploration_constant", self.exploration_constant, 0.0)?;
        check_widening("k_action", self.k_action, "alpha_action", self.alpha_action)?;
        check_widening("k_state", self.k_state, "alpha_state", self.alpha_state)?;
        if !self.init_q.is_finite() {
            return Err(Error::invalid("init_q", self.init_q, "must be finite"));
        }
        Ok(())
    }
}

/// Where a new action is being proposed (for [`ActionGenerator`]s such as "heuristic first").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NodeInfo {
    /// Whether the node is the root of the search.
    pub is_root: bool,
    /// Number of actions the node already has.
    pub children: usize,
    /// The node's visit count.
    pub visits: u64,
    /// The node's depth in the tree (root = 0).
    pub depth: usize,
}

/// Proposes actions under action progressive widening (MCTS.jl's and POMCPOW.jl's
/// `next_action`): a new action to try at a node, from the model `M` the search plans in and
/// what the node offers, `at: &S`.
///
/// Each planner names its `(M, S)`: [`Dpw`] an [`Mdp`] and the node's state (a belief, in a belief
/// MDP), [`crate::Pomcpow`] a POMDP and the node's [`crate::BeliefView`], [`crate::MdhPomcpow`] a
/// hypothesis' POMDP and one particle of the node. One generator type may serve several planners
/// by implementing the trait for each of their `(M, S)`. The defaults are [`SampleAction`],
/// [`crate::SampleStateAction`] and [`crate::SampleParticleAction`].
pub trait ActionGenerator<M: ?Sized, S: ?Sized> {
    /// The action proposed (the model's action type).
    type Action;

    /// A new action to try at the node described by `at` and `node`.
    fn next_action<R: Rng + ?Sized>(
        &mut self,
        model: &M,
        at: &S,
        node: NodeInfo,
        rng: &mut R,
    ) -> Self::Action;
}

/// DPW's default generator: [`Mdp::sample_action`] at the node's state.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SampleAction;

impl<M: Mdp + ?Sized> ActionGenerator<M, M::State> for SampleAction {
    type Action = M::Action;

    fn next_action<R: Rng + ?Sized>(
        &mut self,
        mdp: &M,
        s: &M::State,
        _: NodeInfo,
        rng: &mut R,
    ) -> M::Action {
        mdp.sample_action(s, rng)
    }
}

/// The statistics part of the arena (states are kept apart so that they can be borrowed while
/// the statistics are updated): the shared arena plus each state node's reward and whether its
/// state is terminal. State node 0 is the root.
#[derive(Debug, Clone)]
struct Tree<A> {
    arena: Arena<A>,
    s_reward: Vec<f64>,
    /// `Mdp::is_terminal` of each node's state, evaluated once, when the node is made (its state
    /// is then in cache; a belief MDP's test reads every particle, and a search revisits a node
    /// many times), and for the root at the start of each search.
    s_terminal: Vec<bool>,
}

impl<A> Default for Tree<A> {
    fn default() -> Self {
        Self {
            arena: Arena::default(),
            s_reward: Vec::new(),
            s_terminal: Vec::new(),
        }
    }
}

impl<A> Tree<A> {
    fn clear(&mut self) {
        self.arena.clear();
        self.s_reward.clear();
        self.s_terminal.clear();
    }

    fn reserve(&mut self, states: usize, actions: usize) {
        let more = states.saturating_sub(self.s_reward.len());
        self.s_reward.reserve(more);
        self.s_terminal.reserve(more);
        self.arena.reserve(states, actions);
    }

    fn n_states(&self) -> usize {
        self.s_reward.len()
    }

    /// A new state node reached with reward `reward`, terminal or not (not yet linked to a
    /// parent).
    fn push_state(&mut self, reward: f64, terminal: bool) -> u32 {
        self.s_reward.push(reward);
        self.s_terminal.push(terminal);
        self.arena.push_state()
    }
}

/// DPW planner over the generative MDP `M` with leaf value estimate `V` and action proposals `G`.
///
/// Implements [`Planner`] with `Belief = M::State`: the root is the state (for a belief MDP, the
/// belief) passed to [`Planner::action`]; it is borrowed, not copied. Selection is UCB
/// `Q + c sqrt(ln N / n)` (unvisited actions first, ties broken by the generator); a state node's
/// action gets a new child when its child count is `<= k_state n^alpha_state`, otherwise one of
/// its children is drawn in proportion to how often it was generated (every generated state is its
/// own child, so uniformly); the chosen action has the highest `Q` among visited root actions.
/// [`Mdp::is_terminal`] is evaluated once per node, when the node is made (for the root, once per
/// search), not on every visit: for a belief MDP it reads every particle of the belief.
///
/// # Example: a two-armed bandit as a one-state MDP
///
/// ```
/// use mdh_core::{Actions, ConstantValue, Mdp, Planner, Result, rng_from_seed};
/// use mdh_core::rand::{Rng, RngExt};
/// use mdh_planner::{Dpw, DpwConfig};
///
/// /// Arm 0 pays 1 with probability 0.3, arm 1 with probability 0.7.
/// struct Bandit;
///
/// impl Mdp for Bandit {
///     type State = ();
///     type Action = usize;
///     fn discount(&self) -> f64 { 0.9 }
///     fn is_terminal(&self, _: &()) -> bool { false }
///     fn actions(&self) -> Actions<'_, usize> { Actions::Finite(&[0, 1]) }
///     fn step<R: Rng + ?Sized>(&self, _: &(), a: &usize, rng: &mut R) -> Result<((), f64)> {
///         let p = if *a == 1 { 0.7 } else { 0.3 };
///         Ok(((), f64::from(u8::from(rng.random::<f64>() < p))))
///     }
/// }
///
/// let config = DpwConfig { tree_queries: 2000, depth: 3, ..Default::default() };
/// let mut planner = Dpw::new(Bandit, config, ConstantValue(0.0))?;
/// let (action, info) = planner.action(&(), &mut rng_from_seed(1))?;
/// assert_eq!(action, 1);
/// assert_eq!(info.queries, 2000);
/// // The better arm's Q: at least its first expected payoff (0.7), at most the optimal
/// // three-step value 0.7 (1 + 0.9 + 0.81) (the search still explores below the root).
/// let q = |a| info.root.iter().find(|s| s.action == a).unwrap().q;
/// assert!(q(1) > q(0));
/// assert!(q(1) > 0.6 && q(1) < 0.7 * 2.71 + 0.1, "{}", q(1));
/// # Ok::<(), mdh_core::Error>(())
/// ```
#[derive(Debug)]
pub struct Dpw<M: Mdp, V, G = SampleAction> {
    mdp: M,
    config: DpwConfig,
    estimate: V,
    generator: G,
    tree: Tree<M::Action>,
    /// `states[i]` is state node `i`'s state; `None` for the root (borrowed from the caller).
    states: Vec<Option<M::State>>,
    spare_tree: Tree<M::Action>,
    spare_states: Vec<Option<M::State>>,
    /// True when [`Dpw::reroot`] kept a subtree for the next call.
    kept: bool,
    depth_reached: usize,
}

impl<M: Mdp, V: ValueEstimate<M, M::State>> Dpw<M, V, SampleAction> {
    /// Builds the planner after validating `config`. Fails when the action space is continuous
    /// but `enable_action_pw` is false.
    pub fn new(mdp: M, config: DpwConfig, estimate: V) -> Result<Self> {
        config.validate()?;
        check_action_space(config.enable_action_pw, mdp.actions())?;
        Ok(Self {
            mdp,
            config,
            estimate,
            generator: SampleAction,
            tree: Tree::default(),
            states: Vec::new(),
            spare_tree: Tree::default(),
            spare_states: Vec::new(),
            kept: false,
            depth_reached: 0,
        })
    }
}

impl<M: Mdp, V: ValueEstimate<M, M::State>, G: ActionGenerator<M, M::State, Action = M::Action>>
    Dpw<M, V, G>
{
    /// Replaces the action generator used under action progressive widening.
    pub fn with_action_generator<G2: ActionGenerator<M, M::State, Action = M::Action>>(
        self,
        generator: G2,
    ) -> Dpw<M, V, G2> {
        Dpw {
            mdp: self.mdp,
            config: self.config,
            estimate: self.estimate,
            generator,
            tree: self.tree,
            states: self.states,
            spare_tree: self.spare_tree,
            spare_states: self.spare_states,
            kept: false,
            depth_reached: 0,
        }
    }

    /// The MDP planned in.
    pub fn mdp(&self) -> &M {
        &self.mdp
    }

    /// The options.
    pub fn config(&self) -> &DpwConfig {
        &self.config
    }

    /// The leaf value estimate.
    pub fn estimate_mut(&mut self) -> &mut V {
        &mut self.estimate
    }

    /// Number of children (generated next states) of each root action after the last search, in
    /// the order of [`PlanInfo::root`].
    pub fn root_children(&self) -> Vec<usize> {
        self.root_actions()
            .map(|a| self.tree.arena.a_n_children[a as usize] as usize)
            .collect()
    }

    /// Visit count and child count of every action node in the tree (for checking the widening
    /// rule): `(n, children)` per action node.
    pub fn action_node_counts(&self) -> Vec<(u64, usize)> {
        (0..self.tree.arena.n_actions())
            .map(|a| {
                (
                    self.tree.arena.a_n[a],
                    self.tree.arena.a_n_children[a] as usize,
                )
            })
            .collect()
    }

    /// Total visit count and action count of every state node: `(N, actions)` per state node.
    pub fn state_node_counts(&self) -> Vec<(u64, usize)> {
        (0..self.tree.n_states())
            .map(|s| {
                (
                    self.tree.arena.s_total_n[s],
                    self.tree.arena.s_n_actions[s] as usize,
                )
            })
            .collect()
    }

    fn root_actions(&self) -> impl Iterator<Item = u32> + '_ {
        self.tree.arena.root_actions()
    }

    /// With `keep_tree`, makes the subtree under root action `action` and the first of its
    /// children whose state satisfies `is_next` the tree of the next planning call (whose root
    /// state the caller then passes to [`Planner::action`]; it should be the state `is_next`
    /// matched). Returns whether such a child was found; if not (or without `keep_tree`) the next
    /// call starts a fresh tree.
    pub fn reroot<F: FnMut(&M::State) -> bool>(
        &mut self,
        action: &M::Action,
        mut is_next: F,
    ) -> bool {
        self.kept = false;
        if !self.config.keep_tree || self.tree.n_states() == 0 {
            return false;
        }
        let Some(a) = self
            .root_actions()
            .find(|&a| self.tree.arena.a_action[a as usize] == *action)
        else {
            return false;
        };
        let mut c = self.tree.arena.a_first_child[a as usize];
        while c != NONE {
            if self.states[c as usize].as_ref().is_some_and(&mut is_next) {
                self.extract_subtree(c);
                self.kept = true;
                return true;
            }
            c = self.tree.arena.s_next_sibling[c as usize];
        }
        false
    }

    /// Copies the subtree rooted at state node `new_root` into the spare arena (moving states) and
    /// swaps it in.
    fn extract_subtree(&mut self, new_root: u32) {
        let mut t = std::mem::take(&mut self.spare_tree);
        let mut states = std::mem::take(&mut self.spare_states);
        t.clear();
        states.clear();
        let old = &self.tree;
        let root = t.push_state(0.0, false);
        states.push(None);
        let mut stack = vec![(new_root, root)];
        while let Some((os, ns)) = stack.pop() {
            t.arena.s_total_n[ns as usize] = old.arena.s_total_n[os as usize];
            let mut a = old.arena.s_first_action[os as usize];
            while a != NONE {
                let ai = a as usize;
                let na = t.arena.push_action(
                    ns,
                    old.arena.a_action[ai].clone(),
                    old.arena.a_n[ai],
                    old.arena.a_q[ai],
                );
                let mut c = old.arena.a_first_child[ai];
                while c != NONE {
                    let nc = t.push_state(old.s_reward[c as usize], old.s_terminal[c as usize]);
                    states.push(self.states[c as usize].take());
                    t.arena.link_child(na, nc);
                    stack.push((c, nc));
                    c = old.arena.s_next_sibling[c as usize];
                }
                a = old.arena.a_next_sibling[ai];
            }
        }
        self.spare_tree = std::mem::replace(&mut self.tree, t);
        self.spare_states = std::mem::replace(&mut self.states, states);
        self.spare_states.clear();
    }

    /// Adds the actions of state node `snode` (all of them at the first visit without action
    /// widening; one new action when the widening criterion holds with it).
    fn expand_actions<R: Rng + ?Sized>(
        &mut self,
        root: &M::State,
        snode: u32,
        level: usize,
        rng: &mut R,
    ) {
        let si = snode as usize;
        let s = if snode == 0 {
            root
        } else {
            match self.states[si].as_ref() {
                Some(s) => s,
                None => root,
            }
        };
        let cfg = &self.config;
        if cfg.enable_action_pw {
            let n_act = self.tree.arena.s_n_actions[si];
            let total = self.tree.arena.s_total_n[si];
            if widens(n_act, total, cfg.k_action, cfg.alpha_action) {
                let info = NodeInfo {
                    is_root: snode == 0,
                    children: n_act as usize,
                    visits: total,
                    depth: level,
                };
                let a = self.generator.next_action(&self.mdp, s, info, rng);
                self.tree.arena.add_action(snode, a, cfg.init_n, cfg.init_q);
            }
        } else if self.tree.arena.s_n_actions[si] == 0
            && let Actions::Finite(actions) = self.mdp.actions()
        {
            for a in actions {
                self.tree
                    .arena
                    .add_action(snode, a.clone(), cfg.init_n, cfg.init_q);
            }
        }
    }

    /// UCB selection among the actions of state node `snode` (`c = 0` means greedy by `Q`).
    fn select<R: Rng + ?Sized>(&self, snode: u32, rng: &mut R) -> Result<u32> {
        self.tree
            .arena
            .select_ucb(snode, self.config.exploration_constant, true, "q", rng)
    }

    /// One simulation from state node `snode` with `d` steps to go, at tree level `level`.
    fn simulate<R: Rng + ?Sized>(
        &mut self,
        root: &M::State,
        snode: u32,
        d: usize,
        level: usize,
        rng: &mut R,
    ) -> Result<f64> {
        self.depth_reached = self.depth_reached.max(level);
        let si = snode as usize;
        if d == 0 || self.tree.s_terminal[si] {
            return Ok(0.0);
        }
        self.expand_actions(root, snode, level, rng);
        let anode = self.select(snode, rng)?;
        let ai = anode as usize;
        let gamma = self.mdp.discount();
        let n_children = self.tree.arena.a_n_children[ai];
        let widen = n_children == 0
            || widens(
                n_children,
                self.tree.arena.a_n[ai],
                self.config.k_state,
                self.config.alpha_state,
            );
        let q = if widen {
            let (sp, r) = {
                let s = self.state(root, snode)?;
                self.mdp.step(s, &self.tree.arena.a_action[ai], rng)?
            };
            check_reward(r)?;
            let terminal = self.mdp.is_terminal(&sp);
            let v = if d <= 1 || terminal {
                0.0
            } else {
                self.estimate.estimate(&self.mdp, &sp, d - 1, rng)?
            };
            check_value(v)?;
            let child = self.tree.push_state(r, terminal);
            self.states.push(Some(sp));
            self.tree.arena.link_child(anode, child);
            self.depth_reached = self.depth_reached.max(level + 1);
            r + gamma * v
        } else {
            let k = rng.random_range(0..n_children);
            let child = self.tree.arena.nth_child(anode, k);
            let r = self.tree.s_reward[child as usize];
            r + gamma * self.simulate(root, child, d - 1, level + 1, rng)?
        };
        self.tree.arena.a_n[ai] += 1;
        self.tree.arena.s_total_n[si] += 1;
        let n = self.tree.arena.a_n[ai] as f64;
        self.tree.arena.a_q[ai] += (q - self.tree.arena.a_q[ai]) / n;
        Ok(q)
    }

    fn state<'a>(&'a self, root: &'a M::State, snode: u32) -> Result<&'a M::State> {
        if snode == 0 {
            return Ok(root);
        }
        self.states[snode as usize]
            .as_ref()
            .ok_or_else(|| Error::Planner(format!("tree node {snode} has no state")))
    }

    fn info(&self, queries: u64, elapsed: Duration) -> PlanInfo<M::Action> {
        self.tree
            .arena
            .plan_info(self.depth_reached, queries, elapsed)
    }
}

impl<M: Mdp, V: ValueEstimate<M, M::State>, G: ActionGenerator<M, M::State, Action = M::Action>>
    Planner for Dpw<M, V, G>
{
    type Belief = M::State;
    type Action = M::Action;

    fn action<R: Rng + ?Sized>(
        &mut self,
        b: &M::State,
        rng: &mut R,
    ) -> Result<(M::Action, PlanInfo<M::Action>)> {
        let start = Instant::now();
        if !self.kept {
            self.tree.clear();
            self.states.clear();
            self.tree.push_state(0.0, false);
            self.states.push(None);
        }
        self.kept = false;
        self.tree.s_terminal[0] = self.mdp.is_terminal(b);
        // Preallocate for the query budget (capped: a time-limited search may set a huge budget;
        // the arena keeps its capacity between calls, so later searches do not reallocate).
        let q = (self.config.tree_queries as usize).min(crate::MAX_RESERVE);
        let per_state = match self.mdp.actions() {
            Actions::Finite(a) if !self.config.enable_action_pw => a.len(),
            _ => 2,
        };
        self.tree.reserve(q + 1, (q + 1) * per_state.min(16));
        self.states
            .reserve((q + 1).saturating_sub(self.states.len()));
        self.depth_reached = 0;
        let c = &self.config;
        let budget = Budget::new(c.tree_queries, c.max_time, c.max_cpu, start);
        let depth = c.depth;
        let queries = match run_queries(budget, || self.simulate(b, 0, depth, 0, rng).map(drop)) {
            Ok(q) => q,
            Err(e) => {
                // The tree is inconsistent after a failed simulation: never reuse it.
                self.tree.clear();
                self.states.clear();
                return Err(e);
            }
        };
        let info = self.info(queries, start.elapsed());
        let action = best_by_q(&info.root)
            .ok_or_else(|| Error::Planner("the root has no actions".into()))?;
        Ok((action, info))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mdh_core::{ConstantValue, RandomMdpRollout, rng_from_seed};

    /// Two-armed chain: from the start (0), action 0 pays +1 now and leads to a dead end paying 0;
    /// action 1 pays 0 for three steps and then +10. With gamma 0.95 action 1 is optimal
    /// (0.95^3 * 10 = 8.57 > 1).
    #[derive(Debug, Clone)]
    struct Chain;
    const CHAIN_ACTIONS: [u8; 2] = [0, 1];

    impl Mdp for Chain {
        type State = u8; // 0 start, 1..=3 the long arm, 4 payoff reached, 9 dead end
        type Action = u8;
        fn discount(&self) -> f64 {
            0.95
        }
        fn is_terminal(&self, s: &u8) -> bool {
            *s == 9 || *s == 4
        }
        fn actions(&self) -> Actions<'_, u8> {
            Actions::Finite(&CHAIN_ACTIONS)
        }
        fn step<R: Rng + ?Sized>(&self, s: &u8, a: &u8, _: &mut R) -> Result<(u8, f64)> {
            Ok(match (*s, *a) {
                (0, 0) => (9, 1.0),
                (0, 1) => (1, 0.0),
                (3, _) => (4, 10.0),
                // Never taken: the terminal states pay 100 if a planner expanded them.
                (4 | 9, _) => (*s, 100.0),
                (s, _) => (s + 1, 0.0),
            })
        }
    }

    #[test]
    fn picks_delayed_reward_arm() {
        let cfg = DpwConfig {
            tree_queries: 2000,
            exploration_constant: 5.0,
            k_state: 1.0,
            alpha_state: 0.0,
            ..Default::default()
        };
        let mut p = Dpw::new(Chain, cfg, RandomMdpRollout).unwrap();
        let (a, info) = p.action(&0, &mut rng_from_seed(1)).unwrap();
        assert_eq!(a, 1);
        let q1 = info.root.iter().find(|s| s.action == 1).unwrap().q;
        assert!((q1 - 0.95f64.powi(3) * 10.0).abs() < 1e-9, "Q(1) = {q1}");
        assert_eq!(info.queries, 2000);
        assert_eq!(info.depth_reached, 4);
    }

    /// A deterministic bandit of one step: action i pays `REWARDS[i]`.
    #[derive(Debug, Clone)]
    struct Bandit;
    const BANDIT_ACTIONS: [usize; 3] = [0, 1, 2];
    const REWARDS: [f64; 3] = [0.31, 0.52, 0.93];

    impl Mdp for Bandit {
        type State = u32;
        type Action = usize;
        fn discount(&self) -> f64 {
            0.9
        }
        fn is_terminal(&self, s: &u32) -> bool {
            *s > 0
        }
        fn actions(&self) -> Actions<'_, usize> {
            Actions::Finite(&BANDIT_ACTIONS)
        }
        fn step<R: Rng + ?Sized>(&self, _: &u32, a: &usize, _: &mut R) -> Result<(u32, f64)> {
            Ok((1, REWARDS[*a]))
        }
    }

    #[test]
    fn ucb_visit_counts_follow_the_formula() {
        let c = 0.7;
        let queries = 500;
        let cfg = DpwConfig {
            tree_queries: queries,
            exploration_constant: c,
            k_state: 0.5,
            alpha_state: 0.0,
            ..Default::default()
        };
        let mut p = Dpw::new(Bandit, cfg, ConstantValue(0.0)).unwrap();
        let (a, info) = p.action(&0, &mut rng_from_seed(3)).unwrap();
        assert_eq!(a, 2);
        // Independent replay of UCB1 with exact Q: the first query sees N = 0 (UCB = Q = 0 for all,
        // a tie), the second N = 1 (ln N = 0: visited Q vs unvisited 0), then unvisited first.
        // The order of the first visits does not change later UCB values once all are visited.
        let mut n = [0u64; 3];
        let mut total = 0u64;
        for (i, s) in info.root.iter().enumerate() {
            assert!(s.visits >= 1);
            assert!((s.q - REWARDS[i]).abs() < 1e-12);
        }
        n.iter_mut().for_each(|x| *x = 1);
        total += 3;
        while total < queries {
            let ltn = (total as f64).ln();
            let best = (0..3)
                .max_by(|&i, &j| {
                    let ui = REWARDS[i] + c * (ltn / n[i] as f64).sqrt();
                    let uj = REWARDS[j] + c * (ltn / n[j] as f64).sqrt();
                    ui.partial_cmp(&uj).unwrap()
                })
                .unwrap();
            n[best] += 1;
            total += 1;
        }
        let got: Vec<u64> = info.root.iter().map(|s| s.visits).collect();
        assert_eq!(got, n.to_vec());
        assert_eq!(info.tree_size, 1 + 3 + 3);
    }

    /// A deterministic MDP with a continuous action in [0, 1) whose next state counts the steps.
    #[derive(Debug, Clone)]
    struct Line;
    impl Mdp for Line {
        type State = (u32, f64);
        type Action = f64;
        fn discount(&self) -> f64 {
            0.9
        }
        fn is_terminal(&self, _: &(u32, f64)) -> bool {
            false
        }
        fn actions(&self) -> Actions<'_, f64> {
            Actions::Continuous
        }
        fn sample_action<R: Rng + ?Sized>(&self, _: &(u32, f64), rng: &mut R) -> f64 {
            rng.random::<f64>()
        }
        fn step<R: Rng + ?Sized>(
            &self,
            s: &(u32, f64),
            a: &f64,
            _: &mut R,
        ) -> Result<((u32, f64), f64)> {
            Ok(((s.0 + 1, *a), -(a - 0.7).abs()))
        }
    }

    /// The child count a widening rule `children <= k n^alpha` produces after `n` visits.
    fn widened(n: u64, k: f64, alpha: f64, init: u64) -> usize {
        let mut c = 0usize;
        for visits in init..init + n {
            if c == 0 || c as f64 <= k * (visits as f64).powf(alpha) {
                c += 1;
            }
        }
        c
    }

    #[test]
    fn widening_counts_follow_the_formula() {
        let cfg = DpwConfig {
            tree_queries: 3000,
            depth: 4,
            enable_action_pw: true,
            k_action: 2.0,
            alpha_action: 0.4,
            k_state: 1.5,
            alpha_state: 0.3,
            exploration_constant: 0.5,
            ..Default::default()
        };
        let mut p = Dpw::new(Line, cfg.clone(), ConstantValue(0.0)).unwrap();
        let (_, info) = p.action(&(0, 0.0), &mut rng_from_seed(5)).unwrap();
        assert_eq!(info.queries, 3000);
        let actions = p.action_node_counts();
        let mut checked = 0;
        for &(n, children) in &actions {
            if n > 0 {
                assert_eq!(
                    children,
                    widened(n, cfg.k_state, cfg.alpha_state, 0),
                    "n = {n}"
                );
                checked += 1;
            }
        }
        assert!(checked > 10);
        for &(total, n_act) in &p.state_node_counts() {
            // Widening happens once per visit that does not stop at the node (depth or terminal):
            // a node with total count N was widened on N visits.
            if total > 0 {
                assert_eq!(n_act, widened(total, cfg.k_action, cfg.alpha_action, 0));
            }
        }
        let root_total: u64 = info.root.iter().map(|a| a.visits).sum();
        assert_eq!(root_total, 3000);
    }

    #[test]
    fn same_seed_same_info() {
        let cfg = DpwConfig {
            tree_queries: 700,
            enable_action_pw: true,
            ..Default::default()
        };
        let run = |seed| {
            let mut p = Dpw::new(Line, cfg.clone(), RandomMdpRollout).unwrap();
            let (a, mut info) = p.action(&(0, 0.0), &mut rng_from_seed(seed)).unwrap();
            info.elapsed = Duration::ZERO;
            (a, info)
        };
        assert_eq!(run(11), run(11));
        assert_ne!(run(11).1, run(12).1);
    }

    #[test]
    fn max_time_is_honoured() {
        let cfg = DpwConfig {
            tree_queries: 1 << 29,
            max_time: Some(Duration::from_millis(30)),
            enable_action_pw: true,
            ..Default::default()
        };
        let mut p = Dpw::new(Line, cfg, RandomMdpRollout).unwrap();
        let (_, info) = p.action(&(0, 0.0), &mut rng_from_seed(1)).unwrap();
        assert!(info.queries < 1 << 29);
        assert!(info.queries > 0);
        assert!(info.elapsed >= Duration::from_millis(30));
    }

    #[derive(Debug, Clone)]
    struct Failing;
    impl Mdp for Failing {
        type State = u32;
        type Action = u8;
        fn discount(&self) -> f64 {
            0.9
        }
        fn is_terminal(&self, _: &u32) -> bool {
            false
        }
        fn actions(&self) -> Actions<'_, u8> {
            Actions::Finite(&CHAIN_ACTIONS)
        }
        fn step<R: Rng + ?Sized>(&self, s: &u32, _: &u8, _: &mut R) -> Result<(u32, f64)> {
            if *s >= 2 {
                Err(Error::Model("boom".into()))
            } else {
                Ok((s + 1, 0.0))
            }
        }
    }

    #[test]
    fn model_errors_surface() {
        let cfg = DpwConfig {
            k_state: 1.0,
            alpha_state: 0.0,
            ..Default::default()
        };
        let mut p = Dpw::new(Failing, cfg, ConstantValue(0.0)).unwrap();
        let e = p.action(&0, &mut rng_from_seed(1)).unwrap_err();
        assert_eq!(e, Error::Model("boom".into()));
        // The planner stays usable (fresh tree) afterwards.
        assert!(p.action(&0, &mut rng_from_seed(1)).is_err());
    }

    #[test]
    fn invalid_config_names_the_field() {
        let bad = |f: fn(&mut DpwConfig), field: &str| {
            let mut c = DpwConfig::default();
            f(&mut c);
            match c.validate() {
                Err(Error::InvalidParameter { field: got, .. }) => assert_eq!(got, field),
                other => panic!("expected an error on {field}, got {other:?}"),
            }
        };
        bad(|c| c.tree_queries = 0, "tree_queries");
        bad(|c| c.depth = 0, "depth");
        bad(
            |c| c.exploration_constant = f64::NAN,
            "exploration_constant",
        );
        bad(|c| c.k_action = 0.0, "k_action");
        bad(|c| c.alpha_action = 1.5, "alpha_action");
        bad(|c| c.k_state = -1.0, "k_state");
        bad(|c| c.alpha_state = f64::NAN, "alpha_state");
        bad(|c| c.init_q = f64::INFINITY, "init_q");
        bad(|c| c.max_time = Some(Duration::ZERO), "max_time");
        assert!(DpwConfig::default().validate().is_ok());
        match Dpw::new(Line, DpwConfig::default(), ConstantValue(0.0)) {
            Err(Error::InvalidParameter { field, .. }) => assert_eq!(field, "enable_action_pw"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn keep_tree_reuses_the_subtree() {
        let cfg = DpwConfig {
            tree_queries: 400,
            keep_tree: true,
            exploration_constant: 5.0,
            k_state: 1.0,
            alpha_state: 0.0,
            ..Default::default()
        };
        let mut p = Dpw::new(Chain, cfg, RandomMdpRollout).unwrap();
        let mut rng = rng_from_seed(2);
        let (a, _) = p.action(&0, &mut rng).unwrap();
        assert_eq!(a, 1);
        // Node of state 1 under action 1 had (almost) all the visits of that action.
        assert!(p.reroot(&1, |s| *s == 1));
        let kept_visits: u64 = p.state_node_counts()[0].0;
        assert!(kept_visits > 100, "{kept_visits}");
        let (_, info) = p.action(&1, &mut rng).unwrap();
        let total: u64 = info.root.iter().map(|s| s.visits).sum();
        assert_eq!(total, kept_visits + 400);
        // Without a match the next call starts afresh.
        assert!(!p.reroot(&0, |s| *s == 77));
        let (_, info) = p.action(&1, &mut rng).unwrap();
        assert_eq!(info.root.iter().map(|s| s.visits).sum::<u64>(), 400);
    }

    /// The per-node terminal flag survives a kept tree: after rerooting to 3, whose children are
    /// the terminal state 4 (which would pay 100 if expanded), every root action's value is
    /// exactly the arrival reward 10, in the kept part and in the new queries alike.
    #[test]
    fn terminal_nodes_stay_terminal_in_a_kept_tree() {
        let cfg = DpwConfig {
            tree_queries: 300,
            keep_tree: true,
            k_state: 1.0,
            alpha_state: 0.0,
            ..Default::default()
        };
        let mut p = Dpw::new(Chain, cfg.clone(), ConstantValue(0.0)).unwrap();
        let mut rng = rng_from_seed(4);
        p.action(&2, &mut rng).unwrap();
        assert!(p.reroot(&1, |s| *s == 3));
        let kept: u64 = p.state_node_counts()[0].0;
        assert!(kept > 50, "{kept}");
        let (_, info) = p.action(&3, &mut rng).unwrap();
        assert_eq!(info.root.iter().map(|s| s.visits).sum::<u64>(), kept + 300);
        assert!(info.root.iter().all(|s| s.q == 10.0), "{:?}", info.root);
        // The root itself: a terminal root is never expanded.
        let mut fresh = Dpw::new(Chain, cfg, ConstantValue(0.0)).unwrap();
        assert!(fresh.action(&4, &mut rng).is_err());
    }
}
