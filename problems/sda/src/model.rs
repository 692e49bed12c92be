//! The SDA POMDP: the OOI's orbit under one drag hypothesis, the nominal tasking plan, re-tasking
//! actions, radar observations, and its Gaussian (UKF) view.

use crate::params::{MAX_SENSORS, NominalPlanRule, SdaParams, SiteParams};
use crate::physics::{
    ForceModel, GroundSite, OrbitState, Topocentric, argument_of_latitude, circular_state,
    earth_rotation, eci_to_ecef, propagate, propagate_lanes, rk4_step, rotate_to_ecef, wrap_pi,
    wrap_two_pi,
};
use mdh_core::{Actions, Error, GaussianModel, ObservationModel, Pomdp, Vectorizer};
use nalgebra::{SMatrix, SVector, Vector3};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use std::sync::Arc;

const DEG: f64 = std::f64::consts::PI / 180.0;

/// One measurement block: range (m), azimuth (rad, `[0, 2 pi)`), elevation (rad).
pub type RadarMeasurement = SVector<f64, 3>;

/// The state: the OOI's ECI state and the decision step `t` (time `t * step_s` after the epoch).
///
/// The other catalogued objects are not part of the state: they follow their known nominal orbits
/// (catalogue maintenance keeps them well determined), so they matter only for visibility and the
/// nominal plan.
#[derive(Debug, Clone, PartialEq)]
pub struct SdaState {
    /// The OOI's ECI position and velocity (m, m/s).
    pub x: OrbitState,
    /// Decision step.
    pub t: usize,
}

/// A tasking decision for one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SdaAction {
    /// Follow the nominal plan.
    Nominal,
    /// Follow the nominal plan but task sensor `j` (0-based) to the OOI for this step.
    Retask(usize),
}

/// The OOI measurements of one step: one (range, az, el) block per sensor that was tasked to the
/// OOI and saw it, with the sensor's index. Fixed capacity, no heap allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SdaObservation {
    len: usize,
    sensors: [usize; MAX_SENSORS],
    values: [RadarMeasurement; MAX_SENSORS],
}

impl Default for SdaObservation {
    fn default() -> Self {
        Self::empty()
    }
}

impl SdaObservation {
    /// No measurement.
    pub fn empty() -> Self {
        Self {
            len: 0,
            sensors: [0; MAX_SENSORS],
            values: [RadarMeasurement::zeros(); MAX_SENSORS],
        }
    }

    /// Appends the measurement of `sensor`; fails when full.
    pub fn push(&mut self, sensor: usize, z: RadarMeasurement) -> Result<(), Error> {
        if self.len >= MAX_SENSORS {
            return Err(Error::invalid(
                "observation",
                self.len + 1,
                format!("at most {MAX_SENSORS} measurement blocks"),
            ));
        }
        self.sensors[self.len] = sensor;
        self.values[self.len] = z;
        self.len += 1;
        Ok(())
    }

    /// Number of measurement blocks.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing was measured.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Sensor index of block `k`.
    pub fn sensor(&self, k: usize) -> usize {
        self.sensors[..self.len][k]
    }

    /// Value of block `k`.
    pub fn value(&self, k: usize) -> RadarMeasurement {
        self.values[..self.len][k]
    }

    /// `(sensor, measurement)` pairs.
    pub fn iter(&self) -> impl Iterator<Item = (usize, RadarMeasurement)> + '_ {
        self.sensors[..self.len]
            .iter()
            .copied()
            .zip(self.values[..self.len].iter().copied())
    }
}

/// What every hypothesis shares: sites, the catalogue's predicted positions, visibility and the
/// nominal plan.
#[derive(Debug)]
struct Scenario {
    sites: Vec<GroundSite>,
    /// `positions[o][k]`: ECI position of object `o` at time `k * step_s` (nominal dynamics;
    /// the OOI from its initial mean with its catalogued ballistic coefficient).
    positions: Vec<Vec<Vector3<f64>>>,
    /// `visible[k][j * n_obj + o]`: site `j` sees object `o` at time `k * step_s`.
    visible: Vec<Vec<bool>>,
    /// `plan[t][j]`: the object sensor `j` is tasked to at step `t` (measured at `(t+1) step_s`).
    plan: Vec<Vec<Option<usize>>>,
    /// `rotation[k]`: [`earth_rotation`] at time `k * step_s` for `k` in `0..=horizon`, computed
    /// once (every sigma point of a measurement update is observed at the same step).
    rotation: Vec<(f64, f64)>,
    x0: OrbitState,
}

