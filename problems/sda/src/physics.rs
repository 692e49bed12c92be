//! Orbital physics: two-body + J2 + exponential drag in an Earth-centred inertial (ECI) frame,
//! fixed-step RK4, Earth rotation and topocentric (range, azimuth, elevation) geometry.
//!
//! Modelling choices (documented in `docs/experiments/sda.md`):
//! * ECI state `(r, v)` in metres and m/s; the epoch's Greenwich sidereal angle is 0, so
//!   `ECEF = R_z(omega_E t) ECI`.
//! * Spherical Earth of radius [`R_EARTH`] for altitudes (drag) and ground sites (geodetic =
//!   geocentric latitude).
//! * Drag `a = -1/2 B rho(h) |v_rel| v_rel` with `v_rel = v - omega_E x r` (co-rotating atmosphere),
//!   `B = Cd A / m` in m^2/kg, and Vallado's exponential density table.

use mdh_core::exp;
use nalgebra::{SVector, Vector3};

/// Earth's gravitational parameter `GM` in m^3/s^2.
pub const GM: f64 = 3.986_004_415e14;
/// Earth's equatorial radius in metres (also the radius of the spherical Earth used here).
pub const R_EARTH: f64 = 6_378_136.3;
/// Earth's second zonal harmonic.
pub const J2: f64 = 1.082_635_819_196_7e-3;
/// Earth's rotation rate in rad/s.
pub const OMEGA_EARTH: f64 = 7.292_115_146_706_979e-5;

/// An ECI state `(x, y, z, vx, vy, vz)` in metres and m/s.
pub type OrbitState = SVector<f64, 6>;

/// Vallado's exponential atmosphere: `(h0 [km], rho0 [kg/m^3], H [km])` per band; the band of an
/// altitude is the one with the largest `h0 <= h` (the 0 km band below 0, the 1000 km band above).
pub const DENSITY_TABLE: [(f64, f64, f64); 28] = [
    (0.0, 1.225, 7.249),
    (25.0, 3.899e-2, 6.349),
    (30.0, 1.774e-2, 6.682),
    (40.0, 3.972e-3, 7.554),
    (50.0, 1.057e-3, 8.382),
    (60.0, 3.206e-4, 7.714),
    (70.0, 8.770e-5, 6.549),
    (80.0, 1.905e-5, 5.799),
    (90.0, 3.396e-6, 5.382),
    (100.0, 5.297e-7, 5.877),
    (110.0, 9.661e-8, 7.263),
    (120.0, 2.438e-8, 9.473),
    (130.0, 8.484e-9, 12.636),
    (140.0, 3.845e-9, 16.149),
    (150.0, 2.070e-9, 22.523),
    (180.0, 5.464e-10, 29.740),
    (200.0, 2.789e-10, 37.105),
    (250.0, 7.248e-11, 45.546),
    (300.0, 2.418e-11, 53.628),
    (350.0, 9.518e-12, 53.298),
    (400.0, 3.725e-12, 58.515),
    (450.0, 1.585e-12, 60.828),
    (500.0, 6.967e-13, 63.822),
    (600.0, 1.454e-13, 71.835),
    (700.0, 3.614e-14, 88.667),
    (800.0, 1.170e-14, 124.64),
    (900.0, 5.245e-15, 181.05),
    (1000.0, 3.019e-15, 268.00),
];

/// The highest altitude (km) at which the band of [`DENSITY_TABLE`] can change: its last `h0`.
const LAST_BAND_KM: usize = 1000;

/// `BAND_OF_KM[i]`: the row of [`DENSITY_TABLE`] for every altitude in `[i, i + 1)` km (the one
/// with the largest `h0 <= i`; the table's `h0` are whole kilometres, so that row is the same over
/// the whole interval).
static BAND_OF_KM: [u8; LAST_BAND_KM + 1] = band_of_km();

const fn band_of_km() -> [u8; LAST_BAND_KM + 1] {
    let mut out = [0u8; LAST_BAND_KM + 1];
    let mut band = 0;
    let mut km = 0;
    while km <= LAST_BAND_KM {
        while band + 1 < DENSITY_TABLE.len() && DENSITY_TABLE[band + 1].0 <= km as f64 {
            band += 1;
        }
        out[km] = band as u8;
        km += 1;
    }
    out
}

