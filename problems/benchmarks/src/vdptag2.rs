//! VDPTag2 (Sunberg & Kochenderfer 2018; VDPTag2.jl): an agent tags a target that drifts along a
//! Van der Pol field, observed through 8 noisy range beams.

use mdh_core::{Actions, Error, ObservationModel, Pomdp, Result};
use nalgebra::{SVector, Vector2};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use std::f64::consts::PI;

/// Four barrier segments on the axes, from `start` to `start + len` away from the origin in each
/// cardinal direction (VDPTag2.jl's `CardinalBarriers`). The agent stops just before a barrier
/// it would cross; the target passes through.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CardinalBarriers {
    /// Distance of each segment's inner end from the origin.
    pub start: f64,
    /// Length of each segment.
    pub len: f64,
}

impl CardinalBarriers {
    /// The barriers of the published VDPTag runs: `(0.2, 1.8)`.
    pub const PUBLISHED: Self = Self {
        start: 0.2,
        len: 1.8,
    };

    /// Where a move from `from` by `delta` ends: `from + delta`, or just before the first barrier
    /// segment the move would cross (at fraction `u - 2 eps` of the move, as VDPTag2.jl).
    pub fn stop(&self, from: Vector2<f64>, delta: Vector2<f64>) -> Vector2<f64> {
        let mut shortest = 1.0 + 2.0 * f64::EPSILON;
        for dir in [
            Vector2::new(1.0, 0.0),
            Vector2::new(0.0, 1.0),
            Vector2::new(-1.0, 0.0),
            Vector2::new(0.0, -1.0),
        ] {
            let p = dir * self.start;
            let r = dir * self.len;
            let rxs = cross(r, delta);
            if rxs.abs() < 1e-12 {
                continue; // parallel: no stop
            }
            let qmp = from - p;
            let u = cross(qmp, r) / rxs; // fraction along the move
            let t = cross(qmp, delta) / rxs; // fraction along the barrier
            if (0.0..shortest).contains(&u) && (0.0..=1.0).contains(&t) {
                shortest = u;
            }
        }
        from + delta * (shortest - 2.0 * f64::EPSILON)
    }
}

fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Parameters of [`VdpTag2`]; the defaults are VDPTag2.jl's (no barriers).
#[derive(Debug, Clone, PartialEq)]
pub struct VdpTag2Params {
    /// Van der Pol parameter `mu` (field `dx = mu (x - x^3/3 - y)`, `dy = x / mu`).
    pub mu: f64,
    /// Agent speed (distance per unit time).
    pub agent_speed: f64,
    /// RK4 integration step.
    pub dt: f64,
    /// Duration of one decision step (`step_size / dt` RK4 substeps).
    pub step_size: f64,
    /// The target is tagged when it is closer than this after the move.
    pub tag_radius: f64,
    /// Reward for a tag.
    pub tag_reward: f64,
    /// Cost of every step without a tag.
    pub step_cost: f64,
    /// Standard deviation of the target's position noise per coordinate and step.
    pub pos_std: f64,
    /// Whether a tag ends the episode.
    pub tag_terminate: bool,
    /// Discount factor.
    pub discount: f64,
    /// Cost of looking (the accurate measurement).
    pub meas_cost: f64,
    /// Range noise of the target's beam when looking.
    pub active_meas_std: f64,
    /// Range noise otherwise (the target's beam when not looking, and every other beam).
    pub meas_std: f64,
    /// Optional barriers that block the agent.
    pub barriers: Option<CardinalBarriers>,
}

impl Default for VdpTag2Params {
    fn default() -> Self {
        Self {
            mu: 2.0,
            agent_speed: 1.0,
            dt: 0.1,
            step_size: 0.5,
            tag_radius: 0.1,
            tag_reward: 100.0,
            step_cost: 1.0,
            pos_std: 0.05,
            tag_terminate: true,
            discount: 0.95,
            meas_cost: 5.0,
            active_meas_std: 0.1,
            meas_std: 5.0,
            barriers: None,
        }
    }
}