/// The SDA POMDP for one hypothesis on the OOI's ballistic coefficient.
#[derive(Debug, Clone)]
pub struct Sda {
    params: SdaParams,
    b: f64,
    scenario: Arc<Scenario>,
    actions: Vec<SdaAction>,
    sin_mask: f64,
    sigma: SVector<f64, 3>,
    q: SMatrix<f64, 6, 6>,
    /// Per-axis lower Cholesky factor of the white-acceleration noise: (l11, l21, l22).
    q_chol: (f64, f64, f64),
    /// The vector level of the batched sigma-point propagation (`MDH_SIMD`; never changes a
    /// result).
    simd: Vectorizer,
}

/// Index of the object of interest in the catalogue.
pub const OOI: usize = 0;

fn site_under_track(params: &SdaParams, u_target_deg: f64) -> Result<GroundSite, Error> {
    let o = &params.objects[OOI];
    let mut x = initial_mean(params);
    let u0 = argument_of_latitude(&x);
    let delta = wrap_two_pi(u_target_deg * DEG - u0);
    let h = params.max_substep_s;
    let a = crate::physics::R_EARTH + o.altitude_km * 1e3;
    let period = std::f64::consts::TAU * (a * a * a / crate::physics::GM).sqrt();
    let (mut t, mut progress, mut u_prev) = (0.0, 0.0, u0);
    if delta == 0.0 {
        return Ok(GroundSite::below(&eci_to_ecef(
            &x.fixed_rows::<3>(0).into(),
            0.0,
        )));
    }
    while t < 2.0 * period {
        let next = rk4_step(&x, h, o.ballistic_coefficient, params.forces);
        let u = argument_of_latitude(&next);
        let dp = wrap_pi(u - u_prev);
        if progress + dp >= delta {
            let frac = (delta - progress) / dp;
            let at = rk4_step(&x, frac * h, o.ballistic_coefficient, params.forces);
            let r: Vector3<f64> = at.fixed_rows::<3>(0).into();
            return Ok(GroundSite::below(&eci_to_ecef(&r, t + frac * h)));
        }
        progress += dp;
        u_prev = u;
        x = next;
        t += h;
    }
    Err(Error::invalid(
        "sites",
        u_target_deg,
        "the OOI does not reach this argument of latitude within two orbits",
    ))
}

fn initial_mean(params: &SdaParams) -> OrbitState {
    let o = &params.objects[OOI];
    circular_state(
        o.altitude_km * 1e3,
        o.inclination_deg * DEG,
        o.raan_deg * DEG,
        o.argument_of_latitude_deg * DEG,
    )
}

/// Greedy max-min: each sensor in index order takes the visible object with the fewest planned
/// observations so far (ties by index).
fn greedy_max_min_plan(
    visible: &[Vec<bool>],
    sensors: usize,
    n_obj: usize,
    horizon: usize,
) -> Vec<Vec<Option<usize>>> {
    let mut counts = vec![0usize; n_obj];
    let mut plan = Vec::with_capacity(horizon);
    for t in 0..horizon {
        let mut step = vec![None; sensors];
        for (j, slot) in step.iter_mut().enumerate() {
            let best = (0..n_obj)
                .filter(|&o| visible[t + 1][j * n_obj + o])
                .min_by_key(|&o| (counts[o], o));
            if let Some(o) = best {
                counts[o] += 1;
                *slot = Some(o);
            }
        }
        plan.push(step);
    }
    plan
}

