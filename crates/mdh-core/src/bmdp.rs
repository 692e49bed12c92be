//! The multiple-dynamic hypothesis belief MDP (MDH-BMDP).
//!
//! Given `n` hypothesis-conditioned POMDPs `P_1..P_n` (one [`Updater`] each, whose model is `P_i`),
//! a prior over hypotheses and a [`HypothesisReward`], [`MdhBmdp`] is a generative [`Mdp`] over
//! [`JointBelief`]s:
//!
//! * [`MdhBmdp::update`] is the multiple-model update (the paper's Algorithm 3): every conditional
//!   belief `b_x[i]` is predicted and corrected by its own updater, and
//!   `b_H'[i] ∝ b_H[i] p(o | H_i, b_x[i], a)`, renormalised in log space. No switching between
//!   hypotheses.
//! * [`Mdp::step`] is the belief generative model (Algorithm 2): `s_H ~ b_H`, `s_x ~ b_x[s_H]`,
//!   `o ~ G(P[s_H], s_x, a)`, `b' = update(b, a, o)`, reward `rho(b, a, b')`.
//! * The reward is `rho = sum_i b_H[i] E_{s ~ b_x[i]}[R(s, a)] + w rho_H(b')`.

use crate::multiple::HypothesisOutcome;
use crate::{
    ActionOf, MixtureBelief, MixtureUpdateInfo, MultipleModel, ObservationOf, rng_from_seed,
};
use crate::{Actions, Error, Mdp, Pomdp, Recovery, ReduceBelief, Result, Updater};
use mdh_reward::{Decision, DecisionRule, HypothesisReward};
use rand::{Rng, RngExt};

/// The joint belief `b = (b_H, b_x[1..n], t, decision)`: a [`MixtureBelief`] and the once-only
/// decision.
#[derive(Debug, Clone)]
pub struct JointBelief<B> {
    mixture: MixtureBelief<B>,
    /// The once-only decision (hypothesis, step, probability), when made.
    decision: Option<Decision>,
}

impl<B> JointBelief<B> {
    /// Builds a joint belief from hypothesis probabilities (validated: non-negative, sum to 1) and
    /// one conditional belief per hypothesis, at step `t` with no decision yet.
    pub fn new(probs: &[f64], beliefs: Vec<B>, t: usize) -> Result<Self> {
        Ok(Self {
            mixture: MixtureBelief::new(probs, beliefs, t)?,
            decision: None,
        })
    }

    /// The same `b_H`, step and decision with every conditional belief replaced by
    /// `f(i, b_x[i])` (e.g. a smaller particle set for planning: [`MdhBmdp::reduced_belief`]).
    pub fn map_beliefs<C>(&self, f: impl FnMut(usize, &B) -> C) -> JointBelief<C> {
        JointBelief {
            mixture: self.mixture.map_beliefs(f),
            decision: self.decision,
        }
    }

    /// Number of hypotheses `n`.
    pub fn len(&self) -> usize {
        self.mixture.len()
    }

    /// Always false: a joint belief has at least one hypothesis.
    pub fn is_empty(&self) -> bool {
        self.mixture.is_empty()
    }

    /// The hypothesis probabilities `b_H` without allocation.
    pub fn probs(&self) -> &[f64] {
        self.mixture.probs()
    }

    /// An owned copy of `b_H` (the same values as [`probs`](Self::probs), which does not
    /// allocate).
    pub fn hypothesis_probs(&self) -> Vec<f64> {
        self.mixture.probs().to_vec()
    }

    /// Writes `b_H` into `out` (no allocation when `out` has capacity).
    pub fn hypothesis_probs_into(&self, out: &mut Vec<f64>) {
        out.clear();
        out.extend_from_slice(self.mixture.probs());
    }

    /// `ln b_H`.
    pub fn log_hypothesis_probs(&self) -> &[f64] {
        self.mixture.log_probs()
    }

