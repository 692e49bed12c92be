//! MdhPomcpow on a small problem with an exact root belief: each node's `b_H` is its parent's
//! times the mean bag likelihood per hypothesis, its reward and decision (with the gate) and the
//! action value sums equal the ones recomputed from scratch, the resolution reward is paid at
//! most once along any path, and the planner probes when the hypothesis reward is large and
//! collects the base reward when it is 0.
#![allow(missing_docs)]

use mdh_core::{
    ActionOf, Actions, ConstantValue, Decision, DecisionRule, Error, HypothesisBelief,
    HypothesisReward, HypothesisRewardKind, JointBelief, MdhBmdp, ObservationModel, Planner, Pomdp,
    RandomPolicy, Update, Updater, negative_entropy, rng_from_seed,
};
use mdh_planner::{
    FoRollout, MaxUcb, MdhPomcpow, MdhPomcpowConfig, PomcpowConfig, in_play_threshold,
};
use proptest::prelude::*;
use rand::{Rng, RngExt};

const PROBE: usize = 0;
const WAIT: usize = 1;
const ACTIONS: [usize; 2] = [PROBE, WAIT];

/// Hypothesis `i` has parameter `mu_i`. The state is the step count (terminal at `horizon`).
/// `PROBE` (base reward 0) observes `mu + 0.3 N(0, 1)`, revealing the hypothesis; `WAIT` (base
/// reward 1) observes `N(0, 1)` whatever the hypothesis. With `shared`, the model declares that
/// its transition ignores the action (true here), so a node's actions share one bag.
#[derive(Debug, Clone)]
struct Toy {
    mu: f64,
    horizon: u32,
    shared: bool,
}

fn normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

impl Pomdp for Toy {
    type State = u32;
    type Action = usize;
    type Observation = f64;
    fn discount(&self) -> f64 {
        0.9
    }
    fn is_terminal(&self, s: &u32) -> bool {
        *s >= self.horizon
    }
    fn initial_state<R: Rng + ?Sized>(&self, _: &mut R) -> u32 {
        0
    }
    fn actions(&self) -> Actions<'_, usize> {
        Actions::Finite(&ACTIONS)
    }
    fn transition<R: Rng + ?Sized>(&self, s: &u32, _: &usize, _: &mut R) -> u32 {
        s + 1
    }
    fn transition_ignores_action(&self) -> bool {
        self.shared
    }
    fn observation<R: Rng + ?Sized>(&self, _: &u32, a: &usize, _: &u32, rng: &mut R) -> f64 {
        if *a == PROBE {
            self.mu + 0.3 * normal(rng)
        } else {
            normal(rng)
        }
    }
    fn reward(&self, _: &u32, a: &usize, _: &u32) -> f64 {
        if *a == WAIT { 1.0 } else { 0.0 }
    }
}

impl ObservationModel for Toy {
    fn observation_log_likelihood(&self, _: &u32, a: &usize, _: &u32, o: &f64) -> f64 {
        let z = if *a == PROBE { (o - self.mu) / 0.3 } else { *o };
        -0.5 * z * z
    }
}

fn models(n: usize, horizon: u32) -> Vec<Toy> {
    (0..n)
        .map(|i| Toy {
            mu: i as f64,
            horizon,
            shared: false,
        })
        .collect()
}

/// [`models`] whose actions share bags when `shared`.
fn sharing_models(n: usize, horizon: u32, shared: bool) -> Vec<Toy> {
    let mut ms = models(n, horizon);
    ms.iter_mut().for_each(|m| m.shared = shared);
    ms
}

/// The exact belief: the state is known (the step count), `b_H` is given.
#[derive(Debug, Clone)]
struct Exact {
    log_probs: Vec<f64>,
    t: usize,
    decision: Option<Decision>,
}

impl Exact {
    fn new(probs: &[f64], t: usize) -> Self {
        Self {
            log_probs: probs.iter().map(|p| p.ln()).collect(),
            t,
            decision: None,
        }
    }
}