/// Revisit-driven custody: object `o` is due at `last[o] + revisit[o]`; each sensor in index order
/// takes the visible object that is due at the measurement time `(t + 1) step_s` and fell due
/// first (ties by index), and that observation becomes its last; a sensor with no due object
/// visible stays idle.
fn revisit_plan(
    visible: &[Vec<bool>],
    sensors: usize,
    horizon: usize,
    step_s: f64,
    revisit: &[f64],
    last_observed: &[f64],
) -> Vec<Vec<Option<usize>>> {
    let n_obj = revisit.len();
    let mut last = last_observed.to_vec();
    let mut plan = Vec::with_capacity(horizon);
    for t in 0..horizon {
        let time = (t + 1) as f64 * step_s;
        let mut step = vec![None; sensors];
        for (j, slot) in step.iter_mut().enumerate() {
            let best = (0..n_obj)
                .filter(|&o| visible[t + 1][j * n_obj + o] && last[o] + revisit[o] <= time)
                .min_by(|&a, &b| (last[a] + revisit[a]).total_cmp(&(last[b] + revisit[b])));
            if let Some(o) = best {
                last[o] = time;
                *slot = Some(o);
            }
        }
        plan.push(step);
    }
    plan
}

impl Scenario {
    fn build(params: &SdaParams) -> Result<Self, Error> {
        params.validate()?;
        let mut sites = Vec::with_capacity(params.sites.len());
        for s in &params.sites {
            sites.push(match *s {
                SiteParams::UnderGroundTrack {
                    argument_of_latitude_deg,
                } => site_under_track(params, argument_of_latitude_deg)?,
                SiteParams::Given {
                    latitude_deg,
                    longitude_deg,
                    altitude_m,
                } => GroundSite::new(latitude_deg * DEG, longitude_deg * DEG, altitude_m),
            });
        }
        let n_obj = params.objects.len();
        let horizon = params.horizon_steps;
        let x0 = initial_mean(params);
        let mut positions = Vec::with_capacity(n_obj);
        for (i, o) in params.objects.iter().enumerate() {
            let mut x = if i == OOI {
                x0
            } else {
                circular_state(
                    o.altitude_km * 1e3,
                    o.inclination_deg * DEG,
                    o.raan_deg * DEG,
                    o.argument_of_latitude_deg * DEG,
                )
            };
            let mut traj = Vec::with_capacity(horizon + 1);
            for k in 0..=horizon {
                if k > 0 {
                    x = propagate(
                        &x,
                        params.step_s,
                        params.max_substep_s,
                        o.ballistic_coefficient,
                        params.forces,
                    );
                }
                if !x.iter().all(|v| v.is_finite()) {
                    return Err(Error::Model(format!(
                        "object {i} ({}) left the domain during propagation",
                        o.name
                    )));
                }
                traj.push(Vector3::new(x[0], x[1], x[2]));
            }
            positions.push(traj);
        }
        let sin_mask = (params.elevation_mask_deg * DEG).sin();
        let mut visible = Vec::with_capacity(horizon + 1);
        for k in 0..=horizon {
            let time = k as f64 * params.step_s;
            let mut row = vec![false; sites.len() * n_obj];
            for (j, site) in sites.iter().enumerate() {
                for (o, traj) in positions.iter().enumerate() {
                    let m = site.observe_ecef(&eci_to_ecef(&traj[k], time));
                    row[j * n_obj + o] = m.elevation.sin() >= sin_mask;
                }
            }
            visible.push(row);
        }
        let plan = match &params.nominal_plan {
            NominalPlanRule::GreedyMaxMin => {
                greedy_max_min_plan(&visible, sites.len(), n_obj, horizon)
            }
            NominalPlanRule::Revisit {
                revisit_interval_s,
                last_observed_s,
            } => revisit_plan(
                &visible,
                sites.len(),
                horizon,
                params.step_s,
                revisit_interval_s,
                last_observed_s,
            ),
        };
        let rotation = (0..=horizon)
            .map(|k| earth_rotation(k as f64 * params.step_s))
            .collect();
        Ok(Self {
            sites,
            positions,
            visible,
            plan,
            rotation,
            x0,
        })
    }
}

impl Sda {
    /// The SDA POMDP with the OOI's ballistic coefficient `ooi_ballistic_coefficient` (m^2/kg).
    pub fn new(params: SdaParams, ooi_ballistic_coefficient: f64) -> Result<Self, Error> {
        let scenario = Arc::new(Scenario::build(&params)?);
        Self::with_scenario(params, ooi_ballistic_coefficient, scenario)
    }