    /// The conditional beliefs `b_x`.
    pub fn beliefs(&self) -> &[B] {
        self.mixture.beliefs()
    }

    /// The step count `t`.
    pub fn t(&self) -> usize {
        self.mixture.t()
    }

    /// The decision, once made.
    pub fn decision(&self) -> Option<Decision> {
        self.decision
    }

    /// Whether the hypothesis has been resolved (a decision was made).
    pub fn resolved(&self) -> bool {
        self.decision.is_some()
    }

    /// The mixture part `(b_H, b_x, t)`.
    pub fn mixture(&self) -> &MixtureBelief<B> {
        &self.mixture
    }
}

/// What the multiple-model update reports besides the posterior.
#[derive(Debug, Clone, PartialEq)]
pub struct MdhUpdateInfo {
    /// `ln p(o | H_i, b_x[i], a)` for each hypothesis, as multiplied into `b_H` (see
    /// [`MixtureUpdateInfo::log_marginal_likelihoods`]).
    pub log_marginal_likelihoods: Vec<f64>,
    /// Each updater's estimate of `E_{s ~ b_x[i]}[R(s, a)]` (0 for a failed hypothesis).
    pub expected_rewards: Vec<f64>,
    /// Recoveries the updaters made, by hypothesis.
    pub recoveries: Vec<(usize, Recovery)>,
    /// True when no hypothesis could explain the observation (every likelihood zero): `b_H` was
    /// then left unchanged instead of becoming NaN.
    pub hypothesis_probs_kept: bool,
    /// The mixture's `ln p(o | b, a) = ln sum_i b_H[i] p(o | H_i, b_x[i], a)`.
    pub log_marginal_likelihood: f64,
    /// Hypotheses whose updater failed and were degraded (they keep their prior conditional
    /// belief; see the [degradation rule](crate::MultipleModel)).
    pub failures: Vec<(usize, Error)>,
}

/// The MDH-BMDP over hypothesis-conditioned updaters `U` (one per hypothesis): a
/// [`MultipleModel`] filter composed with a hypothesis reward and its decision rule.
///
/// # Example: decide which coin is being tossed
///
/// ```
/// use mdh_core::prelude::*;
///
/// /// Tossing a coin with P(heads) = `self.0`; the state is the number of tosses.
/// #[derive(Debug, Clone)]
/// struct Coin(f64);
///
/// impl Pomdp for Coin {
///     type State = usize;
///     type Action = ();
///     type Observation = bool;
///     fn discount(&self) -> f64 { 0.95 }
///     fn is_terminal(&self, t: &usize) -> bool { *t >= 50 }
///     fn initial_state<R: Rng + ?Sized>(&self, _: &mut R) -> usize { 0 }
///     fn actions(&self) -> Actions<'_, ()> { Actions::Finite(&[()]) }
///     fn transition<R: Rng + ?Sized>(&self, t: &usize, _: &(), _: &mut R) -> usize { t + 1 }
///     fn observation<R: Rng + ?Sized>(&self, _: &usize, _: &(), _: &usize, rng: &mut R) -> bool {
///         rng.random::<f64>() < self.0
///     }
///     fn reward(&self, _: &usize, _: &(), _: &usize) -> f64 { -1.0 }
/// }
///
/// /// The exact filter: the state is known, so the belief is the step count itself.
/// #[derive(Debug, Clone)]
/// struct Exact(Coin);
///
/// impl Updater for Exact {
///     type Model = Coin;
///     type Belief = usize;
///     fn model(&self) -> &Coin { &self.0 }
///     fn initial_belief<R: Rng + ?Sized>(&self, _: &mut R) -> Result<usize> { Ok(0) }
///     fn update<R: Rng + ?Sized>(&self, t: &usize, _: &(), heads: &bool, _: &mut R)
///         -> Result<Update<usize>> {
///         let p = if *heads { self.0.0 } else { 1.0 - self.0.0 };
///         Ok(Update { belief: t + 1, log_marginal_likelihood: p.ln(), expected_reward: -1.0,
///                     recovery: None })
///     }
///     fn sample_state<R: Rng + ?Sized>(&self, t: &usize, _: &mut R) -> usize { *t }
///     fn expectation<F: FnMut(&usize) -> f64>(&self, t: &usize, mut f: F) -> f64 { f(t) }
/// }
///
/// let rule = DecisionRule::new(0.05, 30)?;
/// let reward = HypothesisReward::new(HypothesisRewardKind::ResolutionTime, 10.0, rule)?;
/// let bmdp = MdhBmdp::new(vec![Exact(Coin(0.3)), Exact(Coin(0.7))], vec![0.5, 0.5], reward)?;
/// let (truth, mut rng) = (Coin(0.7), rng_from_seed(3));
/// let mut b = bmdp.initial_belief(&mut rng)?;
/// let mut s = 0;
/// while !b.resolved() && !truth.is_terminal(&s) {
///     let step = truth.step(&s, &(), &mut rng);
///     let (next, info) = bmdp.update(&b, &(), &step.observation, &mut rng)?;
///     assert!(info.log_marginal_likelihood <= 0.0); // ln P(this toss | tosses so far)
///     (b, s) = (next, step.next_state);
/// }
/// let d = b.decision().expect("50 tosses separate 0.3 from 0.7");
/// assert_eq!(d.hypothesis, 1);
/// assert!(b.probs()[1] >= 0.95);
/// // The belief MDP a planner sees: one step from `b` draws a toss and scores it.
/// let (_, r) = bmdp.step(&b, &(), &mut rng)?;
/// assert_eq!(r, -1.0); // base reward only: the decision was already paid for
/// # Ok::<(), mdh_core::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct MdhBmdp<U> {
    mm: MultipleModel<U>,
    reward: HypothesisReward,
}

