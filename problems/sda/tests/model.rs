//! The SDA scenario and POMDP: parameters, sites, visibility, nominal plan, actions, observations,
//! and the Gaussian model's hooks.
#![allow(clippy::field_reassign_with_default)]

use mdh_core::{Error, GaussianModel, ObservationModel, Pomdp, rng_from_seed};
use sda::physics::{semi_major_axis, wrap_pi};
use sda::{
    NominalPlanRule, OOI, RadarMeasurement, Sda, SdaAction, SdaObservation, SdaParams, SdaState,
};

const DEG: f64 = std::f64::consts::PI / 180.0;

fn field_of(e: Error) -> String {
    match e {
        Error::InvalidParameter { field, .. } => field,
        other => panic!("expected InvalidParameter, got {other:?}"),
    }
}

#[test]
fn default_validates_and_bad_fields_are_named() {
    SdaParams::default().validate().unwrap();
    let mut p = SdaParams::default();
    p.range_sigma_m = -1.0;
    assert_eq!(field_of(p.validate().unwrap_err()), "range_sigma_m");
    let mut p = SdaParams::default();
    p.objects[2].altitude_km = f64::NAN;
    assert_eq!(
        field_of(p.validate().unwrap_err()),
        "objects[2].altitude_km"
    );
    let mut p = SdaParams::default();
    p.max_substep_s = 120.0;
    assert_eq!(field_of(p.validate().unwrap_err()), "max_substep_s");
    let mut p = SdaParams::default();
    p.hypothesis_ballistic_coefficients = vec![0.022, -1.0];
    assert_eq!(
        field_of(Sda::hypotheses(&p).unwrap_err()),
        "hypothesis_ballistic_coefficients[1]"
    );
    assert_eq!(
        field_of(Sda::new(SdaParams::default(), f64::INFINITY).unwrap_err()),
        "ooi_ballistic_coefficient"
    );
    assert_eq!(SdaParams::default().deadline_step(), 26);
}

#[test]
fn sites_lie_under_the_ground_track_at_the_requested_arguments_of_latitude() {
    let sda = Sda::new(SdaParams::default(), 0.022).unwrap();
    let inc = 51.6 * DEG;
    for (site, u) in sda.sites().iter().zip([20.0, 55.0, 90.0]) {
        // spherical trigonometry of the ground track: sin(lat) = sin(i) sin(u)
        let lat = (inc.sin() * (u * DEG).sin()).asin();
        assert!((site.latitude - lat).abs() < 0.05 * DEG, "u={u}");
    }
    // the OOI passes close to the zenith of every site: max elevation over its window > 75 deg
    for j in 0..3 {
        let (a, b) = sda.visibility_windows(OOI, j)[0];
        let max_el = (a..=b)
            .map(|k| sda.topocentric(&pos_state(&sda, k), k, j).elevation)
            .fold(0.0, f64::max);
        assert!(max_el > 75.0 * DEG, "sensor {j}: {}", max_el / DEG);
        // and every site sees the OOI before tau
        assert!((a as f64) * 60.0 <= 1600.0);
    }
}

fn pos_state(sda: &Sda, k: usize) -> sda::OrbitState {
    let p = sda.nominal_position(OOI, k);
    sda::OrbitState::new(p[0], p[1], p[2], 0.0, 0.0, 0.0)
}

#[test]
fn catalogue_objects_are_visible_and_compete_with_the_ooi() {
    let p = SdaParams::default();
    let sda = Sda::new(p.clone(), 0.022).unwrap();
    for o in 0..p.objects.len() {
        let steps = (1..=p.horizon_steps)
            .filter(|&k| (0..3).any(|j| sda.nominally_visible(k, j, o)))
            .count();
        assert!(steps >= 10, "object {o} visible in only {steps} steps");
    }
    let competitors = (1..p.objects.len())
        .filter(|&o| {
            (1..=p.horizon_steps).any(|k| {
                (0..3).any(|j| sda.nominally_visible(k, j, o) && sda.nominally_visible(k, j, OOI))
            })
        })
        .count();
    assert!(competitors >= 2);
}