impl HypothesisBelief<Toy> for Exact {
    fn log_hypothesis_probs(&self) -> &[f64] {
        &self.log_probs
    }
    fn sample_state<R: Rng + ?Sized>(&self, _: usize, _: &Toy, _: &mut R) -> u32 {
        0
    }
    fn t(&self) -> usize {
        self.t
    }
    fn decision(&self) -> Option<Decision> {
        self.decision
    }
}

fn reward(kind: HypothesisRewardKind, w: f64, tau: usize) -> HypothesisReward {
    HypothesisReward::new(kind, w, DecisionRule::new(0.2, tau).unwrap()).unwrap()
}

fn config(queries: u64, k_obs: f64, alpha_obs: f64, bag: usize) -> MdhPomcpowConfig {
    MdhPomcpowConfig {
        search: PomcpowConfig {
            tree_queries: queries,
            max_depth: 4,
            criterion: MaxUcb { c: 5.0 },
            enable_action_pw: false,
            k_observation: k_obs,
            alpha_observation: alpha_obs,
            ..Default::default()
        },
        bag_size: bag,
        min_ess: 0.0,
        check_repeat_obs: true,
    }
}

type Toyplanner = MdhPomcpow<Toy, FoRollout<RandomPolicy>>;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
}

/// `ln sum exp(x)` (`-inf` when every entry is).
fn log_sum_exp(xs: &[f64]) -> f64 {
    let max = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return max;
    }
    max + xs.iter().map(|x| (x - max).exp()).sum::<f64>().ln()
}

/// A child's `b_H` from its parent's and its cloud's log weights (normalised prior weight times
/// likelihood), from scratch: `b_H(h)` proportional to `b_parent(h) * sum_i w_i p_h(o | particle
/// i)`; `None` when nothing explains `o`.
fn posterior(parent: &[f64], particles: &[(usize, f64)]) -> Option<Vec<f64>> {
    let n = parent.len();
    let post: Vec<f64> = (0..n)
        .map(|h| {
            let lls: Vec<f64> = particles.iter().filter(|p| p.0 == h).map(|p| p.1).collect();
            parent[h] * log_sum_exp(&lls).exp()
        })
        .collect();
    let total: f64 = post.iter().sum();
    (total > 0.0).then(|| post.iter().map(|p| p / total).collect())
}

/// Effective sample size of hypothesis `h`'s particles.
fn ess(particles: &[(usize, f64)], h: usize) -> f64 {
    let lls: Vec<f64> = particles.iter().filter(|p| p.0 == h).map(|p| p.1).collect();
    let max = lls.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return 0.0;
    }
    let w: Vec<f64> = lls.iter().map(|l| (l - max).exp()).collect();
    w.iter().sum::<f64>().powi(2) / w.iter().map(|x| x * x).sum::<f64>()
}

