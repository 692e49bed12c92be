//! The SDA scenario's parameters: every number of the experiment, with validation.

use crate::physics::ForceModel;
use mdh_core::Error;

/// Most sensors a scenario may have (observations have this fixed capacity).
pub const MAX_SENSORS: usize = 4;

/// One space object on a circular orbit at the epoch.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct ObjectParams {
    /// Name for logs and plots.
    pub name: String,
    /// Altitude above the spherical Earth, km.
    pub altitude_km: f64,
    /// Inclination, degrees.
    pub inclination_deg: f64,
    /// Right ascension of the ascending node at the epoch, degrees.
    pub raan_deg: f64,
    /// Argument of latitude at the epoch, degrees.
    pub argument_of_latitude_deg: f64,
    /// Catalogued ballistic coefficient `B = Cd A / m`, m^2/kg (for the OOI: the value the nominal
    /// plan is computed with; the hypotheses replace it).
    pub ballistic_coefficient: f64,
}

/// Where a ground radar stands.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "serde",
    serde(deny_unknown_fields, rename_all = "snake_case")
)]
pub enum SiteParams {
    /// Under the OOI's nominal ground track where it first passes this argument of latitude
    /// (degrees, in `[0, 360)`), at altitude 0.
    UnderGroundTrack {
        /// Argument of latitude of the OOI, degrees.
        argument_of_latitude_deg: f64,
    },
    /// At a given place on the spherical Earth.
    Given {
        /// Latitude, degrees.
        latitude_deg: f64,
        /// East longitude, degrees.
        longitude_deg: f64,
        /// Altitude, metres.
        altitude_m: f64,
    },
}

/// How the operator's nominal tasking plan is made. The plan is computed once, from the nominal
/// orbits (every object from its catalogue state with its catalogued ballistic coefficient), and
/// fixes at every step `t` the object each sensor observes at the end of the step (time
/// `(t + 1) step_s`).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "serde",
    serde(deny_unknown_fields, rename_all = "snake_case")
)]
pub enum NominalPlanRule {
    /// Each sensor in index order takes the visible object with the fewest planned observations so
    /// far, ties by index (greedy max-min: every object, the OOI included, gets a fair share of
    /// the looks; issue 6's first rule, `configs/sda-informative-nominal.json`). JSON:
    /// `"greedy_max_min"`.
    GreedyMaxMin,
    /// Catalogue custody by revisit intervals: object `o` is due once `revisit_interval_s[o]`
    /// seconds have passed since its last observation (`last_observed_s[o]` before the first
    /// planned one, then the last planned one); each sensor in index order takes the visible due
    /// object that fell due first, ties by index, and stays idle when no visible object is due.
    /// JSON: `{"revisit": {"revisit_interval_s": [..], "last_observed_s": [..]}}`, one entry per
    /// object of `objects`.
    Revisit {
        /// Revisit interval of each object, seconds (finite, `> 0`).
        revisit_interval_s: Vec<f64>,
        /// Time of each object's last catalogue observation relative to the epoch, seconds
        /// (finite, `<= 0`: before or at the epoch).
        last_observed_s: Vec<f64>,
    },
}

impl NominalPlanRule {
    /// Table 1's rule (`SdaParams::default()`): revisits every 240 s for the four other objects,
    /// last observed at the epoch; the OOI, whose catalogue track at the epoch flagged the anomaly,
    /// has a one-orbit revisit interval (5,400 s), so the plan does not look at it again within
    /// the hour.
    pub fn table1(objects: usize) -> Self {
        let mut revisit_interval_s = vec![240.0; objects];
        if let Some(ooi) = revisit_interval_s.first_mut() {
            *ooi = 5400.0;
        }
        Self::Revisit {
            revisit_interval_s,
            last_observed_s: vec![0.0; objects],
        }
    }

    /// Checks the rule against the number of objects; the error names the field
    /// (`nominal_plan.revisit.revisit_interval_s[2]`, ...).
    pub fn validate(&self, objects: usize) -> Result<(), Error> {
        match self {
            Self::GreedyMaxMin => Ok(()),
            Self::Revisit {
                revisit_interval_s,
                last_observed_s,
            } => {
                for (name, v) in [
                    ("revisit_interval_s", revisit_interval_s),
                    ("last_observed_s", last_observed_s),
                ] {
                    if v.len() != objects {
                        return Err(Error::invalid(
                            format!("nominal_plan.revisit.{name}"),
                            v.len(),
                            format!("needs one entry per object ({objects})"),
                        ));
                    }
                }
                for (o, &r) in revisit_interval_s.iter().enumerate() {
                    positive(&format!("nominal_plan.revisit.revisit_interval_s[{o}]"), r)?;
                }
                for (o, &l) in last_observed_s.iter().enumerate() {
                    if !(l.is_finite() && l <= 0.0) {
                        return Err(Error::invalid(
                            format!("nominal_plan.revisit.last_observed_s[{o}]"),
                            l,
                            "must be finite and <= 0 (at or before the epoch)",
                        ));
                    }
                }
                Ok(())
            }
        }
    }
}