/// The row of [`DENSITY_TABLE`] for altitude `h_km`: the one with the largest `h0 <= h_km`, the
/// first below 0 (and for NaN), the last above 1000 km. A table look-up by whole kilometres, the
/// same row as a scan of the table: `h_km` clamped to `[0, 1000]` (`f64::max` maps NaN to 0),
/// then truncated, which is `(h_km as usize).min(1000)` for every input but vectorises (the
/// saturating cast to `usize` has no vector instruction and was 4 % of a GM-UKF update).
/// Returns the row's index (into [`DENSITY_TABLE`] and [`INV_SCALE`]).
#[inline(always)]
fn density_row(h_km: f64) -> usize {
    usize::from(BAND_OF_KM[band_index(h_km)])
}

/// Kilometres per metre: altitudes are converted by one multiplication instead of a division by
/// 1000 (the two differ by at most one ulp, `1e-3` not being exact in binary).
const KM_PER_M: f64 = 1e-3;

/// `1 / H` of every row of [`DENSITY_TABLE`] (1/km): the density's exponent is one
/// multiplication, not a division, per evaluation.
static INV_SCALE: [f64; DENSITY_TABLE.len()] = inv_scale();

const fn inv_scale() -> [f64; DENSITY_TABLE.len()] {
    let mut out = [0.0; DENSITY_TABLE.len()];
    let mut i = 0;
    while i < DENSITY_TABLE.len() {
        out[i] = 1.0 / DENSITY_TABLE[i].2;
        i += 1;
    }
    out
}

/// `-3/2 J2 GM R^2`, the factor of J2's acceleration `f r (1 - 5 z^2 / r^2) / r^5`.
const J2_FACTOR: f64 = -1.5 * J2 * GM * R_EARTH * R_EARTH;

/// The index into [`BAND_OF_KM`] of altitude `h_km` (see [`density_row`]).
#[inline(always)]
fn band_index(h_km: f64) -> usize {
    h_km.max(0.0).min(LAST_BAND_KM as f64) as i32 as usize
}

/// Atmospheric density in kg/m^3 at altitude `h_m` metres (exponential model, [`DENSITY_TABLE`]).
pub fn density(h_m: f64) -> f64 {
    let h_km = h_m * KM_PER_M;
    let row = density_row(h_km);
    let (h0, rho0, _) = DENSITY_TABLE[row];
    rho0 * ((h0 - h_km) * INV_SCALE[row]).exp()
}

/// [`density`] of every lane: the band look-ups lane by lane, the arithmetic and the exponential
/// vectorised. The exponential is glibc's rule written out ([`exp::exp_lanes`]), the same on
/// every machine; where `f64::exp` is that rule (x86-64 glibc on a CPU with FMA) each lane has
/// [`density`]'s bits, elsewhere it may differ from it in the last bit.
#[inline(always)]
fn density_lanes<const B: usize>(h_m: [f64; B]) -> [f64; B] {
    // plain loops (inlined into the caller's vector context); only the look-ups are scalar
    let (mut h_km, mut row) = ([0.0; B], [0u8; B]);
    for i in 0..B {
        h_km[i] = h_m[i] * KM_PER_M;
    }
    for i in 0..B {
        row[i] = BAND_OF_KM[band_index(h_km[i])];
    }
    let (mut arg, mut rho0) = ([0.0; B], [0.0; B]);
    for i in 0..B {
        let r = usize::from(row[i]);
        let (h0, rho, _) = DENSITY_TABLE[r];
        arg[i] = (h0 - h_km[i]) * INV_SCALE[r];
        rho0[i] = rho;
    }
    let mut e = exp::exp_lanes(arg);
    for i in 0..B {
        e[i] *= rho0[i];
    }
    e
}

/// Which perturbations the dynamics include (two-body gravity is always on).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct ForceModel {
    /// Include the J2 zonal harmonic.
    pub j2: bool,
    /// Include atmospheric drag.
    pub drag: bool,
}

impl Default for ForceModel {
    fn default() -> Self {
        Self {
            j2: true,
            drag: true,
        }
    }
}

