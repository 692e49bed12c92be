//! Benchmark POMDPs used to validate the planners against published results.
//!
//! * [`VdpTag2`]: the continuous-state, continuous-action, continuous-observation tag problem of
//!   Sunberg & Kochenderfer (2018) (VDPTag2.jl), with optional cardinal barriers.

mod vdptag2;

pub use vdptag2::{CardinalBarriers, TagAction, TagObservation, TagState, VdpTag2, VdpTag2Params};