/// Every number of the SDA scenario. [`Default`] is the paper's scenario as specified in issue 6;
/// see `docs/experiments/sda.md` for the reasons behind each choice.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct SdaParams {
    /// The catalogue; `objects[0]` is the object of interest (OOI).
    pub objects: Vec<ObjectParams>,
    /// The ground radars (sensor `j` is `sites[j]`).
    pub sites: Vec<SiteParams>,
    /// Range noise standard deviation, metres.
    pub range_sigma_m: f64,
    /// Azimuth and elevation noise standard deviation, degrees.
    pub angle_sigma_deg: f64,
    /// Minimum elevation for a site to see an object, degrees.
    pub elevation_mask_deg: f64,
    /// Decision step, seconds.
    pub step_s: f64,
    /// Largest RK4 substep inside a decision step, seconds.
    pub max_substep_s: f64,
    /// Number of decision steps (the horizon is `horizon_steps * step_s` seconds).
    pub horizon_steps: usize,
    /// Discount factor.
    pub discount: f64,
    /// Power spectral density `q` of the OOI's white-acceleration process noise, m^2/s^3 per axis.
    pub process_noise_psd: f64,
    /// Initial OOI position uncertainty (1 sigma per ECI axis), metres.
    pub initial_position_sigma_m: f64,
    /// Initial OOI velocity uncertainty (1 sigma per ECI axis), m/s.
    pub initial_velocity_sigma_mps: f64,
    /// The OOI's ballistic coefficient under each hypothesis, m^2/kg.
    pub hypothesis_ballistic_coefficients: Vec<f64>,
    /// The decision probability `p = 1 - eps`.
    pub decision_probability: f64,
    /// The decision deadline `tau`, seconds (steps `t` with `t * step_s <= tau`).
    pub decision_deadline_s: f64,
    /// Perturbations included in the dynamics.
    pub forces: ForceModel,
    /// The rule that makes the nominal tasking plan.
    pub nominal_plan: NominalPlanRule,
}

fn object(name: &str, alt: f64, inc: f64, raan: f64, u: f64) -> ObjectParams {
    ObjectParams {
        name: name.into(),
        altitude_km: alt,
        inclination_deg: inc,
        raan_deg: raan,
        argument_of_latitude_deg: u,
        ballistic_coefficient: 0.022,
    }
}

impl Default for SdaParams {
    fn default() -> Self {
        Self {
            objects: vec![
                object("OOI", 400.0, 51.6, 0.0, 0.0),
                object("SO-1", 420.0, 51.6, 0.0, -4.0),
                object("SO-2", 380.0, 51.0, 2.0, 5.0),
                object("SO-3", 410.0, 51.6, -1.0, 9.0),
                object("SO-4", 390.0, 52.0, 1.0, -9.0),
            ],
            sites: [20.0, 55.0, 90.0]
                .into_iter()
                .map(|u| SiteParams::UnderGroundTrack {
                    argument_of_latitude_deg: u,
                })
                .collect(),
            range_sigma_m: 10.0,
            angle_sigma_deg: 0.01,
            elevation_mask_deg: 10.0,
            step_s: 60.0,
            max_substep_s: 10.0,
            horizon_steps: 60,
            discount: 0.95,
            process_noise_psd: 1e-10,
            initial_position_sigma_m: 50.0,
            initial_velocity_sigma_mps: 0.05,
            hypothesis_ballistic_coefficients: vec![0.022, 1.1, 5.5],
            decision_probability: 0.8,
            decision_deadline_s: 1600.0,
            forces: ForceModel::default(),
            nominal_plan: NominalPlanRule::table1(5),
        }
    }
}

fn positive(field: &str, v: f64) -> Result<(), Error> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(field, v, "must be finite and > 0"))
    }
}

fn non_negative(field: &str, v: f64) -> Result<(), Error> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(field, v, "must be finite and >= 0"))
    }
}

fn finite(field: &str, v: f64) -> Result<(), Error> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::invalid(field, v, "must be finite"))
    }
}

