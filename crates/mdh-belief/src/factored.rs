//! The factored particle filter: one SIR particle set per independent factor of the state.
//!
//! For a [`FactoredPomdp`] (independent factors, a likelihood that is a sum of per-factor terms)
//! the exact posterior is a product over factors, so each factor can be filtered on its own. A
//! joint particle filter represents the same posterior with one particle set over the whole
//! state; then evidence about one factor resamples the particles of every factor, and a factor
//! that is rarely observed loses its diversity to the others' evidence (sample impoverishment).
//! The factored filter avoids that: an update runs the shared SIR step (see the `particle`
//! module) once per factor with that factor's transition and likelihood term, and a factor whose
//! term is 0 keeps its weights (it is never resampled by another factor's evidence).
//!
//! Particles are propagated in batches of 32 (then 8, then one) through
//! [`FactoredPomdp::factor_transitions`], so that a problem can integrate several particles in
//! lock-step (one factor's integration is a serial dependency chain, which a joint state of
//! several factors interleaves for free).
//!
//! `ln p(o | b, a)` is the sum of the factors' SIR estimates, which is exact for a product
//! posterior; the expected reward is the sum of the factors' terms
//! ([`FactoredPomdp::factor_reward`]). [`Updater::expectation`] of a general function of the
//! joint state is exact by enumerating the product of the factors' particles (cost `n^K`);
//! [`FactoredBelief::sum_expectation`] is the `O(n K)` exact answer for sums of per-factor terms.

use crate::particle::{
    BatchStep, ParticleBelief, ParticleFilterConfig, Propagated, propagate, select_ancestors,
};
use mdh_core::{
    ActionOf, Error, FactoredPomdp, ObservationOf, ReduceBelief, Result, StateOf, Update, Updater,
};
use rand::Rng;

/// A factored particle belief: one weighted particle set per factor of the state.
#[derive(Debug, Clone, PartialEq)]
pub struct FactoredBelief<F> {
    factors: Vec<ParticleBelief<F>>,
}

impl<F> FactoredBelief<F> {
    /// A belief from one particle set per factor (in factor order).
    pub fn new(factors: Vec<ParticleBelief<F>>) -> Self {
        Self { factors }
    }

    /// The particle sets, one per factor.
    pub fn factors(&self) -> &[ParticleBelief<F>] {
        &self.factors
    }

    /// `E[sum_k f(k, s_k)] = sum_k E_{b_k}[f(k, s_k)]`: the exact expectation of a sum of
    /// per-factor terms under the product belief, by linearity, in `O(n K)` calls of `f`. (A
    /// general function of several factors needs the product enumeration of
    /// [`FactoredParticleFilter`]'s [`Updater::expectation`].)
    pub fn sum_expectation<G: FnMut(usize, &F) -> f64>(&self, mut f: G) -> f64 {
        self.factors
            .iter()
            .enumerate()
            .map(|(k, p)| p.expectation(|s| f(k, s)))
            .sum()
    }
}

/// [`FactoredPomdp::factor_transitions`] of factor `k` with action `a`, scored against
/// observation `o` with factor `k`'s likelihood and reward terms, for [`propagate`].
struct FactorTransitions<'a, P: FactoredPomdp>(&'a P, usize, &'a P::Action, &'a P::Observation);

impl<P: FactoredPomdp, R: Rng + ?Sized> BatchStep<P::Factor, R> for FactorTransitions<'_, P> {
    #[inline]
    fn many<const B: usize>(&mut self, s: [&P::Factor; B], rng: &mut R) -> [P::Factor; B] {
        self.0.factor_transitions(self.1, s, self.2, rng)
    }

    #[inline]
    fn scores<const B: usize>(
        &self,
        s: [&P::Factor; B],
        next: &[P::Factor; B],
    ) -> ([f64; B], [f64; B]) {
        let Self(m, k, a, o) = *self;
        let ll = m.factor_log_likelihoods(k, s, a, next, o);
        (
            ll,
            std::array::from_fn(|i| m.factor_reward(k, s[i], a, &next[i])),
        )
    }
}

/// The largest number of joint states (combinations of one positive-weight particle per factor)
/// that [`FactoredParticleFilter`]'s exact [`Updater::expectation`] enumerates, `2^24`; beyond it
/// the expectation panics rather than run for hours.
pub const MAX_PRODUCT_STATES: usize = 1 << 24;

