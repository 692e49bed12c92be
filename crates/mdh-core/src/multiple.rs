//! The multiple-model filter: `n` filters, one per hypothesis, and the hypothesis weights `b_H`.
//!
//! One step (the paper's Algorithm 3 without reward or decision): every conditional belief
//! `b_x[i]` is predicted and corrected by its own filter, and
//! `b_H'[i] ∝ b_H[i] p(o | H_i, b_x[i], a)`, renormalised in log space. The normaliser is the
//! mixture's log marginal likelihood `ln p(o | b, a) = ln sum_i b_H[i] p(o | H_i, b_x[i], a)`,
//! which is what model comparison or a likelihood over a data set needs. No switching between
//! hypotheses (an IMM would mix; this is the static multiple-model estimator).
//!
//! **Degradation, per hypothesis.** A hypothesis whose filter fails (an error, or a NaN log
//! likelihood) or reports [`Recovery::ParticleDepletion`] is *degraded*: a failed one keeps its
//! predicted belief (or, if prediction fails too, its prior belief) and is reported in
//! [`MixtureUpdateInfo::failures`]; a depleted one keeps what its filter returned. Neither can
//! explain `o`, so each is scored by the **degradation rule**:
//!
//! `score_i = min(reported_i, min_j ll_j - DEGRADED_MARGIN)`, with `reported_i` the filter's
//! value ([`DEPLETED_LOG_LIKELIHOOD`] for a failure) and `j` over the hypotheses whose filters
//! explained `o` with a finite `ll_j`.
//!
//! So a degraded hypothesis loses at least a factor `e^DEGRADED_MARGIN` of weight against every
//! hypothesis that explained the observation, whatever their scale (a Gaussian hypothesis facing
//! a `10^6`-sigma outlier scores about `-5e11`, far below the fixed depletion value), while its
//! weight stays finite. When every hypothesis is degraded the reported values are used (equal for
//! depletions, so `b_H` does not move, to rounding); when every filter *fails*, the step returns
//! the first error.

use crate::{Error, Filter, Recovery, Result, rng_from_seed};
use rand::{Rng, RngExt};

/// The log marginal likelihood a particle filter reports after particle depletion, and the value
/// a failed hypothesis starts from in the degradation rule (module documentation): finite, and
/// lower than that of any observation a particle explains to within about 1,400 standard
/// deviations of a Gaussian likelihood.
pub const DEPLETED_LOG_LIKELIHOOD: f64 = -1.0e6;

/// How far (in log likelihood) a degraded hypothesis is put below the worst hypothesis that
/// explained the observation (module documentation).
pub const DEGRADED_MARGIN: f64 = 1.0e3;

/// A mixture belief `(b_H, b_x[1..n], t)`: hypothesis weights and one conditional belief each.
///
/// ```
/// use mdh_core::MixtureBelief;
/// let b = MixtureBelief::new(&[0.25, 0.75], vec!["left", "right"], 0).unwrap();
/// assert!((b.probs()[1] - 0.75).abs() < 1e-15); // exp(ln p), normalised in log space
/// assert_eq!(b.map_hypothesis().0, 1);
/// assert!(MixtureBelief::new(&[0.5, 0.6], vec![(), ()], 0).is_err()); // not a distribution
/// ```
#[derive(Debug, Clone)]
pub struct MixtureBelief<B> {
    /// `ln b_H[i]`, normalised (`logsumexp = 0`), so that a very unlikely hypothesis does not
    /// underflow to exactly zero.
    log_probs: Vec<f64>,
    /// `b_H[i] = exp(log_probs[i])`.
    probs: Vec<f64>,
    /// `b_x[i]`: the belief over the state conditioned on hypothesis `i`.
    beliefs: Vec<B>,
    /// Number of steps applied since the initial belief.
    t: usize,
}

