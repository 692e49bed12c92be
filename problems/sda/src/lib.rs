//! SDA: LEO sensor tasking with drag hypotheses on an object of interest (experiment 2 of the
//! MDH-BMDP paper).
//!
//! Five catalogued objects orbit in low Earth orbit; three ground radars maintain custody of them
//! with a nominal tasking plan. An anomaly on the object of interest (OOI) spawns hypotheses on its
//! ballistic coefficient (nothing happened, a small or a large solar panel was deployed). This crate
//! provides
//!
//! * [`physics`]: two-body + J2 + exponential drag dynamics (fixed-step RK4), Earth rotation and
//!   topocentric radar geometry;
//! * [`SdaParams`]: every number of the scenario (serde behind the `serde` feature), including the
//!   rule that makes the nominal plan ([`NominalPlanRule`]);
//! * [`Sda`]: the POMDP for one hypothesis: state = OOI ECI state + step, actions = keep the
//!   nominal plan or re-task one sensor to the OOI, observation = the OOI's (range, az, el) from
//!   every sensor tasked to it that sees it, base reward -1 per plan change. It implements
//!   [`mdh_core::Pomdp`], [`mdh_core::ObservationModel`] and [`mdh_core::GaussianModel<6, 3>`]
//!   (for the GM-UKF).
//!
//! The other four objects follow known nominal orbits and are not part of the state: they matter
//! only for visibility and the nominal plan.

mod model;
mod params;
pub mod physics;

pub use model::{OOI, RadarMeasurement, Sda, SdaAction, SdaObservation, SdaState};
pub use params::{MAX_SENSORS, NominalPlanRule, ObjectParams, SdaParams, SiteParams};
pub use physics::{ForceModel, OrbitState};
