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
//! Particles are propagated in batches of eight through
//! [`FactoredPomdp::factor_transitions`], so that a problem can integrate several particles in
//! lock-step (one factor's integration is a serial dependency chain, which a joint state of
//! several factors interleaves for free).
//!
//! `ln p(o | b, a)` is the sum of the factors' SIR estimates, which is exact for a product
//! posterior; the expected reward is the sum of the factors' terms.

use crate::particle::{
    ParticleBelief, ParticleFilterConfig, Propagated, propagate, select_ancestors,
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
}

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
///     fn reward(&self, _: &[f64; 2], _: &usize, _: &[f64; 2], _: &f64) -> f64 { 0.0 }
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
///     fn factor_belief_reward(&self, _: usize, _: &f64, _: &usize, _: &f64, _: &f64) -> f64 {
///         0.0
///     }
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
    /// Every factor with more than `n` particles reduced by [`ParticleBelief::systematic`].
    fn reduce(&self, b: &Self::Belief, n: usize) -> Self::Belief {
        FactoredBelief::new(
            b.factors
                .iter()
                .map(|p| {
                    if p.len() <= n {
                        p.clone()
                    } else {
                        p.systematic(n)
                    }
                })
                .collect(),
        )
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
            propagate(
                bk,
                &ancestors,
                rng,
                &mut out,
                |prior, rng| m.factor_transitions(k, prior, a, rng),
                |s, rng| m.factor_transition(k, s, a, rng),
                |s, sp| {
                    (
                        m.factor_log_likelihood(k, s, a, sp, o),
                        m.factor_belief_reward(k, s, a, sp, o),
                    )
                },
            );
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

    /// A deterministic `O(n K)` estimate of `E[f(s)]` under the product belief: every factor is
    /// resampled systematically with the fixed offset 1/2 to `n` (the largest particle count)
    /// equally weighted draws, and the `j`-th draws of all factors form the `j`-th joint state.
    /// Exact for a function of a single factor whose particles all have weight `1/n`.
    fn expectation<G: FnMut(&StateOf<Self>) -> f64>(&self, b: &Self::Belief, mut f: G) -> f64 {
        let n = b.factors.iter().map(|p| p.len()).max().unwrap_or(0);
        if n == 0 || b.factors.iter().any(|p| p.is_empty()) {
            return 0.0;
        }
        let mut cursor = vec![0usize; b.factors.len()];
        let mut acc = 0.0;
        for j in 0..n {
            let u = (0.5 + j as f64) / n as f64;
            for (c, p) in cursor.iter_mut().zip(&b.factors) {
                let cum = p.cumulative();
                while *c + 1 < p.len() && cum[*c] <= u {
                    *c += 1;
                }
            }
            let s = self
                .model
                .compose(|k| b.factors[k].particles()[cursor[k]].clone());
            acc += f(&s);
        }
        acc / n as f64
    }

    /// Terminal when, for some factor `k`, at least half of its mass is on values that
    /// [`FactoredPomdp::factor_is_terminal`] marks terminal.
    fn is_terminal(&self, b: &Self::Belief) -> bool {
        let m = &self.model;
        b.factors.iter().enumerate().any(|(k, p)| {
            p.expectation(|s| if m.factor_is_terminal(k, s) { 1.0 } else { 0.0 }) >= 0.5
        })
    }
}
