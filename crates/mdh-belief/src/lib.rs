//! Belief updaters for the MDH-BMDP: the estimators that run inside the tree search and in the
//! real plan-act-observe loop.
//!
//! # Example: a three-hypothesis Gaussian mixture, filtering only
//!
//! ```
//! use mdh_belief::prelude::*;
//!
//! /// `x' = a x + w`, `z = x + v`: the hypotheses differ in `a`.
//! struct Ar1 { a: f64 }
//!
//! impl KalmanModel<1, 1> for Ar1 {
//!     type Context = ();
//!     type Action = ();
//!     type Observation = f64;
//!     fn prior(&self) -> (SVector<f64, 1>, SMatrix<f64, 1, 1>, ()) {
//!         (SVector::<f64, 1>::new(0.0), SMatrix::<f64, 1, 1>::new(1.0), ())
//!     }
//!     fn fx(&self, _: &(), x: &SVector<f64, 1>, _: &()) -> SVector<f64, 1> { x * self.a }
//!     fn next_context(&self, _: &(), _: &SVector<f64, 1>, _: &()) {}
//!     fn q(&self, _: &(), _: &SVector<f64, 1>, _: &()) -> SMatrix<f64, 1, 1> {
//!         SMatrix::<f64, 1, 1>::new(0.1)
//!     }
//!     fn z_count(&self, _: &(), _: &f64) -> usize { 1 }
//!     fn z(&self, _: &(), o: &f64, _: usize) -> SVector<f64, 1> { SVector::<f64, 1>::new(*o) }
//!     fn hx(&self, _: &(), x: &SVector<f64, 1>, _: &(), _: &f64, _: usize) -> SVector<f64, 1> { *x }
//!     fn r(&self, _: &(), _: &f64, _: usize) -> SMatrix<f64, 1, 1> {
//!         SMatrix::<f64, 1, 1>::new(0.5)
//!     }
//! }
//!
//! # fn main() -> mdh_core::Result<()> {
//! let models = vec![Ar1 { a: 0.5 }, Ar1 { a: 0.9 }, Ar1 { a: 1.1 }];
//! let mm = gm_ukf_filter(models, UkfConfig::default(), vec![1.0 / 3.0; 3])?;
//! let mut rng = rng_from_seed(7);
//! let mut b = mm.init(&mut rng)?;
//! let mut log_likelihood = 0.0;
//! for z in [0.3, 0.1, 0.4, 0.2] {
//!     let (next, info) = mm.step(&b, &(), &z, &mut rng)?;
//!     log_likelihood += info.log_marginal_likelihood; // ln p(z_1..z_t)
//!     b = next;
//! }
//! assert!((b.probs().iter().sum::<f64>() - 1.0).abs() < 1e-12);
//! assert!(log_likelihood.is_finite());
//! let prior = mm.predict(&b, &(), &mut rng)?; // the one-step-ahead mixture
//! assert!(prior.beliefs()[0].covariance[(0, 0)] > b.beliefs()[0].covariance[(0, 0)]);
//! # Ok(())
//! # }
//! ```
//!
//! # Contents
//!
//! * [`ParticleFilter`]: a bootstrap (SIR) particle filter over any [`ObservationModel`], with
//!   log-space weighting, systematic resampling triggered by the effective sample size, the SIR
//!   estimate of `ln p(o | b, a)`, and a reported recovery from particle depletion.
//! * [`Ukf`]: an unscented Kalman filter (Wan & van der Merwe scaled sigma points) over any
//!   [`GaussianModel`], with sequential measurement blocks, the innovation log-likelihood from a
//!   Cholesky solve, and bounded jitter when a covariance is not positive definite. Predict and
//!   update use fixed-size nalgebra types on the stack only.
//! * [`FactoredParticleFilter`]: one SIR particle set per independent factor of a
//!   [`FactoredPomdp`] (e.g. independently moving objects), so that evidence about one factor
//!   never resamples another's particles.
//! * [`MmPf`], [`MmFactoredPf`] and [`GmUkf`]: the multiple-model updaters, which are simply
//!   [`mdh_core::MdhBmdp`] over one of these filters per hypothesis (the multiple-model layer is
//!   written once, in mdh-core); `MmPf` and `GmUkf` are the paper's.
//!
//! * Filtering only: [`gm_ukf_filter`] and [`mm_pf_filter`] build a [`mdh_core::MultipleModel`]
//!   (no reward, no decision rule) over models that implement only [`ParticleModel`] or
//!   [`KalmanModel`]; every filter also implements [`mdh_core::Filter`] (`init`, `predict`,
//!   `step`).
//!
//! [`ObservationModel`]: mdh_core::ObservationModel
//! [`ParticleModel`]: mdh_core::ParticleModel
//! [`KalmanModel`]: mdh_core::KalmanModel
//! [`FactoredPomdp`]: mdh_core::FactoredPomdp
//! [`GaussianModel`]: mdh_core::GaussianModel

mod factored;
mod particle;
mod sample;
mod ukf;

pub use factored::{FactoredBelief, FactoredParticleFilter, MAX_PRODUCT_STATES};
pub use particle::{
    DEPLETED_LOG_LIKELIHOOD, MAX_PARTICLES, ParticleBelief, ParticleFilter, ParticleFilterConfig,
};
pub use ukf::{CovarianceUpdate, GaussianBelief, MAX_JITTER_RETRIES, Ukf, UkfConfig, wrap_angle};