/// Acceleration (m/s^2) of an object at ECI state `x` with ballistic coefficient `b` (m^2/kg).
pub fn acceleration(x: &OrbitState, b: f64, forces: ForceModel) -> Vector3<f64> {
    let r = Vector3::new(x[0], x[1], x[2]);
    let r2 = r.norm_squared();
    let rn = r2.sqrt();
    // one division: 1 / r^3, and 1 / r^2 = r / r^3 from it
    let inv_r3 = 1.0 / (r2 * rn);
    let inv_r2 = rn * inv_r3;
    let mut a = r * (-GM * inv_r3);
    if forces.j2 {
        let z2 = r[2] * r[2] * inv_r2;
        let f = J2_FACTOR * inv_r3 * inv_r2;
        a[0] += f * r[0] * (1.0 - 5.0 * z2);
        a[1] += f * r[1] * (1.0 - 5.0 * z2);
        a[2] += f * r[2] * (3.0 - 5.0 * z2);
    }
    if forces.drag && b > 0.0 {
        let v_rel = Vector3::new(x[3] + OMEGA_EARTH * r[1], x[4] - OMEGA_EARTH * r[0], x[5]);
        let rho = density(rn - R_EARTH);
        a -= v_rel * (0.5 * b * rho * v_rel.norm());
    }
    a
}

fn derivative(x: &OrbitState, b: f64, forces: ForceModel) -> OrbitState {
    let a = acceleration(x, b, forces);
    OrbitState::new(x[3], x[4], x[5], a[0], a[1], a[2])
}

/// One classical fourth-order Runge-Kutta step of length `h` seconds.
pub fn rk4_step(x: &OrbitState, h: f64, b: f64, forces: ForceModel) -> OrbitState {
    let k1 = derivative(x, b, forces);
    let k2 = derivative(&(x + k1 * (0.5 * h)), b, forces);
    let k3 = derivative(&(x + k2 * (0.5 * h)), b, forces);
    let k4 = derivative(&(x + k3 * h), b, forces);
    x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
}

/// Propagates `x` by `duration` seconds with equal RK4 substeps of at most `max_substep` seconds.
pub fn propagate(
    x: &OrbitState,
    duration: f64,
    max_substep: f64,
    b: f64,
    forces: ForceModel,
) -> OrbitState {
    let (n, h) = substeps(duration, max_substep);
    let mut y = *x;
    for _ in 0..n {
        y = rk4_step(&y, h, b, forces);
    }
    y
}

/// The equal RK4 substeps of [`propagate`]: their number and length (none for `duration <= 0`).
#[inline(always)]
fn substeps(duration: f64, max_substep: f64) -> (usize, f64) {
    if duration <= 0.0 {
        return (0, 0.0);
    }
    let n = (duration / max_substep).ceil().max(1.0) as usize;
    (n, duration / n as f64)
}

/// `B` ECI states as coordinate arrays (structure of arrays): `x[j][i]` is coordinate `j` of state
/// `i`. The lane functions below evaluate, lane by lane, exactly the expressions of their scalar
/// counterparts ([`acceleration`], [`rk4_step`], [`propagate`]), so each lane's result is
/// bit-identical to the scalar one while the lanes vectorise (the density's table look-up stays
/// one scalar load per lane; its `exp` is glibc's rule written out, `f64::exp`'s bits on x86-64
/// glibc with FMA). Every batch size and vector level gives the same bits on any machine.
pub type OrbitLanes<const B: usize> = [[f64; B]; 6];

