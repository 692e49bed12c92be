//! Interfaces of mdh and the multiple-dynamic hypothesis belief MDP (MDH-BMDP).
//!
//! The vocabulary is that of POMDPs.jl, so a reader of the paper finds the parts at once:
//!
//! * Filtering only: [`ParticleModel`] (transition draws and `ln p(o | s, a, s')`) and
//!   [`KalmanModel`] (`fx`, `Q`, `hx`, `R`) are what filters need, and every [`ObservationModel`]
//!   / [`GaussianModel`] is one; [`Filter`] (`init`, `predict`, `step`) is a Bayesian filter
//!   over them, and [`MultipleModel`] runs one per hypothesis (a mixture with `b_H`, the
//!   mixture's log marginal likelihood, and per-hypothesis degradation), with no reward or
//!   decision rule.
//! * [`Pomdp`]: a generative POMDP (`step(s, a, rng) -> (s', o, r)`, split into transition,
//!   observation and reward), with the capabilities [`ObservationModel`] (`ln p(o | s, a, s')`, for
//!   particle filters), [`GaussianModel`] (additive-noise `f`, `Q`, `h`, `R`, for Kalman-type
//!   filters) and [`FactoredPomdp`] (a state of independent factors, for factored particle
//!   filters).
//! * [`Updater`]: a Bayesian filter `update(b, a, o, rng)` that returns the posterior together with
//!   `ln p(o | b, a)`, the quantity the multiple-model update multiplies into the hypothesis weights.
//! * [`Mdp`]: a generative MDP, what a planner sees; [`Planner`]: `action(b, rng) -> (a, info)`.
//! * [`MdhBmdp`]: any POMDP plus `n` dynamics hypotheses (one updater each) becomes a belief MDP over
//!   [`JointBelief`]s with the paper's Algorithms 2 and 3 and the reward
//!   `rho = E_b[R] + w rho_H` (hypothesis rewards from `mdh-reward`); its update is the
//!   [`MultipleModel`] step followed by the decision rule.
//! * [`prelude`]: one import for all of the above, the nalgebra types and rand's traits.
//!
//! Design decision: the MDH-BMDP is generic over one updater type `U`, so the multiple-model layer
//! is written once and serves particle filters (MM-PF) and UKFs (GM-UKF) alike; hypotheses are
//! values of the same model type that differ in their parameters. Everything random takes an
//! explicit generator ([`SimRng`] in simulations), so a seed fixes every result.

mod bmdp;
mod error;
pub mod exp;
mod filter;
mod hypothesis_belief;
mod mdp;
mod multiple;
mod pomdp;
pub mod rng;
mod rollout;
pub mod simd;
mod updater;

pub use bmdp::{JointBelief, MdhBmdp, MdhUpdateInfo};
pub use error::{Error, Result};
pub use filter::{Filter, FilterStep, KalmanModel, ParticleModel};
pub use hypothesis_belief::{BeliefWithUpdaters, HypothesisBelief, SampleState};
pub use mdh_reward::{
    Decision, DecisionRule, HypothesisReward, HypothesisRewardKind, entropy, negative_entropy,
};
pub use mdp::{
    ActionStats, ConstantValue, Mdp, PlanInfo, Planner, RandomMdpRollout, ValueEstimate,
};
pub use multiple::{
    DEGRADED_MARGIN, DEPLETED_LOG_LIKELIHOOD, MixtureBelief, MixtureUpdateInfo, MultipleModel,
};
pub use pomdp::{Actions, FactoredPomdp, GaussianModel, ObservationModel, Pomdp, Transition};
pub use rng::{SimRng, derive_seed, rng_from_seed};
pub use rollout::{FixedPolicy, RandomPolicy, RolloutPolicy, StateRollout, rollout};
pub use simd::Vectorizer;
pub use updater::{ActionOf, ObservationOf, Recovery, ReduceBelief, StateOf, Update, Updater};

/// The versions of nalgebra, rand and rand_distr this crate is built with, so that a user need
/// not pin them: `mdh_core::nalgebra::SVector`, `mdh_core::rand::Rng`.
pub use nalgebra;
pub use rand;
pub use rand_distr;

/// Everything a user of the interfaces needs, in one import: `use mdh_core::prelude::*;`.
///
/// The model traits, the filter and updater interfaces, the multiple-model filter and the
/// MDH-BMDP, the hypothesis reward, errors, the project's RNG, the nalgebra vector and matrix
/// types, and rand's [`Rng`](rand::Rng) (the generator bound) and
/// [`RngExt`](rand::RngExt) (its `random`, `random_range` and `sample` methods).
pub mod prelude {
    pub use crate::{
        ActionOf, Actions, DecisionRule, Error, FactoredPomdp, Filter, FilterStep, GaussianModel,
        HypothesisReward, HypothesisRewardKind, JointBelief, KalmanModel, MdhBmdp, MdhUpdateInfo,
        Mdp, MixtureBelief, MixtureUpdateInfo, MultipleModel, ObservationModel, ObservationOf,
        ParticleModel, Planner, Pomdp, Recovery, Result, SimRng, StateOf, Transition, Update,
        Updater, derive_seed, rng_from_seed,
    };
    pub use crate::{
        ActionStats, ConstantValue, FixedPolicy, PlanInfo, RandomPolicy, RolloutPolicy,
        StateRollout, ValueEstimate,
    };
    pub use nalgebra::{
        Cholesky, DMatrix, DVector, Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3,
    };
    pub use rand::{Rng, RngExt, SeedableRng};
    pub use rand_distr::{Distribution, Normal, StandardNormal};
}