impl<B> MixtureBelief<B> {
    /// A mixture from hypothesis probabilities (validated: non-negative, sum to 1) and one
    /// conditional belief per hypothesis, at step `t`.
    pub fn new(probs: &[f64], beliefs: Vec<B>, t: usize) -> Result<Self> {
        mdh_reward::validate_distribution(probs)?;
        if beliefs.len() != probs.len() {
            return Err(Error::invalid(
                "beliefs",
                beliefs.len(),
                format!(
                    "need one conditional belief per hypothesis ({})",
                    probs.len()
                ),
            ));
        }
        let mut log_probs: Vec<f64> = probs.iter().map(|p| p.ln()).collect();
        mdh_reward::log_normalize(&mut log_probs)?;
        Ok(Self::from_log_probs(log_probs, beliefs, t))
    }

    /// From normalised log probabilities (not checked).
    pub(crate) fn from_log_probs(log_probs: Vec<f64>, beliefs: Vec<B>, t: usize) -> Self {
        let probs = log_probs.iter().map(|l| l.exp()).collect();
        Self {
            log_probs,
            probs,
            beliefs,
            t,
        }
    }

    /// Number of hypotheses `n`.
    pub fn len(&self) -> usize {
        self.beliefs.len()
    }

    /// Always false: a mixture has at least one hypothesis.
    pub fn is_empty(&self) -> bool {
        self.beliefs.is_empty()
    }

    /// The hypothesis probabilities `b_H` (no allocation).
    pub fn probs(&self) -> &[f64] {
        &self.probs
    }

    /// `ln b_H`.
    pub fn log_probs(&self) -> &[f64] {
        &self.log_probs
    }

    /// The conditional beliefs `b_x`.
    pub fn beliefs(&self) -> &[B] {
        &self.beliefs
    }

    /// The step count `t`.
    pub fn t(&self) -> usize {
        self.t
    }

    /// The same `b_H` and step with every conditional belief replaced by `f(i, b_x[i])`.
    pub fn map_beliefs<C>(&self, mut f: impl FnMut(usize, &B) -> C) -> MixtureBelief<C> {
        MixtureBelief {
            log_probs: self.log_probs.clone(),
            probs: self.probs.clone(),
            beliefs: self
                .beliefs
                .iter()
                .enumerate()
                .map(|(i, b)| f(i, b))
                .collect(),
            t: self.t,
        }
    }

    /// The most probable hypothesis and its probability.
    pub fn map_hypothesis(&self) -> (usize, f64) {
        mdh_reward::argmax(&self.probs).unwrap_or((0, 1.0))
    }
}

/// What a multiple-model step reports besides the posterior.
#[derive(Debug, Clone, PartialEq)]
pub struct MixtureUpdateInfo {
    /// The mixture's `ln p(o | b, a) = ln sum_i b_H[i] exp(score_i)` (the normaliser of `b_H`).
    /// `-inf` when no hypothesis could explain `o` (then `b_H` was kept).
    pub log_marginal_likelihood: f64,
    /// `score_i`: each hypothesis' `ln p(o | H_i, b_x[i], a)` as multiplied into `b_H`; the
    /// filter's own value, except for a degraded hypothesis (module documentation).
    pub log_marginal_likelihoods: Vec<f64>,
    /// Recoveries the filters made, by hypothesis.
    pub recoveries: Vec<(usize, Recovery)>,
    /// Hypotheses whose filter failed (by index, with the error) and were degraded.
    pub failures: Vec<(usize, Error)>,
    /// True when no hypothesis could explain the observation: `b_H` was left unchanged instead of
    /// becoming NaN.
    pub hypothesis_probs_kept: bool,
}

/// What one hypothesis' filter returned inside a multiple-model step.
pub(crate) struct HypothesisOutcome<B, X> {
    pub(crate) belief: B,
    /// The filter's log marginal likelihood, `None` when it failed.
    pub(crate) log_likelihood: Option<f64>,
    pub(crate) recovery: Option<Recovery>,
    pub(crate) failure: Option<Error>,
    /// Anything else the caller collects (the MDH-BMDP's expected rewards).
    pub(crate) extra: X,
}

