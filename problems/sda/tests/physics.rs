//! Physics checks: conservation laws, J2 nodal regression, drag decay, topocentric geometry.

use nalgebra::Vector3;
use sda::physics::*;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

const DEG: f64 = PI / 180.0;

#[test]
fn two_body_conserves_energy_and_angular_momentum_over_one_orbit() {
    let forces = ForceModel {
        j2: false,
        drag: false,
    };
    let x0 = circular_state(400e3, 51.6 * DEG, 0.3, 0.0);
    let a = R_EARTH + 400e3;
    let period = TAU * (a * a * a / GM).sqrt();
    let x1 = propagate(&x0, period, 10.0, 0.0, forces);
    let (e0, e1) = (specific_energy(&x0), specific_energy(&x1));
    let (h0, h1) = (angular_momentum(&x0), angular_momentum(&x1));
    eprintln!(
        "energy drift {:.2e}, angular momentum drift {:.2e}",
        (e1 - e0) / e0,
        (h1 - h0).norm() / h0.norm()
    );
    assert!(
        ((e1 - e0) / e0).abs() < 1e-9,
        "energy drift {}",
        (e1 - e0) / e0
    );
    assert!((h1 - h0).norm() / h0.norm() < 1e-9);
    // and it came back to where it started (a circular orbit closes after one period)
    let back = (x1.fixed_rows::<3>(0) - x0.fixed_rows::<3>(0)).norm();
    assert!(back < 1.0, "closure error {back} m");
}

#[test]
fn j2_nodal_regression_over_a_day_matches_secular_rate() {
    let forces = ForceModel {
        j2: true,
        drag: false,
    };
    let inc = 51.6 * DEG;
    let mut x = circular_state(400e3, inc, 0.0, 0.0);
    let (dt, steps) = (10.0, 8640);
    // least-squares slope of the (unwrapped) osculating RAAN over the day
    let (mut st, mut so, mut stt, mut sto) = (0.0, 0.0, 0.0, 0.0);
    let mut prev = raan(&x);
    let mut unwrapped = prev;
    for k in 0..=steps {
        if k > 0 {
            x = rk4_step(&x, dt, 0.0, forces);
            let r = raan(&x);
            unwrapped += wrap_pi(r - prev);
            prev = r;
        }
        let t = k as f64 * dt;
        st += t;
        so += unwrapped;
        stt += t * t;
        sto += t * unwrapped;
    }
    let n_pts = (steps + 1) as f64;
    let slope = (n_pts * sto - st * so) / (n_pts * stt - st * st);
    let a = R_EARTH + 400e3;
    let n = (GM / (a * a * a)).sqrt();
    let p = a; // circular
    let expected = -1.5 * n * J2 * (R_EARTH / p).powi(2) * inc.cos();
    let rel = (slope - expected) / expected;
    eprintln!("RAAN rate {slope:.6e} rad/s vs {expected:.6e} (rel {rel:.2e})");
    assert!(rel.abs() < 0.01, "RAAN rate {slope} vs {expected} ({rel})");
    // about -5 degrees per day at 400 km, 51.6 deg
    assert!((expected * 86400.0 / DEG + 5.0).abs() < 0.5);
}

#[test]
fn drag_decay_of_a_circular_orbit_matches_analytic_rate() {
    let forces = ForceModel {
        j2: false,
        drag: true,
    };
    let b = 1.0;
    // polar orbit: the co-rotating atmosphere's velocity is across track and barely changes drag
    let mut x = circular_state(400e3, 90.0 * DEG, 0.0, 0.0);
    let a0 = semi_major_axis(&x);
    let (dt, steps) = (10.0, 560);
    let (mut st, mut sa, mut stt, mut sta) = (0.0, 0.0, 0.0, 0.0);
    for k in 0..=steps {
        if k > 0 {
            x = rk4_step(&x, dt, b, forces);
        }
        let t = k as f64 * dt;
        let a = semi_major_axis(&x);
        st += t;
        sa += a;
        stt += t * t;
        sta += t * a;
    }
    let n_pts = (steps + 1) as f64;
    let slope = (n_pts * sta - st * sa) / (n_pts * stt - st * st);
    let rho = density(a0 - R_EARTH);
    let expected = -b * rho * (GM * a0).sqrt();
    let rel = (slope - expected) / expected;
    eprintln!("da/dt {slope:.6e} m/s vs {expected:.6e} (rel {rel:.2e})");
    assert!(rel.abs() < 0.05, "da/dt {slope} vs {expected} ({rel})");
}

