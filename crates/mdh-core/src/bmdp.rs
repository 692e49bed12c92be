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

use crate::{ActionOf, ObservationOf, rng_from_seed};
use crate::{Actions, Error, Mdp, Pomdp, Recovery, Result, Updater};
use mdh_reward::{Decision, DecisionRule, HypothesisReward};
use rand::{Rng, RngExt};

/// The joint belief `b = (b_H, b_x[1..n], t, decision)`.
#[derive(Debug, Clone)]
pub struct JointBelief<B> {
    /// `ln b_H[i]`, normalised (`logsumexp = 0`). Kept in log space so that a hypothesis that has
    /// become very unlikely does not underflow to exactly zero.
    log_probs: Vec<f64>,
    /// `b_x[i]`: the belief over the state conditioned on hypothesis `i`.
    beliefs: Vec<B>,
    /// Number of updates applied since the initial belief.
    t: usize,
    /// The once-only decision (hypothesis, step, probability), when made.
    decision: Option<Decision>,
}

impl<B> JointBelief<B> {
    /// Builds a joint belief from hypothesis probabilities (validated: non-negative, sum to 1) and
    /// one conditional belief per hypothesis, at step `t` with no decision yet.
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
        Ok(Self {
            log_probs,
            beliefs,
            t,
            decision: None,
        })
    }

    /// Number of hypotheses `n`.
    pub fn len(&self) -> usize {
        self.beliefs.len()
    }

    /// Always false: a joint belief has at least one hypothesis.
    pub fn is_empty(&self) -> bool {
        self.beliefs.is_empty()
    }

    /// The hypothesis probabilities `b_H`.
    pub fn hypothesis_probs(&self) -> Vec<f64> {
        self.log_probs.iter().map(|l| l.exp()).collect()
    }

    /// Writes `b_H` into `out` (no allocation when `out` has capacity).
    pub fn hypothesis_probs_into(&self, out: &mut Vec<f64>) {
        out.clear();
        out.extend(self.log_probs.iter().map(|l| l.exp()));
    }

    /// `ln b_H`.
    pub fn log_hypothesis_probs(&self) -> &[f64] {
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

    /// The decision, once made.
    pub fn decision(&self) -> Option<Decision> {
        self.decision
    }

    /// Whether the hypothesis has been resolved (a decision was made).
    pub fn resolved(&self) -> bool {
        self.decision.is_some()
    }
}

/// What the multiple-model update reports besides the posterior.
#[derive(Debug, Clone, PartialEq)]
pub struct MdhUpdateInfo {
    /// `ln p(o | H_i, b_x[i], a)` for each hypothesis.
    pub log_marginal_likelihoods: Vec<f64>,
    /// Each updater's estimate of `E_{s ~ b_x[i]}[R(s, a)]`.
    pub expected_rewards: Vec<f64>,
    /// Recoveries the updaters made, by hypothesis.
    pub recoveries: Vec<(usize, Recovery)>,
    /// True when no hypothesis could explain the observation (every likelihood zero): `b_H` was
    /// then left unchanged instead of becoming NaN.
    pub hypothesis_probs_kept: bool,
}

/// The MDH-BMDP over hypothesis-conditioned updaters `U` (one per hypothesis).
#[derive(Debug, Clone)]
pub struct MdhBmdp<U> {
    updaters: Vec<U>,
    prior: Vec<f64>,
    reward: HypothesisReward,
    common_random_numbers: bool,
}

impl<U: Updater> MdhBmdp<U> {
    /// Builds the MDH-BMDP. `updaters[i]` filters under hypothesis `H_i`; `prior` must be a
    /// distribution over them (non-negative, summing to 1 within 1e-9).
    pub fn new(updaters: Vec<U>, prior: Vec<f64>, reward: HypothesisReward) -> Result<Self> {
        if updaters.is_empty() {
            return Err(Error::invalid(
                "hypotheses",
                "[]",
                "at least one hypothesis is needed",
            ));
        }
        if prior.len() != updaters.len() {
            return Err(Error::invalid(
                "prior",
                format!("{prior:?}"),
                format!("needs one entry per hypothesis ({})", updaters.len()),
            ));
        }
        mdh_reward::validate_distribution(&prior)
            .map_err(|e| Error::invalid("prior", format!("{prior:?}"), e.to_string()))?;
        check_discount(&updaters)?;
        Ok(Self {
            updaters,
            prior,
            reward,
            common_random_numbers: false,
        })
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
        self.common_random_numbers = on;
        self
    }

    /// Whether the updaters share random numbers (see
    /// [`with_common_random_numbers`](Self::with_common_random_numbers)).
    pub fn common_random_numbers(&self) -> bool {
        self.common_random_numbers
    }

    /// The hypothesis-conditioned updaters (hypothesis `i` at index `i`).
    pub fn updaters(&self) -> &[U] {
        &self.updaters
    }