/// A multiple-model filter over `n` filters of one type, one per hypothesis, with a prior over
/// the hypotheses (no reward, no decision rule).
///
/// # Example: which coin?
///
/// Three hypotheses about a coin's bias; each "filter" is exact (no hidden state), so `b_H` and
/// the mixture's log marginal likelihood have closed forms.
///
/// ```
/// use mdh_core::prelude::*;
///
/// struct Coin(f64); // P(heads)
///
/// impl Filter for Coin {
///     type Action = ();
///     type Observation = bool;
///     type Belief = ();
///     fn init<R: Rng + ?Sized>(&self, _: &mut R) -> Result<()> { Ok(()) }
///     fn predict<R: Rng + ?Sized>(&self, _: &(), _: &(), _: &mut R) -> Result<()> { Ok(()) }
///     fn step<R: Rng + ?Sized>(&self, _: &(), _: &(), heads: &bool, _: &mut R)
///         -> Result<FilterStep<()>> {
///         let p = if *heads { self.0 } else { 1.0 - self.0 };
///         Ok(FilterStep { belief: (), log_marginal_likelihood: p.ln(), recovery: None })
///     }
/// }
///
/// let mm = MultipleModel::new(vec![Coin(0.2), Coin(0.5), Coin(0.8)], vec![0.25, 0.5, 0.25])?;
/// let mut rng = rng_from_seed(0);
/// let mut b = mm.init(&mut rng)?;
/// let mut log_evidence = 0.0;
/// for heads in [true, true, false, true] {
///     let (next, info) = mm.step(&b, &(), &heads, &mut rng)?;
///     log_evidence += info.log_marginal_likelihood;
///     b = next;
/// }
/// // Three heads and one tail: b_H[i] ∝ prior_i p_i^3 (1 - p_i).
/// let w: Vec<f64> = [(0.25, 0.2), (0.5, 0.5), (0.25, 0.8)]
///     .iter()
///     .map(|(q, p): &(f64, f64)| q * p.powi(3) * (1.0 - p))
///     .collect();
/// let total: f64 = w.iter().sum();
/// for (p, wi) in b.probs().iter().zip(&w) {
///     assert!((p - wi / total).abs() < 1e-12);
/// }
/// assert!((log_evidence - total.ln()).abs() < 1e-12);
/// assert_eq!(b.t(), 4);
/// # Ok::<(), mdh_core::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct MultipleModel<F> {
    filters: Vec<F>,
    prior: Vec<f64>,
    common_random_numbers: bool,
}

impl<F> MultipleModel<F> {
    /// A multiple-model filter: `filters[i]` filters under hypothesis `H_i`; `prior` must be a
    /// distribution over them (non-negative, summing to 1 within 1e-9).
    pub fn new(filters: Vec<F>, prior: Vec<f64>) -> Result<Self> {
        if filters.is_empty() {
            return Err(Error::invalid(
                "hypotheses",
                "[]",
                "at least one hypothesis is needed",
            ));
        }
        if prior.len() != filters.len() {
            return Err(Error::invalid(
                "prior",
                format!("{prior:?}"),
                format!("needs one entry per hypothesis ({})", filters.len()),
            ));
        }
        mdh_reward::validate_distribution(&prior)
            .map_err(|e| Error::invalid("prior", format!("{prior:?}"), e.to_string()))?;
        Ok(Self {
            filters,
            prior,
            common_random_numbers: false,
        })
    }

    /// Runs every hypothesis' filter on the same random numbers (one seed drawn per step and per
    /// initial belief) instead of one shared stream consumed in turn (see
    /// [`crate::MdhBmdp::with_common_random_numbers`]). Off by default.
    pub fn with_common_random_numbers(mut self, on: bool) -> Self {
        self.common_random_numbers = on;
        self
    }

