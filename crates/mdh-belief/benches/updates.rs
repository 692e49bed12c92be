//! Criterion benchmarks of the belief updates on a self-contained VDPTrack-sized model: three
//! Van der Pol objects (6-D state), RK4 with 2 substeps, an 8-beam Gaussian range likelihood. The
//! model overrides `Pomdp::transitions` to integrate the filter's batches in lock-step.
//!
//! * `mm_pf/update/{100,250,1000}`: the full MM-PF update (3 hypotheses x n particles).
//! * `pf/update/250`: one hypothesis' particle filter alone.
//! * `pf_overhead/update/{weighted,resampled}`: 250 particles of a model that costs almost
//!   nothing, i.e. the filter's own bookkeeping (with and without resampling the prior).
//! * `model/{rk4,transition,likelihood}`: the model's per-particle parts.
//! * `gm_ukf/update/{1,3}`: the full GM-UKF update (6-D state, 3-D range measurement) with 1 and 3
//!   hypotheses.
#![allow(missing_docs)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use mdh_belief::{ParticleFilter, ParticleFilterConfig, UkfConfig, gm_ukf, mm_pf};
use mdh_core::{
    Actions, DecisionRule, GaussianModel, HypothesisReward, HypothesisRewardKind, ObservationModel,
    Pomdp, Updater, rng_from_seed,
};
use nalgebra::{SMatrix, SVector};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use std::hint::black_box;

type S6 = SVector<f64, 6>;
const DT: f64 = 0.1;
const SUBSTEPS: usize = 2;
const BEAMS: usize = 8;
const SIGMA_BEAM: f64 = 1.0;
const SIGMA_PROCESS: f64 = 0.05;

/// Three Van der Pol objects `x' = mu (x - x^3 / 3 - y)`, `y' = x / mu`; 8 range sensors on a
/// circle of radius 3, each measuring the distance to its nearest object (plain `sqrt`, not
/// `f64::hypot`, which is several times slower and dominated the first measurement).
#[derive(Debug, Clone)]
struct VdpTrack {
    mu: [f64; 3],
    /// `1 / mu`, so that the RK4 stages multiply instead of divide.
    inv_mu: [f64; 3],
    sensors: [[f64; 2]; BEAMS],
}

impl VdpTrack {
    fn new(mu3: f64) -> Self {
        let sensors = std::array::from_fn(|k| {
            let a = k as f64 * std::f64::consts::FRAC_PI_4;
            [3.0 * a.cos(), 3.0 * a.sin()]
        });
        let mu = [0.6, 2.0, mu3];
        Self {
            mu,
            inv_mu: mu.map(|m| 1.0 / m),
            sensors,
        }
    }

    /// The Van der Pol field of the three objects.
    fn deriv(&self, s: &S6) -> S6 {
        let mut d = S6::zeros();
        for i in 0..3 {
            let (x, y) = (s[2 * i], s[2 * i + 1]);
            d[2 * i] = self.mu[i] * (x - x * x * x * (1.0 / 3.0) - y);
            d[2 * i + 1] = x * self.inv_mu[i];
        }
        d
    }

    /// RK4 with `SUBSTEPS` substeps on the whole 6-vector. (A per-object scalar version measured
    /// about 30% slower: the four stages are a dependent chain, and the vector form uses SIMD.)
    fn rk4(&self, s: &S6) -> S6 {
        self.rk4_many([*s])[0]
    }

    /// [`Self::rk4`] on `B` states in lock-step, so that their dependent stage chains interleave.
    fn rk4_many<const B: usize>(&self, s: [S6; B]) -> [S6; B] {
        let deriv = |s: &S6| self.deriv(s);
        let h = DT / SUBSTEPS as f64;
        let mut s = s;
        for _ in 0..SUBSTEPS {
            let k1 = s.each_ref().map(deriv);
            let k2: [S6; B] = std::array::from_fn(|j| deriv(&(s[j] + k1[j] * (0.5 * h))));
            let k3: [S6; B] = std::array::from_fn(|j| deriv(&(s[j] + k2[j] * (0.5 * h))));
            let k4: [S6; B] = std::array::from_fn(|j| deriv(&(s[j] + k3[j] * h)));
            for j in 0..B {
                s[j] += (k1[j] + (k2[j] + k3[j]) * 2.0 + k4[j]) * (h / 6.0);
            }
        }
        s
    }

    fn beams(&self, s: &S6) -> [f64; BEAMS] {
        std::array::from_fn(|k| {
            let [px, py] = self.sensors[k];
            (0..3)
                .map(|i| {
                    let (dx, dy) = (s[2 * i] - px, s[2 * i + 1] - py);
                    dx * dx + dy * dy
                })
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        })
    }
}