/// Checks every node of the last search against a recomputation from scratch; returns the
/// from-scratch rewards by node.
fn check_tree(p: &Toyplanner, root: &Exact, n: usize) -> Vec<f64> {
    let min_ess = p.config().min_ess;
    let r = *p.hypothesis_reward();
    let rule = *r.rule();
    let in_play = in_play_threshold(rule.eps());
    let gamma = 0.9;
    let nodes: Vec<_> = (0..p.observation_node_count())
        .map(|i| p.observation_node(i).unwrap())
        .collect();
    assert!(p.observation_node(nodes.len()).is_none());
    let root_probs: Vec<f64> = root.log_probs.iter().map(|l| l.exp()).collect();
    // Node beliefs and the decisions their own beliefs support.
    let mut probs = vec![root_probs.clone()];
    let mut own = vec![root.decision];
    for (i, node) in nodes.iter().enumerate().skip(1) {
        let (parent, _) = node.parent.unwrap();
        assert!(parent < i, "parents come first");
        assert_eq!(node.particles.len(), n * p.config().bag_size);
        let explained = posterior(&probs[parent], &node.particles);
        let b = explained.clone().unwrap_or_else(|| probs[parent].clone());
        for (x, y) in b.iter().zip(&node.hypothesis_probs) {
            assert!(
                close(*x, *y),
                "node {i}: {b:?} vs {:?}",
                node.hypothesis_probs
            );
        }
        // The gate: some particle explains `o`, and every hypothesis in play has min_ess
        // effective particles (the node's ESS: its cloud's, from scratch, less the copies a
        // resample made).
        for h in 0..n {
            assert!(
                node.ess[h] <= ess(&node.particles, h) * (1.0 + 1e-12),
                "node {i}: {:?}",
                node.ess
            );
        }
        if node.gate {
            assert!(explained.is_some());
            assert!(
                (0..n).all(|h| b[h] < in_play || node.ess[h] >= min_ess),
                "node {i}"
            );
        } else {
            assert!(
                explained.is_none()
                    || (0..n).any(|h| b[h] >= in_play && node.ess[h] < min_ess)
                    || node
                        .particles
                        .iter()
                        .filter(|x| x.1 == f64::NEG_INFINITY)
                        .count()
                        == 0,
                "node {i}: gate closed without a reason"
            );
        }
        let gate = node.gate;
        own.push(if gate { rule.test(&b, node.t) } else { None });
        probs.push(b);
    }
    // Rewards with the path decision (root's real decision, else the first decided node).
    let mut before = vec![root.decision];
    let mut scratch = vec![0.0];
    for (i, node) in nodes.iter().enumerate().skip(1) {
        let (parent, _) = node.parent.unwrap();
        let b = if parent == 0 {
            root.decision
        } else {
            before[parent].or(own[parent])
        };
        let rho = r.weighted(&probs[i], node.t, b, b.or(own[i]));
        assert!(
            close(rho, node.reward),
            "node {i}: {rho} vs {}",
            node.reward
        );
        assert_eq!(node.decided, own[i].is_some() && r.weight() > 0.0);
        before.push(b);
        scratch.push(rho);
    }
    // Action value sums: every backup through node m added n(m) gamma^(l-1) rho(m) above it.
    let mut sums = vec![0.0; p.action_node_count()];
    for (i, node) in nodes.iter().enumerate().skip(1) {
        let mut coef = node.backups as f64 * scratch[i];
        let mut cur = node.parent;
        while let Some((obs, a)) = cur {
            sums[a] += coef;
            coef *= gamma;
            cur = nodes[obs].parent;
        }
    }
    for (a, sum) in sums.iter().enumerate() {
        let info = p.action_node(a).unwrap();
        assert!(
            (info.reward_sum - sum).abs() <= 1e-12 * sum.abs().max(info.visits as f64),
            "action {a}: {} vs {sum}",
            info.reward_sum
        );
        if info.visits > 0 {
            let q = (info.base_sum + info.reward_sum) / info.visits as f64;
            assert!(close(q, info.q));
        }
    }
    scratch
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// After searches with any seed and widening, every node's b_H, reward and every action
    /// node's reward sum equal their from-scratch values (entropy and resolution-time rewards).
    #[test]
    fn incremental_tree_equals_recomputation(
        seed in 0u64..1000,
        n in 2usize..4,
        k_obs in 0.5f64..4.0,
        alpha_obs in 0.0f64..0.6,
        bag in 1usize..6,
        gate in 0.0f64..1.0,
        resolution in any::<bool>(),
        t0 in 0usize..4,
        shared in any::<bool>(),
    ) {
        let kind = if resolution {
            HypothesisRewardKind::ResolutionTime
        } else {
            HypothesisRewardKind::NegativeEntropy
        };
        let cfg = MdhPomcpowConfig { min_ess: gate * bag as f64, ..config(300, k_obs, alpha_obs, bag) };
        let mut p = MdhPomcpow::new(
            sharing_models(n, 50, shared),
            cfg,
            reward(kind, 7.0, 3),
            FoRollout(RandomPolicy),
        )
        .unwrap();
        let root = Exact::new(&vec![1.0 / n as f64; n], t0);
        p.plan(&root, &mut rng_from_seed(seed)).unwrap();
        check_tree(&p, &root, n);
    }
}