    /// One POMDP per hypothesis in `params.hypothesis_ballistic_coefficients` (sharing the sites,
    /// catalogue and nominal plan).
    pub fn hypotheses(params: &SdaParams) -> Result<Vec<Sda>, Error> {
        let scenario = Arc::new(Scenario::build(params)?);
        params
            .hypothesis_ballistic_coefficients
            .iter()
            .map(|&b| Self::with_scenario(params.clone(), b, scenario.clone()))
            .collect()
    }

    fn with_scenario(params: SdaParams, b: f64, scenario: Arc<Scenario>) -> Result<Self, Error> {
        if !(b.is_finite() && b >= 0.0) {
            return Err(Error::invalid(
                "ooi_ballistic_coefficient",
                b,
                "must be finite and >= 0",
            ));
        }
        let mut actions = vec![SdaAction::Nominal];
        actions.extend((0..params.sites.len()).map(SdaAction::Retask));
        let qd = params.process_noise_psd;
        let dt = params.step_s;
        let mut q = SMatrix::<f64, 6, 6>::zeros();
        for i in 0..3 {
            q[(i, i)] = qd * dt.powi(3) / 3.0;
            q[(i, i + 3)] = qd * dt * dt / 2.0;
            q[(i + 3, i)] = qd * dt * dt / 2.0;
            q[(i + 3, i + 3)] = qd * dt;
        }
        let q_chol = (
            (qd * dt.powi(3) / 3.0).sqrt(),
            (3.0 * qd * dt).sqrt() / 2.0,
            (qd * dt).sqrt() / 2.0,
        );
        let sa = params.angle_sigma_deg * DEG;
        Ok(Self {
            sin_mask: (params.elevation_mask_deg * DEG).sin(),
            sigma: SVector::<f64, 3>::new(params.range_sigma_m, sa, sa),
            params,
            b,
            scenario,
            actions,
            q,
            q_chol,
            simd: Vectorizer::from_env()?,
        })
    }

    /// The same model with its batched paths run at vector level `simd` instead of `MDH_SIMD`'s
    /// (the results are the same bits; for tests and measurements).
    pub fn with_vectorizer(mut self, simd: Vectorizer) -> Self {
        self.simd = simd;
        self
    }

    /// The scenario parameters.
    pub fn params(&self) -> &SdaParams {
        &self.params
    }

    /// This hypothesis' OOI ballistic coefficient, m^2/kg.
    pub fn ooi_ballistic_coefficient(&self) -> f64 {
        self.b
    }

    /// The ground sites (sensor `j` is `sites()[j]`).
    pub fn sites(&self) -> &[GroundSite] {
        &self.scenario.sites
    }

    /// Number of sensors.
    pub fn sensor_count(&self) -> usize {
        self.scenario.sites.len()
    }

    /// The OOI's initial mean ECI state.
    pub fn initial_mean(&self) -> OrbitState {
        self.scenario.x0
    }

    /// The dynamics' force model.
    pub fn forces(&self) -> ForceModel {
        self.params.forces
    }

    /// The nominal plan: `nominal_plan()[t][j]` is the object sensor `j` is tasked to at step `t`
    /// (`None` when it sees nothing), for `t < horizon_steps`.
    pub fn nominal_plan(&self) -> &[Vec<Option<usize>>] {
        &self.scenario.plan
    }

    /// The target of sensor `j` at step `t` under action `a` (`None`: idle, or past the horizon).
    pub fn assignment(&self, t: usize, a: &SdaAction, j: usize) -> Option<usize> {
        let nominal = self
            .scenario
            .plan
            .get(t)
            .and_then(|s| s.get(j).copied().flatten());
        match *a {
            SdaAction::Retask(r) if r == j && t < self.params.horizon_steps => Some(OOI),
            _ => nominal,
        }
    }

    /// Whether action `a` at step `t` changes the nominal plan (a sensor re-tasked to the OOI that
    /// the plan had tasked elsewhere or left idle). An out-of-range sensor index changes nothing.
    pub fn changes_plan(&self, t: usize, a: &SdaAction) -> bool {
        match *a {
            SdaAction::Nominal => false,
            SdaAction::Retask(j) => {
                j < self.sensor_count()
                    && t < self.params.horizon_steps
                    && self.scenario.plan[t][j] != Some(OOI)
            }
        }
    }