/// The crates mdh-belief is built with, so that a user need not pin their versions.
pub use mdh_core::{self, nalgebra, rand, rand_distr};

use mdh_core::{
    FactoredPomdp, GaussianModel, HypothesisReward, KalmanModel, MdhBmdp, MultipleModel,
    ObservationModel, ParticleModel, Result,
};

/// Everything a filter user needs, in one import: `use mdh_belief::prelude::*;`.
///
/// The filters and their configurations, the model traits to implement ([`ParticleModel`],
/// [`KalmanModel`]), the [`Filter`](mdh_core::Filter) interface and the multiple-model filter, the
/// project's RNG, the nalgebra vector and matrix types, and rand's traits: [`Rng`](rand::Rng) (the
/// bound every generator satisfies) and [`RngExt`](rand::RngExt) (its `random`, `random_range`
/// and `sample` methods, as rand 0.10 splits them).
pub mod prelude {
    pub use crate::{
        CovarianceUpdate, FactoredBelief, FactoredParticleFilter, GaussianBelief, GmUkfFilter,
        MmPfFilter, ParticleBelief, ParticleFilter, ParticleFilterConfig, Ukf, UkfConfig,
        gm_ukf_filter, mm_pf_filter, wrap_angle,
    };
    pub use mdh_core::prelude::*;
}

/// A multiple-model filter with one [`Ukf`] per hypothesis (a Gaussian mixture), no reward.
pub type GmUkfFilter<P, const N: usize, const M: usize> = MultipleModel<Ukf<P, N, M>>;

/// A multiple-model filter with one [`ParticleFilter`] per hypothesis, no reward.
pub type MmPfFilter<P> = MultipleModel<ParticleFilter<P>>;

/// Builds a [`GmUkfFilter`]: one [`Ukf`] with `config` per hypothesis model and the hypothesis
/// `prior` (filtering only: no reward, no decision rule).
pub fn gm_ukf_filter<P: KalmanModel<N, M>, const N: usize, const M: usize>(
    models: Vec<P>,
    config: UkfConfig,
    prior: Vec<f64>,
) -> Result<GmUkfFilter<P, N, M>> {
    let filters = models
        .into_iter()
        .map(|m| Ukf::new(m, config))
        .collect::<Result<Vec<_>>>()?;
    MultipleModel::new(filters, prior)
}

/// Builds an [`MmPfFilter`]: one [`ParticleFilter`] with `config` per hypothesis model and the
/// hypothesis `prior` (filtering only).
pub fn mm_pf_filter<P: ParticleModel>(
    models: Vec<P>,
    config: ParticleFilterConfig,
    prior: Vec<f64>,
) -> Result<MmPfFilter<P>> {
    let filters = models
        .into_iter()
        .map(|m| ParticleFilter::new(m, config))
        .collect::<Result<Vec<_>>>()?;
    MultipleModel::new(filters, prior)
}

/// MM-PF: the MDH-BMDP with one bootstrap particle filter per hypothesis.
pub type MmPf<P> = MdhBmdp<ParticleFilter<P>>;

/// MM-PF with a factored particle filter per hypothesis.
pub type MmFactoredPf<P> = MdhBmdp<FactoredParticleFilter<P>>;

/// GM-UKF: the MDH-BMDP with one unscented Kalman filter per hypothesis (a Gaussian mixture over
/// the hypotheses).
pub type GmUkf<P, const N: usize, const M: usize> = MdhBmdp<Ukf<P, N, M>>;

/// Builds an [`MmPf`]: one [`ParticleFilter`] with `config` per hypothesis model, the hypothesis
/// `prior`, and the hypothesis reward.
pub fn mm_pf<P: ObservationModel>(
    models: Vec<P>,
    config: ParticleFilterConfig,
    prior: Vec<f64>,
    reward: HypothesisReward,
) -> Result<MmPf<P>> {
    let filters = models
        .into_iter()
        .map(|m| ParticleFilter::new(m, config))
        .collect::<Result<Vec<_>>>()?;
    MdhBmdp::new(filters, prior, reward)
}

/// Builds a [`GmUkf`]: one [`Ukf`] with `config` per hypothesis model, the hypothesis `prior`,
/// and the hypothesis reward.
pub fn gm_ukf<P: GaussianModel<N, M>, const N: usize, const M: usize>(
    models: Vec<P>,
    config: UkfConfig,
    prior: Vec<f64>,
    reward: HypothesisReward,
) -> Result<GmUkf<P, N, M>> {
    let filters = models
        .into_iter()
        .map(|m| Ukf::new(m, config))
        .collect::<Result<Vec<_>>>()?;
    MdhBmdp::new(filters, prior, reward)
}

/// Builds an [`MmFactoredPf`]: one [`FactoredParticleFilter`] with `config` (particles per factor)
/// per hypothesis model, the hypothesis `prior`, and the hypothesis reward.
pub fn mm_factored_pf<P: FactoredPomdp>(
    models: Vec<P>,
    config: ParticleFilterConfig,
    prior: Vec<f64>,
    reward: HypothesisReward,
) -> Result<MmFactoredPf<P>> {
    let filters = models
        .into_iter()
        .map(|m| FactoredParticleFilter::new(m, config))
        .collect::<Result<Vec<_>>>()?;
    MdhBmdp::new(filters, prior, reward)
}
