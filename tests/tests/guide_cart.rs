//! The complete program of docs/guide.md (a cart with three drift hypotheses, MM-PF, DPW), kept
//! here so that the guide stays true: if this file changes, update the guide's listing.

use mdh_belief::{ParticleFilterConfig, mm_pf};
use mdh_core::{
    Actions, DecisionRule, FixedPolicy, HypothesisReward, HypothesisRewardKind, ObservationModel,
    Planner, Pomdp, StateRollout, rng_from_seed,
};
use mdh_planner::{Dpw, DpwConfig};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;

/// A cart on a line drifts by `drift` per step; the agent either takes a cheap, noisy
/// position reading (action 0) or pays 0.1 for an accurate one (action 1). Its job is to
/// stay cheap; the hypotheses are three possible drifts.
#[derive(Debug, Clone)]
struct Cart {
    drift: f64,
}

const NOISE: [f64; 2] = [2.0, 0.2];

impl Pomdp for Cart {
    type State = (f64, usize); // position, step
    type Action = usize;
    type Observation = f64;

    fn discount(&self) -> f64 {
        0.95
    }
    fn is_terminal(&self, s: &Self::State) -> bool {
        s.1 >= 40
    }
    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> Self::State {
        (rng.random_range(-1.0..1.0), 0)
    }
    fn actions(&self) -> Actions<'_, usize> {
        Actions::Finite(&[0, 1])
    }
    fn transition<R: Rng + ?Sized>(&self, s: &Self::State, _: &usize, rng: &mut R) -> Self::State {
        let w: f64 = rng.sample(StandardNormal);
        (s.0 + self.drift + 0.05 * w, s.1 + 1)
    }
    fn observation<R: Rng + ?Sized>(
        &self,
        _: &Self::State,
        a: &usize,
        sp: &Self::State,
        rng: &mut R,
    ) -> f64 {
        let v: f64 = rng.sample(StandardNormal);
        sp.0 + NOISE[*a] * v
    }
    fn reward(&self, _: &Self::State, a: &usize, _: &Self::State) -> f64 {
        if *a == 1 { -0.1 } else { 0.0 }
    }
}

impl ObservationModel for Cart {
    fn observation_log_likelihood(
        &self,
        _: &Self::State,
        a: &usize,
        sp: &Self::State,
        o: &f64,
    ) -> f64 {
        let z = (o - sp.0) / NOISE[*a];
        -0.5 * z * z - NOISE[*a].ln() - 0.5 * (2.0 * std::f64::consts::PI).ln()
    }
}

/// The guide's program; returns the decision and the hypothesis probabilities seen on the way.
fn run_guide() -> Result<(Option<mdh_core::Decision>, Vec<Vec<f64>>), mdh_core::Error> {
    // 1. The hypotheses: one model per drift, a uniform prior.
    let models = vec![
        Cart { drift: 0.0 },
        Cart { drift: 0.1 },
        Cart { drift: -0.1 },
    ];
    // 2. The reward: resolution time, decide at 0.8 within 15 steps, weight 5.
    let rule = DecisionRule::new(0.2, 15)?;
    let reward = HypothesisReward::new(HypothesisRewardKind::ResolutionTime, 5.0, rule)?;
    // 3. The MDH-BMDP with one 200-particle filter per hypothesis (MM-PF).
    let config = ParticleFilterConfig {
        particles: 200,
        resample_threshold: 0.5,
    };
    let bmdp = mm_pf(models.clone(), config, vec![1.0 / 3.0; 3], reward)?;
    // 4. A DPW planner on it; leaves valued by rolling out "cheap readings" from a sampled state.
    let dpw_config = DpwConfig {
        tree_queries: 300,
        depth: 8,
        ..DpwConfig::default()
    };
    let mut planner = Dpw::new(&bmdp, dpw_config, StateRollout(FixedPolicy(0usize)))?;

    // 5. Plan, act, observe, estimate.
    let mut rng = rng_from_seed(7);
    let truth = &models[1];
    let mut s = truth.initial_state(&mut rng);
    let mut b = bmdp.initial_belief(&mut rng)?;
    let mut history = vec![];
    while !truth.is_terminal(&s) && !b.resolved() {
        let (a, info) = planner.action(&b, &mut rng)?;
        let step = truth.step(&s, &a, &mut rng);
        let (b_next, _) = bmdp.update(&b, &a, &step.observation, &mut rng)?;
        println!(
            "t={:2} a={a} b_H={:.3?} queries={}",
            b_next.t(),
            b_next.hypothesis_probs(),
            info.queries
        );
        history.push(b_next.hypothesis_probs());
        s = step.next_state;
        b = b_next;
    }
    println!("decision: {:?}", b.decision());
    Ok((b.decision(), history))
}

/// The program of docs/guide.md runs, and its seeded episode decides for the true hypothesis
/// (drift 0.1) with probability at least 0.8 by the deadline.
#[test]
fn the_guide_program_runs_and_decides_correctly() {
    let (decision, history) = run_guide().expect("the guide's program runs");
    for probs in &history {
        assert!((probs.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(probs.iter().all(|p| p.is_finite() && *p >= 0.0));
    }
    let d = decision.expect("a decision within the episode");
    assert_eq!(d.hypothesis, 1);
    assert!(d.probability >= 0.8 && d.t <= 15, "{d:?}");
}