    /// Whether site `j` sees catalogue object `o` at time `k * step_s` on its nominal orbit.
    pub fn nominally_visible(&self, k: usize, j: usize, o: usize) -> bool {
        let n_obj = self.params.objects.len();
        self.scenario.visible[k][j * n_obj + o]
    }

    /// ECI position of catalogue object `o` at time `k * step_s` on its nominal orbit.
    pub fn nominal_position(&self, o: usize, k: usize) -> Vector3<f64> {
        self.scenario.positions[o][k]
    }

    /// Windows `(first, last)` of time indices `k` (time `k * step_s`, `1..=horizon`) during which
    /// site `j` nominally sees object `o`.
    pub fn visibility_windows(&self, o: usize, j: usize) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        let mut start = None;
        for k in 1..=self.params.horizon_steps {
            let v = self.nominally_visible(k, j, o);
            match (v, start) {
                (true, None) => start = Some(k),
                (false, Some(s)) => {
                    out.push((s, k - 1));
                    start = None;
                }
                _ => {}
            }
        }
        if let Some(s) = start {
            out.push((s, self.params.horizon_steps));
        }
        out
    }

    /// Range, azimuth and elevation of an OOI at ECI state `x` from sensor `j` at step time `t`.
    pub fn topocentric(&self, x: &OrbitState, t: usize, j: usize) -> Topocentric {
        let site = &self.scenario.sites[j];
        match self.scenario.rotation.get(t) {
            // the stored rotation of this step: the bits `observe` computes
            Some(&rotation) => {
                site.observe_ecef(&rotate_to_ecef(&Vector3::new(x[0], x[1], x[2]), rotation))
            }
            None => site.observe(x, t as f64 * self.params.step_s),
        }
    }

    /// The noise-free dynamics over one decision step: [`propagate`] over `step_s`, computed as a
    /// batch of one through the lane path of the batched transitions, so that a single state and
    /// a batch give the same bits on every machine (the lanes' `exp` is the same rule everywhere;
    /// on x86-64 glibc with FMA it is `f64::exp`'s, so this is `propagate`'s result bit for bit).
    pub fn propagate_step(&self, x: &OrbitState) -> OrbitState {
        let [y] = self.propagate_batch([x]);
        y
    }

    /// The orbits of `x` integrated in lock-step ([`propagate_lanes`]) at the dispatched vector
    /// level: lane by lane the expressions of [`propagate`].
    fn propagate_batch<const B: usize>(&self, x: [&OrbitState; B]) -> [OrbitState; B] {
        let lanes: [[f64; B]; 6] = std::array::from_fn(|j| std::array::from_fn(|i| x[i][j]));
        let (step, max_sub, b, forces) = (
            self.params.step_s,
            self.params.max_substep_s,
            self.b,
            self.params.forces,
        );
        let y = self.simd.run(
            #[inline(always)]
            move || propagate_lanes(&lanes, step, max_sub, b, forces),
        );
        std::array::from_fn(|i| OrbitState::from_fn(|j, _| y[j][i]))
    }

    /// Adds one step's white-acceleration process noise to `x` (nothing when its PSD is 0).
    fn add_process_noise<R: Rng + ?Sized>(&self, x: &mut OrbitState, rng: &mut R) {
        if self.params.process_noise_psd > 0.0 {
            let (l11, l21, l22) = self.q_chol;
            for i in 0..3 {
                let n1: f64 = rng.sample(StandardNormal);
                let n2: f64 = rng.sample(StandardNormal);
                x[i] += l11 * n1;
                x[i + 3] += l21 * n1 + l22 * n2;
            }
        }
    }

    fn measurement_vector(&self, x: &OrbitState, t: usize, j: usize) -> RadarMeasurement {
        let m = self.topocentric(x, t, j);
        RadarMeasurement::new(m.range, m.azimuth, m.elevation)
    }
}

impl Pomdp for Sda {
    type State = SdaState;
    type Action = SdaAction;
    type Observation = SdaObservation;

    fn discount(&self) -> f64 {
        self.params.discount
    }