fn informative_nominal() -> SdaParams {
    let mut p = SdaParams::default();
    p.nominal_plan = NominalPlanRule::GreedyMaxMin;
    p
}

#[test]
fn nominal_plan_is_greedy_max_min_over_visible_objects() {
    let p = informative_nominal();
    let sda = Sda::new(p.clone(), 0.022).unwrap();
    let plan = sda.nominal_plan();
    assert_eq!(plan.len(), p.horizon_steps);
    let mut counts = vec![0usize; p.objects.len()];
    for (t, step) in plan.iter().enumerate() {
        for (j, slot) in step.iter().enumerate() {
            let visible: Vec<usize> = (0..p.objects.len())
                .filter(|&o| sda.nominally_visible(t + 1, j, o))
                .collect();
            match slot {
                None => assert!(visible.is_empty()),
                Some(o) => {
                    assert!(visible.contains(o));
                    let best = visible.iter().min_by_key(|&&v| (counts[v], v)).unwrap();
                    assert_eq!(o, best, "step {t} sensor {j}");
                    counts[*o] += 1;
                }
            }
        }
    }
    // the OOI is observed by the plan, but in fewer than half of the steps it is visible
    let visible_ooi = (1..=p.horizon_steps)
        .flat_map(|k| (0..3).map(move |j| (k, j)))
        .filter(|&(k, j)| sda.nominally_visible(k, j, OOI))
        .count();
    assert!(counts[OOI] > 0 && 2 * counts[OOI] < visible_ooi);
    // deterministic: the same plan twice
    assert_eq!(Sda::new(p, 1.0).unwrap().nominal_plan(), plan);
}

#[test]
#[allow(clippy::needless_range_loop)] // `j` is a sensor index, not only an index into the plan
fn nominal_plan_keeps_revisit_custody_and_leaves_the_ooi_alone_before_tau() {
    let p = SdaParams::default();
    let NominalPlanRule::Revisit {
        revisit_interval_s,
        last_observed_s,
    } = p.nominal_plan.clone()
    else {
        panic!("Table 1's plan is revisit-driven");
    };
    let sda = Sda::new(p.clone(), 0.022).unwrap();
    let plan = sda.nominal_plan();
    assert_eq!(plan.len(), p.horizon_steps);
    // re-derive the rule: due objects only, the earliest due first, ties by index
    let mut last = last_observed_s.clone();
    let mut counts = vec![0usize; p.objects.len()];
    for (t, step) in plan.iter().enumerate() {
        let time = (t + 1) as f64 * p.step_s;
        for (j, slot) in step.iter().enumerate() {
            let due: Vec<usize> = (0..p.objects.len())
                .filter(|&o| {
                    sda.nominally_visible(t + 1, j, o) && last[o] + revisit_interval_s[o] <= time
                })
                .collect();
            let expected = due.iter().copied().min_by(|&a, &b| {
                (last[a] + revisit_interval_s[a]).total_cmp(&(last[b] + revisit_interval_s[b]))
            });
            assert_eq!(*slot, expected, "step {t} sensor {j}");
            if let Some(o) = *slot {
                // a planned look is never closer than the revisit interval to the previous one
                assert!(time - last[o] >= revisit_interval_s[o]);
                last[o] = time;
                counts[o] += 1;
            }
        }
    }
    // custody of the catalogue: every other object is observed in each of its passes (at least
    // once per site that sees it), and the OOI not at all before tau
    for o in 1..p.objects.len() {
        for j in 0..3 {
            for (a, b) in sda.visibility_windows(o, j) {
                assert!(
                    (a..=b).any(|k| k >= 1 && plan[k - 1][j] == Some(o)),
                    "object {o} unobserved in its pass {a}-{b} over sensor {j}"
                );
            }
        }
    }
    let ooi_before_tau = (0..p.deadline_step())
        .filter(|&t| plan[t].contains(&Some(OOI)))
        .count();
    assert_eq!(ooi_before_tau, 0, "{counts:?}");
}

