//! The factored particle filter against exact answers: two independent scalar random walks, one
//! of which the action observes, so the exact posterior is one scalar Kalman filter per factor.

use mdh_belief::{
    FactoredBelief, FactoredParticleFilter, MAX_PRODUCT_STATES, ParticleBelief,
    ParticleFilterConfig, mm_factored_pf,
};
use mdh_core::{
    Actions, DecisionRule, Error, FactoredPomdp, HypothesisReward, HypothesisRewardKind, Pomdp,
    Updater, derive_seed, rng_from_seed,
};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;

/// Number of factors.
const K: usize = 2;
static ACTIONS: [usize; K] = [0, 1];

/// `x_k' = x_k + N(0, q_k)`, `x_k(0) ~ N(0, 1)`; action `a` observes `o = x'_a + N(0, r)`;
/// reward `x_a` (so the expected reward is the prior mean of the observed factor).
#[derive(Debug, Clone)]
struct Walks {
    q: [f64; K],
    r: f64,
}

impl Walks {
    fn ll(&self, x: f64, o: f64) -> f64 {
        let e = o - x;
        -0.5 * e * e / self.r - 0.5 * (2.0 * std::f64::consts::PI * self.r).ln()
    }
}

impl Pomdp for Walks {
    type State = [f64; K];
    type Action = usize;
    type Observation = f64;
    fn discount(&self) -> f64 {
        0.9
    }
    fn is_terminal(&self, _s: &[f64; K]) -> bool {
        false
    }
    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> [f64; K] {
        std::array::from_fn(|k| self.initial_factor(k, rng))
    }
    fn actions(&self) -> Actions<'_, usize> {
        Actions::Finite(&ACTIONS)
    }
    fn transition<R: Rng + ?Sized>(&self, s: &[f64; K], a: &usize, rng: &mut R) -> [f64; K] {
        std::array::from_fn(|k| self.factor_transition(k, &s[k], a, rng))
    }
    fn observation<R: Rng + ?Sized>(
        &self,
        _s: &[f64; K],
        a: &usize,
        next: &[f64; K],
        rng: &mut R,
    ) -> f64 {
        let z: f64 = rng.sample(StandardNormal);
        next[*a] + self.r.sqrt() * z
    }
    fn reward(&self, s: &[f64; K], a: &usize, _next: &[f64; K]) -> f64 {
        s[*a]
    }
}

impl FactoredPomdp for Walks {
    type Factor = f64;
    fn factor_count(&self) -> usize {
        K
    }
    fn initial_factor<R: Rng + ?Sized>(&self, _k: usize, rng: &mut R) -> f64 {
        rng.sample(StandardNormal)
    }
    fn factor_transition<R: Rng + ?Sized>(
        &self,
        k: usize,
        s_k: &f64,
        _a: &usize,
        rng: &mut R,
    ) -> f64 {
        let z: f64 = rng.sample(StandardNormal);
        s_k + self.q[k].sqrt() * z
    }
    fn factor_log_likelihood(&self, k: usize, _s: &f64, a: &usize, next: &f64, o: &f64) -> f64 {
        if *a == k { self.ll(*next, *o) } else { 0.0 }
    }
    fn factor_reward(&self, k: usize, s: &f64, a: &usize, _next: &f64) -> f64 {
        if *a == k { *s } else { 0.0 }
    }
    fn factor_is_terminal(&self, _k: usize, _s: &f64) -> bool {
        false
    }
    fn compose<F: FnMut(usize) -> f64>(&self, part: F) -> [f64; K] {
        std::array::from_fn(part)
    }
}

/// The exact answer: one scalar Kalman filter per factor; `step` returns `ln p(o | a)`.
#[derive(Debug, Clone, Copy)]
struct Kalman {
    mean: [f64; K],
    var: [f64; K],
}

impl Kalman {
    fn step(&mut self, m: &Walks, a: usize, o: f64) -> f64 {
        for k in 0..K {
            self.var[k] += m.q[k];
        }
        let s = self.var[a] + m.r;
        let e = o - self.mean[a];
        let gain = self.var[a] / s;
        self.mean[a] += gain * e;
        self.var[a] *= 1.0 - gain;
        -0.5 * e * e / s - 0.5 * (2.0 * std::f64::consts::PI * s).ln()
    }
}

fn model() -> Walks {
    Walks {
        q: [0.05, 0.2],
        r: 0.25,
    }
}