    fn is_terminal(&self, s: &SdaState) -> bool {
        s.t >= self.params.horizon_steps
    }

    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> SdaState {
        let mut x = self.scenario.x0;
        for i in 0..3 {
            x[i] += self.params.initial_position_sigma_m * rng.sample::<f64, _>(StandardNormal);
            x[i + 3] +=
                self.params.initial_velocity_sigma_mps * rng.sample::<f64, _>(StandardNormal);
        }
        SdaState { x, t: 0 }
    }

    fn actions(&self) -> Actions<'_, SdaAction> {
        Actions::Finite(&self.actions)
    }

    /// Tasking decides which sensor looks at which object; the OOI's orbit is the same.
    fn transition_ignores_action(&self) -> bool {
        true
    }

    fn transition<R: Rng + ?Sized>(&self, s: &SdaState, _a: &SdaAction, rng: &mut R) -> SdaState {
        let mut x = self.propagate_step(&s.x);
        self.add_process_noise(&mut x, rng);
        SdaState { x, t: s.t + 1 }
    }

    /// The batch's orbits integrated in lock-step (as [`GaussianModel::mean_transitions`], the
    /// same bits as one [`propagate_step`](Sda::propagate_step) each), then each state's process
    /// noise in the order `B` calls of [`transition`](Pomdp::transition) draw it: the same bits
    /// as those calls.
    fn transitions<R: Rng + ?Sized, const B: usize>(
        &self,
        s: [&SdaState; B],
        a: &SdaAction,
        rng: &mut R,
    ) -> [SdaState; B] {
        let mut next = GaussianModel::mean_transitions(self, s, a);
        for n in &mut next {
            self.add_process_noise(&mut n.x, rng);
        }
        next
    }

    fn observation<R: Rng + ?Sized>(
        &self,
        s: &SdaState,
        a: &SdaAction,
        next_state: &SdaState,
        rng: &mut R,
    ) -> SdaObservation {
        let mut o = SdaObservation::empty();
        for j in 0..self.sensor_count() {
            if self.assignment(s.t, a, j) != Some(OOI) {
                continue;
            }
            let m = self.topocentric(&next_state.x, next_state.t, j);
            if m.elevation.sin() < self.sin_mask {
                continue;
            }
            let z = RadarMeasurement::new(
                m.range + self.sigma[0] * rng.sample::<f64, _>(StandardNormal),
                wrap_two_pi(m.azimuth + self.sigma[1] * rng.sample::<f64, _>(StandardNormal)),
                m.elevation + self.sigma[2] * rng.sample::<f64, _>(StandardNormal),
            );
            // capacity is MAX_SENSORS >= sensor_count (validated)
            let _ = o.push(j, z);
        }
        o
    }

    fn reward(&self, s: &SdaState, a: &SdaAction, _: &SdaState) -> f64 {
        if self.changes_plan(s.t, a) { -1.0 } else { 0.0 }
    }

    /// The reward depends on the step and the action only, so a fixed-action rollout's return is
    /// known without propagating the orbit: the same sum, in the same order, as the simulated
    /// rollout (bit-identical). For `Nominal` it is exactly 0.
    fn fixed_action_return(&self, s: &SdaState, a: &SdaAction, depth: usize) -> Option<f64> {
        if *a == SdaAction::Nominal {
            return Some(0.0);
        }
        let gamma = self.discount();
        let (mut value, mut discount) = (0.0, 1.0);
        for t in (s.t..).take(depth) {
            if t >= self.params.horizon_steps {
                break;
            }
            let r = if self.changes_plan(t, a) { -1.0 } else { 0.0 };
            value += discount * r;
            discount *= gamma;
        }
        Some(value)
    }
}

impl ObservationModel for Sda {
    /// Gaussian likelihood of the measurement blocks at `next_state` (azimuth residual wrapped).
    /// The visibility pattern itself is not scored: a block from a sensor that could not see the
    /// state gets the same Gaussian likelihood.
    fn observation_log_likelihood(
        &self,
        _s: &SdaState,
        _a: &SdaAction,
        next_state: &SdaState,
        o: &SdaObservation,
    ) -> f64 {
        let mut ll = 0.0;
        let norm = -0.5 * 3.0 * std::f64::consts::TAU.ln()
            - self.sigma.iter().map(|s| s.ln()).sum::<f64>();
        for (j, z) in o.iter() {
            let h = self.measurement_vector(&next_state.x, next_state.t, j);
            let r = self.measurement_residual(&z, &h);
            ll += norm - 0.5 * r.component_div(&self.sigma).norm_squared();
        }
        ll
    }
}