/// [`acceleration`] of every lane of `x`. Plain loops over the lanes, one per quantity (each
/// vectorises on its own, and a loop is inlined into the caller's vector context, where
/// `std::array::from_fn` was left an out-of-line call compiled for the baseline instruction set).
#[inline(always)]
fn acceleration_lanes<const B: usize>(
    x: &OrbitLanes<B>,
    b: f64,
    forces: ForceModel,
) -> [[f64; B]; 3] {
    let (r0, r1, r2v) = (&x[0], &x[1], &x[2]);
    let (mut r2, mut rn, mut g) = ([0.0; B], [0.0; B], [0.0; B]);
    let (mut inv_r3, mut inv_r2) = ([0.0; B], [0.0; B]);
    for i in 0..B {
        r2[i] = r0[i] * r0[i] + r1[i] * r1[i] + r2v[i] * r2v[i];
    }
    for i in 0..B {
        rn[i] = r2[i].sqrt();
    }
    for i in 0..B {
        inv_r3[i] = 1.0 / (r2[i] * rn[i]);
        inv_r2[i] = rn[i] * inv_r3[i];
        g[i] = -GM * inv_r3[i];
    }
    let mut a = [[0.0; B]; 3];
    for j in 0..3 {
        for i in 0..B {
            a[j][i] = x[j][i] * g[i];
        }
    }
    if forces.j2 {
        let (mut z2, mut f) = ([0.0; B], [0.0; B]);
        for i in 0..B {
            z2[i] = r2v[i] * r2v[i] * inv_r2[i];
        }
        for i in 0..B {
            f[i] = J2_FACTOR * inv_r3[i] * inv_r2[i];
        }
        for i in 0..B {
            a[0][i] += f[i] * r0[i] * (1.0 - 5.0 * z2[i]);
            a[1][i] += f[i] * r1[i] * (1.0 - 5.0 * z2[i]);
            a[2][i] += f[i] * r2v[i] * (3.0 - 5.0 * z2[i]);
        }
    }
    if forces.drag && b > 0.0 {
        // the density (table look-ups lane by lane, the exponential vectorised), then the drag
        let mut h = [0.0; B];
        for i in 0..B {
            h[i] = rn[i] - R_EARTH;
        }
        let rho = density_lanes(h);
        for i in 0..B {
            let v0 = x[3][i] + OMEGA_EARTH * x[1][i];
            let v1 = x[4][i] - OMEGA_EARTH * x[0][i];
            let v2 = x[5][i];
            let vn = (v0 * v0 + v1 * v1 + v2 * v2).sqrt();
            let k = 0.5 * b * rho[i] * vn;
            a[0][i] -= v0 * k;
            a[1][i] -= v1 * k;
            a[2][i] -= v2 * k;
        }
    }
    a
}

/// The state derivative of every lane of `x` (velocity, then acceleration).
#[inline(always)]
fn derivative_lanes<const B: usize>(
    x: &OrbitLanes<B>,
    b: f64,
    forces: ForceModel,
) -> OrbitLanes<B> {
    let [a0, a1, a2] = acceleration_lanes(x, b, forces);
    [x[3], x[4], x[5], a0, a1, a2]
}

/// `x + k * h`, lane by lane.
#[inline(always)]
fn axpy_lanes<const B: usize>(x: &OrbitLanes<B>, k: &OrbitLanes<B>, h: f64) -> OrbitLanes<B> {
    let mut y = [[0.0; B]; 6];
    for j in 0..6 {
        for i in 0..B {
            y[j][i] = x[j][i] + k[j][i] * h;
        }
    }
    y
}

/// [`rk4_step`] of every lane of `x`.
#[inline(always)]
pub fn rk4_step_lanes<const B: usize>(
    x: &OrbitLanes<B>,
    h: f64,
    b: f64,
    forces: ForceModel,
) -> OrbitLanes<B> {
    let k1 = derivative_lanes(x, b, forces);
    let k2 = derivative_lanes(&axpy_lanes(x, &k1, 0.5 * h), b, forces);
    let k3 = derivative_lanes(&axpy_lanes(x, &k2, 0.5 * h), b, forces);
    let k4 = derivative_lanes(&axpy_lanes(x, &k3, h), b, forces);
    let sixth = h / 6.0;
    let mut y = [[0.0; B]; 6];
    for j in 0..6 {
        for i in 0..B {
            y[j][i] = x[j][i] + (k1[j][i] + (k2[j][i] + k3[j][i]) * 2.0 + k4[j][i]) * sixth;
        }
    }
    y
}

/// [`propagate`] of every lane of `x`.
#[inline(always)]
pub fn propagate_lanes<const B: usize>(
    x: &OrbitLanes<B>,
    duration: f64,
    max_substep: f64,
    b: f64,
    forces: ForceModel,
) -> OrbitLanes<B> {
    let (n, h) = substeps(duration, max_substep);
    let mut y = *x;
    for _ in 0..n {
        y = rk4_step_lanes(&y, h, b, forces);
    }
    y
}