#[test]
fn density_table_matches_vallado_reference_points() {
    assert!((density(400e3) - 3.725e-12).abs() < 1e-18);
    assert!((density(700e3) - 3.614e-14).abs() < 1e-20);
    // within a band: exponential decay with the band's scale height
    let r = density(425e3) / density(400e3);
    assert!((r - (-25.0f64 / 58.515).exp()).abs() < 1e-12);
    // monotone decreasing over 0..1000 km
    let mut prev = f64::INFINITY;
    for h in (0..=1000).map(|k| k as f64 * 1e3) {
        let d = density(h);
        assert!(d > 0.0 && d <= prev, "density not decreasing at {h}");
        prev = d;
    }
}

#[test]
fn object_straight_overhead_has_elevation_90_and_range_equal_to_height() {
    let site = GroundSite::new(30.0 * DEG, 40.0 * DEG, 0.0);
    let above = site.ecef.normalize() * (R_EARTH + 500e3);
    let m = site.observe_ecef(&above);
    assert!((m.range - 500e3).abs() < 1e-6);
    assert!((m.elevation - FRAC_PI_2).abs() < 1e-9);
}

#[test]
fn object_on_the_horizon_due_east_and_due_north() {
    let site = GroundSite::new(30.0 * DEG, 40.0 * DEG, 0.0);
    // 1000 km due east along the local horizontal plane
    let east = Vector3::new(-(40.0 * DEG).sin(), (40.0 * DEG).cos(), 0.0);
    let m = site.observe_ecef(&(site.ecef + east * 1000e3));
    assert!((m.range - 1000e3).abs() < 1e-6);
    assert!(m.elevation.abs() < 1e-9);
    assert!((m.azimuth - FRAC_PI_2).abs() < 1e-9);
    // due north
    let (sl, cl) = (30.0 * DEG).sin_cos();
    let (so, co) = (40.0 * DEG).sin_cos();
    let north = Vector3::new(-sl * co, -sl * so, cl);
    let m = site.observe_ecef(&(site.ecef + north * 800e3));
    assert!(m.azimuth.abs() < 1e-9 || (m.azimuth - TAU).abs() < 1e-9);
    assert!(m.elevation.abs() < 1e-9);
    // 45 degrees up towards the south-west: hand-computed azimuth 225 deg, elevation 45 deg
    let up = site.ecef.normalize();
    let dir = (-(north + east).normalize() + up).normalize();
    let m = site.observe_ecef(&(site.ecef + dir * 300e3));
    assert!((m.azimuth - 225.0 * DEG).abs() < 1e-9);
    assert!((m.elevation - 45.0 * DEG).abs() < 1e-9);
    assert!((m.range - 300e3).abs() < 1e-6);
}

#[test]
fn earth_rotation_moves_a_fixed_inertial_point_westward() {
    // after a quarter sidereal rotation, the inertial x axis sits at ECEF longitude -90 deg
    let t = FRAC_PI_2 / OMEGA_EARTH;
    let p = eci_to_ecef(&Vector3::new(7e6, 0.0, 0.0), t);
    assert!((p[0]).abs() < 1e-3 && (p[1] + 7e6).abs() < 1e-3);
}

#[test]
fn orbital_element_helpers_recover_the_construction() {
    let x = circular_state(500e3, 70.0 * DEG, 1.2, 0.7);
    assert!((semi_major_axis(&x) - (R_EARTH + 500e3)).abs() < 1e-6);
    assert!((inclination(&x) - 70.0 * DEG).abs() < 1e-12);
    assert!((raan(&x) - 1.2).abs() < 1e-12);
    assert!((argument_of_latitude(&x) - 0.7).abs() < 1e-12);
    assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
    assert!((wrap_two_pi(-0.5) - (TAU - 0.5)).abs() < 1e-12);
}