#[test]
fn nominal_plan_rule_is_validated_naming_the_field() {
    let mut p = SdaParams::default();
    p.nominal_plan = NominalPlanRule::Revisit {
        revisit_interval_s: vec![600.0; 4],
        last_observed_s: vec![0.0; 5],
    };
    assert_eq!(
        field_of(p.validate().unwrap_err()),
        "nominal_plan.revisit.revisit_interval_s"
    );
    p.nominal_plan = NominalPlanRule::Revisit {
        revisit_interval_s: vec![600.0, 600.0, 0.0, 600.0, 600.0],
        last_observed_s: vec![0.0; 5],
    };
    assert_eq!(
        field_of(p.validate().unwrap_err()),
        "nominal_plan.revisit.revisit_interval_s[2]"
    );
    p.nominal_plan = NominalPlanRule::Revisit {
        revisit_interval_s: vec![600.0; 5],
        last_observed_s: vec![0.0, 0.0, 0.0, f64::NAN, 0.0],
    };
    assert_eq!(
        field_of(p.validate().unwrap_err()),
        "nominal_plan.revisit.last_observed_s[3]"
    );
    p.nominal_plan = NominalPlanRule::Revisit {
        revisit_interval_s: vec![600.0; 5],
        last_observed_s: vec![0.0, 10.0, 0.0, 0.0, 0.0],
    };
    assert_eq!(
        field_of(p.validate().unwrap_err()),
        "nominal_plan.revisit.last_observed_s[1]"
    );
    // and Sda::new refuses the same
    assert_eq!(
        field_of(Sda::new(p, 0.022).unwrap_err()),
        "nominal_plan.revisit.last_observed_s[1]"
    );
}

#[test]
fn plan_changes_and_base_reward() {
    for (p, free) in [(informative_nominal(), true), (SdaParams::default(), false)] {
        plan_changes_and_base_reward_with(p, free);
    }
}

fn plan_changes_and_base_reward_with(params: SdaParams, some_free: bool) {
    let sda = Sda::new(params, 0.022).unwrap();
    let mut rng = rng_from_seed(1);
    let s0 = sda.initial_state(&mut rng);
    let actions = sda.actions().as_slice().unwrap().to_vec();
    assert_eq!(actions.len(), 4);
    let mut changes = 0;
    for t in 0..60 {
        let s = SdaState { x: s0.x, t };
        for a in &actions {
            let c = sda.changes_plan(t, a);
            let expected = match a {
                SdaAction::Nominal => false,
                SdaAction::Retask(j) => sda.nominal_plan()[t][*j] != Some(OOI),
            };
            assert_eq!(c, expected);
            let tr = sda.step(&s, a, &mut rng);
            assert_eq!(tr.reward, if c { -1.0 } else { 0.0 });
            changes += c as usize;
        }
    }
    if some_free {
        // greedy max-min: some re-taskings are free (the plan already looks at the OOI), most are
        // not
        assert!(changes > 100 && changes < 180, "{changes}");
    } else {
        // Table 1's plan never looks at the OOI: every re-tasking changes the plan
        assert_eq!(changes, 180);
    }
    assert!(!sda.changes_plan(60, &SdaAction::Retask(0)));
    assert!(!sda.changes_plan(3, &SdaAction::Retask(7)));
}

