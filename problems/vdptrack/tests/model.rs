//! Tests of the VDPTrack model: dynamics, beams, likelihood, generative statistics, rewards and
//! parameter validation.

use mdh_core::{Error, FactoredPomdp, ObservationModel, Pomdp, rng_from_seed};
use nalgebra::Vector2;
use vdptrack::{
    NoiseRule, OBJECTS, PAPER_OOI_MUS, VdpObject, VdpObservation, VdpState, VdpTrack,
    VdpTrackParams, active_beam, oracle_greedy_return, rk4_step,
};

fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

/// Integrates `t_end` time units with `n` RK4 steps.
fn integrate(mu: f64, p0: Vector2<f64>, t_end: f64, n: usize) -> Vector2<f64> {
    let dt = t_end / n as f64;
    (0..n).fold(p0, |p, _| rk4_step(mu, &p, dt))
}

#[test]
fn rk4_step_matches_hand_computation() {
    // Hand-written scalar RK4, evaluated independently (Python floats) and pasted here.
    let p = rk4_step(1.4, &v(0.7, -1.3), 0.1);
    assert!((p.x - 0.967018119508899).abs() < 1e-12, "{p}");
    assert!((p.y - -1.2404806236508308).abs() < 1e-12, "{p}");
    let p = rk4_step(3.0, &v(-3.2, 2.5), 0.05);
    assert!((p.x - -2.747867005811065).abs() < 1e-12, "{p}");
    assert!((p.y - 2.4513299504026014).abs() < 1e-12, "{p}");

    // The same with the stages written out here.
    let (mu, x, y, h) = (0.6_f64, 1.1_f64, 0.4_f64, 0.2_f64);
    let f = |x: f64, y: f64| (mu * (x - x.powi(3) / 3.0 - y), x / mu);
    let k1 = f(x, y);
    let k2 = f(x + h / 2.0 * k1.0, y + h / 2.0 * k1.1);
    let k3 = f(x + h / 2.0 * k2.0, y + h / 2.0 * k2.1);
    let k4 = f(x + h * k3.0, y + h * k3.1);
    let ex = x + h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
    let ey = y + h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
    let p = rk4_step(mu, &v(x, y), h);
    assert!((p.x - ex).abs() < 1e-12 && (p.y - ey).abs() < 1e-12);
}

#[test]
fn rk4_converges_with_fourth_order() {
    for (mu, p0) in [(1.4, v(1.0, 0.5)), (3.0, v(-2.0, 1.0)), (0.6, v(0.3, -0.2))] {
        let reference = integrate(mu, p0, 2.0, 16_384);
        let errors: Vec<f64> = [40, 80, 160]
            .iter()
            .map(|&n| (integrate(mu, p0, 2.0, n) - reference).norm())
            .collect();
        for w in errors.windows(2) {
            let ratio = w[0] / w[1];
            assert!(
                (13.0..19.0).contains(&ratio),
                "mu {mu}: error ratio {ratio} (errors {errors:?}), expected ~16"
            );
        }
    }
}

/// Points of the limit cycle of `mu`, sampled densely after a long transient.
fn limit_cycle(mu: f64) -> Vec<Vector2<f64>> {
    let mut p = integrate(mu, v(2.0, 0.0), 100.0, 100_000);
    (0..30_000)
        .map(|_| {
            p = rk4_step(mu, &p, 0.001);
            p
        })
        .collect()
}