    /// Whether the filters share random numbers.
    pub fn common_random_numbers(&self) -> bool {
        self.common_random_numbers
    }

    /// The filters (hypothesis `i` at index `i`).
    pub fn filters(&self) -> &[F] {
        &self.filters
    }

    /// The prior `b_H` at `t = 0`.
    pub fn prior(&self) -> &[f64] {
        &self.prior
    }

    /// Number of hypotheses.
    pub fn len(&self) -> usize {
        self.filters.len()
    }

    /// Always false: there is at least one hypothesis.
    pub fn is_empty(&self) -> bool {
        self.filters.is_empty()
    }

    /// The seed for common random numbers, drawn from `rng` when they are on.
    pub(crate) fn crn_seed<R: Rng + ?Sized>(&self, rng: &mut R) -> Option<u64> {
        self.common_random_numbers.then(|| rng.random::<u64>())
    }

    /// Checks that `b` has one belief per hypothesis.
    pub(crate) fn check<B>(&self, b: &MixtureBelief<B>) -> Result<()> {
        let n = self.filters.len();
        if b.len() != n {
            return Err(Error::invalid(
                "belief",
                b.len(),
                format!("joint belief has the wrong number of hypotheses (expected {n})"),
            ));
        }
        Ok(())
    }

    /// The multiple-model step, with `one(i, filter_i, b_x[i])` running hypothesis `i`'s filter:
    /// applies the degradation rule, updates `b_H` in log space, and returns the posterior, the
    /// report and the callers' extras (in hypothesis order).
    pub(crate) fn combine<B, X, G>(
        &self,
        b: &MixtureBelief<B>,
        mut one: G,
    ) -> Result<(MixtureBelief<B>, MixtureUpdateInfo, Vec<X>)>
    where
        G: FnMut(usize, &F, &B) -> HypothesisOutcome<B, X>,
    {
        self.check(b)?;
        let n = self.filters.len();
        let mut beliefs = Vec::with_capacity(n);
        let mut scores = Vec::with_capacity(n);
        let mut extras = Vec::with_capacity(n);
        let mut degraded = vec![false; n];
        let mut info = MixtureUpdateInfo {
            log_marginal_likelihood: f64::NEG_INFINITY,
            log_marginal_likelihoods: Vec::with_capacity(n),
            recoveries: Vec::new(),
            failures: Vec::new(),
            hypothesis_probs_kept: false,
        };
        let mut worst_explained = f64::INFINITY;
        for (i, (f, bx)) in self.filters.iter().zip(&b.beliefs).enumerate() {
            let out = one(i, f, bx);
            if let Some(r) = out.recovery {
                info.recoveries.push((i, r));
            }
            let score = match (out.log_likelihood, out.failure) {
                (Some(l), None) if !l.is_nan() => {
                    if out.recovery == Some(Recovery::ParticleDepletion) {
                        degraded[i] = true;
                    } else if l.is_finite() {
                        worst_explained = worst_explained.min(l);
                    }
                    l
                }
                (_, failure) => {
                    degraded[i] = true;
                    info.failures.push((
                        i,
                        failure
                            .unwrap_or_else(|| {
                                Error::filter("the filter returned a NaN log marginal likelihood")
                            })
                            .in_hypothesis(i),
                    ));
                    DEPLETED_LOG_LIKELIHOOD
                }
            };
            scores.push(score);
            beliefs.push(out.belief);
            extras.push(out.extra);
        }
        if info.failures.len() == n {
            return Err(info.failures.swap_remove(0).1);
        }
        if worst_explained.is_finite() {
            let cap = worst_explained - DEGRADED_MARGIN;
            for (s, _) in scores.iter_mut().zip(&degraded).filter(|(_, d)| **d) {
                *s = s.min(cap);
            }
        }
        let mut log_probs: Vec<f64> = b
            .log_probs
            .iter()
            .zip(&scores)
            .map(|(l, s)| l + s)
            .collect();
        match mdh_reward::log_normalize(&mut log_probs) {
            Ok(z) => info.log_marginal_likelihood = z,
            Err(_) => {
                // Every hypothesis assigns zero likelihood: keep the previous hypothesis weights
                // rather than produce NaN, and say so.
                log_probs.clear();
                log_probs.extend_from_slice(&b.log_probs);
                info.hypothesis_probs_kept = true;
            }
        }
        info.log_marginal_likelihoods = scores;
        Ok((
            MixtureBelief::from_log_probs(log_probs, beliefs, b.t + 1),
            info,
            extras,
        ))
    }
}