impl Pomdp for VdpTrack {
    type State = S6;
    type Action = ();
    type Observation = [f64; BEAMS];
    fn discount(&self) -> f64 {
        0.95
    }
    fn is_terminal(&self, _: &S6) -> bool {
        false
    }
    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> S6 {
        S6::from_fn(|_, _| rng.random_range(-0.25..0.25))
    }
    fn actions(&self) -> Actions<'_, ()> {
        Actions::Finite(&[()])
    }
    fn transition<R: Rng + ?Sized>(&self, s: &S6, _: &(), rng: &mut R) -> S6 {
        self.rk4(s) + S6::from_fn(|_, _| SIGMA_PROCESS * rng.sample::<f64, _>(StandardNormal))
    }
    /// Lock-step integration, then the noise state by state (the draws of one call per state).
    fn transitions<R: Rng + ?Sized, const B: usize>(
        &self,
        s: [&S6; B],
        _: &(),
        rng: &mut R,
    ) -> [S6; B] {
        self.rk4_many(s.map(|s| *s))
            .map(|x| x + S6::from_fn(|_, _| SIGMA_PROCESS * rng.sample::<f64, _>(StandardNormal)))
    }
    fn observation<R: Rng + ?Sized>(&self, _: &S6, _: &(), sp: &S6, rng: &mut R) -> [f64; BEAMS] {
        let b = self.beams(sp);
        std::array::from_fn(|k| b[k] + SIGMA_BEAM * rng.sample::<f64, _>(StandardNormal))
    }
    fn reward(&self, _: &S6, _: &(), sp: &S6) -> f64 {
        -sp.norm_squared()
    }
}

impl ObservationModel for VdpTrack {
    fn observation_log_likelihood(&self, _: &S6, _: &(), sp: &S6, o: &[f64; BEAMS]) -> f64 {
        let b = self.beams(sp);
        let sq: f64 = b.iter().zip(o).map(|(h, z)| (z - h) * (z - h)).sum();
        -0.5 * sq / (SIGMA_BEAM * SIGMA_BEAM)
    }
}

/// The GM-UKF view: the same dynamics, and a 3-D measurement (the range of each object from the
/// origin).
impl GaussianModel<6, 3> for VdpTrack {
    fn initial_gaussian(&self) -> (S6, SMatrix<f64, 6, 6>) {
        (
            S6::from_element(0.5),
            SMatrix::<f64, 6, 6>::identity() * 0.02,
        )
    }
    fn initial_context(&self) -> S6 {
        S6::zeros()
    }
    fn state_vector(&self, s: &S6) -> S6 {
        *s
    }
    fn with_state_vector(&self, _: &S6, x: &S6) -> S6 {
        *x
    }
    fn mean_transition(&self, s: &S6, _: &()) -> S6 {
        self.rk4(s)
    }
    fn process_noise(&self, _: &S6, _: &()) -> SMatrix<f64, 6, 6> {
        SMatrix::<f64, 6, 6>::identity() * (SIGMA_PROCESS * SIGMA_PROCESS)
    }
    fn measurement_count(&self, _: &(), _: &[f64; BEAMS]) -> usize {
        1
    }
    fn measurement(&self, _: &(), o: &[f64; BEAMS], _: usize) -> SVector<f64, 3> {
        SVector::<f64, 3>::new(o[0], o[1], o[2])
    }
    fn measurement_function(&self, sp: &S6, _: &(), _: &[f64; BEAMS], _: usize) -> SVector<f64, 3> {
        SVector::<f64, 3>::from_fn(|i, _| {
            (sp[2 * i] * sp[2 * i] + sp[2 * i + 1] * sp[2 * i + 1]).sqrt()
        })
    }
    fn measurement_noise(&self, _: &(), _: &[f64; BEAMS], _: usize) -> SMatrix<f64, 3, 3> {
        SMatrix::<f64, 3, 3>::identity() * 0.01
    }
}

fn hypotheses(n: usize) -> Vec<VdpTrack> {
    [1.4, 3.0, 0.75]
        .iter()
        .take(n)
        .map(|&mu| VdpTrack::new(mu))
        .collect()
}

fn reward() -> HypothesisReward {
    HypothesisReward::new(
        HypothesisRewardKind::NegativeEntropy,
        50.0,
        DecisionRule::new(0.2, 30).unwrap(),
    )
    .unwrap()
}