/// The resolution-time reward is paid at most once along any path, only by `tau`, and not at all
/// when the root is already decided. The toy makes decisions at several depths, so that paths
/// through a decided node with decided nodes below exist (the test could fail).
#[test]
fn resolution_reward_is_paid_at_most_once_along_any_path() {
    let n = 3;
    let mut deep_decided_below_decided = 0;
    let mut paid = 0;
    for seed in 0..6 {
        let mut p = MdhPomcpow::new(
            models(n, 50),
            config(1500, 2.0, 0.3, 4),
            reward(HypothesisRewardKind::ResolutionTime, 10.0, 30),
            FoRollout(RandomPolicy),
        )
        .unwrap();
        let root = Exact::new(&[0.5, 0.3, 0.2], 0);
        p.plan(&root, &mut rng_from_seed(seed)).unwrap();
        let scratch = check_tree(&p, &root, n);
        for i in 1..p.observation_node_count() {
            let mut count = 0;
            let mut decided_on_path = 0;
            let mut cur = Some(i);
            while let Some(m) = cur.filter(|m| *m != 0) {
                let node = p.observation_node(m).unwrap();
                assert_eq!(node.reward, scratch[m]);
                count += usize::from(node.reward > 0.0);
                decided_on_path += usize::from(node.decided);
                cur = node.parent.map(|x| x.0);
            }
            assert!(count <= 1, "node {i}: paid {count} times");
            paid += usize::from(p.observation_node(i).unwrap().reward > 0.0);
            deep_decided_below_decided += usize::from(decided_on_path >= 2);
        }
    }
    assert!(paid > 10, "{paid}");
    assert!(
        deep_decided_below_decided > 10,
        "{deep_decided_below_decided}"
    );

    // By the deadline only: from t0 = tau - 1, only depth-1 nodes (t = tau) can pay.
    let mut p = MdhPomcpow::new(
        models(n, 50),
        config(800, 2.0, 0.3, 1),
        reward(HypothesisRewardKind::ResolutionTime, 10.0, 5),
        FoRollout(RandomPolicy),
    )
    .unwrap();
    let root = Exact::new(&[0.5, 0.3, 0.2], 4);
    p.plan(&root, &mut rng_from_seed(3)).unwrap();
    check_tree(&p, &root, n);
    let mut shallow_paid = 0;
    for i in 1..p.observation_node_count() {
        let node = p.observation_node(i).unwrap();
        if node.t > 5 {
            assert_eq!(node.reward, 0.0);
        } else {
            shallow_paid += usize::from(node.reward > 0.0);
        }
    }
    assert!(shallow_paid > 0);

    // A root already decided leaves nothing to pay.
    let mut decided = Exact::new(&[0.9, 0.05, 0.05], 0);
    decided.decision = Some(Decision {
        hypothesis: 0,
        t: 0,
        probability: 0.9,
    });
    p.plan(&decided, &mut rng_from_seed(4)).unwrap();
    check_tree(&p, &decided, n);
    for i in 0..p.observation_node_count() {
        assert_eq!(p.observation_node(i).unwrap().reward, 0.0);
    }
}

fn root_q(info: &mdh_core::PlanInfo<usize>, a: usize) -> f64 {
    info.root.iter().find(|s| s.action == a).unwrap().q
}

