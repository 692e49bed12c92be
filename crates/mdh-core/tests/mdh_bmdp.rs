//! The MDH-BMDP against exact Bayes on a small discrete POMDP with three dynamics hypotheses.
//!
//! The test POMDP has 4 states, 2 actions and 3 observations; each hypothesis has its own
//! transition matrices. [`ExactUpdater`] enumerates the state space, so the multiple-model update of
//! `MdhBmdp` must agree with Bayes' rule on the joint (hypothesis, state) space to rounding.

// Index loops mirror the sums of Bayes' rule over tables; iterators would hide them.
#![allow(clippy::needless_range_loop)]

use mdh_core::{
    Actions, DecisionRule, Error, HypothesisReward, HypothesisRewardKind, MdhBmdp, Mdp, Pomdp,
    Result, StateOf, Update, Updater, rng_from_seed,
};
use rand::{Rng, RngExt};

const S: usize = 4;
const A: usize = 2;
const O: usize = 3;

/// A discrete POMDP with explicit tables.
#[derive(Debug, Clone)]
struct Discrete {
    /// `t[a][s][s']`
    t: [[[f64; S]; S]; A],
    /// `z[a][s'][o]`
    z: [[[f64; O]; S]; A],
    /// `r[s][a]`
    r: [[f64; A]; S],
    b0: [f64; S],
}

fn categorical<R: Rng + ?Sized>(p: &[f64], rng: &mut R) -> usize {
    let u: f64 = rng.random();
    let mut acc = 0.0;
    for (i, &pi) in p.iter().enumerate() {
        acc += pi;
        if u < acc {
            return i;
        }
    }
    p.len() - 1
}

impl Pomdp for Discrete {
    type State = usize;
    type Action = usize;
    type Observation = usize;
    fn discount(&self) -> f64 {
        0.9
    }
    fn is_terminal(&self, _: &usize) -> bool {
        false
    }
    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> usize {
        categorical(&self.b0, rng)
    }
    fn actions(&self) -> Actions<'_, usize> {
        Actions::Finite(&[0, 1])
    }
    fn transition<R: Rng + ?Sized>(&self, s: &usize, a: &usize, rng: &mut R) -> usize {
        categorical(&self.t[*a][*s], rng)
    }
    fn observation<R: Rng + ?Sized>(&self, _: &usize, a: &usize, sp: &usize, rng: &mut R) -> usize {
        categorical(&self.z[*a][*sp], rng)
    }
    fn reward(&self, s: &usize, a: &usize, _: &usize) -> f64 {
        self.r[*s][*a]
    }
}

/// Exact Bayes filter by enumeration.
#[derive(Debug, Clone)]
struct ExactUpdater(Discrete);

impl Updater for ExactUpdater {
    type Model = Discrete;
    type Belief = [f64; S];
    fn model(&self) -> &Discrete {
        &self.0
    }
    fn initial_belief<R: Rng + ?Sized>(&self, _: &mut R) -> Result<[f64; S]> {
        Ok(self.0.b0)
    }
    fn update<R: Rng + ?Sized>(
        &self,
        b: &[f64; S],
        a: &usize,
        o: &usize,
        _: &mut R,
    ) -> Result<Update<[f64; S]>> {
        let m = &self.0;
        let mut post = [0.0; S];
        for (s, &bs) in b.iter().enumerate() {
            for (sp, p) in post.iter_mut().enumerate() {
                *p += bs * m.t[*a][s][sp];
            }
        }
        for (sp, p) in post.iter_mut().enumerate() {
            *p *= m.z[*a][sp][*o];
        }
        let evidence: f64 = post.iter().sum();
        if evidence <= 0.0 {
            return Err(Error::filter("impossible observation"));
        }
        post.iter_mut().for_each(|p| *p /= evidence);
        let expected_reward = b.iter().enumerate().map(|(s, bs)| bs * m.r[s][*a]).sum();
        Ok(Update {
            belief: post,
            log_marginal_likelihood: evidence.ln(),
            expected_reward,
            recovery: None,
        })
    }
    fn sample_state<R: Rng + ?Sized>(&self, b: &[f64; S], rng: &mut R) -> usize {
        categorical(b, rng)
    }
    fn expectation<F: FnMut(&StateOf<Self>) -> f64>(&self, b: &[f64; S], mut f: F) -> f64 {
        b.iter().enumerate().map(|(s, p)| p * f(&s)).sum()
    }
}