/// A particle filter with one SIR particle set per factor of a [`FactoredPomdp`] (see the module
/// documentation). `config.particles` is the number of particles *per factor*.
///
/// # Example: two random walks, only the first one observed
///
/// ```
/// use mdh_belief::prelude::*;
///
/// /// Two independent walks `x_k' = x_k + N(0, 0.1)`; action `a` observes `x_a' + N(0, 1)`.
/// #[derive(Debug, Clone)]
/// struct Walks;
///
/// impl Pomdp for Walks {
///     type State = [f64; 2];
///     type Action = usize;
///     type Observation = f64;
///     fn discount(&self) -> f64 { 0.9 }
///     fn is_terminal(&self, _: &[f64; 2]) -> bool { false }
///     fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> [f64; 2] {
///         [rng.sample(StandardNormal), rng.sample(StandardNormal)]
///     }
///     fn actions(&self) -> Actions<'_, usize> { Actions::Finite(&[0, 1]) }
///     fn transition<R: Rng + ?Sized>(&self, s: &[f64; 2], a: &usize, rng: &mut R) -> [f64; 2] {
///         [self.factor_transition(0, &s[0], a, rng), self.factor_transition(1, &s[1], a, rng)]
///     }
///     fn observation<R: Rng + ?Sized>(&self, _: &[f64; 2], a: &usize, sp: &[f64; 2], rng: &mut R)
///         -> f64 {
///         sp[*a] + rng.sample::<f64, _>(StandardNormal)
///     }
///     fn reward(&self, _: &[f64; 2], _: &usize, _: &[f64; 2]) -> f64 { 0.0 }
/// }
///
/// impl FactoredPomdp for Walks {
///     type Factor = f64;
///     fn factor_count(&self) -> usize { 2 }
///     fn initial_factor<R: Rng + ?Sized>(&self, _: usize, rng: &mut R) -> f64 {
///         rng.sample(StandardNormal)
///     }
///     fn factor_transition<R: Rng + ?Sized>(&self, _: usize, x: &f64, _: &usize, rng: &mut R)
///         -> f64 {
///         x + 0.1f64.sqrt() * rng.sample::<f64, _>(StandardNormal)
///     }
///     fn factor_log_likelihood(&self, k: usize, _: &f64, a: &usize, x: &f64, o: &f64) -> f64 {
///         if k == *a { -0.5 * (o - x).powi(2) } else { 0.0 } // exactly 0: says nothing
///     }
///     fn factor_reward(&self, _: usize, _: &f64, _: &usize, _: &f64) -> f64 { 0.0 }
///     fn factor_is_terminal(&self, _: usize, _: &f64) -> bool { false }
///     fn compose<F: FnMut(usize) -> f64>(&self, part: F) -> [f64; 2] { std::array::from_fn(part) }
/// }
///
/// let pf = FactoredParticleFilter::new(Walks, ParticleFilterConfig::default())?;
/// let mut rng = rng_from_seed(4);
/// let mut b = pf.initial_belief(&mut rng)?;
/// for _ in 0..10 {
///     b = pf.update(&b, &0, &1.5, &mut rng)?.belief;
/// }
/// // Factor 0 was weighted (and resampled); factor 1 was never touched by factor 0's evidence.
/// let n = b.factors()[1].len() as f64;
/// assert!(b.factors()[0].effective_sample_size() < n);
/// assert!((b.factors()[1].effective_sample_size() - n).abs() < 1e-9); // still uniform
/// # Ok::<(), mdh_core::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct FactoredParticleFilter<P> {
    model: P,
    config: ParticleFilterConfig,
}

impl<P: FactoredPomdp> FactoredParticleFilter<P> {
    /// A filter for `model`; fails with [`Error::InvalidParameter`] naming `particles` or
    /// `resample_threshold` when the configuration is out of range, or `factor_count` when the
    /// model has no factor.
    pub fn new(model: P, config: ParticleFilterConfig) -> Result<Self> {
        config.validate()?;
        if model.factor_count() == 0 {
            return Err(Error::invalid(
                "factor_count",
                0,
                "a factored model needs at least one factor",
            ));
        }
        Ok(Self { model, config })
    }

    /// The configuration.
    pub fn config(&self) -> &ParticleFilterConfig {
        &self.config
    }

    fn check(&self, b: &FactoredBelief<P::Factor>) -> Result<()> {
        let k = self.model.factor_count();
        if b.factors.len() != k {
            return Err(Error::invalid(
                "belief",
                b.factors.len(),
                format!("a factored belief of this model needs one particle set per factor ({k})"),
            ));
        }
        Ok(())
    }
}

impl<P: FactoredPomdp> ReduceBelief for FactoredParticleFilter<P> {
    /// Every factor reduced by [`ParticleBelief::at_most`]`(n)`.
    fn reduce(&self, b: &Self::Belief, n: usize) -> Self::Belief {
        FactoredBelief::new(b.factors.iter().map(|p| p.at_most(n)).collect())
    }
}

impl<P: FactoredPomdp> Updater for FactoredParticleFilter<P> {
    type Model = P;
    type Belief = FactoredBelief<P::Factor>;

    fn model(&self) -> &P {
        &self.model
    }

    /// `particles` draws of [`FactoredPomdp::initial_factor`] per factor, equally weighted.
    fn initial_belief<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Self::Belief> {
        let m = &self.model;
        let factors = (0..m.factor_count())
            .map(|k| {
                let states = (0..self.config.particles)
                    .map(|_| m.initial_factor(k, rng))
                    .collect();
                ParticleBelief::uniform(states)
            })
            .collect();
        Ok(FactoredBelief { factors })
    }