/// With a large hypothesis reward the planner probes (the informative action); with `w = 0` it
/// waits (the base-reward action), for both reward kinds.
#[test]
fn probes_when_w_is_large_and_waits_when_w_is_zero() {
    for (kind, w) in [
        (HypothesisRewardKind::NegativeEntropy, 10.0),
        (HypothesisRewardKind::ResolutionTime, 20.0),
    ] {
        for seed in 0..3 {
            let root = Exact::new(&[1.0 / 3.0; 3], 0);
            let cfg = config(2000, 2.0, 0.3, 1);
            let mut p = MdhPomcpow::new(
                models(3, 50),
                cfg.clone(),
                reward(kind, w, 10),
                ConstantValue(0.0),
            )
            .unwrap()
            .into_planner::<Exact>();
            let (a, info) = p.action(&root, &mut rng_from_seed(seed)).unwrap();
            assert_eq!(a, PROBE, "{kind} w {w}: {info:?}");
            let mut p = MdhPomcpow::new(
                models(3, 50),
                cfg,
                reward(kind, 0.0, 10),
                ConstantValue(0.0),
            )
            .unwrap();
            let (a, info) = p.plan(&root, &mut rng_from_seed(seed)).unwrap();
            assert_eq!(a, WAIT, "{kind} w 0: {info:?}");
            // With w = 0 the values are the base returns only: waiting pays 1 per step.
            assert!(root_q(&info, WAIT) > root_q(&info, PROBE) + 0.5);
            for i in 0..p.observation_node_count() {
                assert_eq!(p.observation_node(i).unwrap().reward, 0.0);
            }
        }
    }
}

#[test]
fn seeds_repeat_and_budgets_hold() {
    let root = Exact::new(&[0.2, 0.8], 2);
    let mut p = MdhPomcpow::new(
        models(2, 6),
        config(500, 2.0, 0.3, 2),
        reward(HypothesisRewardKind::NegativeEntropy, 3.0, 10),
        FoRollout(RandomPolicy),
    )
    .unwrap();
    let (_, mut a) = p.plan(&root, &mut rng_from_seed(9)).unwrap();
    let (_, mut b) = p.plan(&root, &mut rng_from_seed(9)).unwrap();
    assert_eq!(a.queries, 500);
    assert_eq!(a.root.iter().map(|s| s.visits).sum::<u64>(), 500);
    // The horizon is 6 steps from state 0, below max_depth + 1.
    assert!(a.depth_reached <= 5, "{}", a.depth_reached);
    a.elapsed = std::time::Duration::ZERO;
    b.elapsed = std::time::Duration::ZERO;
    assert_eq!(a, b);
    // The root holds the real b_H and its step count.
    let r = p.observation_node(0).unwrap();
    assert!((r.hypothesis_probs[1] - 0.8).abs() < 1e-15);
    assert_eq!(r.t, 2);
    // Entropy rewards: each node's is w times the negative entropy of its b_H.
    for i in 1..p.observation_node_count() {
        let node = p.observation_node(i).unwrap();
        assert!(close(
            node.reward,
            3.0 * negative_entropy(&node.hypothesis_probs)
        ));
    }
}

#[test]
fn invalid_input_is_reported() {
    let bad = |c: MdhPomcpowConfig, field: &str| {
        let e = c.validate().unwrap_err();
        assert!(
            matches!(&e, Error::InvalidParameter { field: f, .. } if f == field),
            "{e}"
        );
    };
    let search = |f: fn(&mut PomcpowConfig)| {
        let mut c = MdhPomcpowConfig::default();
        f(&mut c.search);
        c
    };
    bad(search(|c| c.tree_queries = 0), "tree_queries");
    bad(search(|c| c.max_depth = 0), "max_depth");
    bad(
        search(|c| c.criterion = MaxUcb { c: f64::NAN }),
        "criterion.c",
    );
    bad(search(|c| c.k_observation = 0.0), "k_observation");
    bad(search(|c| c.alpha_action = 1.5), "alpha_action");
    bad(
        search(|c| c.max_cpu = Some(std::time::Duration::ZERO)),
        "max_cpu",
    );
    let own = |bag_size, min_ess| MdhPomcpowConfig {
        bag_size,
        min_ess,
        ..Default::default()
    };
    bad(own(0, 0.0), "bag_size");
    bad(own(1025, 0.0), "bag_size");
    bad(own(8, f64::NAN), "min_ess");
    bad(own(8, -1.0), "min_ess");
    bad(own(8, 9.0), "min_ess");
    assert!(own(8, 8.0).validate().is_ok());
    let r = reward(HypothesisRewardKind::NegativeEntropy, 1.0, 10);
    assert!(
        MdhPomcpow::new(
            Vec::<Toy>::new(),
            MdhPomcpowConfig::default(),
            r,
            ConstantValue(0.0)
        )
        .is_err()
    );
    let mut p =
        MdhPomcpow::new(models(3, 5), config(10, 2.0, 0.3, 1), r, ConstantValue(0.0)).unwrap();
    // A belief over the wrong number of hypotheses, or without mass.
    let e = p
        .plan(&Exact::new(&[0.5, 0.5], 0), &mut rng_from_seed(1))
        .unwrap_err();
    assert!(matches!(&e, Error::InvalidParameter { field, .. } if field == "belief"));
    let e = p
        .plan(&Exact::new(&[0.0, 0.0, 0.0], 0), &mut rng_from_seed(1))
        .unwrap_err();
    assert!(matches!(&e, Error::InvalidParameter { field, .. } if field == "belief"));
}