impl<U: Updater> MdhBmdp<U> {
    /// Builds the MDH-BMDP. `updaters[i]` filters under hypothesis `H_i`; `prior` must be a
    /// distribution over them (non-negative, summing to 1 within 1e-9).
    pub fn new(updaters: Vec<U>, prior: Vec<f64>, reward: HypothesisReward) -> Result<Self> {
        let mm = MultipleModel::new(updaters, prior)?;
        check_discount(mm.filters())?;
        Ok(Self { mm, reward })
    }

    /// Runs every hypothesis' updater on the same random numbers (one seed drawn per update and
    /// per initial belief), instead of one shared stream consumed in turn.
    ///
    /// Each conditional filter is still an ordinary filter of its own hypothesis; only the
    /// correlation *between* hypotheses changes. With sampling filters of one model type this is
    /// the classic common-random-numbers variance reduction: the parts of the state on which the
    /// hypotheses agree get the same particles, so an observation of those parts yields the same
    /// likelihood under every hypothesis and leaves `b_H` unchanged, instead of moving it by
    /// Monte-Carlo noise. Off by default (the paper's independent filters).
    pub fn with_common_random_numbers(mut self, on: bool) -> Self {
        self.mm = self.mm.with_common_random_numbers(on);
        self
    }

    /// Whether the updaters share random numbers (see
    /// [`with_common_random_numbers`](Self::with_common_random_numbers)).
    pub fn common_random_numbers(&self) -> bool {
        self.mm.common_random_numbers()
    }

    /// The hypothesis-conditioned updaters (hypothesis `i` at index `i`).
    pub fn updaters(&self) -> &[U] {
        self.mm.filters()
    }

    /// The multiple-model filter this MDH-BMDP is built on.
    pub fn multiple_model(&self) -> &MultipleModel<U> {
        &self.mm
    }

    /// The prior `b_H` at `t = 0`.
    pub fn prior(&self) -> &[f64] {
        self.mm.prior()
    }