impl VdpTag2Params {
    /// The published validation setting: defaults with [`CardinalBarriers::PUBLISHED`].
    pub fn with_barriers() -> Self {
        Self {
            barriers: Some(CardinalBarriers::PUBLISHED),
            ..Self::default()
        }
    }

    /// Checks every parameter; the error names the field.
    pub fn validate(&self) -> Result<()> {
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::invalid(field, v, "must be a finite number > 0"))
            }
        };
        let non_negative = |field: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(Error::invalid(field, v, "must be a finite number >= 0"))
            }
        };
        positive("mu", self.mu)?;
        non_negative("agent_speed", self.agent_speed)?;
        positive("dt", self.dt)?;
        positive("step_size", self.step_size)?;
        if (self.step_size / self.dt).round() < 1.0 {
            return Err(Error::invalid(
                "step_size",
                self.step_size,
                format!("must be at least dt ({})", self.dt),
            ));
        }
        non_negative("tag_radius", self.tag_radius)?;
        if !self.tag_reward.is_finite() {
            return Err(Error::invalid(
                "tag_reward",
                self.tag_reward,
                "must be finite",
            ));
        }
        if !self.step_cost.is_finite() {
            return Err(Error::invalid(
                "step_cost",
                self.step_cost,
                "must be finite",
            ));
        }
        non_negative("pos_std", self.pos_std)?;
        if !(self.discount > 0.0 && self.discount <= 1.0) {
            return Err(Error::invalid(
                "discount",
                self.discount,
                "must lie in (0, 1]",
            ));
        }
        if !self.meas_cost.is_finite() {
            return Err(Error::invalid(
                "meas_cost",
                self.meas_cost,
                "must be finite",
            ));
        }
        positive("active_meas_std", self.active_meas_std)?;
        positive("meas_std", self.meas_std)?;
        if let Some(b) = self.barriers {
            non_negative("barriers.start", b.start)?;
            positive("barriers.len", b.len)?;
        }
        Ok(())
    }
}

/// State: agent and target positions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagState {
    /// Agent position.
    pub agent: Vector2<f64>,
    /// Target position.
    pub target: Vector2<f64>,
}

/// Action: a heading and whether to take the accurate (costly) measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagAction {
    /// Take the accurate measurement of the target's beam.
    pub look: bool,
    /// Heading of the move, radians.
    pub angle: f64,
}

/// Observation: the 8 range readings, beam `i` covering angles `(45 i, 45 (i + 1)]` degrees.
pub type TagObservation = SVector<f64, 8>;

/// The VDPTag2 POMDP.
#[derive(Debug, Clone, PartialEq)]
pub struct VdpTag2 {
    params: VdpTag2Params,
    substeps: usize,
    /// `ln meas_std + ln sqrt(2 pi)` and `ln active_meas_std + ln sqrt(2 pi)`, precomputed for the
    /// likelihood.
    log_norm: f64,
    log_norm_active: f64,
    /// `1 / mu` (the field's `x / mu` without a division in the hot loop).
    inv_mu: f64,
}

impl Default for VdpTag2 {
    fn default() -> Self {
        Self::new(VdpTag2Params::default()).expect("the default parameters are valid")
    }
}

const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;