impl SdaParams {
    /// Checks every field; the error names the first offending one.
    pub fn validate(&self) -> Result<(), Error> {
        if self.objects.is_empty() {
            return Err(Error::invalid(
                "objects",
                0,
                "need at least the object of interest (objects[0])",
            ));
        }
        for (i, o) in self.objects.iter().enumerate() {
            let f = |name: &str| format!("objects[{i}].{name}");
            let alt = o.altitude_km;
            if !(alt.is_finite() && (150.0..=2000.0).contains(&alt)) {
                return Err(Error::invalid(
                    f("altitude_km"),
                    alt,
                    "must be in [150, 2000] km (LEO above the dense atmosphere)",
                ));
            }
            let inc = o.inclination_deg;
            if !(inc.is_finite() && (0.0..=180.0).contains(&inc)) {
                return Err(Error::invalid(
                    f("inclination_deg"),
                    inc,
                    "must be in [0, 180]",
                ));
            }
            finite(&f("raan_deg"), o.raan_deg)?;
            finite(&f("argument_of_latitude_deg"), o.argument_of_latitude_deg)?;
            non_negative(&f("ballistic_coefficient"), o.ballistic_coefficient)?;
        }
        if self.sites.is_empty() || self.sites.len() > MAX_SENSORS {
            return Err(Error::invalid(
                "sites",
                self.sites.len(),
                format!("need between 1 and {MAX_SENSORS} sensors"),
            ));
        }
        let inc0 = self.objects[0].inclination_deg;
        for (j, s) in self.sites.iter().enumerate() {
            match s {
                SiteParams::UnderGroundTrack {
                    argument_of_latitude_deg: u,
                } => {
                    if !(u.is_finite() && (0.0..360.0).contains(u)) {
                        return Err(Error::invalid(
                            format!("sites[{j}].argument_of_latitude_deg"),
                            u,
                            "must be in [0, 360)",
                        ));
                    }
                    if !(1.0..=179.0).contains(&inc0) {
                        return Err(Error::invalid(
                            format!("sites[{j}]"),
                            inc0,
                            "a site under the ground track needs an inclined OOI orbit (1..179 deg) to define the argument of latitude",
                        ));
                    }
                }
                SiteParams::Given {
                    latitude_deg,
                    longitude_deg,
                    altitude_m,
                } => {
                    if !(latitude_deg.is_finite() && latitude_deg.abs() <= 90.0) {
                        return Err(Error::invalid(
                            format!("sites[{j}].latitude_deg"),
                            latitude_deg,
                            "must be in [-90, 90]",
                        ));
                    }
                    finite(&format!("sites[{j}].longitude_deg"), *longitude_deg)?;
                    if !(altitude_m.is_finite() && (-500.0..=10_000.0).contains(altitude_m)) {
                        return Err(Error::invalid(
                            format!("sites[{j}].altitude_m"),
                            altitude_m,
                            "must be in [-500, 10000] m",
                        ));
                    }
                }
            }
        }
        positive("range_sigma_m", self.range_sigma_m)?;
        positive("angle_sigma_deg", self.angle_sigma_deg)?;
        let m = self.elevation_mask_deg;
        if !(m.is_finite() && (-90.0..90.0).contains(&m)) {
            return Err(Error::invalid(
                "elevation_mask_deg",
                m,
                "must be in [-90, 90)",
            ));
        }
        positive("step_s", self.step_s)?;
        positive("max_substep_s", self.max_substep_s)?;
        if self.max_substep_s > self.step_s {
            return Err(Error::invalid(
                "max_substep_s",
                self.max_substep_s,
                format!("must not exceed step_s = {}", self.step_s),
            ));
        }
        if self.horizon_steps == 0 || self.horizon_steps > 100_000 {
            return Err(Error::invalid(
                "horizon_steps",
                self.horizon_steps,
                "must be in 1..=100000",
            ));
        }
        let g = self.discount;
        if !(g.is_finite() && g > 0.0 && g <= 1.0) {
            return Err(Error::invalid("discount", g, "must be in (0, 1]"));
        }
        non_negative("process_noise_psd", self.process_noise_psd)?;
        positive("initial_position_sigma_m", self.initial_position_sigma_m)?;
        positive(
            "initial_velocity_sigma_mps",
            self.initial_velocity_sigma_mps,
        )?;
        if self.hypothesis_ballistic_coefficients.is_empty() {
            return Err(Error::invalid(
                "hypothesis_ballistic_coefficients",
                "[]",
                "need at least one hypothesis",
            ));
        }
        for (i, &b) in self.hypothesis_ballistic_coefficients.iter().enumerate() {
            non_negative(&format!("hypothesis_ballistic_coefficients[{i}]"), b)?;
        }
        let p = self.decision_probability;
        if !(p.is_finite() && p > 0.0 && p <= 1.0) {
            return Err(Error::invalid(
                "decision_probability",
                p,
                "must be in (0, 1]",
            ));
        }
        non_negative("decision_deadline_s", self.decision_deadline_s)?;
        self.nominal_plan.validate(self.objects.len())?;
        Ok(())
    }

    /// The last step `t` at which a decision is in time: the largest `t` with `t * step_s <= tau`.
    pub fn deadline_step(&self) -> usize {
        (self.decision_deadline_s / self.step_s + 1e-9).floor() as usize
    }
}