#[test]
fn observations_follow_the_tasking_and_have_the_stated_noise() {
    let sda = Sda::new(SdaParams::default(), 0.022).unwrap();
    let mut rng = rng_from_seed(7);
    let s0 = sda.initial_state(&mut rng);
    // walk the nominal trajectory; at each step re-task every sensor in turn
    let mut s = s0;
    let (mut n, mut sum, mut sum2) = (0usize, [0.0; 3], [0.0; 3]);
    for _ in 0..30 {
        let next = sda.mean_transition(&s, &SdaAction::Nominal);
        for j in 0..3 {
            let a = SdaAction::Retask(j);
            let truth = sda.topocentric(&next.x, next.t, j);
            let visible = truth.elevation >= 10.0 * DEG;
            for _ in 0..20 {
                let o = sda.observation(&s, &a, &next, &mut rng);
                let has_j = o.iter().any(|(sj, _)| sj == j);
                assert_eq!(has_j, visible);
                for (sj, z) in o.iter() {
                    // every block comes from a sensor tasked to the OOI
                    assert!(sj == j || sda.nominal_plan()[s.t][sj] == Some(OOI));
                    if sj == j {
                        let h = RadarMeasurement::new(truth.range, truth.azimuth, truth.elevation);
                        let r = sda.measurement_residual(&z, &h);
                        for c in 0..3 {
                            sum[c] += r[c];
                            sum2[c] += r[c] * r[c];
                        }
                        n += 1;
                    }
                }
            }
        }
        s = next;
    }
    assert!(n > 300, "{n}");
    let sig = [10.0, 0.01 * DEG, 0.01 * DEG];
    for c in 0..3 {
        let mean = sum[c] / n as f64;
        let sd = (sum2[c] / n as f64 - mean * mean).sqrt();
        assert!(
            mean.abs() < 4.0 * sig[c] / (n as f64).sqrt(),
            "component {c} bias"
        );
        assert!(
            (sd / sig[c] - 1.0).abs() < 0.1,
            "component {c} sd ratio {}",
            sd / sig[c]
        );
    }
}

#[test]
fn gaussian_model_hooks_are_consistent() {
    let sda = Sda::new(SdaParams::default(), 0.022).unwrap();
    let (mean, cov) = sda.initial_gaussian();
    assert_eq!(mean, sda.initial_mean());
    assert!((cov[(0, 0)] - 2500.0).abs() < 1e-9 && (cov[(4, 4)] - 0.0025).abs() < 1e-12);
    // measurement function = noise-free observation
    let ctx = sda.initial_context();
    let next = sda.mean_transition(&ctx, &SdaAction::Retask(0));
    let mut o = SdaObservation::empty();
    o.push(0, RadarMeasurement::zeros()).unwrap();
    let h = sda.measurement_function(&next, &SdaAction::Retask(0), &o, 0);
    let t = sda.topocentric(&next.x, next.t, 0);
    assert_eq!(h, RadarMeasurement::new(t.range, t.azimuth, t.elevation));
    assert_eq!(sda.measurement_count(&SdaAction::Nominal, &o), 1);
    // the azimuth residual wraps
    let z = RadarMeasurement::new(1.0, 0.01, 0.2);
    let zh = RadarMeasurement::new(1.0, std::f64::consts::TAU - 0.01, 0.2);
    assert!((sda.measurement_residual(&z, &zh)[1] - 0.02).abs() < 1e-12);
    // the measurement mean of points straddling north is near north, not south
    let pts = [
        RadarMeasurement::new(1.0, 0.001, 0.5),
        RadarMeasurement::new(3.0, std::f64::consts::TAU - 0.003, 0.7),
    ];
    let m = sda.measurement_mean(&pts, &[0.5, 0.5]);
    assert!((m[0] - 2.0).abs() < 1e-12 && (m[2] - 0.6).abs() < 1e-12);
    assert!(wrap_pi(m[1] + 0.001).abs() < 1e-12, "{}", m[1]);
    // Q is the white-acceleration discretisation: symmetric, positive semi-definite, q dt on velocity
    let q = sda.process_noise(&ctx, &SdaAction::Nominal);
    assert!((q - q.transpose()).norm() == 0.0);
    assert!((q[(3, 3)] - 1e-10 * 60.0).abs() < 1e-20);
    assert!(q.symmetric_eigenvalues().iter().all(|&e| e >= -1e-20));
}