    /// The prior `b_H` at `t = 0`.
    pub fn prior(&self) -> &[f64] {
        &self.prior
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
        let seed = self.common_random_numbers.then(|| rng.random::<u64>());
        let beliefs = self
            .updaters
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
        let mut b = JointBelief::new(&self.prior, beliefs, 0)?;
        // A prior can already be decisive.
        b.decision = self.decision_rule().test(&self.prior, 0);
        Ok(b)
    }

    /// The multiple-model update (Algorithm 3) of `b` with action `a` and observation `o`.
    pub fn update<R: Rng + ?Sized>(
        &self,
        b: &JointBelief<U::Belief>,
        a: &ActionOf<U>,
        o: &ObservationOf<U>,
        rng: &mut R,
    ) -> Result<(JointBelief<U::Belief>, MdhUpdateInfo)> {
        let n = self.updaters.len();
        if b.len() != n {
            return Err(Error::invalid(
                "belief",
                b.len(),
                format!("joint belief has the wrong number of hypotheses (expected {n})"),
            ));
        }
        let mut beliefs = Vec::with_capacity(n);
        let mut log_probs = Vec::with_capacity(n);
        let mut info = MdhUpdateInfo {
            log_marginal_likelihoods: Vec::with_capacity(n),
            expected_rewards: Vec::with_capacity(n),
            recoveries: Vec::new(),
            hypothesis_probs_kept: false,
        };
        let seed = self.common_random_numbers.then(|| rng.random::<u64>());
        for (i, (u, bx)) in self.updaters.iter().zip(&b.beliefs).enumerate() {
            let up = match seed {
                Some(seed) => u.update(bx, a, o, &mut rng_from_seed(seed)),
                None => u.update(bx, a, o, rng),
            }
            .map_err(|e| e.in_hypothesis(i))?;
            if up.log_marginal_likelihood.is_nan() {
                return Err(Error::Filter {
                    hypothesis: Some(i),
                    message: "updater returned a NaN log marginal likelihood".into(),
                });
            }
            if let Some(r) = up.recovery {
                info.recoveries.push((i, r));
            }
            log_probs.push(b.log_probs[i] + up.log_marginal_likelihood);
            info.log_marginal_likelihoods
                .push(up.log_marginal_likelihood);
            info.expected_rewards.push(up.expected_reward);
            beliefs.push(up.belief);
        }
        if mdh_reward::log_normalize(&mut log_probs).is_err() {
            // Every hypothesis assigns zero likelihood: keep the previous hypothesis weights rather
            // than produce NaN, and say so.
            log_probs.clear();
            log_probs.extend_from_slice(&b.log_probs);
            info.hypothesis_probs_kept = true;
        }
        let t = b.t + 1;
        let probs: Vec<f64> = log_probs.iter().map(|l| l.exp()).collect();
        let decision = self.decision_rule().advance(b.decision, &probs, t);
        Ok((
            JointBelief {
                log_probs,
                beliefs,
                t,
                decision,
            },
            info,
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
            .log_probs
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
        let probs = b_next.hypothesis_probs();
        base + self
            .reward
            .weighted(&probs, b_next.t, b.decision, b_next.decision)
    }

    /// Draws a hypothesis index from `b_H`.
    pub fn sample_hypothesis<R: Rng + ?Sized>(
        &self,
        b: &JointBelief<U::Belief>,
        rng: &mut R,
    ) -> usize {
        let u: f64 = rng.random();
        let mut acc = 0.0;
        for (i, l) in b.log_probs.iter().enumerate() {
            acc += l.exp();
            if u < acc {
                return i;
            }
        }
        // Rounding: the last hypothesis with positive mass.
        b.log_probs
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

impl<U: Updater> Mdp for MdhBmdp<U> {
    type State = JointBelief<U::Belief>;
    type Action = ActionOf<U>;

    fn discount(&self) -> f64 {
        self.updaters[0].model().discount()
    }

    /// Terminal when the most probable hypothesis' conditional belief is terminal.
    fn is_terminal(&self, b: &Self::State) -> bool {
        let (i, _) = mdh_reward::argmax(&b.log_probs).unwrap_or((0, 0.0));
        self.updaters[i].is_terminal(&b.beliefs[i])
    }

    fn actions(&self) -> Actions<'_, Self::Action> {
        self.updaters[0].model().actions()
    }

    fn sample_action<R: Rng + ?Sized>(&self, b: &Self::State, rng: &mut R) -> Self::Action {
        let h = self.sample_hypothesis(b, rng);
        let s = self.updaters[h].sample_state(&b.beliefs[h], rng);
        self.updaters[h].model().sample_action(&s, rng)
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
        let u = &self.updaters[h];
        let s = u.sample_state(&b.beliefs[h], rng);
        let model = u.model();
        let sp = model.transition(&s, a, rng);
        let o = model.observation(&s, a, &sp, rng);
        let (b_next, info) = self.update(b, a, &o, rng)?;
        let r = self.reward(b, &info.expected_rewards, &b_next);
        Ok((b_next, r))
    }
}