fn distance_to(cycle: &[Vector2<f64>], p: &Vector2<f64>) -> f64 {
    cycle
        .iter()
        .map(|c| (c - p).norm())
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn limit_cycle_is_reached_from_the_initial_boxes() {
    for mu in [0.6, 2.0, 1.4, 3.0, 0.75] {
        let cycle = limit_cycle(mu);
        // The Van der Pol cycle's x-amplitude is about 2 for every mu.
        let amp = cycle.iter().map(|p| p.x.abs()).fold(0.0, f64::max);
        assert!((1.95..2.1).contains(&amp), "mu {mu}: amplitude {amp}");
        // Table 1 preset: from anywhere in [-4, 4]^2, 75 noise-free steps of 0.5 end on the cycle.
        let params = VdpTrackParams {
            mu: [mu; 3],
            ..VdpTrackParams::table1()
        };
        let model = VdpTrack::new(params).unwrap();
        for &x in &[-4.0, -1.5, 0.3, 4.0] {
            for &y in &[-4.0, 0.7, 4.0] {
                let mut s = VdpState::new([v(x, y); 3], 0);
                while !model.is_terminal(&s) {
                    s = model.mean_step(&s);
                }
                let d = distance_to(&cycle, &s.pos[0]);
                assert!(d < 0.05, "mu {mu}, start ({x}, {y}): {d} from the cycle");
            }
        }
        // The paper text's box [-0.5, 0)^2 (near the unstable equilibrium): reached eventually.
        for p0 in [v(-0.5, -0.5), v(-0.01, -0.02), v(-0.25, -0.4)] {
            let p = integrate(mu, p0, 150.0, 15_000);
            let d = distance_to(&cycle, &p);
            assert!(d < 0.05, "mu {mu}, start {p0}: {d} from the cycle");
        }
    }
}

#[test]
fn box05_initial_states_lie_in_the_half_open_box() {
    // The paper text's box: every coordinate on [-0.5, 0), near the unstable equilibrium.
    let model = VdpTrack::new(VdpTrackParams::box05()).unwrap();
    let mut rng = rng_from_seed(1);
    let s = model.initial_state(&mut rng);
    for p in &s.pos {
        assert!((-0.5..0.0).contains(&p.x) && (-0.5..0.0).contains(&p.y));
    }
}

#[test]
fn beam_indexing_at_sector_edges() {
    // Paper beam k (1-based) covers bearings (45(k-1), 45k]; our index is k - 1.
    let edges = [
        (v(1.0, 0.0), 7),   // 0 deg = 360 deg: last sector
        (v(1.0, 1.0), 0),   // 45
        (v(0.0, 2.0), 1),   // 90
        (v(-3.0, 3.0), 2),  // 135
        (v(-1.0, 0.0), 3),  // 180
        (v(-1.0, -0.0), 3), // 180 (negative zero)
        (v(-2.0, -2.0), 4), // 225
        (v(0.0, -1.0), 5),  // 270
        (v(-0.0, -1.0), 5), // 270 (negative zero)
        (v(5.0, -5.0), 6),  // 315
        (v(0.0, 0.0), 7),   // origin: bearing 0 by atan2 convention
    ];
    for (p, k) in edges {
        assert_eq!(active_beam(&p), k, "point {p}");
    }
    // Just either side of every edge, and agreement with atan2 away from edges.
    for e in 0..8 {
        let edge = e as f64 * std::f64::consts::FRAC_PI_4;
        for (offset, expected) in [(-1e-9, (e + 7) % 8), (1e-9, e)] {
            let th = edge + offset;
            let p = v(2.0 * th.cos(), 2.0 * th.sin());
            assert_eq!(active_beam(&p), expected, "bearing {th} rad");
        }
    }
    let mut rng = rng_from_seed(9);
    for _ in 0..10_000 {
        let p = VdpTrack::new(VdpTrackParams::table1())
            .unwrap()
            .initial_state(&mut rng)
            .pos[0];
        let mut th = p.y.atan2(p.x).to_degrees();
        if th <= 0.0 {
            th += 360.0;
        }
        let k = (th / 45.0).ceil() as usize - 1;
        assert_eq!(active_beam(&p), k, "point {p}, bearing {th}");
    }
}

fn table1() -> VdpTrack {
    VdpTrack::new(VdpTrackParams::table1()).unwrap()
}

#[test]
fn likelihood_matches_hand_computation() {
    let m = table1();
    let s = VdpState::new([v(0.0, 0.0); 3], 3);
    // Object 2 (index 1) at (-1.5, 2): range 2.5, bearing 126.87 deg -> beam index 2.
    let sp = VdpState::new([v(9.0, 9.0), v(-1.5, 2.0), v(9.0, 9.0)], 4);
    let ranges = [4.1, 2.2, 1.9, 3.3, -0.4, 2.5, 2.0, 6.0];
    // Independent values (Python): ln 0.8 + ln N(r_2; 2.5, 0.5^2) + sum_{k != 2} ln N(r_k; 2.5, 2^2)
    // and ln 0.2 + sum_k ln N(r_k; 2.5, 2^2).
    let det = VdpObservation {
        ranges,
        detected: true,
    };
    let miss = VdpObservation {
        ranges,
        detected: false,
    };
    let l1 = m.observation_log_likelihood(&s, &1, &sp, &det);
    let l0 = m.observation_log_likelihood(&s, &1, &sp, &miss);
    assert!((l1 - -15.47853490031126).abs() < 1e-12, "{l1}");
    assert!((l0 - -17.57612362255104).abs() < 1e-12, "{l0}");
    // Non-finite readings are impossible, not NaN.
    let mut bad = det;
    bad.ranges[3] = f64::NAN;
    assert_eq!(
        m.observation_log_likelihood(&s, &1, &sp, &bad),
        f64::NEG_INFINITY
    );
    // A detection of an object that is never detected is impossible.
    let never = VdpTrack::new(VdpTrackParams {
        p_detect: [0.95, 0.0, 0.65],
        ..VdpTrackParams::table1()
    })
    .unwrap();
    assert_eq!(
        never.observation_log_likelihood(&s, &1, &sp, &det),
        f64::NEG_INFINITY
    );
}

/// Mean and standard deviation.
fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, var.sqrt())
}

