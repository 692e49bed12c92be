//! VDPTrack, experiment 1 of the MDH-BMDP paper: a sensor at the origin tracks three objects that
//! move as Van der Pol oscillators, pointing its one accurate beam at one object per step, while an
//! operator suspects that object 3 (the object of interest) does not move with its nominal `mu`.
//!
//! * [`VdpTrack`] is the base POMDP for one dynamics hypothesis; it implements
//!   [`mdh_core::Pomdp`] and [`mdh_core::ObservationModel`] (for particle filters), and
//!   [`mdh_core::FactoredPomdp`] with one factor per object ([`VdpObject`]; for a factored
//!   particle filter, which keeps one particle set per object).
//! * [`VdpTrack::hypotheses`] builds one model per hypothesis on object 3's `mu`
//!   ([`PAPER_OOI_MUS`]: 1.4, 3.0, 0.75); an `MdhBmdp` over particle filters of these is the paper's
//!   MM-PF setting.
//! * [`VdpTrackParams`] holds every number, with the presets [`VdpTrackParams::table1`] (box
//!   `[-4, 4]^2`, step 0.5: reproduces Table 1's base reward) and [`VdpTrackParams::box05`] (the
//!   paper text's box with the final code's step 0.1). The `serde` feature derives
//!   (de)serialisation for configs.
//! * [`oracle_greedy_return`] is the reference base return of a policy that knows the true state.
//!
//! Indexing: objects, actions and beams are 0-based; the paper's object/action `k` is index
//! `k - 1`, and its beam `k` (sector `(45(k-1), 45k]` degrees) is index `k - 1`.

mod model;
mod oracle;
mod params;

pub use model::{
    BEAMS, OBJECTS, VdpObject, VdpObservation, VdpState, VdpTrack, active_beam, rk4_step,
    vdp_derivative,
};
pub use oracle::{GreedyRangePolicy, oracle_greedy_action, oracle_greedy_return};
pub use params::{NoiseRule, PAPER_OOI_MUS, VdpTrackParams, paper_ooi_mus};