/// The ECI state of a circular orbit at altitude `alt_m` with inclination `inc`, right ascension of
/// the ascending node `raan` and argument of latitude `u` (radians).
pub fn circular_state(alt_m: f64, inc: f64, raan: f64, u: f64) -> OrbitState {
    let a = R_EARTH + alt_m;
    let v = (GM / a).sqrt();
    let (so, co) = raan.sin_cos();
    let (si, ci) = inc.sin_cos();
    let (su, cu) = u.sin_cos();
    OrbitState::new(
        a * (co * cu - so * su * ci),
        a * (so * cu + co * su * ci),
        a * su * si,
        v * (-co * su - so * cu * ci),
        v * (-so * su + co * cu * ci),
        v * cu * si,
    )
}

/// Specific orbital energy `v^2/2 - GM/r` (two-body), J/kg.
pub fn specific_energy(x: &OrbitState) -> f64 {
    let r = Vector3::new(x[0], x[1], x[2]).norm();
    let v2 = x[3] * x[3] + x[4] * x[4] + x[5] * x[5];
    0.5 * v2 - GM / r
}

/// Specific angular momentum `r x v`, m^2/s.
pub fn angular_momentum(x: &OrbitState) -> Vector3<f64> {
    let r = Vector3::new(x[0], x[1], x[2]);
    let v = Vector3::new(x[3], x[4], x[5]);
    r.cross(&v)
}

/// Osculating semi-major axis `a = -GM / (2 energy)`, metres.
pub fn semi_major_axis(x: &OrbitState) -> f64 {
    -GM / (2.0 * specific_energy(x))
}

/// Osculating right ascension of the ascending node, radians in `(-pi, pi]`.
pub fn raan(x: &OrbitState) -> f64 {
    let h = angular_momentum(x);
    h[0].atan2(-h[1])
}

/// Osculating inclination, radians.
pub fn inclination(x: &OrbitState) -> f64 {
    let h = angular_momentum(x);
    (h[2] / h.norm()).clamp(-1.0, 1.0).acos()
}

/// Osculating argument of latitude (angle from the ascending node to `r` in the orbit plane),
/// radians in `(-pi, pi]`.
pub fn argument_of_latitude(x: &OrbitState) -> f64 {
    let r = Vector3::new(x[0], x[1], x[2]);
    let h = angular_momentum(x).normalize();
    let node = Vector3::new(-h[1], h[0], 0.0);
    let node = if node.norm() < 1e-12 {
        Vector3::x()
    } else {
        node.normalize()
    };
    let q = h.cross(&node);
    r.dot(&q).atan2(r.dot(&node))
}

/// ECI position at time `t` seconds after the epoch, rotated into ECEF.
pub fn eci_to_ecef(r: &Vector3<f64>, t: f64) -> Vector3<f64> {
    rotate_to_ecef(r, earth_rotation(t))
}

/// `(sin, cos)` of Earth's rotation angle `omega_E t` at `t` seconds after the epoch: what
/// [`eci_to_ecef`] rotates by, for callers that rotate many positions at the same time.
pub fn earth_rotation(t: f64) -> (f64, f64) {
    (OMEGA_EARTH * t).sin_cos()
}

/// ECI position `r` rotated into ECEF by the angle whose `(sin, cos)` is `rotation` (from
/// [`earth_rotation`]); `eci_to_ecef(r, t)` is `rotate_to_ecef(r, earth_rotation(t))`, bit for bit.
#[inline]
pub fn rotate_to_ecef(r: &Vector3<f64>, rotation: (f64, f64)) -> Vector3<f64> {
    let (s, c) = rotation;
    Vector3::new(c * r[0] + s * r[1], -s * r[0] + c * r[1], r[2])
}

/// A ground site on the spherical Earth: position in ECEF and its local east-north-up axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundSite {
    /// Latitude in radians.
    pub latitude: f64,
    /// East longitude in radians.
    pub longitude: f64,
    /// Altitude above the sphere in metres.
    pub altitude: f64,
    /// ECEF position, metres.
    pub ecef: Vector3<f64>,
    east: Vector3<f64>,
    north: Vector3<f64>,
    up: Vector3<f64>,
}