    fn update<R: Rng + ?Sized>(
        &self,
        b: &Self::Belief,
        a: &ActionOf<Self>,
        o: &ObservationOf<Self>,
        rng: &mut R,
    ) -> Result<Update<Self::Belief>> {
        self.check(b)?;
        let m = &self.model;
        let mut factors = Vec::with_capacity(b.factors.len());
        let mut log_marginal_likelihood = 0.0;
        let mut expected_reward = 0.0;
        let mut recovery = None;
        let mut ancestors = Vec::new();
        for (k, bk) in b.factors.iter().enumerate() {
            let resampled = select_ancestors(&self.config, bk, rng, &mut ancestors)?;
            let mut out = Propagated::new(bk.len(), resampled);
            propagate(bk, &ancestors, rng, &mut out, FactorTransitions(m, k, a, o));
            let up = out.finish(bk)?;
            log_marginal_likelihood += up.log_marginal_likelihood;
            expected_reward += up.expected_reward;
            recovery = recovery.or(up.recovery);
            factors.push(up.belief);
        }
        Ok(Update {
            belief: FactoredBelief { factors },
            log_marginal_likelihood,
            expected_reward,
            recovery,
        })
    }

    /// One particle of every factor, each drawn with its own weights (the factors are
    /// independent), composed into a joint state; an empty factor set draws from the initial
    /// distribution.
    fn sample_state<R: Rng + ?Sized>(&self, b: &Self::Belief, rng: &mut R) -> StateOf<Self> {
        let m = &self.model;
        m.compose(|k| match b.factors.get(k).and_then(|f| f.sample(rng)) {
            Some(s) => s.clone(),
            None => m.initial_factor(k, rng),
        })
    }

    /// The exact `E[f(s)]` under the product belief `b(s) = prod_k b_k(s_k)`: `f` summed over
    /// every joint state made of one particle per factor, weighted by the product of the
    /// particles' weights (particles of weight 0 are skipped). Exact for any `f`, at the cost of
    /// one call of `f` per joint state, `prod_k n_k` of them (`n^K`, e.g. `250^3 ~ 1.6e7` for
    /// three objects of 250 particles); 0 when a factor has no particle.
    ///
    /// There is no cheaper exact answer for a general function of several factors: pairing the
    /// factors' particles instead (the `j`-th of each) costs `O(n K)` but correlates the factors,
    /// which are independent (two factors with particles `{0, 1}` and `f = x0 x1`: 0.5 instead
    /// of 0.25). For a sum of per-factor terms use [`FactoredBelief::sum_expectation`] (exact,
    /// `O(n K)`); for a Monte Carlo estimate of anything else, average `f` over
    /// [`sample_state`](Updater::sample_state) draws.
    ///
    /// # Panics
    ///
    /// When the product has more than [`MAX_PRODUCT_STATES`] joint states of positive weight (the
    /// enumeration would not finish in reasonable time); use one of the alternatives above.
    fn expectation<G: FnMut(&StateOf<Self>) -> f64>(&self, b: &Self::Belief, mut f: G) -> f64 {
        // The positive-weight particles of each factor, as (index, weight).
        let support: Vec<Vec<(usize, f64)>> = b
            .factors
            .iter()
            .map(|p| {
                p.weights()
                    .iter()
                    .enumerate()
                    .filter(|(_, w)| **w > 0.0)
                    .map(|(j, w)| (j, *w))
                    .collect()
            })
            .collect();
        if support.is_empty() || support.iter().any(Vec::is_empty) {
            return 0.0;
        }
        let count = support
            .iter()
            .try_fold(1usize, |acc, s| acc.checked_mul(s.len()))
            .filter(|&c| c <= MAX_PRODUCT_STATES);
        assert!(
            count.is_some(),
            "FactoredParticleFilter::expectation would enumerate more than {MAX_PRODUCT_STATES} \
             joint states (particles per factor: {:?}); use FactoredBelief::sum_expectation for a \
             sum of per-factor terms, or average over sample_state draws",
            support.iter().map(Vec::len).collect::<Vec<_>>()
        );
        // An odometer over the joint states, the last factor turning fastest.
        let mut digit = vec![0usize; support.len()];
        let mut acc = 0.0;
        loop {
            let mut w = 1.0;
            for (d, s) in digit.iter().zip(&support) {
                w *= s[*d].1;
            }
            let s = self
                .model
                .compose(|k| b.factors[k].particles()[support[k][digit[k]].0].clone());
            acc += w * f(&s);
            let mut k = digit.len();
            loop {
                if k == 0 {
                    return acc;
                }
                k -= 1;
                digit[k] += 1;
                if digit[k] < support[k].len() {
                    break;
                }
                digit[k] = 0;
            }
        }
    }

    /// Terminal when, for some factor `k`, at least half of its mass is on values that
    /// [`FactoredPomdp::factor_is_terminal`] marks terminal.
    fn is_terminal(&self, b: &Self::Belief) -> bool {
        let m = &self.model;
        b.factors
            .iter()
            .enumerate()
            .any(|(k, p)| p.at_least_half(|s| m.factor_is_terminal(k, s)))
    }
}
