//! Common random numbers across hypotheses (`MdhBmdp::with_common_random_numbers`): with particle
//! filters whose hypotheses agree on the observed part of the state, observations of that part
//! leave the hypothesis probabilities exactly where they were; with independent streams they
//! random-walk by Monte-Carlo noise.

use mdh_belief::{ParticleFilterConfig, mm_pf};
use mdh_core::{
    Actions, DecisionRule, HypothesisReward, HypothesisRewardKind, ObservationModel, Pomdp,
    rng_from_seed,
};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;

/// Two independent random walks: `x` is observed, `y` drifts by the hypothesis' `drift` and is
/// never observed.
#[derive(Debug, Clone)]
struct TwoWalks {
    drift: f64,
}

impl Pomdp for TwoWalks {
    type State = [f64; 2];
    type Action = usize;
    type Observation = f64;
    fn discount(&self) -> f64 {
        0.9
    }
    fn is_terminal(&self, _: &[f64; 2]) -> bool {
        false
    }
    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> [f64; 2] {
        [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)]
    }
    fn actions(&self) -> Actions<'_, usize> {
        Actions::Finite(&[0])
    }
    fn transition<R: Rng + ?Sized>(&self, s: &[f64; 2], _: &usize, rng: &mut R) -> [f64; 2] {
        let (wx, wy): (f64, f64) = (rng.sample(StandardNormal), rng.sample(StandardNormal));
        [s[0] + 0.3 * wx, s[1] + self.drift + 0.3 * wy]
    }
    fn observation<R: Rng + ?Sized>(
        &self,
        _: &[f64; 2],
        _: &usize,
        sp: &[f64; 2],
        rng: &mut R,
    ) -> f64 {
        let v: f64 = rng.sample(StandardNormal);
        sp[0] + 0.5 * v
    }
    fn reward(&self, _: &[f64; 2], _: &usize, _: &[f64; 2]) -> f64 {
        0.0
    }
}

impl ObservationModel for TwoWalks {
    fn observation_log_likelihood(&self, _: &[f64; 2], _: &usize, sp: &[f64; 2], o: &f64) -> f64 {
        let z = (o - sp[0]) / 0.5;
        -0.5 * z * z
    }
}

fn final_probs(crn: bool) -> Vec<f64> {
    let models = vec![
        TwoWalks { drift: 0.0 },
        TwoWalks { drift: 0.5 },
        TwoWalks { drift: -0.5 },
    ];
    let rule = DecisionRule::new(0.2, 10).unwrap();
    let reward = HypothesisReward::new(HypothesisRewardKind::None, 0.0, rule).unwrap();
    let config = ParticleFilterConfig {
        particles: 100,
        resample_threshold: 0.5,
    };
    let m = mm_pf(models.clone(), config, vec![0.5, 0.3, 0.2], reward)
        .unwrap()
        .with_common_random_numbers(crn);
    let mut rng = rng_from_seed(11);
    let mut s = models[1].initial_state(&mut rng);
    let mut b = m.initial_belief(&mut rng).unwrap();
    for _ in 0..30 {
        let step = models[1].step(&s, &0, &mut rng);
        b = m.update(&b, &0, &step.observation, &mut rng).unwrap().0;
        s = step.next_state;
    }
    b.hypothesis_probs()
}

#[test]
fn common_random_numbers_remove_drift_from_uninformative_observations() {
    let prior = [0.5, 0.3, 0.2];
    let with = final_probs(true);
    for (p, q) in with.iter().zip(prior) {
        assert!(
            (p - q).abs() < 1e-12,
            "with common random numbers: {with:?}"
        );
    }
    let without = final_probs(false);
    let moved = without
        .iter()
        .zip(prior)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max);
    assert!(
        moved > 0.01,
        "independent filters should drift: {without:?}"
    );
}