/// Topocentric measurement of an object from a site.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Topocentric {
    /// Slant range, metres.
    pub range: f64,
    /// Azimuth from north towards east, radians in `[0, 2 pi)`.
    pub azimuth: f64,
    /// Elevation above the local horizontal plane, radians in `[-pi/2, pi/2]`.
    pub elevation: f64,
}

impl GroundSite {
    /// A site at latitude/longitude (radians) and altitude (metres) on the spherical Earth.
    pub fn new(latitude: f64, longitude: f64, altitude: f64) -> Self {
        let (sl, cl) = latitude.sin_cos();
        let (so, co) = longitude.sin_cos();
        let up = Vector3::new(cl * co, cl * so, sl);
        Self {
            latitude,
            longitude,
            altitude,
            ecef: up * (R_EARTH + altitude),
            east: Vector3::new(-so, co, 0.0),
            north: Vector3::new(-sl * co, -sl * so, cl),
            up,
        }
    }

    /// The site directly below an ECEF position (the sub-satellite point), at altitude 0.
    pub fn below(ecef: &Vector3<f64>) -> Self {
        let lat = (ecef[2] / ecef.norm()).clamp(-1.0, 1.0).asin();
        let lon = ecef[1].atan2(ecef[0]);
        Self::new(lat, lon, 0.0)
    }

    /// Range, azimuth and elevation of an object at ECEF position `ecef`.
    pub fn observe_ecef(&self, ecef: &Vector3<f64>) -> Topocentric {
        let d = ecef - self.ecef;
        let (e, n, u) = (d.dot(&self.east), d.dot(&self.north), d.dot(&self.up));
        let range = d.norm();
        let mut azimuth = e.atan2(n);
        if azimuth < 0.0 {
            azimuth += std::f64::consts::TAU;
        }
        if azimuth >= std::f64::consts::TAU {
            azimuth = 0.0;
        }
        let elevation = if range > 0.0 {
            (u / range).clamp(-1.0, 1.0).asin()
        } else {
            std::f64::consts::FRAC_PI_2
        };
        Topocentric {
            range,
            azimuth,
            elevation,
        }
    }

    /// Range, azimuth and elevation of an object at ECI state `x`, at time `t` after the epoch.
    pub fn observe(&self, x: &OrbitState, t: f64) -> Topocentric {
        let r = Vector3::new(x[0], x[1], x[2]);
        self.observe_ecef(&eci_to_ecef(&r, t))
    }
}

/// Wraps an angle to `(-pi, pi]`.
pub fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    // `a % TAU` is `a` itself, exactly, when |a| < TAU (IEEE remainder by truncation): the library
    // call is skipped for the common case of an angle already near the range (NaN takes the call).
    let mut w = if a.abs() < TAU { a } else { a % TAU };
    if w > PI {
        w -= TAU;
    } else if w <= -PI {
        w += TAU;
    }
    w
}