    /// The hypothesis reward (kind, weight `w` and decision rule).
    pub fn hypothesis_reward(&self) -> &HypothesisReward {
        &self.reward
    }

    /// The decision rule (`eps`, `tau`).
    pub fn decision_rule(&self) -> &DecisionRule {
        self.reward.rule()
    }

    /// The initial joint belief: the prior, and each updater's initial belief.
    pub fn initial_belief<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<JointBelief<U::Belief>> {
        let seed = self.mm.crn_seed(rng);
        let beliefs = self
            .updaters()
            .iter()
            .enumerate()
            .map(|(i, u)| {
                match seed {
                    Some(seed) => u.initial_belief(&mut rng_from_seed(seed)),
                    None => u.initial_belief(rng),
                }
                .map_err(|e| e.in_hypothesis(i))
            })
            .collect::<Result<Vec<_>>>()?;
        let mut b = JointBelief::new(self.prior(), beliefs, 0)?;
        // A prior can already be decisive.
        b.decision = self.decision_rule().test(self.prior(), 0);
        Ok(b)
    }

    /// The multiple-model update (Algorithm 3) of `b` with action `a` and observation `o`: the
    /// [`MultipleModel`] step (with its per-hypothesis degradation), then the decision rule.
    pub fn update<R: Rng + ?Sized>(
        &self,
        b: &JointBelief<U::Belief>,
        a: &ActionOf<U>,
        o: &ObservationOf<U>,
        rng: &mut R,
    ) -> Result<(JointBelief<U::Belief>, MdhUpdateInfo)> {
        let seed = self.mm.crn_seed(rng);
        let (mixture, info, expected_rewards) =
            self.mm.combine(&b.mixture, |_, u, bx| match seed {
                Some(seed) => run_updater(u, bx, a, o, &mut rng_from_seed(seed)),
                None => run_updater(u, bx, a, o, rng),
            })?;
        let MixtureUpdateInfo {
            log_marginal_likelihood,
            log_marginal_likelihoods,
            recoveries,
            failures,
            hypothesis_probs_kept,
        } = info;
        let decision = self
            .decision_rule()
            .advance(b.decision, mixture.probs(), mixture.t());
        Ok((
            JointBelief { mixture, decision },
            MdhUpdateInfo {
                log_marginal_likelihoods,
                expected_rewards,
                recoveries,
                hypothesis_probs_kept,
                log_marginal_likelihood,
                failures,
            },
        ))
    }

    /// The belief reward `rho(b, a, b') = sum_i b_H[i] E_{b_x[i]}[R(s, a)] + w rho_H(b')`, given the
    /// per-hypothesis expected rewards of the update from `b` to `b_next`.
    pub fn reward(
        &self,
        b: &JointBelief<U::Belief>,
        expected_rewards: &[f64],
        b_next: &JointBelief<U::Belief>,
    ) -> f64 {
        let base: f64 = b
            .log_hypothesis_probs()
            .iter()
            .zip(expected_rewards)
            .map(|(l, r)| {
                if *l == f64::NEG_INFINITY {
                    0.0
                } else {
                    l.exp() * r
                }
            })
            .sum();
        base + self
            .reward
            .weighted(b_next.probs(), b_next.t(), b.decision, b_next.decision)
    }

    /// Draws a hypothesis index from `b_H`.
    pub fn sample_hypothesis<R: Rng + ?Sized>(
        &self,
        b: &JointBelief<U::Belief>,
        rng: &mut R,
    ) -> usize {
        let u: f64 = rng.random();
        let mut acc = 0.0;
        for (i, l) in b.log_hypothesis_probs().iter().enumerate() {
            acc += l.exp();
            if u < acc {
                return i;
            }
        }
        // Rounding: the last hypothesis with positive mass.
        b.log_hypothesis_probs()
            .iter()
            .rposition(|l| *l > f64::NEG_INFINITY)
            .unwrap_or(0)
    }
}

