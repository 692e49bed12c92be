//! Online tree search for the plan step: DPW (double progressive widening MCTS, MCTS.jl's
//! `DPWSolver`) over any generative [`mdh_core::Mdp`], which on a belief MDP such as the MDH-BMDP
//! is PFT-DPW, and POMCPOW (Sunberg & Kochenderfer 2018) for POMDPs with continuous observations.
//!
//! Both planners keep their tree in a flat arena (struct of arrays with integer node ids) that is
//! reused between planning calls, take an explicit generator (the same seed gives the same tree),
//! honour both a query budget and an optional time budget, and surface model errors raised inside
//! a search as errors (there is no silent fallback action).
//!
//! * [`Dpw`] / [`DpwConfig`]: DPW with option names and defaults as in MCTS.jl.
//! * [`Pomcpow`] / [`PomcpowConfig`]: POMCPOW with option names and defaults as in POMCPOW.jl,
//!   planning from a [`ParticleSet`] root belief.
//! * [`RandomPlanner`] / [`FixedPlanner`]: baselines without search (uniformly random actions,
//!   always the same action).
//! * [`MdhPomcpow`] / [`MdhPomcpowConfig`]: POMCPOW over the MDH-BMDP's hypothesis-augmented
//!   POMDP (particles are `(hypothesis, state)`), with the hypothesis reward computed from each
//!   node's own particles and kept up to date incrementally (see its module documentation);
//!   planning from any [`mdh_core::HypothesisBelief`].
//! * [`ActionGenerator`]: how new actions are proposed under action progressive widening, one
//!   trait for every planner (defaults [`SampleAction`], [`SampleStateAction`],
//!   [`SampleParticleAction`]: the model's `sample_action`); leaf values are
//!   [`mdh_core::ValueEstimate`]s, likewise one trait for every planner.

mod baseline;
mod budget;
mod dpw;
mod mdh_pomcpow;
mod pomcpow;
mod tree;

pub use baseline::{FixedPlanner, RandomPlanner};
pub use dpw::{ActionGenerator, Dpw, DpwConfig, NodeInfo, SampleAction};
pub use mdh_pomcpow::{
    ActionNodeInfo, IN_PLAY, MdhPomcpow, MdhPomcpowBmdpPlanner, MdhPomcpowConfig,
    MdhPomcpowPlanner, ObservationNodeInfo, SampleParticleAction, in_play_threshold,
};
pub use pomcpow::{
    BeliefView, FoRollout, MaxUcb, ParticleSet, Pomcpow, PomcpowConfig, SampleStateAction,
};

/// `Option<Duration>` as optional seconds (`null` or a number) in configs.
#[cfg(feature = "serde")]
pub(crate) mod seconds {
    use std::time::Duration;

    pub fn serialize<S: serde::Serializer>(d: &Option<Duration>, s: S) -> Result<S::Ok, S::Error> {
        match d {
            Some(d) => s.serialize_some(&d.as_secs_f64()),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, D: serde::Deserializer<'de>>(
        d: D,
    ) -> Result<Option<Duration>, D::Error> {
        let secs: Option<f64> = serde::Deserialize::deserialize(d)?;
        secs.map(|x| {
            Duration::try_from_secs_f64(x).map_err(|_| {
                serde::de::Error::custom(format!(
                    "max_time_s = {x}: must be a finite number of seconds >= 0"
                ))
            })
        })
        .transpose()
    }
}

/// Most nodes preallocated for one search (the arenas grow past it when needed).
pub(crate) const MAX_RESERVE: usize = 1 << 18;

/// Index meaning "no node" in the arenas' linked lists.
pub(crate) const NONE: u32 = u32::MAX;

/// Checks that `value` is finite and at least `min`, naming `field` otherwise.
pub(crate) fn check_finite_min(field: &str, value: f64, min: f64) -> mdh_core::Result<()> {
    if !value.is_finite() || value < min {
        return Err(mdh_core::Error::invalid(
            field,
            value,
            format!("must be a finite number >= {min}"),
        ));
    }
    Ok(())
}

/// Checks that `value` is finite and strictly positive, naming `field` otherwise.
pub(crate) fn check_positive(field: &str, value: f64) -> mdh_core::Result<()> {
    if !value.is_finite() || value <= 0.0 {
        return Err(mdh_core::Error::invalid(
            field,
            value,
            "must be a finite number > 0",
        ));
    }
    Ok(())
}

/// Checks a progressive-widening exponent: finite, in `[0, 1]`.
pub(crate) fn check_alpha(field: &str, value: f64) -> mdh_core::Result<()> {
    if !(0.0..=1.0).contains(&value) {
        return Err(mdh_core::Error::invalid(field, value, "must lie in [0, 1]"));
    }
    Ok(())
}