#[test]
fn likelihood_prefers_the_true_state() {
    let sda = Sda::new(SdaParams::default(), 0.022).unwrap();
    let mut rng = rng_from_seed(3);
    let s = SdaState {
        x: sda.initial_mean(),
        t: 0,
    };
    let a = SdaAction::Retask(0);
    let mut s = sda.mean_transition(&s, &a);
    s = sda.mean_transition(&s, &a);
    s = sda.mean_transition(&s, &a);
    let next = sda.transition(&s, &a, &mut rng);
    let el = sda.topocentric(&next.x, next.t, 0).elevation / DEG;
    assert!(el > 20.0, "{el}");
    let o = sda.observation(&s, &a, &next, &mut rng);
    assert_eq!(o.len(), 1);
    let ll_true = sda.observation_log_likelihood(&s, &a, &next, &o);
    let mut off = next.clone();
    off.x[0] += 200.0;
    let ll_off = sda.observation_log_likelihood(&s, &a, &off, &o);
    assert!(ll_true.is_finite() && ll_true > ll_off + 10.0);
    assert_eq!(
        sda.observation_log_likelihood(&s, &a, &next, &SdaObservation::empty()),
        0.0
    );
}

#[test]
fn hypotheses_share_the_plan_and_differ_in_drag() {
    let p = SdaParams::default();
    let hyps = Sda::hypotheses(&p).unwrap();
    assert_eq!(hyps.len(), 3);
    let mut a_end = Vec::new();
    for (h, &b) in hyps.iter().zip(&p.hypothesis_ballistic_coefficients) {
        assert_eq!(h.ooi_ballistic_coefficient(), b);
        assert_eq!(h.nominal_plan(), hyps[0].nominal_plan());
        let mut x = h.initial_mean();
        for _ in 0..26 {
            x = h.propagate_step(&x);
        }
        a_end.push(semi_major_axis(&x));
    }
    // more drag, lower orbit
    assert!(a_end[0] > a_end[1] && a_end[1] > a_end[2]);
    // terminal at the horizon
    let s = SdaState {
        x: hyps[0].initial_mean(),
        t: 60,
    };
    assert!(hyps[0].is_terminal(&s));
}

#[cfg(feature = "serde")]
#[test]
fn params_round_trip_through_json_and_reject_unknown_fields() {
    let p = SdaParams::default();
    let json = serde_json::to_string(&p).unwrap();
    let back: SdaParams = serde_json::from_str(&json).unwrap();
    assert_eq!(back, p);
    assert!(json.contains("\"under_ground_track\""));
    let bad = json.replacen("\"range_sigma_m\"", "\"range_sigma\"", 1);
    assert!(serde_json::from_str::<SdaParams>(&bad).is_err());
}

#[test]
fn given_sites_are_used_as_is_and_validated() {
    let mut p = SdaParams::default();
    p.sites = vec![sda::SiteParams::Given {
        latitude_deg: 45.0,
        longitude_deg: -10.0,
        altitude_m: 100.0,
    }];
    let sda = Sda::new(p.clone(), 0.022).unwrap();
    let s = sda.sites()[0];
    assert!((s.latitude - 45.0 * DEG).abs() < 1e-12 && (s.longitude + 10.0 * DEG).abs() < 1e-12);
    assert!((s.ecef.norm() - (sda::physics::R_EARTH + 100.0)).abs() < 1e-6);
    assert_eq!(sda.actions().as_slice().unwrap().len(), 2);
    p.sites = vec![sda::SiteParams::Given {
        latitude_deg: 95.0,
        longitude_deg: 0.0,
        altitude_m: 0.0,
    }];
    assert_eq!(field_of(p.validate().unwrap_err()), "sites[0].latitude_deg");
    p.sites = vec![];
    assert_eq!(field_of(p.validate().unwrap_err()), "sites");
}

/// The same fixed action as `FixedPolicy`, without its closed form: `rollout` simulates it.
struct Simulated(SdaAction);

