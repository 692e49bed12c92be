//! The numbers of the VDPTrack problem and their validation.

use mdh_core::Error;

/// The paper's hypotheses on the mu of object 3 (the object of interest): H1 nominal 1.4, H2 3.0,
/// H3 0.75.
pub const PAPER_OOI_MUS: [f64; 3] = [1.4, 3.0, 0.75];

/// The paper's hypotheses on object 3's mu ([`PAPER_OOI_MUS`]) as a function, for callers that
/// prefer one.
pub fn paper_ooi_mus() -> [f64; 3] {
    PAPER_OOI_MUS
}

/// When the process noise `N(0, process_noise_std^2)` is added to each coordinate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum NoiseRule {
    /// Once per decision step, after all RK4 substeps (the authors' VDPTrack.jl; default).
    #[default]
    PerStep,
    /// After every RK4 substep (the paper's text).
    PerSubstep,
}

/// All numbers of the VDPTrack POMDP.
///
/// Objects are indexed 0..3 here; the paper's objects (and actions) 1, 2, 3 are index + 1.
/// With the `serde` feature the struct (de)serialises with unknown fields rejected and missing
/// fields taken from [`VdpTrackParams::table1`].
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct VdpTrackParams {
    /// Van der Pol parameter of each object (`dx/dt = mu (x - x^3/3 - y)`, `dy/dt = x / mu`).
    pub mu: [f64; 3],
    /// Probability that looking at object `k` detects it (the accurate beam works).
    pub p_detect: [f64; 3],
    /// `[lo, hi]`: every coordinate of every object starts uniform on `[lo, hi)`.
    pub initial_box: [f64; 2],
    /// Length of one RK4 substep.
    pub dt: f64,
    /// RK4 substeps per decision step (a decision step lasts `dt * substeps`).
    pub substeps: usize,
    /// Standard deviation of the process noise on each coordinate.
    pub process_noise_std: f64,
    /// When the process noise is added.
    pub noise_rule: NoiseRule,
    /// Standard deviation of the active beam when the selected object is detected.
    pub accurate_beam_std: f64,
    /// Standard deviation of the other beams (and of the active one without detection).
    pub coarse_beam_std: f64,
    /// Number of decision steps: states with `t >= horizon` are terminal.
    pub horizon: usize,
    /// Discount factor in `(0, 1]`.
    pub discount: f64,
}

impl Default for VdpTrackParams {
    fn default() -> Self {
        Self::table1()
    }
}

impl VdpTrackParams {
    /// The Table 1 reproduction: initial box `[-4, 4]^2`, step 0.5 (dt 0.1 x 5 RK4 substeps, as
    /// the authors' VDPTag2), noise once per step.
    pub fn table1() -> Self {
        Self {
            mu: [0.6, 2.0, PAPER_OOI_MUS[0]],
            p_detect: [0.95, 0.8, 0.65],
            initial_box: [-4.0, 4.0],
            dt: 0.1,
            substeps: 5,
            process_noise_std: 0.05,
            noise_rule: NoiseRule::PerStep,
            accurate_beam_std: 0.5,
            coarse_beam_std: 2.0,
            horizon: 75,
            discount: 0.95,
        }
    }

    /// The paper text's box `[-0.5, 0)^2` with the authors' final step of 0.1 (dt 0.05 x 2).
    pub fn box05() -> Self {
        Self {
            initial_box: [-0.5, 0.0],
            dt: 0.05,
            substeps: 2,
            ..Self::table1()
        }
    }

    /// Checks every field; the error names the field and the reason.
    pub fn validate(&self) -> Result<(), Error> {
        for (k, &m) in self.mu.iter().enumerate() {
            validate_mu(&format!("mu[{k}]"), m)?;
        }
        for (k, &p) in self.p_detect.iter().enumerate() {
            if !(0.0..=1.0).contains(&p) {
                return Err(Error::invalid(
                    format!("p_detect[{k}]"),
                    p,
                    "must be a probability in [0, 1]",
                ));
            }
        }
        let [lo, hi] = self.initial_box;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(Error::invalid(
                "initial_box",
                format!("[{lo}, {hi}]"),
                "must be finite with lo < hi",
            ));
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(Error::invalid("dt", self.dt, "must be finite and > 0"));
        }
        if self.substeps == 0 {
            return Err(Error::invalid("substeps", self.substeps, "must be >= 1"));
        }
        if !(self.process_noise_std.is_finite() && self.process_noise_std >= 0.0) {
            return Err(Error::invalid(
                "process_noise_std",
                self.process_noise_std,
                "must be finite and >= 0",
            ));
        }
        for (name, s) in [
            ("accurate_beam_std", self.accurate_beam_std),
            ("coarse_beam_std", self.coarse_beam_std),
        ] {
            if !(s.is_finite() && s > 0.0) {
                return Err(Error::invalid(name, s, "must be finite and > 0"));
            }
        }
        if self.horizon == 0 {
            return Err(Error::invalid("horizon", self.horizon, "must be >= 1"));
        }
        if !(self.discount > 0.0 && self.discount <= 1.0) {
            return Err(Error::invalid(
                "discount",
                self.discount,
                "must lie in (0, 1]",
            ));
        }
        Ok(())
    }
}

/// A Van der Pol mu must be finite and positive (it divides `x` in `dy/dt`).
pub(crate) fn validate_mu(field: &str, mu: f64) -> Result<(), Error> {
    if !(mu.is_finite() && mu > 0.0) {
        return Err(Error::invalid(field, mu, "must be finite and > 0"));
    }
    Ok(())
}
