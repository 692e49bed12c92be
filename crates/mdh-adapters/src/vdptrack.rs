//! VDPTrack (experiment 1 of the paper): hypotheses on object 3's mu, MM-PF (joint or factored).

use mdh_core::HypothesisRewardKind as Kind;
use mdh_experiment::{Beliefs, ConfigError, Problem, ProblemFacts, Reference, ReferenceRow};
use serde::{Deserialize, Serialize};
use vdptrack::{VdpObservation, VdpTrack, VdpTrackParams};

/// `{"type": "vdptrack", "params": {..}, "ooi_mus": [..]}`.
#[derive(Debug, Clone, Copy, Default)]
pub struct VdpTrackProblem;

/// VDPTrack's config: the problem's parameters (missing fields take the Table 1 preset's values)
/// and one hypothesis per value of object 3's mu.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VdpTrackConfig {
    /// The POMDP's numbers (`vdptrack::VdpTrackParams`; `mu[2]` is replaced by each hypothesis).
    #[serde(default)]
    pub params: VdpTrackParams,
    /// Object 3's mu under each hypothesis (default the paper's `[1.4, 3.0, 0.75]`).
    #[serde(default = "paper_mus")]
    pub ooi_mus: Vec<f64>,
}

/// Rejects a step that a run cannot integrate: the noise-free motion from the corners of the
/// initial box must stay finite and bounded (|coordinate| < 1e3; the Van der Pol limit cycles
/// stay within a few units) over the whole horizon, under every hypothesis. A too large `dt`
/// makes RK4 diverge to infinity, and the run would only fail later with NaN values.
const MAX_HORIZON: usize = 100_000;

fn check_bounded(p: &VdpTrackParams, models: &[VdpTrack]) -> Result<(), ConfigError> {
    if p.horizon > MAX_HORIZON {
        return Err(ConfigError::new(
            "problem.params.horizon",
            p.horizon,
            format!("must be at most {MAX_HORIZON} steps"),
        ));
    }
    let [lo, hi] = p.initial_box;
    for (h, m) in models.iter().enumerate() {
        for corner in [[lo, lo], [lo, hi], [hi, lo], [hi, hi]] {
            let start = nalgebra::Vector2::new(corner[0], corner[1]);
            let mut s = vdptrack::VdpState::new([start; 3], 0);
            for t in 0..p.horizon {
                s = m.mean_step(&s);
                if s.pos.iter().any(|q| !(q.x.abs() < 1e3 && q.y.abs() < 1e3)) {
                    return Err(ConfigError::new(
                        "problem.params.dt",
                        p.dt,
                        format!(
                            "the dynamics diverge: from the initial box corner ({}, {}) under \
                             hypothesis {h} the state leaves |x| < 1e3 at step {} of {}; use a \
                             smaller dt or more substeps",
                            corner[0],
                            corner[1],
                            t + 1,
                            p.horizon
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

fn paper_mus() -> Vec<f64> {
    vdptrack::PAPER_OOI_MUS.to_vec()
}

/// The paper's Table 1, VDPTrack rows (mean (SEM) over 50 runs).
const PAPER: &[ReferenceRow] = &[
    ReferenceRow {
        reward: Kind::None,
        weight: 0.0,
        base_reward: (52.9, 0.84),
        steps_to_decide: Some((30.5, 2.94)),
        success_in_time_pct: 34.0,
        success_late_pct: 62.0,
    },
    ReferenceRow {
        reward: Kind::ResolutionTime,
        weight: 50.0,
        base_reward: (51.3, 0.83),
        steps_to_decide: Some((12.2, 0.85)),
        success_in_time_pct: 84.0,
        success_late_pct: 84.0,
    },
    ReferenceRow {
        reward: Kind::ResolutionTime,
        weight: 75.0,
        base_reward: (50.1, 0.74),
        steps_to_decide: Some((12.1, 0.81)),
        success_in_time_pct: 86.0,
        success_late_pct: 88.0,
    },
    ReferenceRow {
        reward: Kind::NegativeEntropy,
        weight: 50.0,
        base_reward: (46.0, 0.66),
        steps_to_decide: Some((14.2, 1.11)),
        success_in_time_pct: 76.0,
        success_late_pct: 80.0,
    },
];

static REFERENCE: Reference = Reference {
    source: "the paper's Table 1",
    rows: PAPER,
};

impl Problem for VdpTrackProblem {
    type Params = VdpTrackConfig;
    type Model = VdpTrack;

    fn name(&self) -> &'static str {
        "vdptrack"
    }

    fn check(&self, c: &VdpTrackConfig) -> Result<ProblemFacts, ConfigError> {
        c.params
            .validate()
            .map_err(|e| crate::param_error("problem.params", e))?;
        if c.ooi_mus.is_empty() {
            return Err(ConfigError::new(
                "problem.ooi_mus",
                "[]",
                "needs at least one hypothesis (a mu of object 3)",
            ));
        }
        for (i, m) in c.ooi_mus.iter().enumerate() {
            if !(m.is_finite() && *m > 0.0) {
                return Err(ConfigError::new(
                    format!("problem.ooi_mus[{i}]"),
                    m,
                    "must be finite and > 0",
                ));
            }
        }
        let models = VdpTrack::hypotheses(&c.params, &c.ooi_mus)
            .map_err(|e| crate::param_error("problem", e))?;
        check_bounded(&c.params, &models)?;
        Ok(ProblemFacts::of(&models, c.params.horizon))
    }

    fn hypotheses(&self, c: &VdpTrackConfig) -> mdh_core::Result<Vec<VdpTrack>> {
        VdpTrack::hypotheses(&c.params, &c.ooi_mus)
    }

    fn beliefs(&self) -> Beliefs<VdpTrack> {
        Beliefs::new().particle_filter().factored_particle_filter()
    }

    fn observation_summary(&self, o: &VdpObservation) -> serde_json::Value {
        serde_json::json!({ "detected": o.detected, "ranges": o.ranges })
    }

    fn reference(&self) -> Option<&'static Reference> {
        Some(&REFERENCE)
    }
}