/// Wraps an angle to `[0, 2 pi)`.
pub fn wrap_two_pi(a: f64) -> f64 {
    use std::f64::consts::TAU;
    let w = a.rem_euclid(TAU);
    if w >= TAU { 0.0 } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The band by a scan of the table, as [`density`] found it before the look-up table.
    fn scanned_band(h_km: f64) -> (f64, f64, f64) {
        let mut band = DENSITY_TABLE[0];
        for row in DENSITY_TABLE.iter() {
            if row.0 <= h_km {
                band = *row;
            } else {
                break;
            }
        }
        band
    }

    /// The shortcut of [`wrap_pi`] gives the bits of the remainder it skips, on both sides of
    /// `+-TAU`, signed zeros and non-finite values included.
    #[test]
    fn wrap_pi_is_the_remainder_rule() {
        use std::f64::consts::{PI, TAU};
        let reference = |a: f64| {
            let mut w = a % TAU;
            if w > PI {
                w -= TAU;
            } else if w <= -PI {
                w += TAU;
            }
            w
        };
        let mut xs = vec![0.0, -0.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300];
        for e in [PI, TAU, 2.0 * TAU, 1e-300] {
            for v in [e, -e] {
                xs.extend([v, v.next_up(), v.next_down()]);
            }
        }
        xs.extend((0..200_001).map(|i| (i as f64 - 100_000.0) * 2e-4));
        for a in xs {
            let (g, w) = (wrap_pi(a), reference(a));
            assert!(
                g.to_bits() == w.to_bits() || (g.is_nan() && w.is_nan()),
                "{a}"
            );
        }
    }

    /// The acceleration with one division per evaluation stays within a few ulps of the
    /// quotients it replaces (two-body, J2 and drag, from low LEO to beyond GEO), and so does the
    /// density with its multiplications by `1e-3` and `1 / H` (within a few ulps of its exponent,
    /// which `exp` scales by the exponent's size).
    #[test]
    fn reciprocals_agree_with_the_quotients() {
        let quotients = |x: &OrbitState, b: f64| {
            let r = Vector3::new(x[0], x[1], x[2]);
            let r2 = r.norm_squared();
            let rn = r2.sqrt();
            let mut a = r * (-GM / (r2 * rn));
            let z2 = r[2] * r[2] / r2;
            let f = -1.5 * J2 * GM * R_EARTH * R_EARTH / (r2 * r2 * rn);
            a[0] += f * r[0] * (1.0 - 5.0 * z2);
            a[1] += f * r[1] * (1.0 - 5.0 * z2);
            a[2] += f * r[2] * (3.0 - 5.0 * z2);
            let v_rel = Vector3::new(x[3] + OMEGA_EARTH * r[1], x[4] - OMEGA_EARTH * r[0], x[5]);
            let h_km = (rn - R_EARTH) / 1000.0;
            let (h0, rho0, scale) = scanned_band(h_km);
            let arg = -(h_km - h0) / scale;
            let rho = rho0 * arg.exp();
            a -= v_rel * (0.5 * b * rho * v_rel.norm());
            (a, rho, arg)
        };
        let mut worst = (0.0f64, 0.0f64);
        for i in 0..2_000 {
            let alt = 150e3 + 40e6 * (i as f64 / 2_000.0).powi(2);
            let x = circular_state(
                alt,
                0.1 + 0.0013 * i as f64,
                0.37 * i as f64,
                0.71 * i as f64,
            );
            let (a_ref, rho_ref, arg) = quotients(&x, 0.02);
            let a = acceleration(&x, 0.02, ForceModel::default());
            let rel = (a - a_ref).norm() / a_ref.norm();
            let rho = density(Vector3::new(x[0], x[1], x[2]).norm() - R_EARTH);
            let rel_rho = (rho - rho_ref).abs() / rho_ref;
            assert!(rel < 4.0 * f64::EPSILON, "{alt}: acceleration off by {rel}");
            // the exponent's few-ulp difference is amplified by |arg| in exp
            let bound = 4.0 * (2.0 + arg.abs()) * f64::EPSILON;
            assert!(rel_rho < bound, "{alt}: density off by {rel_rho}");
            worst = (worst.0.max(rel), worst.1.max(rel_rho));
        }
        // not a vacuous comparison: the two forms do differ in the last bits somewhere
        assert!(worst.0 > 0.0 && worst.1 > 0.0, "{worst:?}");
    }

    #[test]
    fn band_look_up_is_the_table_scan() {
        let mut hs = vec![
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -0.0,
            -1e-300,
            -0.5,
            -7.0,
            1e300,
            f64::MAX,
        ];
        for row in DENSITY_TABLE {
            let h0 = row.0;
            hs.extend([h0, h0.next_down(), h0.next_up(), h0 + 0.5, h0 - 0.5]);
        }
        hs.extend((0..=2_400_000).map(|i| i as f64 * 5e-4 - 100.0));
        for h in hs {
            let (a, b) = (DENSITY_TABLE[density_row(h)], scanned_band(h));
            assert!(
                a.0.to_bits() == b.0.to_bits()
                    && a.1.to_bits() == b.1.to_bits()
                    && a.2.to_bits() == b.2.to_bits(),
                "{h}: {a:?} != {b:?}"
            );
        }
    }
}