/// Three hypotheses that differ in their transition matrices.
fn hypotheses() -> Vec<ExactUpdater> {
    let z = [
        [
            [0.7, 0.2, 0.1],
            [0.2, 0.6, 0.2],
            [0.1, 0.2, 0.7],
            [0.3, 0.4, 0.3],
        ],
        [
            [0.4, 0.3, 0.3],
            [0.3, 0.4, 0.3],
            [0.3, 0.3, 0.4],
            [0.5, 0.25, 0.25],
        ],
    ];
    let r = [[1.0, 0.0], [0.0, 2.0], [-1.0, 0.5], [3.0, -2.0]];
    let b0 = [0.4, 0.3, 0.2, 0.1];
    let shift = |p_stay: f64| {
        let mut t = [[[0.0; S]; S]; A];
        for s in 0..S {
            // action 0: stay or move right; action 1: stay or move left
            t[0][s][s] += p_stay;
            t[0][s][(s + 1) % S] += 1.0 - p_stay;
            t[1][s][s] += p_stay;
            t[1][s][(s + S - 1) % S] += 1.0 - p_stay;
        }
        t
    };
    [0.9, 0.5, 0.1]
        .into_iter()
        .map(|p| {
            ExactUpdater(Discrete {
                t: shift(p),
                z,
                r,
                b0,
            })
        })
        .collect()
}

fn bmdp(prior: Vec<f64>, kind: HypothesisRewardKind, w: f64) -> MdhBmdp<ExactUpdater> {
    let rule = DecisionRule::new(0.2, 5).unwrap();
    MdhBmdp::new(
        hypotheses(),
        prior,
        HypothesisReward::new(kind, w, rule).unwrap(),
    )
    .unwrap()
}

/// Exact Bayes on the joint space: `p[h][s]`.
fn joint_update(hs: &[ExactUpdater], p: &[[f64; S]], a: usize, o: usize) -> Vec<[f64; S]> {
    let mut next = vec![[0.0; S]; hs.len()];
    for (h, u) in hs.iter().enumerate() {
        let m = &u.0;
        for s in 0..S {
            for sp in 0..S {
                next[h][sp] += p[h][s] * m.t[a][s][sp] * m.z[a][sp][o];
            }
        }
    }
    let total: f64 = next.iter().flatten().sum();
    next.iter_mut().flatten().for_each(|x| *x /= total);
    next
}