/// Looks at factor 0 for 8 steps, then at factor 1 for 4, then at factor 0 again for 4.
fn action(t: usize) -> usize {
    usize::from((8..12).contains(&t))
}

#[test]
fn factored_filter_matches_per_factor_kalman_filters() {
    let m = model();
    let cfg = ParticleFilterConfig {
        particles: 2000,
        resample_threshold: 0.5,
    };
    let pf = FactoredParticleFilter::new(m.clone(), cfg).unwrap();
    let seeds = 20;
    let steps = 16;
    // Per step: the sums over seeds of the errors (PF - exact) of ln p(o), and of each factor's
    // posterior mean in units of the exact posterior standard deviation.
    let mut ll_err = vec![0.0; steps];
    let mut mean_err = vec![[0.0; K]; steps];
    let mut var_ratio = vec![[0.0; K]; steps];
    for seed in 0..seeds {
        let mut rng = rng_from_seed(derive_seed(11, &[seed]));
        let mut truth = m.initial_state(&mut rng);
        let mut b = pf.initial_belief(&mut rng).unwrap();
        let mut kf = Kalman {
            mean: [0.0; K],
            var: [1.0; K],
        };
        for t in 0..steps {
            let a = action(t);
            let tr = m.step(&truth, &a, &mut rng);
            let exact_ll = kf.step(&m, a, tr.observation);
            let up = pf.update(&b, &a, &tr.observation, &mut rng).unwrap();
            assert!(up.recovery.is_none());
            ll_err[t] += up.log_marginal_likelihood - exact_ll;
            b = up.belief;
            for (k, f) in b.factors().iter().enumerate() {
                let sum: f64 = f.weights().iter().sum();
                assert!(
                    (sum - 1.0).abs() < 1e-12,
                    "weights of factor {k} sum to {sum}"
                );
                let (mean, var) = f.mean_and_covariance(|x| nalgebra::Vector1::new(*x));
                mean_err[t][k] += (mean[0] - kf.mean[k]) / kf.var[k].sqrt();
                var_ratio[t][k] += var[(0, 0)] / kf.var[k];
            }
            truth = tr.next_state;
        }
    }
    let n = seeds as f64;
    for t in 0..steps {
        // With 2000 particles the SIR estimate of ln p(o) is within a few hundredths of the exact
        // value; its seed average must be within 0.02.
        assert!(
            (ll_err[t] / n).abs() < 0.02,
            "step {t}: mean ln p(o) error {}",
            ll_err[t] / n
        );
        for k in 0..K {
            // A posterior mean from an effective sample of >= 1000 particles has a standard error
            // of about 0.03 exact standard deviations; averaged over 20 seeds about 0.007.
            assert!(
                (mean_err[t][k] / n).abs() < 0.05,
                "step {t} factor {k}: mean error {} sd",
                mean_err[t][k] / n
            );
            assert!(
                (var_ratio[t][k] / n - 1.0).abs() < 0.1,
                "step {t} factor {k}: variance ratio {}",
                var_ratio[t][k] / n
            );
        }
    }
}

#[test]
fn evidence_about_one_factor_never_reweights_another() {
    let m = model();
    let cfg = ParticleFilterConfig {
        particles: 300,
        resample_threshold: 1.0,
    };
    let pf = FactoredParticleFilter::new(m.clone(), cfg).unwrap();
    let mut rng = rng_from_seed(5);
    let mut b = pf.initial_belief(&mut rng).unwrap();
    let mut truth = m.initial_state(&mut rng);
    for _ in 0..10 {
        let before: Vec<f64> = b.factors()[1].particles().to_vec();
        let tr = m.step(&truth, &0, &mut rng);
        let up = pf.update(&b, &0, &tr.observation, &mut rng).unwrap();
        let f1 = &up.belief.factors()[1];
        // Factor 1 keeps equal weights and its full effective sample size even though the
        // filter resamples at every update: only factor 0 was reweighted.
        assert!(
            f1.weights()
                .iter()
                .all(|&w| (w - 1.0 / 300.0).abs() < 1e-15)
        );
        assert!((f1.effective_sample_size() - 300.0).abs() < 1e-9);
        assert!(up.belief.factors()[0].effective_sample_size() < 300.0);
        // And its particles are the previous ones moved by the dynamics, not resampled
        // ancestors: the sample variance of the increments is q_1 (chi-square bound, 300 draws).
        let inc: Vec<f64> = f1
            .particles()
            .iter()
            .zip(&before)
            .map(|(a, b)| a - b)
            .collect();
        let var = inc.iter().map(|d| d * d).sum::<f64>() / inc.len() as f64;
        assert!((var / m.q[1] - 1.0).abs() < 0.3, "increment variance {var}");
        b = up.belief;
        truth = tr.next_state;
    }
}

