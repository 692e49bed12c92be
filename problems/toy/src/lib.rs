//! A tiny built-in problem with an exact belief, for tests and demonstrations of the pipeline.
//!
//! The state is only the step count (known), so the belief under each hypothesis is exact and the
//! hypotheses differ in what the observations say: action `a` yields the binary observation `1`
//! with probability `p_one[i][a]` under hypothesis `i`, and a deterministic base reward
//! `rewards[a]`. Choosing between a rewarding but uninformative action and an informative one is
//! the MDH-BMDP trade-off in miniature.

use mdh_core::{Actions, Error, ObservationModel, Pomdp, Update, Updater};
use rand::{Rng, RngExt};

/// The largest reward a toy action may pay: over the longest episode (a million steps) the
/// base reward then sums to at most 1e18.
pub const MAX_ABS_REWARD: f64 = 1e12;

/// Parameters of the toy problem (embedded in configs as `problem: {"type": "toy", ...}`; with
/// the `serde` feature, unknown fields are rejected).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields)
)]
pub struct ToyParams {
    /// Episode length in steps (terminal at `t = horizon`).
    pub horizon: usize,
    /// Discount factor in (0, 1].
    pub discount: f64,
    /// Base reward of each action.
    pub rewards: Vec<f64>,
    /// `p_one[i][a]`: probability of observing `true` with action `a` under hypothesis `i`.
    pub p_one: Vec<Vec<f64>>,
}

impl ToyParams {
    /// Checks every value; the error names the field (`horizon`, `p_one[1][0]`, ...).
    pub fn validate(&self) -> mdh_core::Result<()> {
        if self.horizon < 1 {
            return Err(Error::invalid(
                "horizon",
                self.horizon,
                "must be at least 1",
            ));
        }
        if !(self.discount > 0.0 && self.discount <= 1.0) {
            return Err(Error::invalid(
                "discount",
                self.discount,
                "must lie in (0, 1]",
            ));
        }
        if self.rewards.is_empty() {
            return Err(Error::invalid(
                "rewards",
                "[]",
                "needs one reward per action (at least one)",
            ));
        }
        if let Some((i, r)) = self
            .rewards
            .iter()
            .enumerate()
            .find(|(_, r)| !(r.is_finite() && r.abs() <= MAX_ABS_REWARD))
        {
            return Err(Error::invalid(
                format!("rewards[{i}]"),
                r,
                format!(
                    "must be finite and at most {MAX_ABS_REWARD:e} in size (so that the sum over \
                     the longest episode stays finite)"
                ),
            ));
        }
        if self.p_one.is_empty() {
            return Err(Error::invalid(
                "p_one",
                "[]",
                "needs one row per hypothesis (at least one)",
            ));
        }
        for (i, row) in self.p_one.iter().enumerate() {
            if row.len() != self.rewards.len() {
                return Err(Error::invalid(
                    format!("p_one[{i}]"),
                    format!("{row:?}"),
                    format!("needs one probability per action ({})", self.rewards.len()),
                ));
            }
            if let Some((j, x)) = row
                .iter()
                .enumerate()
                .find(|(_, x)| !(**x > 0.0 && **x < 1.0))
            {
                return Err(Error::invalid(
                    format!("p_one[{i}][{j}]"),
                    x,
                    "must lie in the open interval (0, 1)",
                ));
            }
        }
        Ok(())
    }

    /// One model per hypothesis (a row of `p_one`), after [`ToyParams::validate`].
    pub fn hypotheses(&self) -> mdh_core::Result<Vec<ToyModel>> {
        self.validate()?;
        Ok((0..self.p_one.len())
            .map(|i| ToyModel::new(self, i))
            .collect())
    }
}

/// The toy POMDP under one hypothesis.
#[derive(Debug, Clone)]
pub struct ToyModel {
    horizon: usize,
    discount: f64,
    rewards: Vec<f64>,
    p_one: Vec<f64>,
    actions: Vec<usize>,
}

impl ToyModel {
    /// The POMDP of hypothesis `i` (parameters validated by the config layer).
    pub fn new(params: &ToyParams, i: usize) -> Self {
        Self {
            horizon: params.horizon,
            discount: params.discount,
            rewards: params.rewards.clone(),
            p_one: params.p_one[i].clone(),
            actions: (0..params.rewards.len()).collect(),
        }
    }
}

impl Pomdp for ToyModel {
    type State = usize;
    type Action = usize;
    type Observation = bool;
    fn discount(&self) -> f64 {
        self.discount
    }
    fn is_terminal(&self, s: &usize) -> bool {
        *s >= self.horizon
    }
    fn initial_state<R: Rng + ?Sized>(&self, _: &mut R) -> usize {
        0
    }
    fn actions(&self) -> Actions<'_, usize> {
        Actions::Finite(&self.actions)
    }
    fn transition<R: Rng + ?Sized>(&self, s: &usize, _: &usize, _: &mut R) -> usize {
        s + 1
    }
    fn observation<R: Rng + ?Sized>(&self, _: &usize, a: &usize, _: &usize, rng: &mut R) -> bool {
        rng.random::<f64>() < self.p_one[*a]
    }
    fn reward(&self, s: &usize, a: &usize, _: &usize) -> f64 {
        if self.is_terminal(s) {
            0.0
        } else {
            self.rewards[*a]
        }
    }
}

impl ObservationModel for ToyModel {
    fn observation_log_likelihood(&self, _: &usize, a: &usize, _: &usize, o: &bool) -> f64 {
        let p = self.p_one[*a];
        if *o { p.ln() } else { (1.0 - p).ln() }
    }
}

/// The exact updater of the toy problem: the state is known, so the belief is the step count and
/// `ln p(o | b, a)` is the observation log-likelihood itself.
#[derive(Debug, Clone)]
pub struct ToyUpdater {
    model: ToyModel,
}

impl ToyUpdater {
    /// The exact updater for one hypothesis' model.
    pub fn new(model: ToyModel) -> Self {
        Self { model }
    }
}

impl Updater for ToyUpdater {
    type Model = ToyModel;
    type Belief = usize;
    fn model(&self) -> &ToyModel {
        &self.model
    }
    fn initial_belief<R: Rng + ?Sized>(&self, _: &mut R) -> mdh_core::Result<usize> {
        Ok(0)
    }
    fn update<R: Rng + ?Sized>(
        &self,
        b: &usize,
        a: &usize,
        o: &bool,
        _: &mut R,
    ) -> mdh_core::Result<Update<usize>> {
        let sp = b + 1;
        Ok(Update {
            belief: sp,
            log_marginal_likelihood: self.model.observation_log_likelihood(b, a, &sp, o),
            expected_reward: self.model.reward(b, a, &sp),
            recovery: None,
        })
    }
    fn sample_state<R: Rng + ?Sized>(&self, b: &usize, _: &mut R) -> usize {
        *b
    }
    fn expectation<F: FnMut(&usize) -> f64>(&self, b: &usize, mut f: F) -> f64 {
        f(b)
    }
}
