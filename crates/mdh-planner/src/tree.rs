//! What DPW and POMCPOW share: the flat tree arena (node links and action statistics), UCB
//! selection, the widening test, the query-budget loop, plan-info assembly and the checks of
//! options both planners have.

use crate::NONE;
use mdh_core::{ActionStats, Actions, Error, PlanInfo, Result};
use rand::{Rng, RngExt};
use std::time::Duration;

/// The arena of a search tree as a struct of arrays: "state" nodes (DPW's states, POMCPOW's
/// observation nodes) and the action nodes under them, linked through integer ids. The planners
/// keep what else a node holds (states, rewards, beliefs) in arrays of their own with the same ids.
#[derive(Debug, Clone)]
pub(crate) struct Arena<A> {
    pub(crate) s_total_n: Vec<u64>,
    pub(crate) s_first_action: Vec<u32>,
    pub(crate) s_last_action: Vec<u32>,
    pub(crate) s_n_actions: Vec<u32>,
    pub(crate) s_next_sibling: Vec<u32>,
    pub(crate) a_action: Vec<A>,
    pub(crate) a_n: Vec<u64>,
    pub(crate) a_q: Vec<f64>,
    pub(crate) a_first_child: Vec<u32>,
    pub(crate) a_last_child: Vec<u32>,
    pub(crate) a_n_children: Vec<u32>,
    pub(crate) a_next_sibling: Vec<u32>,
}

impl<A> Default for Arena<A> {
    fn default() -> Self {
        Self {
            s_total_n: Vec::new(),
            s_first_action: Vec::new(),
            s_last_action: Vec::new(),
            s_n_actions: Vec::new(),
            s_next_sibling: Vec::new(),
            a_action: Vec::new(),
            a_n: Vec::new(),
            a_q: Vec::new(),
            a_first_child: Vec::new(),
            a_last_child: Vec::new(),
            a_n_children: Vec::new(),
            a_next_sibling: Vec::new(),
        }
    }
}

impl<A> Arena<A> {
    /// Empties the arena, keeping its capacity.
    pub(crate) fn clear(&mut self) {
        self.s_total_n.clear();
        self.s_first_action.clear();
        self.s_last_action.clear();
        self.s_n_actions.clear();
        self.s_next_sibling.clear();
        self.a_action.clear();
        self.a_n.clear();
        self.a_q.clear();
        self.a_first_child.clear();
        self.a_last_child.clear();
        self.a_n_children.clear();
        self.a_next_sibling.clear();
    }

    /// Makes room for `states` state nodes and `actions` action nodes in all.
    pub(crate) fn reserve(&mut self, states: usize, actions: usize) {
        let s = states.saturating_sub(self.s_total_n.len());
        self.s_total_n.reserve(s);
        self.s_first_action.reserve(s);
        self.s_last_action.reserve(s);
        self.s_n_actions.reserve(s);
        self.s_next_sibling.reserve(s);
        let a = actions.saturating_sub(self.a_n.len());
        self.a_action.reserve(a);
        self.a_n.reserve(a);
        self.a_q.reserve(a);
        self.a_first_child.reserve(a);
        self.a_last_child.reserve(a);
        self.a_n_children.reserve(a);
        self.a_next_sibling.reserve(a);
    }

    pub(crate) fn n_states(&self) -> usize {
        self.s_total_n.len()
    }

    pub(crate) fn n_actions(&self) -> usize {
        self.a_n.len()
    }

    /// A new state node without actions (not yet linked to a parent).
    pub(crate) fn push_state(&mut self) -> u32 {
        let id = self.s_total_n.len() as u32;
        self.s_total_n.push(0);
        self.s_first_action.push(NONE);
        self.s_last_action.push(NONE);
        self.s_n_actions.push(0);
        self.s_next_sibling.push(NONE);
        id
    }