/// The exact filter of the toy: the state (the step count) is known, so `b_H` is updated with
/// the exact likelihood of the observation.
#[derive(Debug, Clone)]
struct Known(Toy);

impl Updater for Known {
    type Model = Toy;
    type Belief = u32;
    fn model(&self) -> &Toy {
        &self.0
    }
    fn initial_belief<R: Rng + ?Sized>(&self, _: &mut R) -> mdh_core::Result<u32> {
        Ok(0)
    }
    fn update<R: Rng + ?Sized>(
        &self,
        b: &u32,
        a: &usize,
        o: &f64,
        _: &mut R,
    ) -> mdh_core::Result<Update<u32>> {
        let sp = b + 1;
        Ok(Update {
            belief: sp,
            log_marginal_likelihood: self.0.observation_log_likelihood(b, a, &sp, o),
            expected_reward: self.0.reward(b, a, &sp),
            recovery: None,
        })
    }
    fn sample_state<R: Rng + ?Sized>(&self, b: &u32, _: &mut R) -> u32 {
        *b
    }
    fn expectation<F: FnMut(&u32) -> f64>(&self, b: &u32, mut f: F) -> f64 {
        f(b)
    }
}

/// What the episode loop requires of a planner for the MDH-BMDP over `U`.
fn loop_planner<U: Updater, Pl: Planner<Belief = JointBelief<U::Belief>, Action = ActionOf<U>>>(
    _: &MdhBmdp<U>,
    p: Pl,
) -> Pl {
    p
}

/// Built from an MDH-BMDP and planning from its joint beliefs (as the episode loop would): it
/// probes from the uniform prior and, once a probe has made `b_H` nearly certain, waits.
#[test]
fn plans_from_the_mdh_bmdp_joint_belief() {
    let updaters = models(3, 50).into_iter().map(Known).collect();
    let bmdp = MdhBmdp::new(
        updaters,
        vec![1.0 / 3.0; 3],
        reward(HypothesisRewardKind::NegativeEntropy, 10.0, 10),
    )
    .unwrap();
    let inner =
        MdhPomcpow::from_bmdp(&bmdp, config(2000, 2.0, 0.3, 1), ConstantValue(0.0)).unwrap();
    let mut p = loop_planner(&bmdp, inner.for_bmdp(&bmdp));
    let mut rng = rng_from_seed(5);
    let b = bmdp.initial_belief(&mut rng).unwrap();
    let (a, info) = p.action(&b, &mut rng).unwrap();
    assert_eq!(a, PROBE, "{info:?}");
    assert_eq!(p.inner().observation_node(0).unwrap().t, 0);
    let (b1, _) = bmdp.update(&b, &PROBE, &1.0, &mut rng).unwrap();
    assert!(b1.hypothesis_probs()[1] > 0.99);
    let (a, info) = p.action(&b1, &mut rng).unwrap();
    assert_eq!(a, WAIT, "{info:?}");
    let root = p.inner().observation_node(0).unwrap();
    assert_eq!(root.t, 1);
    assert!((root.hypothesis_probs[1] - b1.hypothesis_probs()[1]).abs() < 1e-12);
}

