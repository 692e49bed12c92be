//! Calibration of MdhPomcpow's node beliefs on a linear-Gaussian problem with state uncertainty:
//! each node's `b_H` against the exact posterior along its `(a, o)` path, from one Kalman filter
//! per hypothesis.
#![allow(missing_docs)]

use mdh_core::rand_distr::StandardNormal;
use mdh_core::{
    Actions, ConstantValue, Decision, DecisionRule, HypothesisBelief, HypothesisReward,
    HypothesisRewardKind, ObservationModel, Pomdp, negative_entropy, rng_from_seed,
};
use mdh_planner::{MaxUcb, MdhPomcpow, MdhPomcpowConfig, PomcpowConfig};
use rand::{Rng, RngExt};

const LOOK: usize = 0;
const WAIT: usize = 1;
const ACTIONS: [usize; 2] = [LOOK, WAIT];
/// Process noise, measurement noise and prior standard deviations.
const Q_SD: f64 = 0.1;
const R_SD: f64 = 0.3;
const P0_SD: f64 = 0.3;
const DRIFTS: [f64; 3] = [0.0, 0.6, 1.2];
const EPS: f64 = 0.2;

/// `x' = x + drift_h + N(0, Q_SD^2)`; `LOOK` observes `x' + N(0, R_SD^2)` (base reward 0),
/// `WAIT` observes nothing (the constant 0, base reward 1). The second field declares that the
/// transition ignores the action (true here), so a node's actions share one bag.
#[derive(Debug, Clone)]
struct Drift(f64, bool);

fn normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    rng.sample(StandardNormal)
}

impl Pomdp for Drift {
    type State = f64;
    type Action = usize;
    type Observation = f64;
    fn discount(&self) -> f64 {
        0.95
    }
    fn is_terminal(&self, _: &f64) -> bool {
        false
    }
    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        P0_SD * normal(rng)
    }
    fn actions(&self) -> Actions<'_, usize> {
        Actions::Finite(&ACTIONS)
    }
    fn transition<R: Rng + ?Sized>(&self, s: &f64, _: &usize, rng: &mut R) -> f64 {
        s + self.0 + Q_SD * normal(rng)
    }
    fn transition_ignores_action(&self) -> bool {
        self.1
    }
    fn observation<R: Rng + ?Sized>(&self, _: &f64, a: &usize, sp: &f64, rng: &mut R) -> f64 {
        if *a == LOOK {
            sp + R_SD * normal(rng)
        } else {
            0.0
        }
    }
    fn reward(&self, _: &f64, a: &usize, _: &f64) -> f64 {
        if *a == WAIT { 1.0 } else { 0.0 }
    }
}

impl ObservationModel for Drift {
    fn observation_log_likelihood(&self, _: &f64, a: &usize, sp: &f64, o: &f64) -> f64 {
        if *a == LOOK {
            let z = (o - sp) / R_SD;
            -0.5 * z * z
        } else {
            0.0
        }
    }
}

/// The root belief: uniform `b_H`, `x ~ N(0, P0_SD^2)` under every hypothesis.
struct Prior {
    log_probs: Vec<f64>,
}

impl HypothesisBelief<Drift> for Prior {
    fn log_hypothesis_probs(&self) -> &[f64] {
        &self.log_probs
    }
    fn sample_state<R: Rng + ?Sized>(&self, _: usize, m: &Drift, rng: &mut R) -> f64 {
        m.initial_state(rng)
    }
    fn t(&self) -> usize {
        0
    }
    fn decision(&self) -> Option<Decision> {
        None
    }
}

/// One scalar Kalman filter per hypothesis: `(mean, variance)`.
#[derive(Debug, Clone, Copy)]
struct Kf {
    m: f64,
    p: f64,
}

impl Kf {
    /// Predicts under `drift`, then (for `LOOK`) updates with `o`; returns `ln p(o | path)`
    /// up to the constant every hypothesis shares (0 for `WAIT`).
    fn step(&mut self, drift: f64, a: usize, o: f64) -> f64 {
        self.m += drift;
        self.p += Q_SD * Q_SD;
        if a != LOOK {
            return 0.0;
        }
        let s = self.p + R_SD * R_SD;
        let k = self.p / s;
        let ll = -0.5 * (o - self.m).powi(2) / s - 0.5 * s.ln();
        self.m += k * (o - self.m);
        self.p *= 1.0 - k;
        ll
    }
}

/// Calibration over the nodes of depth 1-3 of planned trees.
#[derive(Debug)]
struct Calibration {
    /// Share of nodes decided whose exact `b_H` is not.
    falsely_decided: f64,
    /// Share of nodes not decided whose exact `b_H` is.
    missed: f64,
    /// Share of nodes whose exact `b_H` is decided.
    exact_decided: f64,
    /// Mean absolute error of the negative entropy (nats).
    entropy_mae: f64,
    nodes: usize,
}