#[test]
fn the_marginal_likelihood_is_the_observed_factors() {
    // A factor the observation says nothing about contributes exactly ln 1 = 0: two filters that
    // differ only in the unobserved factor's noise report the same ln p(o) on the same numbers.
    let a = Walks {
        q: [0.05, 0.2],
        r: 0.25,
    };
    let b = Walks {
        q: [0.05, 3.0],
        r: 0.25,
    };
    let cfg = ParticleFilterConfig {
        particles: 200,
        resample_threshold: 0.5,
    };
    let (fa, fb) = (
        FactoredParticleFilter::new(a.clone(), cfg).unwrap(),
        FactoredParticleFilter::new(b, cfg).unwrap(),
    );
    let b0 = fa.initial_belief(&mut rng_from_seed(1)).unwrap();
    let (mut ba, mut bb) = (b0.clone(), b0);
    let mut truth = a.initial_state(&mut rng_from_seed(2));
    let mut rng = rng_from_seed(3);
    for t in 0..12 {
        let tr = a.step(&truth, &0, &mut rng);
        let ua = fa
            .update(&ba, &0, &tr.observation, &mut rng_from_seed(t))
            .unwrap();
        let ub = fb
            .update(&bb, &0, &tr.observation, &mut rng_from_seed(t))
            .unwrap();
        assert_eq!(
            ua.log_marginal_likelihood, ub.log_marginal_likelihood,
            "step {t}"
        );
        assert_eq!(ua.expected_reward, ub.expected_reward, "step {t}");
        assert_eq!(ua.belief.factors()[0], ub.belief.factors()[0]);
        ba = ua.belief;
        bb = ub.belief;
        truth = tr.next_state;
    }
}

#[test]
fn sampling_and_expectation_follow_the_factors() {
    let m = model();
    let cfg = ParticleFilterConfig {
        particles: 400,
        resample_threshold: 0.5,
    };
    let pf = FactoredParticleFilter::new(m, cfg).unwrap();
    let mut rng = rng_from_seed(9);
    let b = pf.initial_belief(&mut rng).unwrap();
    // With equal weights the expectation of a one-factor function is that factor's sample mean,
    // exactly (up to rounding).
    for k in 0..K {
        let mean = b.factors()[k].particles().iter().sum::<f64>() / 400.0;
        let e = pf.expectation(&b, |s| s[k]);
        assert!((e - mean).abs() < 1e-12, "factor {k}: {e} vs {mean}");
    }
    // The product of the two independent factors has mean ~0 and E[x0^2 x1^2] ~ 1.
    let prod = pf.expectation(&b, |s| s[0] * s[0] * s[1] * s[1]);
    assert!((prod - 1.0).abs() < 0.3, "E[x0^2 x1^2] = {prod}");
    // Draws take each coordinate from its own factor's particles.
    for _ in 0..50 {
        let s = pf.sample_state(&b, &mut rng);
        for (f, x) in b.factors().iter().zip(&s) {
            assert!(f.particles().contains(x));
        }
    }
    assert!(!pf.is_terminal(&b));
}