/// All hypotheses share one discount factor in (0, 1].
fn check_discount<U: Updater>(updaters: &[U]) -> Result<f64> {
    let d = updaters[0].model().discount();
    if !(d > 0.0 && d <= 1.0) {
        return Err(Error::invalid("discount", d, "must lie in (0, 1]"));
    }
    if let Some((i, u)) = updaters
        .iter()
        .enumerate()
        .find(|(_, u)| u.model().discount() != d)
    {
        return Err(Error::invalid(
            "discount",
            u.model().discount(),
            format!("hypothesis {i} differs from hypothesis 0 ({d}): all hypotheses share gamma"),
        ));
    }
    Ok(d)
}

impl<U: ReduceBelief> MdhBmdp<U> {
    /// `b` with every hypothesis' belief reduced to at most `n` particles
    /// ([`ReduceBelief::reduce`]); `b_H`, the step and the decision are unchanged. PFT-DPW's
    /// in-tree particle budget: plan from this, keep updating the real `b`.
    pub fn reduced_belief(&self, b: &JointBelief<U::Belief>, n: usize) -> JointBelief<U::Belief> {
        b.map_beliefs(|i, bi| self.updaters()[i].reduce(bi, n))
    }
}

impl<U: Updater> Mdp for MdhBmdp<U> {
    type State = JointBelief<U::Belief>;
    type Action = ActionOf<U>;

    fn discount(&self) -> f64 {
        self.updaters()[0].model().discount()
    }

    /// Terminal when the most probable hypothesis' conditional belief is terminal.
    fn is_terminal(&self, b: &Self::State) -> bool {
        let (i, _) = mdh_reward::argmax(b.log_hypothesis_probs()).unwrap_or((0, 0.0));
        self.updaters()[i].is_terminal(&b.beliefs()[i])
    }

    fn actions(&self) -> Actions<'_, Self::Action> {
        self.updaters()[0].model().actions()
    }

    fn sample_action<R: Rng + ?Sized>(&self, b: &Self::State, rng: &mut R) -> Self::Action {
        let h = self.sample_hypothesis(b, rng);
        let s = self.updaters()[h].sample_state(&b.beliefs()[h], rng);
        self.updaters()[h].model().sample_action(&s, rng)
    }

    /// Algorithm 2: sample a hypothesis and a state, generate an observation with that hypothesis'
    /// POMDP, update the joint belief, and score the transition.
    fn step<R: Rng + ?Sized>(
        &self,
        b: &Self::State,
        a: &Self::Action,
        rng: &mut R,
    ) -> Result<(Self::State, f64)> {
        let h = self.sample_hypothesis(b, rng);
        let u = &self.updaters()[h];
        let s = u.sample_state(&b.beliefs()[h], rng);
        let model = u.model();
        let sp = model.transition(&s, a, rng);
        let o = model.observation(&s, a, &sp, rng);
        let (b_next, info) = self.update(b, a, &o, rng)?;
        let r = self.reward(b, &info.expected_rewards, &b_next);
        Ok((b_next, r))
    }
}

/// One hypothesis of [`MdhBmdp::update`]: the updater's update, or on failure the prior
/// conditional belief (the [`Updater`] interface has no prediction step).
fn run_updater<U: Updater, R: Rng + ?Sized>(
    u: &U,
    bx: &U::Belief,
    a: &ActionOf<U>,
    o: &ObservationOf<U>,
    rng: &mut R,
) -> HypothesisOutcome<U::Belief, f64> {
    match u.update(bx, a, o, rng) {
        Ok(up) => HypothesisOutcome {
            belief: up.belief,
            log_likelihood: Some(up.log_marginal_likelihood),
            recovery: up.recovery,
            failure: None,
            extra: up.expected_reward,
        },
        Err(e) => HypothesisOutcome {
            belief: bx.clone(),
            log_likelihood: None,
            recovery: None,
            failure: Some(e),
            extra: 0.0,
        },
    }
}