impl VdpTag2 {
    /// Builds the problem after validating `params`.
    pub fn new(params: VdpTag2Params) -> Result<Self> {
        params.validate()?;
        let substeps = (params.step_size / params.dt).round() as usize;
        Ok(Self {
            log_norm: params.meas_std.ln() + LN_SQRT_2PI,
            log_norm_active: params.active_meas_std.ln() + LN_SQRT_2PI,
            inv_mu: 1.0 / params.mu,
            params,
            substeps,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &VdpTag2Params {
        &self.params
    }

    /// The Van der Pol field `(mu (x - x^3/3 - y), x / mu)`.
    pub fn vdp_field(&self, p: Vector2<f64>) -> Vector2<f64> {
        const THIRD: f64 = 1.0 / 3.0;
        let mu = self.params.mu;
        Vector2::new(
            mu * (p.x - p.x * p.x * p.x * THIRD - p.y),
            p.x * self.inv_mu,
        )
    }

    /// One classical RK4 step of length `dt` along the field.
    pub fn rk4_step(&self, p: Vector2<f64>) -> Vector2<f64> {
        let h = self.params.dt;
        let k1 = self.vdp_field(p);
        let k2 = self.vdp_field(p + k1 * (h / 2.0));
        let k3 = self.vdp_field(p + k2 * (h / 2.0));
        let k4 = self.vdp_field(p + k3 * h);
        const SIXTH: f64 = 1.0 / 6.0;
        p + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h * SIXTH)
    }

    /// The noise-free target position after one decision step (`step_size / dt` RK4 steps).
    pub fn next_ml_target(&self, mut p: Vector2<f64>) -> Vector2<f64> {
        for _ in 0..self.substeps {
            p = self.rk4_step(p);
        }
        p
    }

    /// VDPTag2.jl's `ToNextML` heading: from `agent` towards the target's next noise-free
    /// position.
    pub fn ml_heading(&self, agent: Vector2<f64>, target: Vector2<f64>) -> f64 {
        let d = self.next_ml_target(target) - agent;
        d.y.atan2(d.x)
    }

    /// The index (0..8) of the beam containing the direction `rel`: beam `i` covers
    /// `(45 i, 45 (i + 1)]` degrees (a zero vector falls in beam 7).
    pub fn active_beam(rel: Vector2<f64>) -> usize {
        // The octant by sign and magnitude comparisons (no atan2), with VDPTag2.jl's half-open
        // sectors: e.g. exactly 45 degrees is beam 0, exactly 0 degrees is beam 7.
        let (x, y) = (rel.x, rel.y);
        if y > 0.0 {
            if x > 0.0 {
                if y <= x { 0 } else { 1 }
            } else if x == 0.0 {
                1
            } else if y >= -x {
                2
            } else {
                3
            }
        } else if y < 0.0 {
            if x < 0.0 {
                if -y <= -x { 4 } else { 5 }
            } else if x == 0.0 {
                5
            } else if -y >= x {
                6
            } else {
                7
            }
        } else if x < 0.0 || (x == 0.0 && x.is_sign_negative()) {
            3 // exactly 180 degrees (atan2(0, -0) = pi as well)
        } else {
            7 // exactly 0 degrees, or the zero vector (angle 0 -> 360)
        }
    }

    /// [`Self::active_beam`] written with `atan2`, as VDPTag2.jl (the reference for the tests).
    #[cfg(test)]
    fn active_beam_atan2(rel: Vector2<f64>) -> usize {
        let mut angle = rel.y.atan2(rel.x);
        while angle <= 0.0 {
            angle += 2.0 * PI;
        }
        let bm = (8.0 * angle / (2.0 * PI)).ceil() as i64;
        (bm.clamp(1, 8) - 1) as usize
    }

    /// The agent's position after moving from `agent` with heading `angle` (stopped by barriers).
    pub fn move_agent(&self, agent: Vector2<f64>, angle: f64) -> Vector2<f64> {
        let step = self.params.agent_speed * self.params.step_size;
        let delta = Vector2::new(angle.cos(), angle.sin()) * step;
        match &self.params.barriers {
            None => agent + delta,
            Some(b) => b.stop(agent, delta),
        }
    }

    /// Whether the agent tags the target in `s`.
    pub fn tagged(&self, s: &TagState) -> bool {
        (s.agent - s.target).norm() < self.params.tag_radius
    }
}

impl Pomdp for VdpTag2 {
    type State = TagState;
    type Action = TagAction;
    type Observation = TagObservation;

    fn discount(&self) -> f64 {
        self.params.discount
    }

    fn is_terminal(&self, s: &TagState) -> bool {
        self.params.tag_terminate && self.tagged(s)
    }

    /// Agent at the origin, target uniform on `[-4, 4]^2`.
    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> TagState {
        let x = 8.0 * rng.random::<f64>() - 4.0;
        let y = 8.0 * rng.random::<f64>() - 4.0;
        TagState {
            agent: Vector2::zeros(),
            target: Vector2::new(x, y),
        }
    }

    fn actions(&self) -> Actions<'_, TagAction> {
        Actions::Continuous
    }

    /// Look with probability 1/2; heading uniform on `[0, 2 pi)`.
    fn sample_action<R: Rng + ?Sized>(&self, _: &TagState, rng: &mut R) -> TagAction {
        let look = rng.random::<bool>();
        TagAction {
            look,
            angle: 2.0 * PI * rng.random::<f64>(),
        }
    }

    fn transition<R: Rng + ?Sized>(&self, s: &TagState, a: &TagAction, rng: &mut R) -> TagState {
        let ml = self.next_ml_target(s.target);
        let nx: f64 = rng.sample(StandardNormal);
        let ny: f64 = rng.sample(StandardNormal);
        TagState {
            agent: self.move_agent(s.agent, a.angle),
            target: ml + Vector2::new(nx, ny) * self.params.pos_std,
        }
    }

    fn observation<R: Rng + ?Sized>(
        &self,
        _: &TagState,
        a: &TagAction,
        sp: &TagState,
        rng: &mut R,
    ) -> TagObservation {
        let rel = sp.target - sp.agent;
        let beam = Self::active_beam(rel);
        let std = self.params.meas_std;
        let mut o = TagObservation::zeros();
        for (i, v) in o.iter_mut().enumerate() {
            let z: f64 = rng.sample(StandardNormal);
            *v = if i == beam {
                let s = if a.look {
                    self.params.active_meas_std
                } else {
                    std
                };
                rel.norm() + s * z
            } else {
                1.0 + std * z
            };
        }
        o
    }

    /// `+tag_reward` on a tag after the move, else `-step_cost`; `-meas_cost` more when looking.
    fn reward(&self, _: &TagState, a: &TagAction, sp: &TagState) -> f64 {
        let base = if self.tagged(sp) {
            self.params.tag_reward
        } else {
            -self.params.step_cost
        };
        if a.look {
            base - self.params.meas_cost
        } else {
            base
        }
    }
}

impl ObservationModel for VdpTag2 {
    /// Sum of the 8 beams' Gaussian log-densities (the active beam centred on the distance).
    fn observation_log_likelihood(
        &self,
        _: &TagState,
        a: &TagAction,
        sp: &TagState,
        o: &TagObservation,
    ) -> f64 {
        let rel = sp.target - sp.agent;
        let beam = Self::active_beam(rel);
        let inv = 1.0 / self.params.meas_std;
        let mut z2 = 0.0;
        for (i, &v) in o.iter().enumerate() {
            if i != beam {
                let z = (v - 1.0) * inv;
                z2 += z * z;
            }
        }
        let (std, norm) = if a.look {
            (self.params.active_meas_std, self.log_norm_active)
        } else {
            (self.params.meas_std, self.log_norm)
        };
        let za = (o[beam] - rel.norm()) / std;
        -0.5 * (z2 + za * za) - 7.0 * self.log_norm - norm
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mdh_core::rng_from_seed;

    #[test]
    fn field_and_rk4_match_a_fine_integration() {
        let p = VdpTag2::default();
        let x = Vector2::new(1.5, -0.7);
        let f = p.vdp_field(x);
        assert!((f.x - 2.0 * (1.5 - 1.5f64.powi(3) / 3.0 + 0.7)).abs() < 1e-12);
        assert!((f.y - 0.75).abs() < 1e-12);
        // Reference: RK4 with 1000 substeps of 0.0005 over the same 0.5 time units (error ~1e-13).
        let fine = VdpTag2::new(VdpTag2Params {
            dt: 0.0005,
            ..Default::default()
        })
        .unwrap();
        for start in [
            Vector2::new(1.5, -0.7),
            Vector2::new(-3.0, 2.5),
            Vector2::new(0.1, 0.2),
        ] {
            let coarse = p.next_ml_target(start);
            let reference = fine.next_ml_target(start);
            // Global RK4 error O(dt^4) with dt = 0.1 on this stiff-ish field: well below 1e-2.
            assert!(
                (coarse - reference).norm() < 2e-3,
                "{start:?}: {coarse:?} vs {reference:?}"
            );
            assert!((coarse - start).norm() > 1e-3);
        }
    }

    #[test]
    fn beams_cover_45_degree_sectors() {
        let at = |deg: f64| {
            let r = deg.to_radians();
            VdpTag2::active_beam(Vector2::new(r.cos(), r.sin()))
        };
        assert_eq!(at(10.0), 0);
        assert_eq!(at(44.9), 0);
        assert_eq!(at(45.1), 1);
        assert_eq!(at(100.0), 2);
        assert_eq!(at(181.0), 4);
        assert_eq!(at(-10.0), 7);
        assert_eq!(at(-46.0), 6);
        assert_eq!(VdpTag2::active_beam(Vector2::new(1.0, 0.0)), 7); // angle 0 -> 360 degrees
        assert_eq!(VdpTag2::active_beam(Vector2::new(0.0, 1.0)), 1); // exactly 90 -> (45, 90]
        // The comparison version agrees with the atan2 reference on the axes, the diagonals, zero
        // and random directions.
        let mut pts = vec![Vector2::zeros()];
        for x in [-1.0, -0.0, 0.0, 1.0, 2.0] {
            for y in [-2.0, -1.0, -0.0, 0.0, 1.0] {
                pts.push(Vector2::new(x, y));
            }
        }
        let mut rng = rng_from_seed(12);
        for _ in 0..20_000 {
            pts.push(Vector2::new(
                rng.random::<f64>() * 2.0 - 1.0,
                rng.random::<f64>() * 2.0 - 1.0,
            ));
        }
        for p in pts {
            assert_eq!(
                VdpTag2::active_beam(p),
                VdpTag2::active_beam_atan2(p),
                "{p:?}"
            );
        }
    }

    #[test]
    fn likelihood_is_the_product_of_beam_gaussians() {
        let p = VdpTag2::default();
        let s = TagState {
            agent: Vector2::new(0.0, 0.0),
            target: Vector2::new(1.0, 1.0),
        };
        let o = TagObservation::from_column_slice(&[0.5, 1.3, -2.0, 4.0, 1.0, 0.0, 7.0, 1.1]);
        let pdf = |x: f64, m: f64, sd: f64| {
            (-(x - m) * (x - m) / (2.0 * sd * sd)).exp() / (sd * (2.0 * PI).sqrt())
        };
        for look in [false, true] {
            let a = TagAction { look, angle: 0.0 };
            // The target is at 45 degrees: beam 0.
            let sd0 = if look { 0.1 } else { 5.0 };
            let mut expect = pdf(o[0], 2f64.sqrt(), sd0);
            for i in 1..8 {
                expect *= pdf(o[i], 1.0, 5.0);
            }
            let got = p.observation_log_likelihood(&s, &a, &s, &o);
            assert!(
                (got - expect.ln()).abs() < 1e-10,
                "{got} vs {}",
                expect.ln()
            );
        }
    }

    #[test]
    fn observations_have_the_stated_moments() {
        let p = VdpTag2::default();
        let s = TagState {
            agent: Vector2::new(0.0, 0.0),
            target: Vector2::new(0.0, -2.0), // 270 degrees: beam 5
        };
        let a = TagAction {
            look: true,
            angle: 0.0,
        };
        let mut rng = rng_from_seed(4);
        let n = 20_000;
        let (mut m5, mut v5, mut m0) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let o = p.observation(&s, &a, &s, &mut rng);
            m5 += o[5];
            v5 += (o[5] - 2.0) * (o[5] - 2.0);
            m0 += o[0];
        }
        let (m5, sd5, m0) = (m5 / n as f64, (v5 / n as f64).sqrt(), m0 / n as f64);
        // SEMs: 0.1/141 and 5/141 = 0.035; bounds at about 4 SEM.
        assert!((m5 - 2.0).abs() < 0.003, "{m5}");
        assert!((sd5 - 0.1).abs() < 0.003, "{sd5}");
        assert!((m0 - 1.0).abs() < 0.15, "{m0}");
    }