fn calibration(
    bag_size: usize,
    min_ess: f64,
    seeds: std::ops::Range<u64>,
    shared: bool,
) -> Calibration {
    let rule = DecisionRule::new(EPS, 100).unwrap();
    let reward = HypothesisReward::new(HypothesisRewardKind::NegativeEntropy, 5.0, rule).unwrap();
    let (mut false_dec, mut missed, mut decided, mut abs_err, mut count) = (0, 0, 0, 0.0, 0);
    for seed in seeds {
        let config = MdhPomcpowConfig {
            search: PomcpowConfig {
                tree_queries: 2000,
                max_depth: 3,
                criterion: MaxUcb { c: 3.0 },
                enable_action_pw: false,
                k_observation: 4.0,
                alpha_observation: 0.5,
                ..Default::default()
            },
            bag_size,
            min_ess,
            ..Default::default()
        };
        let models = DRIFTS.iter().map(|d| Drift(*d, shared)).collect();
        let mut p = MdhPomcpow::new(models, config, reward, ConstantValue(0.0)).unwrap();
        let root = Prior {
            log_probs: vec![(1.0f64 / 3.0).ln(); 3],
        };
        p.plan(&root, &mut rng_from_seed(seed)).unwrap();
        // Exact filters and b_H per node, parents first.
        let prior = Kf {
            m: 0.0,
            p: P0_SD * P0_SD,
        };
        let mut kfs = vec![[prior; 3]];
        let mut exact = vec![vec![1.0 / 3.0; 3]];
        for i in 1..p.observation_node_count() {
            let node = p.observation_node(i).unwrap();
            let (parent, a) = node.parent.unwrap();
            let a = *p.action_of(a).unwrap();
            let o = *p.observation_of(i).unwrap();
            let mut kf = kfs[parent];
            let mut post = exact[parent].clone();
            let lls: Vec<f64> = (0..3).map(|h| kf[h].step(DRIFTS[h], a, o)).collect();
            let max = lls.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            for (b, ll) in post.iter_mut().zip(&lls) {
                *b *= (ll - max).exp();
            }
            let z: f64 = post.iter().sum();
            post.iter_mut().for_each(|b| *b /= z);
            assert!(node.t <= 3, "the depth is capped at 3");
            let exact_decided = rule.test(&post, node.t).is_some();
            false_dec += usize::from(node.decided && !exact_decided);
            missed += usize::from(!node.decided && exact_decided);
            decided += usize::from(exact_decided);
            abs_err += (negative_entropy(&node.hypothesis_probs) - negative_entropy(&post)).abs();
            count += 1;
            kfs.push(kf);
            exact.push(post);
        }
    }
    let c = count as f64;
    Calibration {
        falsely_decided: false_dec as f64 / c,
        missed: missed as f64 / c,
        exact_decided: decided as f64 / c,
        entropy_mae: abs_err / c,
        nodes: count,
    }
}

/// At the default bag size and gate: at most 5 % of the nodes of depth 1-3 falsely decided, at
/// most 5 % missed, and the negative entropy within 0.05 nats on average, over trees where the
/// exact belief is decided in a good share of the nodes (so that both errors are possible).
#[test]
fn node_beliefs_are_calibrated_at_the_default_settings() {
    let d = MdhPomcpowConfig::default();
    for shared in [false, true] {
        let c = calibration(d.bag_size, d.min_ess, 0..36, shared);
        println!(
            "bag_size {}, min_ess {}, shared bags {shared}: {c:?}",
            d.bag_size, d.min_ess
        );
        assert!(c.nodes > 5000, "{c:?}");
        assert!(c.exact_decided > 0.2 && c.exact_decided < 0.8, "{c:?}");
        assert!(c.falsely_decided <= 0.05, "{c:?}");
        assert!(c.missed <= 0.05, "{c:?}");
        assert!(c.entropy_mae <= 0.05, "{c:?}");
    }
}

/// The errors shrink as the bag grows (one particle per hypothesis, the small-sample estimator's
/// regime, is far off).
#[test]
fn calibration_errors_shrink_as_the_bag_grows() {
    let min_ess = MdhPomcpowConfig::default().min_ess;
    let cs: Vec<Calibration> = [2, 8, 32, 128]
        .iter()
        .map(|m| calibration(*m, min_ess.min(*m as f64), 0..4, false))
        .collect();
    for (m, c) in [2, 8, 32, 128].iter().zip(&cs) {
        println!("bag_size {m}: {c:?}");
    }
    for w in cs.windows(2) {
        assert!(w[1].entropy_mae < w[0].entropy_mae, "{cs:?}");
        assert!(
            w[1].falsely_decided + w[1].missed < w[0].falsely_decided + w[0].missed,
            "{cs:?}"
        );
    }
    assert!(cs[0].entropy_mae > 0.1, "{cs:?}");
    assert!(cs[3].entropy_mae < 0.03, "{cs:?}");
}
