//! Benchmark POMDPs used to validate the planners against published results.
//!
//! * [`VdpTag2`]: the continuous-state, continuous-action, continuous-observation tag problem of
//!   Sunberg & Kochenderfer (2018) (VDPTag2.jl), with optional cardinal barriers.

mod vdptag2;

pub use vdptag2::{CardinalBarriers, TagAction, TagObservation, TagState, VdpTag2, VdpTag2Params};

/// The planner settings of the published VDPTag2 results (Sunberg & Kochenderfer 2018, the
/// authors' `icaps_2018/vdpbarrier_table.jl`), as plain numbers so that this crate needs no
/// planner: the validation (`cargo xtask validate vdptag`), the benchmarks and the tests build
/// their planner configs from these, and nowhere else are they written.
pub mod published {
    /// The search depth of both planners.
    pub const DEPTH: usize = 10;

    /// POMCPOW's settings: the MaxUCB constant and the action and observation widening.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct PomcpowSettings {
        /// MaxUCB exploration constant `c`.
        pub c: f64,
        /// Action widening `k_action`.
        pub k_action: f64,
        /// Action widening `alpha_action`.
        pub alpha_action: f64,
        /// Observation widening `k_observation`.
        pub k_observation: f64,
        /// Observation widening `alpha_observation`.
        pub alpha_observation: f64,
    }

    /// POMCPOW: MaxUCB(100), k_action 25, alpha_action 1/20, k_observation 6, alpha_observation
    /// 1/100.
    pub const POMCPOW: PomcpowSettings = PomcpowSettings {
        c: 100.0,
        k_action: 25.0,
        alpha_action: 1.0 / 20.0,
        k_observation: 6.0,
        alpha_observation: 1.0 / 100.0,
    };

    /// PFT-DPW's settings: the UCB constant, the action and state widening, and the particles of
    /// a node belief.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct PftSettings {
        /// UCB exploration constant `c`.
        pub c: f64,
        /// Action widening `k_action`.
        pub k_action: f64,
        /// Action widening `alpha_action`.
        pub alpha_action: f64,
        /// State widening `k_state`.
        pub k_state: f64,
        /// State widening `alpha_state`.
        pub alpha_state: f64,
        /// Particles of a node belief (a larger root belief is first resampled down to these).
        pub node_particles: usize,
    }

    /// PFT-DPW: c 90, k_action 20, alpha_action 1/20, k_state 6, alpha_state 1/55, 10-particle
    /// node beliefs.
    pub const PFT: PftSettings = PftSettings {
        c: 90.0,
        k_action: 20.0,
        alpha_action: 1.0 / 20.0,
        k_state: 6.0,
        alpha_state: 1.0 / 55.0,
        node_particles: 10,
    };
}