    #[test]
    fn transition_moves_agent_and_target() {
        let p = VdpTag2::default();
        let s = TagState {
            agent: Vector2::new(0.0, 0.0),
            target: Vector2::new(1.0, 2.0),
        };
        let a = TagAction {
            look: false,
            angle: PI / 2.0,
        };
        let mut rng = rng_from_seed(9);
        let n = 5000;
        let mut mean = Vector2::zeros();
        for _ in 0..n {
            let sp = p.transition(&s, &a, &mut rng);
            assert!((sp.agent - Vector2::new(0.0, 0.5)).norm() < 1e-12);
            mean += sp.target;
        }
        mean /= n as f64;
        // 0.05 / sqrt(5000) = 7e-4 per coordinate.
        assert!((mean - p.next_ml_target(s.target)).norm() < 3e-3);
        let tag = TagState {
            agent: Vector2::new(0.0, 0.0),
            target: Vector2::new(0.05, 0.0),
        };
        assert_eq!(p.reward(&s, &a, &tag), 100.0);
        assert!(p.is_terminal(&tag));
        let look = TagAction {
            look: true,
            angle: 0.0,
        };
        assert_eq!(p.reward(&s, &look, &s), -6.0);
    }

    #[test]
    fn barriers_stop_the_agent() {
        let b = CardinalBarriers::PUBLISHED;
        // Crossing the +x barrier (y = 0, x in [0.2, 2]) from below stops just short of it.
        let stop = b.stop(Vector2::new(1.0, -0.2), Vector2::new(0.0, 0.5));
        assert!((stop.x - 1.0).abs() < 1e-12);
        assert!(stop.y < 0.0 && stop.y > -1e-9, "{stop:?}");
        // Passing beside a barrier (x = 0.1 < start) is free.
        let free = b.stop(Vector2::new(0.1, -0.2), Vector2::new(0.0, 0.5));
        assert!((free - Vector2::new(0.1, 0.3)).norm() < 1e-12);
        // Beyond the far end (x = 2.5) is free too.
        let far = b.stop(Vector2::new(2.5, -0.2), Vector2::new(0.0, 0.5));
        assert!((far - Vector2::new(2.5, 0.3)).norm() < 1e-12);
        let p = VdpTag2::new(VdpTag2Params::with_barriers()).unwrap();
        let moved = p.move_agent(Vector2::new(-0.1, 1.0), 0.0);
        assert!(moved.x < 0.0 && moved.x > -1e-9);
    }

    #[test]
    fn invalid_params_name_the_field() {
        let field = |p: VdpTag2Params| match VdpTag2::new(p) {
            Err(Error::InvalidParameter { field, .. }) => field,
            other => panic!("{other:?}"),
        };
        assert_eq!(
            field(VdpTag2Params {
                meas_std: 0.0,
                ..Default::default()
            }),
            "meas_std"
        );
        assert_eq!(
            field(VdpTag2Params {
                discount: 1.5,
                ..Default::default()
            }),
            "discount"
        );
        assert_eq!(
            field(VdpTag2Params {
                barriers: Some(CardinalBarriers {
                    start: 0.2,
                    len: f64::NAN
                }),
                ..Default::default()
            }),
            "barriers.len"
        );
    }
}