impl GaussianModel<6, 3> for Sda {
    fn initial_gaussian(&self) -> (SVector<f64, 6>, SMatrix<f64, 6, 6>) {
        let (ps, vs) = (
            self.params.initial_position_sigma_m,
            self.params.initial_velocity_sigma_mps,
        );
        let p = SMatrix::<f64, 6, 6>::from_diagonal(&SVector::<f64, 6>::new(
            ps * ps,
            ps * ps,
            ps * ps,
            vs * vs,
            vs * vs,
            vs * vs,
        ));
        (self.scenario.x0, p)
    }

    fn initial_context(&self) -> SdaState {
        SdaState {
            x: self.scenario.x0,
            t: 0,
        }
    }

    fn state_vector(&self, s: &SdaState) -> SVector<f64, 6> {
        s.x
    }

    fn with_state_vector(&self, context: &SdaState, x: &SVector<f64, 6>) -> SdaState {
        SdaState {
            x: *x,
            t: context.t,
        }
    }

    fn mean_transition(&self, s: &SdaState, _a: &SdaAction) -> SdaState {
        SdaState {
            x: self.propagate_step(&s.x),
            t: s.t + 1,
        }
    }

    /// The batch's orbits integrated in lock-step ([`propagate_lanes`]) at the dispatched vector
    /// level: the same bits as one [`mean_transition`](Self::mean_transition) per state.
    fn mean_transitions<const B: usize>(&self, s: [&SdaState; B], _a: &SdaAction) -> [SdaState; B] {
        let y = self.propagate_batch(s.map(|s| &s.x));
        std::array::from_fn(|i| SdaState {
            x: y[i],
            t: s[i].t + 1,
        })
    }

    fn process_noise(&self, _s: &SdaState, _a: &SdaAction) -> SMatrix<f64, 6, 6> {
        self.q
    }

    fn measurement_count(&self, _a: &SdaAction, o: &SdaObservation) -> usize {
        o.len()
    }

    fn measurement(&self, _a: &SdaAction, o: &SdaObservation, k: usize) -> RadarMeasurement {
        o.value(k)
    }

    fn measurement_function(
        &self,
        next_state: &SdaState,
        _a: &SdaAction,
        o: &SdaObservation,
        k: usize,
    ) -> RadarMeasurement {
        self.measurement_vector(&next_state.x, next_state.t, o.sensor(k))
    }

    fn measurement_noise(
        &self,
        _a: &SdaAction,
        _o: &SdaObservation,
        _k: usize,
    ) -> SMatrix<f64, 3, 3> {
        SMatrix::<f64, 3, 3>::from_diagonal(&self.sigma.component_mul(&self.sigma))
    }

    fn measurement_residual(
        &self,
        z: &RadarMeasurement,
        z_hat: &RadarMeasurement,
    ) -> RadarMeasurement {
        RadarMeasurement::new(z[0] - z_hat[0], wrap_pi(z[1] - z_hat[1]), z[2] - z_hat[2])
    }

    /// Weighted mean with the azimuth averaged as deviations from the first point (the propagated
    /// mean in a UKF), so that points on both sides of north average near north, not south; valid
    /// for negative weights too.
    fn measurement_mean(&self, points: &[RadarMeasurement], weights: &[f64]) -> RadarMeasurement {
        let Some(first) = points.first() else {
            return RadarMeasurement::zeros();
        };
        let reference = first[1];
        let (mut range, mut daz, mut el, mut wsum) = (0.0, 0.0, 0.0, 0.0);
        for (p, &w) in points.iter().zip(weights) {
            range += w * p[0];
            daz += w * wrap_pi(p[1] - reference);
            el += w * p[2];
            wsum += w;
        }
        // weights sum to 1 in a UKF; normalise the azimuth deviation anyway
        let daz = if wsum.abs() > 1e-12 { daz / wsum } else { daz };
        RadarMeasurement::new(range, wrap_two_pi(reference + daz), el)
    }
}