impl mdh_core::RolloutPolicy<Sda> for Simulated {
    fn action<R: rand::Rng + ?Sized>(&mut self, _: &Sda, _: &SdaState, _: &mut R) -> SdaAction {
        self.0
    }
}

#[test]
fn closed_form_fixed_rollout_equals_the_simulated_rollout() {
    use mdh_core::{FixedPolicy, RolloutPolicy, rollout};
    let sda = Sda::new(SdaParams::default(), 0.55).unwrap();
    let mut rng = rng_from_seed(11);
    let s0 = sda.initial_state(&mut rng);
    for a in sda.actions().as_slice().unwrap().to_vec() {
        for t in [0, 1, 5, 13, 20, 26, 50, 55, 59, 60] {
            for depth in [0, 1, 3, 10] {
                let s = SdaState { x: s0.x, t };
                let closed = FixedPolicy(a).closed_form_value(&sda, &s, depth);
                assert!(closed.is_some());
                let simulated = rollout(&sda, &mut Simulated(a), &s, depth, &mut rng);
                assert_eq!(
                    closed.unwrap().to_bits(),
                    simulated.to_bits(),
                    "{a:?} t={t} depth={depth}"
                );
                // the rollout through `FixedPolicy` returns the closed form and draws nothing
                let before = rng.clone();
                let fixed = rollout(&sda, &mut FixedPolicy(a), &s, depth, &mut rng);
                assert_eq!(fixed.to_bits(), simulated.to_bits());
                assert_eq!(rng, before);
                if a == SdaAction::Nominal {
                    // keeping the nominal plan never changes it: exactly 0
                    assert_eq!(simulated.to_bits(), 0.0f64.to_bits());
                }
            }
        }
    }
}

/// The batched sigma-point propagation (`mean_transitions`, structure of arrays, dispatched to
/// the widest vector unit) gives the bits of one `mean_transition` per state, at every vector
/// level this CPU has, with and without drag and J2, for states spread over a wide band of
/// altitudes (all density bands of LEO) and speeds.
#[test]
fn batched_mean_transitions_are_bit_identical_to_single_ones() {
    use mdh_core::Vectorizer;
    use mdh_core::rand::RngExt;
    let mut rng = rng_from_seed(41);
    for forces in [(true, true), (true, false), (false, true)] {
        let mut p = SdaParams::default();
        p.forces.j2 = forces.0;
        p.forces.drag = forces.1;
        for v in Vectorizer::available() {
            for m in Sda::hypotheses(&p).unwrap() {
                let m = m.with_vectorizer(v);
                let s0 = m.initial_context();
                let states: Vec<SdaState> = (0..16)
                    .map(|_| {
                        let mut s = s0.clone();
                        let scale = rng.random_range(0.97..1.12);
                        for j in 0..3 {
                            s.x[j] *= scale;
                            s.x[j + 3] *= rng.random_range(0.95..1.05);
                        }
                        s
                    })
                    .collect();
                let a = SdaAction::Nominal;
                let eight: [&SdaState; 8] = std::array::from_fn(|i| &states[i]);
                let four: [&SdaState; 4] = std::array::from_fn(|i| &states[8 + i]);
                let got: Vec<SdaState> = m
                    .mean_transitions(eight, &a)
                    .into_iter()
                    .chain(m.mean_transitions(four, &a))
                    .collect();
                for (g, s) in got.iter().zip(&states) {
                    let want = m.mean_transition(s, &a);
                    assert_eq!(g.t, want.t);
                    for j in 0..6 {
                        assert_eq!(
                            g.x[j].to_bits(),
                            want.x[j].to_bits(),
                            "{} {forces:?} coordinate {j}",
                            v.name()
                        );
                    }
                }
            }
        }
    }
}