    /// A new action node with statistics `(n, q)` under state node `s`, appended to its list of
    /// actions (the state's total count is left alone).
    pub(crate) fn push_action(&mut self, s: u32, action: A, n: u64, q: f64) -> u32 {
        let id = self.a_n.len() as u32;
        self.a_action.push(action);
        self.a_n.push(n);
        self.a_q.push(q);
        self.a_first_child.push(NONE);
        self.a_last_child.push(NONE);
        self.a_n_children.push(0);
        self.a_next_sibling.push(NONE);
        let si = s as usize;
        let last = self.s_last_action[si];
        if last == NONE {
            self.s_first_action[si] = id;
        } else {
            self.a_next_sibling[last as usize] = id;
        }
        self.s_last_action[si] = id;
        self.s_n_actions[si] += 1;
        id
    }

    /// A new action under state node `s` with initial statistics `(init_n, init_q)`; `init_n` is
    /// also added to the state's total count.
    pub(crate) fn add_action(&mut self, s: u32, action: A, init_n: u64, init_q: f64) -> u32 {
        let id = self.push_action(s, action, init_n, init_q);
        self.s_total_n[s as usize] += init_n;
        id
    }

    /// Links state node `child` under action node `a`.
    pub(crate) fn link_child(&mut self, a: u32, child: u32) {
        let ai = a as usize;
        let last = self.a_last_child[ai];
        if last == NONE {
            self.a_first_child[ai] = child;
        } else {
            self.s_next_sibling[last as usize] = child;
        }
        self.a_last_child[ai] = child;
        self.a_n_children[ai] += 1;
    }

    /// The `k`-th child (in creation order) of action node `a`.
    pub(crate) fn nth_child(&self, a: u32, k: u32) -> u32 {
        let mut c = self.a_first_child[a as usize];
        for _ in 0..k {
            c = self.s_next_sibling[c as usize];
        }
        c
    }

    /// The action nodes of the root (none when the arena is empty), in creation order.
    pub(crate) fn root_actions(&self) -> impl Iterator<Item = u32> + '_ {
        let first = if self.n_states() > 0 {
            self.s_first_action[0]
        } else {
            NONE
        };
        std::iter::successors((first != NONE).then_some(first), |&a| {
            let n = self.a_next_sibling[a as usize];
            (n != NONE).then_some(n)
        })
    }

    /// UCB selection `q + c sqrt(ln N / n)` among the actions of state node `s`: an unvisited
    /// action scores `+inf` (or its `q` while `N` is 0 or 1); with `greedy_at_zero_c` a zero `c`
    /// scores every action by its `q` alone. Ties are broken uniformly with one `rng` draw per
    /// tie met (reservoir style, in creation order). `label` names `q` in the NaN error.
    pub(crate) fn select_ucb<R: Rng + ?Sized>(
        &self,
        s: u32,
        c: f64,
        greedy_at_zero_c: bool,
        label: &str,
        rng: &mut R,
    ) -> Result<u32> {
        let si = s as usize;
        let ltn = (self.s_total_n[si] as f64).ln();
        let mut best = NONE;
        let mut best_ucb = f64::NEG_INFINITY;
        let mut ties = 0u32;
        let mut a = self.s_first_action[si];
        while a != NONE {
            let ai = a as usize;
            let n = self.a_n[ai];
            let q = self.a_q[ai];
            let ucb = if (ltn <= 0.0 && n == 0) || (greedy_at_zero_c && c == 0.0) {
                q
            } else if n == 0 {
                f64::INFINITY
            } else {
                q + c * (ltn / n as f64).sqrt()
            };
            if ucb.is_nan() {
                return Err(Error::Planner(format!(
                    "UCB is NaN ({label} = {q}, n = {n}, ln N = {ltn})"
                )));
            }
            if best == NONE || ucb > best_ucb {
                best = a;
                best_ucb = ucb;
                ties = 1;
            } else if ucb == best_ucb {
                ties += 1;
                if rng.random_range(0..ties) == 0 {
                    best = a;
                }
            }
            a = self.a_next_sibling[ai];
        }
        if best == NONE {
            return Err(Error::Planner("a tree node has no actions".into()));
        }
        Ok(best)
    }
}