#[test]
fn transition_noise_matches_the_stated_std() {
    let m = table1();
    let s = VdpState::new([v(1.0, -0.5), v(-2.0, 1.5), v(0.3, 3.0)], 0);
    let mean = m.mean_step(&s);
    let mut rng = rng_from_seed(42);
    let n = 20_000;
    let mut res: Vec<Vec<f64>> = (0..6).map(|_| Vec::with_capacity(n)).collect();
    for _ in 0..n {
        let sp = m.transition(&s, &0, &mut rng);
        assert_eq!(sp.t, 1);
        for k in 0..3 {
            let e = sp.pos[k] - mean.pos[k];
            res[2 * k].push(e.x);
            res[2 * k + 1].push(e.y);
        }
    }
    // Per-step rule: residuals are N(0, 0.05^2). Bounds: 5 standard errors.
    let se_mean = 0.05 / (n as f64).sqrt();
    let se_std = 0.05 / (2.0 * n as f64).sqrt();
    for r in &res {
        let (mu, sd) = mean_std(r);
        assert!(mu.abs() < 5.0 * se_mean, "mean {mu}");
        assert!((sd - 0.05).abs() < 5.0 * se_std, "std {sd}");
    }
    // Coordinates are independent: sample correlation of x and y of object 1 near 0.
    let (mx, sx) = mean_std(&res[0]);
    let (my, sy) = mean_std(&res[1]);
    let c = res[0]
        .iter()
        .zip(&res[1])
        .map(|(a, b)| (a - mx) * (b - my))
        .sum::<f64>()
        / ((n - 1) as f64 * sx * sy);
    assert!(c.abs() < 5.0 / (n as f64).sqrt(), "correlation {c}");
}

#[test]
fn per_substep_noise_accumulates_through_the_dynamics() {
    // With mu chosen so the dynamics are near-linear at the origin, the per-substep rule's
    // covariance is the linearised sum: C = sum_j J^j sigma^2 J^jT over the remaining substeps.
    let params = VdpTrackParams {
        noise_rule: NoiseRule::PerSubstep,
        ..VdpTrackParams::table1()
    };
    let m = VdpTrack::new(params.clone()).unwrap();
    let s = VdpState::new([v(0.0, 0.0); 3], 0);
    let mut rng = rng_from_seed(5);
    let n = 20_000;
    let xs: Vec<f64> = (0..n)
        .map(|_| m.transition(&s, &0, &mut rng).pos[2].x)
        .collect();
    // Jacobian of one RK4 step at the origin by central differences (the origin is a fixed point).
    let (mu, dt, h) = (params.mu[2], params.dt, 1e-6);
    let col =
        |e: Vector2<f64>| (rk4_step(mu, &(e * h), dt) - rk4_step(mu, &(-e * h), dt)) / (2.0 * h);
    let j = nalgebra::Matrix2::from_columns(&[col(v(1.0, 0.0)), col(v(0.0, 1.0))]);
    let mut c = nalgebra::Matrix2::<f64>::zeros();
    for _ in 0..params.substeps {
        c = j * c * j.transpose() + nalgebra::Matrix2::identity() * 0.05_f64.powi(2);
    }
    let expected = c[(0, 0)].sqrt();
    let (_, sd) = mean_std(&xs);
    // Much larger than the per-step rule's 0.05; within 5 % of the linearised value (the
    // nonlinearity at this noise level is well below that; sampling error is ~0.5 %).
    assert!(expected > 0.1);
    assert!(
        (sd / expected - 1.0).abs() < 0.05,
        "std {sd}, expected {expected}"
    );
}

