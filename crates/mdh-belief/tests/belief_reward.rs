//! The belief's base reward `E_{s ~ b}[R(s, a)]` when the realised reward depends on the
//! observation: a static target of type 0 or 1 is detected with probability `p[s]` and pays
//! `v[s]` only when detected. Scoring every particle with the realised observation (the old
//! default of `Pomdp::belief_reward`) credits each type with `v[s]` after a detection; the belief
//! reward is `sum_s b(s) p[s] v[s]`.

use mdh_belief::{ParticleBelief, ParticleFilter, ParticleFilterConfig};
use mdh_core::{Actions, ObservationModel, Pomdp, Updater, rng_from_seed};
use rand::{Rng, RngExt};

/// Detection probability of each type.
const P_DETECT: [f64; 2] = [0.2, 0.9];
/// Value of detecting each type.
const VALUE: [f64; 2] = [1.0, 3.0];

/// The state is the target's type (it never changes); the observation is "detected".
#[derive(Debug, Clone)]
struct Detect;

impl Pomdp for Detect {
    type State = usize;
    type Action = ();
    type Observation = bool;
    fn discount(&self) -> f64 {
        0.9
    }
    fn is_terminal(&self, _: &usize) -> bool {
        false
    }
    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> usize {
        rng.random_range(0..2)
    }
    fn actions(&self) -> Actions<'_, ()> {
        Actions::Finite(&[()])
    }
    fn transition<R: Rng + ?Sized>(&self, s: &usize, _: &(), _: &mut R) -> usize {
        *s
    }
    fn observation<R: Rng + ?Sized>(&self, _: &usize, _: &(), sp: &usize, rng: &mut R) -> bool {
        rng.random::<f64>() < P_DETECT[*sp]
    }
    /// `E[detected * v[s] | s] = p[s] v[s]`.
    fn reward(&self, s: &usize, _: &(), _: &usize) -> f64 {
        P_DETECT[*s] * VALUE[*s]
    }
    /// `detected * v[s]`.
    fn sampled_reward(&self, s: &usize, _: &(), _: &usize, o: &bool) -> f64 {
        if *o { VALUE[*s] } else { 0.0 }
    }
}

impl ObservationModel for Detect {
    fn observation_log_likelihood(&self, _: &usize, _: &(), sp: &usize, o: &bool) -> f64 {
        let p = P_DETECT[*sp];
        if *o { p.ln() } else { (1.0 - p).ln() }
    }
}

#[test]
fn belief_reward_averages_the_observation_out() {
    // b = (1/4, 3/4) over the types, as weighted particles; never resample, so the update's
    // expected reward is over exactly these particles with these weights.
    let b = ParticleBelief::from_weighted(vec![0, 1], vec![0.25, 0.75]).unwrap();
    let pf = ParticleFilter::new(
        Detect,
        ParticleFilterConfig {
            particles: 2,
            resample_threshold: 0.0,
        },
    )
    .unwrap();
    // The analytic belief reward E_{s ~ b}[R(s, a)] = sum_s b(s) p[s] v[s].
    let exact = 0.25 * 0.2 * 1.0 + 0.75 * 0.9 * 3.0; // 2.075
    for o in [true, false] {
        let up = pf.update(&b, &(), &o, &mut rng_from_seed(1)).unwrap();
        assert!(
            (up.expected_reward - exact).abs() < 1e-12,
            "o = {o}: expected reward {} vs E_b[R] = {exact}",
            up.expected_reward
        );
        // What scoring each particle with the realised observation (the old default) gives:
        // 2.5 after a detection, 0 after a miss; both differ from E_b[R].
        let realised: f64 = [(0, 0.25), (1, 0.75)]
            .iter()
            .map(|&(s, w)| w * Detect.sampled_reward(&s, &(), &s, &o))
            .sum();
        assert_eq!(realised, if o { 2.5 } else { 0.0 });
        assert!((realised - exact).abs() > 0.4);
    }
    // `step` still pays the realised reward: v[s] or 0, with mean p[s] v[s].
    let mut rng = rng_from_seed(2);
    let n = 20_000;
    let mut total = 0.0;
    for _ in 0..n {
        let t = Detect.step(&1, &(), &mut rng);
        assert_eq!(t.reward, if t.observation { 3.0 } else { 0.0 });
        total += t.reward;
    }
    let se = 3.0 * (0.9f64 * 0.1 / n as f64).sqrt();
    assert!((total / n as f64 - 0.9 * 3.0).abs() < 5.0 * se);
}