#[test]
fn multiple_model_update_matches_exact_joint_bayes() {
    let prior = vec![0.5, 0.3, 0.2];
    let m = bmdp(prior.clone(), HypothesisRewardKind::None, 0.0);
    let mut rng = rng_from_seed(1);
    let mut b = m.initial_belief(&mut rng).unwrap();
    let hs = hypotheses();
    let mut joint: Vec<[f64; S]> = prior
        .iter()
        .map(|ph| hs[0].0.b0.map(|bs| ph * bs))
        .collect();
    let sequence = [
        (0, 0),
        (0, 2),
        (1, 1),
        (1, 0),
        (0, 0),
        (1, 2),
        (0, 1),
        (0, 0),
        (1, 1),
        (0, 2),
    ];
    for (k, &(a, o)) in sequence.iter().enumerate() {
        let (next, info) = m.update(&b, &a, &o, &mut rng).unwrap();
        joint = joint_update(&hs, &joint, a, o);
        let probs = next.hypothesis_probs();
        assert!((probs.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        for h in 0..3 {
            let ph: f64 = joint[h].iter().sum();
            assert!(
                (probs[h] - ph).abs() < 1e-12,
                "step {k} hypothesis {h}: {} vs {ph}",
                probs[h]
            );
            for s in 0..S {
                let exact = joint[h][s] / ph;
                assert!((next.beliefs()[h][s] - exact).abs() < 1e-12);
            }
        }
        assert_eq!(next.t(), k + 1);
        assert_eq!(info.log_marginal_likelihoods.len(), 3);
        b = next;
    }
}

#[test]
fn belief_generative_model_matches_the_exact_predictive_distribution() {
    // A belief in which the hypotheses' state beliefs differ strongly.
    let m = bmdp(vec![0.2, 0.5, 0.3], HypothesisRewardKind::None, 0.0);
    let mut rng = rng_from_seed(2);
    let b0 = m.initial_belief(&mut rng).unwrap();
    let (b, _) = m.update(&b0, &0, &2, &mut rng).unwrap();
    let (b, _) = m.update(&b, &0, &2, &mut rng).unwrap();
    let a = 1usize;

    // Exact predictive p(o | b, a) = sum_h b_H sum_s b_x sum_s' T Z.
    let hs = m.updaters();
    let probs = b.hypothesis_probs();
    let mut pred = [0.0; O];
    for (h, u) in hs.iter().enumerate() {
        for s in 0..S {
            for sp in 0..S {
                for (o, po) in pred.iter_mut().enumerate() {
                    *po += probs[h] * b.beliefs()[h][s] * u.0.t[a][s][sp] * u.0.z[a][sp][o];
                }
            }
        }
    }
    // Each observation leads to a distinct posterior; identify o from b'.
    let candidates: Vec<Vec<f64>> = (0..O)
        .map(|o| m.update(&b, &a, &o, &mut rng).unwrap().0.hypothesis_probs())
        .collect();
    let n = 20_000;
    let mut counts = [0usize; O];
    for _ in 0..n {
        let (bp, _) = m.step(&b, &a, &mut rng).unwrap();
        let pp = bp.hypothesis_probs();
        let o = (0..O)
            .find(|&o| {
                candidates[o]
                    .iter()
                    .zip(&pp)
                    .all(|(x, y)| (x - y).abs() < 1e-12)
            })
            .expect("posterior matches one observation");
        counts[o] += 1;
    }
    let chi2: f64 = (0..O)
        .map(|o| {
            let e = pred[o] * n as f64;
            (counts[o] as f64 - e).powi(2) / e
        })
        .sum();
    // 2 degrees of freedom: P(chi2 > 13.82) = 0.001.
    assert!(
        chi2 < 13.82,
        "chi2 = {chi2}, counts {counts:?}, expected {pred:?}"
    );

    // Hypotheses are drawn in proportion to b_H.
    let mut hcounts = [0usize; 3];
    for _ in 0..n {
        hcounts[m.sample_hypothesis(&b, &mut rng)] += 1;
    }
    let chi2: f64 = (0..3)
        .map(|h| {
            let e = probs[h] * n as f64;
            (hcounts[h] as f64 - e).powi(2) / e
        })
        .sum();
    assert!(
        chi2 < 13.82,
        "chi2 = {chi2}, counts {hcounts:?}, expected {probs:?}"
    );
}

#[test]
fn reward_composes_expected_base_reward_and_weighted_hypothesis_reward() {
    let prior = vec![0.5, 0.3, 0.2];
    let a = 1usize;
    for (kind, w) in [
        (HypothesisRewardKind::None, 10.0),
        (HypothesisRewardKind::NegativeEntropy, 2.0),
    ] {
        let m = bmdp(prior.clone(), kind, w);
        let mut rng = rng_from_seed(3);
        let b = m.initial_belief(&mut rng).unwrap();
        let (bp, info) = m.update(&b, &a, &0, &mut rng).unwrap();
        let r = m.reward(&b, &info.expected_rewards, &bp);
        let b0 = hypotheses()[0].0.b0;
        let base: f64 = (0..S).map(|s| b0[s] * hypotheses()[0].0.r[s][a]).sum();
        let hyp = match kind {
            HypothesisRewardKind::NegativeEntropy => {
                w * mdh_core::negative_entropy(&bp.hypothesis_probs())
            }
            _ => 0.0,
        };
        assert!(
            (r - (base + hyp)).abs() < 1e-12,
            "{kind}: {r} vs {}",
            base + hyp
        );
    }
}

#[test]
fn resolution_reward_is_paid_once_and_not_after_tau() {
    // Under observation 0 after action 0 the belief decides for hypothesis 0 at t = 5 (exact).
    for (tau, expected_firings) in [(5, 1), (4, 0)] {
        let rule = DecisionRule::new(0.2, tau).unwrap();
        let reward =
            HypothesisReward::new(HypothesisRewardKind::ResolutionTime, 50.0, rule).unwrap();
        let m = MdhBmdp::new(hypotheses(), vec![1.0 / 3.0; 3], reward).unwrap();
        let mut rng = rng_from_seed(4);
        let mut b = m.initial_belief(&mut rng).unwrap();
        let mut fired = 0;
        for _ in 0..20 {
            let (bp, info) = m.update(&b, &0, &0, &mut rng).unwrap();
            let base: f64 = b
                .hypothesis_probs()
                .iter()
                .zip(&info.expected_rewards)
                .map(|(p, r)| p * r)
                .sum();
            let bonus = m.reward(&b, &info.expected_rewards, &bp) - base;
            if bonus.abs() > 1e-9 {
                fired += 1;
                assert!((bonus - 50.0).abs() < 1e-9);
                assert_eq!(bp.t(), 5);
            }
            b = bp;
        }
        let d = b.decision().expect("decided");
        assert_eq!((d.hypothesis, d.t), (0, 5));
        assert!(d.probability >= 0.8);
        assert_eq!(fired, expected_firings, "tau = {tau}");
    }
}

#[test]
fn invalid_inputs_are_typed_errors() {
    let rule = DecisionRule::new(0.2, 5).unwrap();
    let reward = HypothesisReward::new(HypothesisRewardKind::None, 0.0, rule).unwrap();
    let field = |e: Error| match e {
        Error::InvalidParameter { field, .. } => field,
        other => panic!("expected InvalidParameter, got {other}"),
    };
    assert_eq!(
        field(MdhBmdp::<ExactUpdater>::new(vec![], vec![], reward).unwrap_err()),
        "hypotheses"
    );
    assert_eq!(
        field(MdhBmdp::new(hypotheses(), vec![0.5, 0.5], reward).unwrap_err()),
        "prior"
    );
    assert_eq!(
        field(MdhBmdp::new(hypotheses(), vec![0.5, 0.4, 0.2], reward).unwrap_err()),
        "prior"
    );
    assert_eq!(
        field(MdhBmdp::new(hypotheses(), vec![1.2, -0.1, -0.1], reward).unwrap_err()),
        "prior"
    );
    assert!(MdhBmdp::new(hypotheses(), vec![0.5, 0.3, 0.2 + 1e-10], reward).is_ok());
    let msg = MdhBmdp::new(hypotheses(), vec![0.5, 0.4, 0.2], reward)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("prior") && msg.contains("sum"), "{msg}");
    // eps, tau and w are checked by mdh-reward and convert into the same error type.
    let e: Error = DecisionRule::new(1.0, 5).unwrap_err().into();
    assert_eq!(field(e), "eps");
    let e: Error = DecisionRule::new(0.2, 0).unwrap_err().into();
    assert_eq!(field(e), "tau");
    let e: Error = HypothesisReward::new(HypothesisRewardKind::ResolutionTime, -1.0, rule)
        .unwrap_err()
        .into();
    assert_eq!(field(e), "weight");
}

#[test]
fn everything_is_deterministic_given_a_seed() {
    let m = bmdp(
        vec![0.5, 0.3, 0.2],
        HypothesisRewardKind::NegativeEntropy,
        1.0,
    );
    let run = |seed| {
        let mut rng = rng_from_seed(seed);
        let mut b = m.initial_belief(&mut rng).unwrap();
        let mut rewards = vec![];
        for k in 0..10 {
            let (bp, r) = m.step(&b, &(k % 2), &mut rng).unwrap();
            rewards.push(r);
            b = bp;
        }
        (rewards, b.hypothesis_probs())
    };
    assert_eq!(run(9), run(9));
    assert_ne!(run(9), run(10));
}