#[test]
fn expectation_is_the_product_expectation() {
    let pf = FactoredParticleFilter::new(model(), ParticleFilterConfig::default()).unwrap();
    // Two independent factors, each {0, 1} equally weighted: E[x0 x1] = E[x0] E[x1] = 1/4.
    // (Pairing the factors' j-th systematic draws gives (0, 0) and (1, 1), so 1/2.)
    let coin = ParticleBelief::uniform(vec![0.0, 1.0]);
    let b = FactoredBelief::new(vec![coin.clone(), coin]);
    assert_eq!(pf.expectation(&b, |s| s[0] * s[1]), 0.25);
    assert_eq!(pf.expectation(&b, |s| (s[0] - s[1]).abs()), 0.5);
    // Unequal weights and sizes, and a zero-weight particle (skipped): x0 in {0, 1} w.p.
    // (1/4, 3/4), x1 in {2, 5, 7} w.p. (1/2, 1/2, 0).
    let b = FactoredBelief::new(vec![
        ParticleBelief::from_weighted(vec![0.0, 1.0], vec![1.0, 3.0]).unwrap(),
        ParticleBelief::from_weighted(vec![2.0, 5.0, 7.0], vec![1.0, 1.0, 0.0]).unwrap(),
    ]);
    assert!((pf.expectation(&b, |s| s[0] * s[1]) - 0.75 * 3.5).abs() < 1e-15);
    let max = 0.25 * (0.5 * 2.0 + 0.5 * 5.0) + 0.75 * (0.5 * 2.0 + 0.5 * 5.0);
    assert!((pf.expectation(&b, |s| s[0].max(s[1])) - max).abs() < 1e-15);
    assert!((pf.expectation(&b, |_| 1.0) - 1.0).abs() < 1e-15);
    // A sum of per-factor terms, exactly and in O(n K): E[x0 + x1^2] = 3/4 + (4 + 25) / 2.
    let e = b.sum_expectation(|k, x| if k == 0 { *x } else { x * x });
    assert!((e - (0.75 + 14.5)).abs() < 1e-15);
    assert!((pf.expectation(&b, |s| s[0] + s[1] * s[1]) - e).abs() < 1e-12);
}

#[test]
#[should_panic(expected = "sum_expectation")]
fn expectation_refuses_a_product_too_large_to_enumerate() {
    let pf = FactoredParticleFilter::new(model(), ParticleFilterConfig::default()).unwrap();
    let n = (MAX_PRODUCT_STATES as f64).sqrt() as usize + 1;
    let many = ParticleBelief::uniform(vec![0.0; n]);
    let b = FactoredBelief::new(vec![many.clone(), many]);
    pf.expectation(&b, |s| s[0] * s[1]);
}

#[test]
fn bad_input_names_its_field() {
    let m = model();
    let e = FactoredParticleFilter::new(
        m.clone(),
        ParticleFilterConfig {
            particles: 0,
            resample_threshold: 0.5,
        },
    )
    .unwrap_err();
    assert!(matches!(e, Error::InvalidParameter { ref field, .. } if field == "particles"));
    let pf = FactoredParticleFilter::new(m, ParticleFilterConfig::default()).unwrap();
    let b = pf.initial_belief(&mut rng_from_seed(1)).unwrap();
    let short = mdh_belief::FactoredBelief::new(b.factors()[..1].to_vec());
    let e = pf
        .update(&short, &0, &0.0, &mut rng_from_seed(2))
        .unwrap_err();
    assert!(matches!(e, Error::InvalidParameter { ref field, .. } if field == "belief"));
}

#[test]
fn hypotheses_over_a_factored_model_sum_to_one() {
    // Two hypotheses that differ in factor 1's noise only; observing factor 0 alone must leave
    // b_H exactly at the prior under common random numbers, and looking at factor 1 moves it.
    let models = vec![
        Walks {
            q: [0.05, 0.01],
            r: 0.25,
        },
        Walks {
            q: [0.05, 1.0],
            r: 0.25,
        },
    ];
    let rule = DecisionRule::new(0.2, 30).unwrap();
    let reward = HypothesisReward::new(HypothesisRewardKind::None, 0.0, rule).unwrap();
    let cfg = ParticleFilterConfig {
        particles: 500,
        resample_threshold: 0.5,
    };
    let mdp = mm_factored_pf(models.clone(), cfg, vec![0.5, 0.5], reward)
        .unwrap()
        .with_common_random_numbers(true);
    let mut rng = rng_from_seed(4);
    let mut b = mdp.initial_belief(&mut rng).unwrap();
    let mut truth = models[1].initial_state(&mut rng);
    for t in 0..20 {
        let a = usize::from(t >= 10);
        let tr = models[1].step(&truth, &a, &mut rng);
        b = mdp.update(&b, &a, &tr.observation, &mut rng).unwrap().0;
        let p = b.hypothesis_probs();
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        if t < 10 {
            assert!(
                p.iter().all(|x| (x - 0.5).abs() < 1e-12),
                "step {t}: factor-0 evidence moved b_H to {p:?}"
            );
        }
        truth = tr.next_state;
    }
    // Ten looks at a factor that moves with sd 1 per step against sd 0.1: the truth (H2) wins.
    assert!(b.hypothesis_probs()[1] > 0.99, "{:?}", b.hypothesis_probs());
}