/// Known states (only the hypothesis is uncertain): every node's `b_H` is the exact Bayes
/// posterior along its `(a, o)` path to 1e-12, a `WAIT` child (its observation carries no
/// information) has its parent's `b_H` and all of an action's `WAIT` observations share one
/// node, and a node is decided exactly when the exact posterior is (the gate holds: every
/// cloud has `M` equal-weight copies of the known state).
#[test]
fn known_states_give_the_exact_posterior_in_every_node() {
    let n = 3;
    let (mut decided, mut waits, mut deep) = (0, 0, 0);
    for (seed, kind) in (0..4).flat_map(|s| {
        [
            (s, HypothesisRewardKind::NegativeEntropy),
            (s, HypothesisRewardKind::ResolutionTime),
        ]
    }) {
        let cfg = MdhPomcpowConfig {
            min_ess: 4.0,
            ..config(1500, 2.0, 0.3, 8)
        };
        // Odd seeds share one bag among a node's actions.
        let mut p = MdhPomcpow::new(
            sharing_models(n, 50, seed % 2 == 1),
            cfg,
            reward(kind, 10.0, 30),
            FoRollout(RandomPolicy),
        )
        .unwrap();
        let root = Exact::new(&[0.5, 0.3, 0.2], 0);
        p.plan(&root, &mut rng_from_seed(seed)).unwrap();
        let rule = *p.hypothesis_reward().rule();
        let mut exact = vec![vec![0.5, 0.3, 0.2]];
        let mut level = vec![0u32];
        for i in 1..p.observation_node_count() {
            let node = p.observation_node(i).unwrap();
            let (parent, a) = node.parent.unwrap();
            let act = *p.action_of(a).unwrap();
            let o = p.observation_of(i).unwrap();
            let s = level[parent];
            let mut post: Vec<f64> = (0..n)
                .map(|h| {
                    exact[parent][h]
                        * p.models()[h]
                            .observation_log_likelihood(&s, &act, &(s + 1), o)
                            .exp()
                })
                .collect();
            let z: f64 = post.iter().sum();
            post.iter_mut().for_each(|b| *b /= z);
            for (x, y) in post.iter().zip(&node.hypothesis_probs) {
                assert!(
                    (x - y).abs() <= 1e-12,
                    "node {i}: {post:?} vs {:?}",
                    node.hypothesis_probs
                );
            }
            if act == WAIT {
                waits += 1;
                let up = p.observation_node(parent).unwrap().hypothesis_probs;
                for (x, y) in up.iter().zip(&node.hypothesis_probs) {
                    assert!(
                        (x - y).abs() <= 1e-12,
                        "node {i}: {up:?} vs {:?}",
                        node.hypothesis_probs
                    );
                }
                let siblings = (1..p.observation_node_count())
                    .filter(|j| p.observation_node(*j).unwrap().parent == node.parent)
                    .count();
                assert_eq!(siblings, 1, "WAIT observations share one node");
            }
            // M copies of the known state, less one per level for the hypothesis whose particle
            // generated `o` (left out of the estimate and the cloud, whose weights the next bag
            // carries).
            assert!(
                node.ess.iter().all(|e| *e >= 8.0 - f64::from(s + 1) - 1e-9),
                "{:?}",
                node.ess
            );
            let exact_decided = rule.test(&post, node.t).is_some();
            assert_eq!(node.decided, exact_decided, "node {i}: {post:?}");
            decided += usize::from(node.decided);
            deep += usize::from(s >= 2);
            exact.push(post);
            level.push(s + 1);
        }
    }
    assert!(
        decided > 50 && waits > 50 && deep > 50,
        "{decided} {waits} {deep}"
    );
}