#[test]
fn observations_match_the_stated_noise_and_detection_rate() {
    let m = table1();
    let s = VdpState::new([v(1.0, 1.0); 3], 0);
    let sp = VdpState::new([v(3.0, 1.0), v(-2.0, -1.0), v(0.5, -3.0)], 1);
    let mut rng = rng_from_seed(7);
    let n = 20_000;
    for a in 0..3 {
        let p = sp.pos[a];
        let d = p.norm();
        let active = active_beam(&p);
        let (mut det_active, mut miss_active, mut others) = (vec![], vec![], vec![]);
        for _ in 0..n {
            let o = m.observation(&s, &a, &sp, &mut rng);
            for (k, r) in o.ranges.iter().enumerate() {
                let e = r - d;
                match (k == active, o.detected) {
                    (true, true) => det_active.push(e),
                    (true, false) => miss_active.push(e),
                    _ => others.push(e),
                }
            }
        }
        let pd = m.params().p_detect[a];
        let rate = det_active.len() as f64 / n as f64;
        let se = (pd * (1.0 - pd) / n as f64).sqrt();
        assert!((rate - pd).abs() < 5.0 * se, "action {a}: rate {rate}");
        for (xs, sigma) in [(&det_active, 0.5), (&miss_active, 2.0), (&others, 2.0)] {
            let (mu, sd) = mean_std(xs);
            let k = xs.len() as f64;
            assert!(mu.abs() < 5.0 * sigma / k.sqrt(), "action {a}: mean {mu}");
            assert!(
                (sd - sigma).abs() < 5.0 * sigma / (2.0 * k).sqrt(),
                "action {a}: std {sd} vs {sigma}"
            );
        }
    }
}

#[test]
fn reward_is_detected_times_range_before_the_move() {
    let m = table1();
    let s = VdpState::new([v(3.0, 4.0), v(-1.0, 0.0), v(0.0, 2.0)], 10);
    let sp = VdpState::new([v(9.0, 9.0); 3], 11);
    let det = VdpObservation {
        ranges: [0.0; 8],
        detected: true,
    };
    let miss = VdpObservation {
        detected: false,
        ..det
    };
    assert_eq!(m.sampled_reward(&s, &0, &sp, &det), 5.0);
    assert_eq!(m.sampled_reward(&s, &0, &sp, &miss), 0.0);
    assert_eq!(m.sampled_reward(&s, &2, &sp, &det), 2.0);
    // The reward beliefs are scored with is the mean over detection, exactly `expected_reward`.
    assert!((m.reward(&s, &0, &sp) - 0.95 * 5.0).abs() < 1e-15);
    assert!((m.reward(&s, &2, &sp) - 0.65 * 2.0).abs() < 1e-15);
    for a in 0..OBJECTS {
        assert_eq!(m.reward(&s, &a, &sp), m.expected_reward(&s, a));
    }
    // Terminal states earn nothing.
    let end = VdpState { t: 75, ..s };
    assert!(m.is_terminal(&end) && !m.is_terminal(&s));
    assert_eq!(m.sampled_reward(&end, &0, &sp, &det), 0.0);
    assert_eq!(m.reward(&end, &0, &sp), 0.0);
    // The sampled reward's mean is the reward beliefs are scored with.
    let mut rng = rng_from_seed(3);
    let n = 20_000;
    let mean = (0..n).map(|_| m.step(&s, &1, &mut rng).reward).sum::<f64>() / n as f64;
    let se = (0.8 * 0.2 / n as f64).sqrt();
    assert!((mean - 0.8).abs() < 5.0 * se, "mean reward {mean}");
}