impl<F: Filter> MultipleModel<F> {
    /// The initial mixture: the prior, and each filter's initial belief.
    pub fn init<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<MixtureBelief<F::Belief>> {
        let seed = self.crn_seed(rng);
        let beliefs = self
            .filters
            .iter()
            .enumerate()
            .map(|(i, f)| {
                match seed {
                    Some(seed) => f.init(&mut rng_from_seed(seed)),
                    None => f.init(rng),
                }
                .map_err(|e| e.in_hypothesis(i))
            })
            .collect::<Result<Vec<_>>>()?;
        MixtureBelief::new(&self.prior, beliefs, 0)
    }

    /// Predicts every conditional belief with `a` (`b_H` is unchanged, `t` advances).
    pub fn predict<R: Rng + ?Sized>(
        &self,
        b: &MixtureBelief<F::Belief>,
        a: &F::Action,
        rng: &mut R,
    ) -> Result<MixtureBelief<F::Belief>> {
        self.check(b)?;
        let seed = self.crn_seed(rng);
        let beliefs = self
            .filters
            .iter()
            .zip(&b.beliefs)
            .enumerate()
            .map(|(i, (f, bx))| {
                match seed {
                    Some(seed) => f.predict(bx, a, &mut rng_from_seed(seed)),
                    None => f.predict(bx, a, rng),
                }
                .map_err(|e| e.in_hypothesis(i))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(MixtureBelief::from_log_probs(
            b.log_probs.clone(),
            beliefs,
            b.t + 1,
        ))
    }

    /// One multiple-model step with action `a` and observation `o` (module documentation).
    pub fn step<R: Rng + ?Sized>(
        &self,
        b: &MixtureBelief<F::Belief>,
        a: &F::Action,
        o: &F::Observation,
        rng: &mut R,
    ) -> Result<(MixtureBelief<F::Belief>, MixtureUpdateInfo)> {
        let seed = self.crn_seed(rng);
        let (posterior, info, _) = self.combine(b, |_, f, bx| match seed {
            Some(seed) => run_filter(f, bx, a, o, &mut rng_from_seed(seed)),
            None => run_filter(f, bx, a, o, rng),
        })?;
        Ok((posterior, info))
    }
}

/// One hypothesis of [`MultipleModel::step`]: the filter's step, or on failure its prediction
/// (or the prior belief).
fn run_filter<F: Filter, R: Rng + ?Sized>(
    f: &F,
    bx: &F::Belief,
    a: &F::Action,
    o: &F::Observation,
    rng: &mut R,
) -> HypothesisOutcome<F::Belief, ()> {
    match f.step(bx, a, o, rng) {
        Ok(s) => HypothesisOutcome {
            belief: s.belief,
            log_likelihood: Some(s.log_marginal_likelihood),
            recovery: s.recovery,
            failure: None,
            extra: (),
        },
        Err(e) => HypothesisOutcome {
            belief: f.predict(bx, a, rng).unwrap_or_else(|_| bx.clone()),
            log_likelihood: None,
            recovery: None,
            failure: Some(e),
            extra: (),
        },
    }
}