/// On x86-64 glibc with FMA, whose `exp` is the rule the lanes write out, a decision step by the
/// lane path (`propagate_step`, any vector level) is the scalar `physics::propagate`'s result bit
/// for bit: the lane path's `exp` changed no result of the shipped configurations there.
#[cfg(all(target_arch = "x86_64", target_os = "linux", target_env = "gnu"))]
#[test]
fn the_lane_path_is_the_scalar_propagation_bit_for_bit_on_glibc_with_fma() {
    use mdh_core::Vectorizer;
    use mdh_core::rand::RngExt;
    if !std::arch::is_x86_feature_detected!("fma") {
        return;
    }
    let p = SdaParams::default();
    let mut rng = rng_from_seed(43);
    for v in Vectorizer::available() {
        for m in Sda::hypotheses(&p).unwrap() {
            let m = m.with_vectorizer(v);
            for _ in 0..200 {
                let mut x = m.initial_mean();
                let scale = rng.random_range(0.97..1.12);
                for j in 0..3 {
                    x[j] *= scale;
                    x[j + 3] *= rng.random_range(0.95..1.05);
                }
                let want = sda::physics::propagate(
                    &x,
                    p.step_s,
                    p.max_substep_s,
                    m.ooi_ballistic_coefficient(),
                    p.forces,
                );
                let got = m.propagate_step(&x);
                for j in 0..6 {
                    assert_eq!(got[j].to_bits(), want[j].to_bits(), "{} {j}", v.name());
                }
            }
        }
    }
}

/// The batched noisy propagation (`Pomdp::transitions`, which MdhPomcpow's bags use) gives the
/// bits and consumes the random stream of `B` calls of `transition` in order, for every
/// hypothesis and every action (the transition ignores the action).
#[test]
fn batched_transitions_are_bit_identical_to_single_ones() {
    let p = SdaParams::default();
    for m in Sda::hypotheses(&p).unwrap() {
        assert!(m.transition_ignores_action());
        let mut rng = rng_from_seed(42);
        let states: Vec<SdaState> = (0..8).map(|_| m.initial_state(&mut rng)).collect();
        for a in [SdaAction::Nominal, SdaAction::Retask(1)] {
            let refs: [&SdaState; 8] = std::array::from_fn(|i| &states[i]);
            let (mut r1, mut r2) = (rng_from_seed(5), rng_from_seed(5));
            let got = m.transitions(refs, &a, &mut r1);
            let want: Vec<SdaState> = states
                .iter()
                .map(|s| m.transition(s, &a, &mut r2))
                .collect();
            for (g, w) in got.iter().zip(&want) {
                assert_eq!(g.t, w.t);
                for j in 0..6 {
                    assert_eq!(g.x[j].to_bits(), w.x[j].to_bits(), "{a:?} coordinate {j}");
                }
            }
            use mdh_core::rand::RngExt;
            assert_eq!(
                r1.random::<u64>(),
                r2.random::<u64>(),
                "same draws consumed"
            );
        }
    }
}

/// `Sda::topocentric` (Earth's rotation stored per step) gives the bits of the site's own
/// `observe` at that step's time (rotation computed on the spot), at every step of the horizon
/// and past it, for states off the nominal orbit.
#[test]
fn topocentric_is_the_sites_observation_at_the_step_time() {
    use mdh_core::rand::RngExt;
    let sda = Sda::new(SdaParams::default(), 0.022).unwrap();
    let mut rng = rng_from_seed(43);
    let horizon = sda.params().horizon_steps;
    for t in 0..=horizon + 3 {
        let mut x = pos_state(&sda, t.min(horizon));
        for v in x.iter_mut().take(3) {
            *v *= rng.random_range(0.9..1.1);
        }
        for j in 0..sda.sensor_count() {
            let got = sda.topocentric(&x, t, j);
            let want = sda.sites()[j].observe(&x, t as f64 * sda.params().step_s);
            assert_eq!(got.range.to_bits(), want.range.to_bits(), "t {t} j {j}");
            assert_eq!(got.azimuth.to_bits(), want.azimuth.to_bits(), "t {t} j {j}");
            assert_eq!(
                got.elevation.to_bits(),
                want.elevation.to_bits(),
                "t {t} j {j}"
            );
        }
    }
}