#[test]
fn invalid_parameters_name_their_field() {
    let base = VdpTrackParams::table1();
    let cases: Vec<(VdpTrackParams, &str)> = vec![
        (
            VdpTrackParams {
                mu: [0.6, -2.0, 1.4],
                ..base.clone()
            },
            "mu[1]",
        ),
        (
            VdpTrackParams {
                mu: [f64::NAN, 2.0, 1.4],
                ..base.clone()
            },
            "mu[0]",
        ),
        (
            VdpTrackParams {
                p_detect: [0.95, 0.8, 1.5],
                ..base.clone()
            },
            "p_detect[2]",
        ),
        (
            VdpTrackParams {
                initial_box: [1.0, 1.0],
                ..base.clone()
            },
            "initial_box",
        ),
        (
            VdpTrackParams {
                dt: 0.0,
                ..base.clone()
            },
            "dt",
        ),
        (
            VdpTrackParams {
                substeps: 0,
                ..base.clone()
            },
            "substeps",
        ),
        (
            VdpTrackParams {
                process_noise_std: -0.1,
                ..base.clone()
            },
            "process_noise_std",
        ),
        (
            VdpTrackParams {
                accurate_beam_std: 0.0,
                ..base.clone()
            },
            "accurate_beam_std",
        ),
        (
            VdpTrackParams {
                coarse_beam_std: f64::INFINITY,
                ..base.clone()
            },
            "coarse_beam_std",
        ),
        (
            VdpTrackParams {
                horizon: 0,
                ..base.clone()
            },
            "horizon",
        ),
        (
            VdpTrackParams {
                discount: 1.5,
                ..base.clone()
            },
            "discount",
        ),
    ];
    for (p, field) in cases {
        match VdpTrack::new(p) {
            Err(Error::InvalidParameter { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: expected InvalidParameter, got {other:?}"),
        }
    }
    assert!(VdpTrack::new(VdpTrackParams::box05()).is_ok());
    match VdpTrack::hypotheses(&base, &[1.4, 0.0]) {
        Err(Error::InvalidParameter { field, .. }) => assert_eq!(field, "ooi_mus[1]"),
        other => panic!("expected InvalidParameter, got {other:?}"),
    }
    assert!(matches!(
        VdpTrack::hypotheses(&base, &[]),
        Err(Error::InvalidParameter { .. })
    ));
    let m = table1();
    assert!(m.check_action(2).is_ok());
    assert!(matches!(
        m.check_action(3),
        Err(Error::InvalidParameter { .. })
    ));
}

#[test]
fn hypotheses_change_only_the_ooi_mu() {
    let base = VdpTrackParams::box05();
    let hs = VdpTrack::hypotheses(&base, &PAPER_OOI_MUS).unwrap();
    assert_eq!(hs.len(), 3);
    for (h, &mu) in hs.iter().zip(&PAPER_OOI_MUS) {
        assert_eq!(h.params().mu, [0.6, 2.0, mu]);
        assert_eq!(
            VdpTrackParams {
                mu: base.mu,
                ..h.params().clone()
            },
            base
        );
    }
    // The hypotheses move object 3 differently and objects 1, 2 identically.
    let s = VdpState::new([v(1.0, 1.0); 3], 0);
    let a = hs[1].mean_step(&s);
    let b = hs[2].mean_step(&s);
    assert_eq!(a.pos[0], b.pos[0]);
    assert_eq!(a.pos[1], b.pos[1]);
    assert!((a.pos[2] - b.pos[2]).norm() > 0.1);
}

#[test]
fn presets_hold_the_documented_numbers() {
    let t = VdpTrackParams::default();
    assert_eq!(t, VdpTrackParams::table1());
    assert_eq!(
        (t.initial_box, t.dt, t.substeps, t.horizon),
        ([-4.0, 4.0], 0.1, 5, 75)
    );
    assert_eq!(t.noise_rule, NoiseRule::PerStep);
    let b = VdpTrackParams::box05();
    assert_eq!((b.initial_box, b.dt, b.substeps), ([-0.5, 0.0], 0.05, 2));
    assert_eq!((t.mu, t.p_detect), ([0.6, 2.0, 1.4], [0.95, 0.8, 0.65]));
}

#[test]
fn oracle_reference_matches_the_issue_measurement() {
    // The issue measured 52.6-52.9 (sd ~5) for the Table 1 preset; 200 episodes give an SEM ~0.35.
    let m = table1();
    let returns: Vec<f64> = (0..200)
        .map(|seed| oracle_greedy_return(&m, seed))
        .collect();
    let (mean, sd) = mean_std(&returns);
    assert!((51.5..54.0).contains(&mean), "oracle mean {mean}");
    assert!((3.0..7.5).contains(&sd), "oracle sd {sd}");
    assert_eq!(oracle_greedy_return(&m, 11), oracle_greedy_return(&m, 11));
}

#[test]
fn the_factored_view_is_the_joint_model_object_by_object() {
    use rand::RngExt;
    for rule in [NoiseRule::PerStep, NoiseRule::PerSubstep] {
        let m = VdpTrack::new(VdpTrackParams {
            noise_rule: rule,
            ..VdpTrackParams::table1()
        })
        .unwrap();
        let quiet = VdpTrack::new(VdpTrackParams {
            noise_rule: rule,
            process_noise_std: 0.0,
            ..VdpTrackParams::table1()
        })
        .unwrap();
        let mut rng = rng_from_seed(77);
        for i in 0..200 {
            let s = VdpState::new(
                std::array::from_fn(|_| {
                    v(rng.random_range(-4.0..4.0), rng.random_range(-4.0..4.0))
                }),
                i % 80,
            );
            let part = |k: usize, st: &VdpState| VdpObject {
                pos: st.pos[k],
                t: st.t,
            };
            let a = i % OBJECTS;
            // Noise-free, each factor moves exactly as its object does in the joint step.
            let mean = quiet.mean_step(&s);
            for k in 0..OBJECTS {
                let f = quiet.factor_transition(k, &part(k, &s), &a, &mut rng);
                assert_eq!(f, part(k, &mean), "rule {rule:?}, object {k}");
            }
            // With the per-step rule the factors draw their noise in the joint order, so on the same
            // random numbers the composed factor transitions are the joint transition.
            if rule == NoiseRule::PerStep {
                let seed = 1000 + i as u64;
                let joint = m.transition(&s, &a, &mut rng_from_seed(seed));
                let mut r = rng_from_seed(seed);
                let parts: Vec<VdpObject> = (0..OBJECTS)
                    .map(|k| m.factor_transition(k, &part(k, &s), &a, &mut r))
                    .collect();
                assert_eq!(m.compose(|k| parts[k]), joint);
            }
            let states: [VdpState; 4] = std::array::from_fn(|j| VdpState::new(s.pos, s.t + j));
            let seed = 9000 + i as u64;
            let together = m.transitions(states.each_ref(), &a, &mut rng_from_seed(seed));
            let mut r = rng_from_seed(seed);
            let one_by_one = states.map(|st| m.transition(&st, &a, &mut r));
            assert_eq!(together, one_by_one, "rule {rule:?}");
            // The batched transition draws the same numbers in the same order as one call per
            // particle, so it gives exactly the same values.
            let batch: [VdpObject; 4] = std::array::from_fn(|j| part(j % OBJECTS, &s));
            let seed = 5000 + i as u64;
            let together = m.factor_transitions(1, batch.each_ref(), &a, &mut rng_from_seed(seed));
            let mut r = rng_from_seed(seed);
            let one_by_one = batch.map(|b| m.factor_transition(1, &b, &a, &mut r));
            assert_eq!(together, one_by_one, "rule {rule:?}");
            // Likelihood and reward: the selected object's term is the joint value, the
            // others are exactly 0.
            let sp = m.transition(&s, &a, &mut rng);
            let o = m.observation(&s, &a, &sp, &mut rng);
            let terms: Vec<f64> = (0..OBJECTS)
                .map(|k| m.factor_log_likelihood(k, &part(k, &s), &a, &part(k, &sp), &o))
                .collect();
            let rewards: Vec<f64> = (0..OBJECTS)
                .map(|k| m.factor_reward(k, &part(k, &s), &a, &part(k, &sp)))
                .collect();
            for k in 0..OBJECTS {
                if k == a {
                    assert_eq!(terms[k], m.observation_log_likelihood(&s, &a, &sp, &o));
                    assert_eq!(rewards[k], m.reward(&s, &a, &sp));
                } else {
                    assert_eq!((terms[k], rewards[k]), (0.0, 0.0));
                }
            }
            assert_eq!(
                m.factor_is_terminal(a, &part(a, &s)),
                m.is_terminal(&s),
                "t = {}",
                s.t
            );
        }
    }
}