fn bench_mm_pf(c: &mut Criterion) {
    let mut group = c.benchmark_group("mm_pf/update");
    for particles in [100, 250, 1000] {
        let config = ParticleFilterConfig {
            particles,
            resample_threshold: 0.5,
        };
        let mdp = mm_pf(hypotheses(3), config, vec![1.0 / 3.0; 3], reward()).unwrap();
        let truth = VdpTrack::new(1.4);
        let mut rng = rng_from_seed(11);
        let mut s = truth.initial_state(&mut rng);
        let mut b = mdp.initial_belief(&mut rng).unwrap();
        // A few real updates, so that the benchmarked belief has unequal weights.
        let mut o = [0.0; BEAMS];
        for _ in 0..5 {
            let sp = truth.transition(&s, &(), &mut rng);
            o = truth.observation(&s, &(), &sp, &mut rng);
            s = sp;
            b = mdp.update(&b, &(), &o, &mut rng).unwrap().0;
        }
        group.bench_with_input(
            BenchmarkId::from_parameter(particles),
            &particles,
            |bench, _| {
                bench.iter(|| {
                    mdp.update(black_box(&b), &(), black_box(&o), &mut rng)
                        .unwrap()
                })
            },
        );
    }
    group.finish();

    let pf = ParticleFilter::new(VdpTrack::new(1.4), ParticleFilterConfig::default()).unwrap();
    let mut rng = rng_from_seed(12);
    let b = pf.initial_belief(&mut rng).unwrap();
    let o = [2.5; BEAMS];
    c.bench_function("pf/update/250", |bench| {
        bench.iter(|| {
            pf.update(black_box(&b), &(), black_box(&o), &mut rng)
                .unwrap()
        })
    });
}

/// A model whose transition and likelihood cost almost nothing (a copy of the 6-D state and a
/// one-term Gaussian), to isolate the particle filter's own per-particle cost.
#[derive(Debug, Clone)]
struct Trivial;

impl Pomdp for Trivial {
    type State = S6;
    type Action = ();
    type Observation = f64;
    fn discount(&self) -> f64 {
        0.95
    }
    fn is_terminal(&self, _: &S6) -> bool {
        false
    }
    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> S6 {
        S6::from_fn(|_, _| rng.random::<f64>())
    }
    fn actions(&self) -> Actions<'_, ()> {
        Actions::Finite(&[()])
    }
    fn transition<R: Rng + ?Sized>(&self, s: &S6, _: &(), _: &mut R) -> S6 {
        *s
    }
    fn observation<R: Rng + ?Sized>(&self, _: &S6, _: &(), sp: &S6, _: &mut R) -> f64 {
        sp[0]
    }
    fn reward(&self, _: &S6, _: &(), sp: &S6) -> f64 {
        sp[1]
    }
}

impl ObservationModel for Trivial {
    fn observation_log_likelihood(&self, _: &S6, _: &(), sp: &S6, o: &f64) -> f64 {
        -0.5 * (o - sp[0]) * (o - sp[0])
    }
}

fn bench_pf_overhead(c: &mut Criterion) {
    let mut group = c.benchmark_group("pf_overhead/update");
    for (name, threshold) in [("weighted", 0.0), ("resampled", 1.0)] {
        let config = ParticleFilterConfig {
            particles: 250,
            resample_threshold: threshold,
        };
        let pf = ParticleFilter::new(Trivial, config).unwrap();
        let mut rng = rng_from_seed(14);
        let b0 = pf.initial_belief(&mut rng).unwrap();
        let b = pf.update(&b0, &(), &0.5, &mut rng).unwrap().belief;
        group.bench_function(name, |bench| {
            bench.iter(|| {
                pf.update(black_box(&b), &(), black_box(&0.5), &mut rng)
                    .unwrap()
            })
        });
    }
    group.finish();
}

/// The model's parts per particle, to see where an MM-PF update spends its time.
fn bench_model_parts(c: &mut Criterion) {
    let m = VdpTrack::new(1.4);
    let mut rng = rng_from_seed(15);
    let s = m.initial_state(&mut rng);
    let sp = m.transition(&s, &(), &mut rng);
    let o = m.observation(&s, &(), &sp, &mut rng);
    let mut group = c.benchmark_group("model");
    group.bench_function("rk4", |bench| bench.iter(|| m.rk4(black_box(&s))));
    group.bench_function("transition", |bench| {
        bench.iter(|| m.transition(black_box(&s), &(), &mut rng))
    });
    group.bench_function("likelihood", |bench| {
        bench.iter(|| m.observation_log_likelihood(&s, &(), black_box(&sp), black_box(&o)))
    });
    group.finish();
}

fn bench_gm_ukf(c: &mut Criterion) {
    let mut group = c.benchmark_group("gm_ukf/update");
    for n in [1, 3] {
        let mdp = gm_ukf(
            hypotheses(n),
            UkfConfig::default(),
            vec![1.0 / n as f64; n],
            reward(),
        )
        .unwrap();
        let mut rng = rng_from_seed(13);
        let b = mdp.initial_belief(&mut rng).unwrap();
        let o = [0.7, 0.7, 0.7, 0.0, 0.0, 0.0, 0.0, 0.0];
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |bench, _| {
            bench.iter(|| {
                mdp.update(black_box(&b), &(), black_box(&o), &mut rng)
                    .unwrap()
            })
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(30)
        .warm_up_time(std::time::Duration::from_millis(500))
        .measurement_time(std::time::Duration::from_secs(2));
    targets = bench_mm_pf, bench_pf_overhead, bench_model_parts, bench_gm_ukf
}
criterion_main!(benches);