impl<A: Clone> Arena<A> {
    /// The search summary: the root actions' statistics, `tree_size` state plus action nodes.
    pub(crate) fn plan_info(
        &self,
        depth_reached: usize,
        queries: u64,
        elapsed: Duration,
    ) -> PlanInfo<A> {
        PlanInfo {
            root: self
                .root_actions()
                .map(|a| ActionStats {
                    action: self.a_action[a as usize].clone(),
                    visits: self.a_n[a as usize],
                    q: self.a_q[a as usize],
                })
                .collect(),
            tree_size: self.n_states() + self.n_actions(),
            depth_reached,
            queries,
            elapsed,
        }
    }
}

/// The progressive-widening test: a node with `children` children and `visits` visits gets a new
/// one when `children <= k visits^alpha`.
#[inline]
pub(crate) fn widens(children: u32, visits: u64, k: f64, alpha: f64) -> bool {
    f64::from(children) <= k * (visits as f64).powf(alpha)
}

/// The best action by `Q` among visited actions (all actions when none was visited); the first
/// one on ties.
pub(crate) fn best_by_q<A: Clone>(root: &[ActionStats<A>]) -> Option<A> {
    let any_visited = root.iter().any(|a| a.visits > 0);
    root.iter()
        .filter(|a| !any_visited || a.visits > 0)
        .fold(None::<&ActionStats<A>>, |best, a| match best {
            Some(b) if a.q <= b.q => Some(b),
            _ => Some(a),
        })
        .map(|a| a.action.clone())
}

/// Checks the budget options: `tree_queries` in `1..2^30`, `max_time` and `max_cpu` positive
/// when set (and the CPU clock readable).
pub(crate) fn check_budget(
    tree_queries: u64,
    max_time: Option<Duration>,
    max_cpu: Option<Duration>,
) -> Result<()> {
    if tree_queries == 0 {
        return Err(Error::invalid("tree_queries", 0, "must be at least 1"));
    }
    if tree_queries >= u64::from(u32::MAX / 4) {
        return Err(Error::invalid(
            "tree_queries",
            tree_queries,
            "must be below 2^30 (node ids are 32-bit); use max_time for long searches",
        ));
    }
    if let Some(t) = max_time
        && t.is_zero()
    {
        return Err(Error::invalid(
            "max_time",
            format!("{t:?}"),
            "must be positive (or none)",
        ));
    }
    crate::budget::check_cpu_budget(max_cpu)
}

/// Checks a widening pair: `k` finite and positive, `alpha` in `[0, 1]`.
pub(crate) fn check_widening(k_field: &str, k: f64, alpha_field: &str, alpha: f64) -> Result<()> {
    crate::check_positive(k_field, k)?;
    crate::check_alpha(alpha_field, alpha)
}

/// Checks that the action space can be searched: a continuous one needs action widening, a finite
/// one must not be empty.
pub(crate) fn check_action_space<A>(enable_action_pw: bool, actions: Actions<'_, A>) -> Result<()> {
    if !enable_action_pw && matches!(actions, Actions::Continuous) {
        return Err(Error::invalid(
            "enable_action_pw",
            false,
            "must be true for a continuous action space",
        ));
    }
    if let Actions::Finite(a) = actions
        && a.is_empty()
    {
        return Err(Error::invalid("actions", "[]", "the action set is empty"));
    }
    Ok(())
}

/// A NaN reward from the generative model is a model error.
pub(crate) fn check_reward(r: f64) -> Result<()> {
    if r.is_nan() {
        return Err(Error::Model(
            "the generative model returned a NaN reward".into(),
        ));
    }
    Ok(())
}

/// A NaN leaf value is a planner error.
pub(crate) fn check_value(v: f64) -> Result<()> {
    if v.is_nan() {
        return Err(Error::Planner("the value estimate returned NaN".into()));
    }
    Ok(())
}
