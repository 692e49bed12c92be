//! `cargo xtask experiment calibration [--episodes N] [--particles 250,1000,4000,16000]
//! [--models] [--only-models] [--joint-only] [--reference N] [--policies ooi,round-robin]
//! [--threads N] [--seed S]`: is the MM-PF's hypothesis belief `b_H` calibrated on VDPTrack?
//!
//! The real filters only (no planner), along episodes under fixed action policies (always the
//! object of interest; objects 1, 2, 3 in turn). Every episode (its true hypothesis, drawn from
//! the uniform prior, its true trajectory and its observations) is generated once from a seeded
//! generator, and every filter is fed the same action and observation sequence; the true
//! trajectory is the same under both policies (a transition does not depend on the action).
//!
//! For each filter (joint or factored MM-PF, particles per hypothesis):
//!
//! * a reliability diagram: the reported `max b_H` at every step of the decision window
//!   (`1..=tau`) in bins of width 0.1, against the rate at which the argmax is the true
//!   hypothesis ([`reliability`]);
//! * the expected calibration error of those bins ([`ece`]);
//! * the first step at which `max b_H >= 1 - eps` (the decision rule's test), the share of those
//!   crossings that name the truth, and the share a calibrated belief predicts for them, the mean
//!   `max b_H` at the crossing (for the exact posterior, `P(argmax true | data) = max b_H` at any
//!   stopping time, so the two agree in expectation) ([`crossings`]);
//! * the mean total-variation distance of its `b_H` from a reference filter's over the window
//!   ([`mean_tv`]): the factored filter with the most particles.
//!
//! `--joint-only` runs only the paper's joint filter (and the reference, whose particle count
//! `--reference` sets; default the largest count); `--policies` restricts the policies.
//!
//! With `--models`, the same measurements under the model readings the paper's text leaves open
//! ([`variants`]): noise per RK4 substep, the paper's initial box (with and without the final
//! code's step), the detection flag not observed, and only the active beam measuring the object.
//!
//! With the default episodes and particle counts the report replaces the `<!-- calibration -->`
//! block of docs/experiments/vdptrack.md and the figures go to
//! docs/experiments/figures/calibration/; otherwise both go to results/calibration/.

use crate::common::{load_average, rewrite_block, root};
use mdh_belief::{ParticleFilterConfig, mm_factored_pf, mm_pf};
use mdh_core::{
    Actions, DecisionRule, FactoredPomdp, HypothesisReward, HypothesisRewardKind, MdhBmdp,
    ObservationModel, Pomdp, SimRng, Updater, derive_seed, rng_from_seed,
};
use mdh_experiment::MeanSem;
use mdh_experiment::figures::{LineSeries, lines_panel};
use nalgebra::Vector2;
use rand::{Rng, RngExt};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;
use vdptrack::{
    NoiseRule, PAPER_OOI_MUS, VdpObject, VdpObservation, VdpState, VdpTrack, VdpTrackParams,
    active_beam,
};

/// Number of hypotheses (the paper's three mus of object 3).
const H: usize = 3;
/// The decision rule of every shipped VDPTrack config: `1 - eps = 0.8` within `tau = 30` steps.
const EPS: f64 = 0.2;
/// See [`EPS`].
const TAU: usize = 30;
/// The lower edges of the reliability bins of `max b_H` (which is at least 1/3 with three
/// hypotheses): `[0.3, 0.4)`, ..., `[0.9, 1.0]`; the decision threshold 0.8 is an edge.
const BIN_EDGES: [f64; 8] = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0];
/// The default particle counts per hypothesis of the main study.
const PARTICLES: [usize; 4] = [250, 1000, 4000, 16000];
/// The default number of episodes per policy.
const EPISODES: usize = 200;
/// The default master seed.
const SEED: u64 = 2828;
/// The particle counts of the model checks; the factored filter at the last one is the
/// variant's reference.
const MODEL_PARTICLES: [usize; 2] = [250, 1000];

/// A fixed action policy (`ooi`, `round-robin` on the command line).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Policy {
    /// Always look at the object of interest (object 3, index 2).
    Ooi,
    /// Objects 1, 2, 3 in turn (`a = t mod 3`).
    RoundRobin,
}

impl Policy {
    /// The action at step `t` (0-based).
    fn action(self, t: usize) -> usize {
        match self {
            Policy::Ooi => 2,
            Policy::RoundRobin => t % 3,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Policy::Ooi => "always object 3",
            Policy::RoundRobin => "objects 1, 2, 3 in turn",
        }
    }

    fn slug(self) -> &'static str {
        match self {
            Policy::Ooi => "ooi",
            Policy::RoundRobin => "round-robin",
        }
    }
}

const POLICIES: [Policy; 2] = [Policy::Ooi, Policy::RoundRobin];

/// How an observation is generated and read (the beam and detection model).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Reading {
    /// Ours (`vdptrack`): every beam reads the selected object's range, the active one with
    /// sigma 0.5 when the object is detected; the detection flag is observed.
    Ours,
    /// The same sensor, but the filter is not told whether the object was detected (the paper's
    /// observation space is R^8): the active beam's likelihood is the mixture
    /// `p_d N(r; d, 0.5^2) + (1 - p_d) N(r; d, 2^2)`.
    DetectionUnobserved,
    /// Only the beam that holds the selected object measures its range; the other seven read
    /// `N(0, 2^2)` noise that carries no information about it.
    ActiveBeamOnly,
}

/// `ln sqrt(2 pi)`.
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;

/// `ln N(r; m, s^2)`.
fn ln_normal(r: f64, m: f64, s: f64) -> f64 {
    let e = (r - m) / s;
    -0.5 * e * e - s.ln() - LN_SQRT_2PI
}

/// `ln(e^a + e^b)` without overflow.
fn log_add_exp(a: f64, b: f64) -> f64 {
    let m = a.max(b);
    if m == f64::NEG_INFINITY {
        return m;
    }
    m + ((a - m).exp() + (b - m).exp()).ln()
}

/// VDPTrack with an observation [`Reading`]: the dynamics are `inner`'s; the observation and its
/// likelihood follow the reading ([`Reading::Ours`] is `inner`'s own, batched paths included).
#[derive(Debug, Clone)]
struct Read {
    inner: VdpTrack,
    reading: Reading,
}

impl Read {
    /// `ln p(o | a, p'_a)` under a reading other than [`Reading::Ours`].
    fn position_log_likelihood(&self, a: usize, p: &Vector2<f64>, o: &VdpObservation) -> f64 {
        let d = p.norm();
        if !(d.is_finite() && o.ranges.iter().all(|r| r.is_finite())) {
            return f64::NEG_INFINITY;
        }
        let q = self.inner.params();
        let (sa, sc, pd) = (q.accurate_beam_std, q.coarse_beam_std, q.p_detect[a]);
        let k = active_beam(p);
        let r = o.ranges[k];
        match self.reading {
            Reading::Ours => unreachable!("Reading::Ours uses the model's own likelihood"),
            Reading::DetectionUnobserved => {
                let coarse: f64 = o.ranges.iter().map(|&r| ln_normal(r, d, sc)).sum();
                let accurate = coarse - ln_normal(r, d, sc) + ln_normal(r, d, sa);
                log_add_exp(pd.ln() + accurate, (1.0 - pd).ln() + coarse)
            }
            Reading::ActiveBeamOnly => {
                // p(o | p) = P(detected) N(r_k; d, s^2) prod_{j != k} N(r_j; 0, sc^2); the product
                // over all eight beams of N(r_j; 0, sc^2) is the same for every particle and is
                // left out, which leaves the active beam's ratio.
                let (ln_det, s) = if o.detected {
                    (pd.ln(), sa)
                } else {
                    ((1.0 - pd).ln(), sc)
                };
                ln_det + ln_normal(r, d, s) - ln_normal(r, 0.0, sc)
            }
        }
    }
}

impl Pomdp for Read {
    type State = VdpState;
    type Action = usize;
    type Observation = VdpObservation;

    fn discount(&self) -> f64 {
        self.inner.discount()
    }

    fn is_terminal(&self, s: &VdpState) -> bool {
        self.inner.is_terminal(s)
    }

    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> VdpState {
        self.inner.initial_state(rng)
    }

    fn actions(&self) -> Actions<'_, usize> {
        self.inner.actions()
    }

    fn transition<R: Rng + ?Sized>(&self, s: &VdpState, a: &usize, rng: &mut R) -> VdpState {
        self.inner.transition(s, a, rng)
    }

    fn transitions<R: Rng + ?Sized, const B: usize>(
        &self,
        s: [&VdpState; B],
        a: &usize,
        rng: &mut R,
    ) -> [VdpState; B] {
        self.inner.transitions(s, a, rng)
    }

    fn observation<R: Rng + ?Sized>(
        &self,
        s: &VdpState,
        a: &usize,
        next_state: &VdpState,
        rng: &mut R,
    ) -> VdpObservation {
        let mut o = self.inner.observation(s, a, next_state, rng);
        if self.reading == Reading::ActiveBeamOnly {
            // The same draws as the model's sensor; the beams without the object lose the range.
            let (d, k) = (next_state.pos[*a].norm(), active_beam(&next_state.pos[*a]));
            for (j, r) in o.ranges.iter_mut().enumerate() {
                if j != k {
                    *r -= d;
                }
            }
        }
        o
    }

    fn reward(&self, s: &VdpState, a: &usize, next: &VdpState) -> f64 {
        self.inner.reward(s, a, next)
    }
}

impl ObservationModel for Read {
    fn observation_log_likelihood(
        &self,
        s: &VdpState,
        a: &usize,
        next_state: &VdpState,
        o: &VdpObservation,
    ) -> f64 {
        match self.reading {
            Reading::Ours => self.inner.observation_log_likelihood(s, a, next_state, o),
            _ => self.position_log_likelihood(*a, &next_state.pos[*a], o),
        }
    }

    fn observation_log_likelihoods<const B: usize>(
        &self,
        s: [&VdpState; B],
        a: &usize,
        next_states: &[VdpState; B],
        o: &VdpObservation,
    ) -> [f64; B] {
        match self.reading {
            Reading::Ours => self.inner.observation_log_likelihoods(s, a, next_states, o),
            _ => std::array::from_fn(|i| {
                self.position_log_likelihood(*a, &next_states[i].pos[*a], o)
            }),
        }
    }
}

impl FactoredPomdp for Read {
    type Factor = VdpObject;

    fn factor_count(&self) -> usize {
        self.inner.factor_count()
    }

    fn initial_factor<R: Rng + ?Sized>(&self, k: usize, rng: &mut R) -> VdpObject {
        self.inner.initial_factor(k, rng)
    }

    fn factor_transition<R: Rng + ?Sized>(
        &self,
        k: usize,
        s_k: &VdpObject,
        a: &usize,
        rng: &mut R,
    ) -> VdpObject {
        self.inner.factor_transition(k, s_k, a, rng)
    }

    fn factor_transitions<R: Rng + ?Sized, const B: usize>(
        &self,
        k: usize,
        s: [&VdpObject; B],
        a: &usize,
        rng: &mut R,
    ) -> [VdpObject; B] {
        self.inner.factor_transitions(k, s, a, rng)
    }

    fn factor_log_likelihood(
        &self,
        k: usize,
        s_k: &VdpObject,
        a: &usize,
        next_k: &VdpObject,
        o: &VdpObservation,
    ) -> f64 {
        match self.reading {
            Reading::Ours => self.inner.factor_log_likelihood(k, s_k, a, next_k, o),
            _ if *a == k => self.position_log_likelihood(k, &next_k.pos, o),
            _ => 0.0,
        }
    }

    fn factor_log_likelihoods<const B: usize>(
        &self,
        k: usize,
        s: [&VdpObject; B],
        a: &usize,
        next: &[VdpObject; B],
        o: &VdpObservation,
    ) -> [f64; B] {
        match self.reading {
            Reading::Ours => self.inner.factor_log_likelihoods(k, s, a, next, o),
            _ if *a == k => {
                std::array::from_fn(|i| self.position_log_likelihood(k, &next[i].pos, o))
            }
            _ => [0.0; B],
        }
    }

    fn factor_reward(&self, k: usize, s_k: &VdpObject, a: &usize, next_k: &VdpObject) -> f64 {
        self.inner.factor_reward(k, s_k, a, next_k)
    }

    fn factor_is_terminal(&self, k: usize, s_k: &VdpObject) -> bool {
        self.inner.factor_is_terminal(k, s_k)
    }

    fn compose<F: FnMut(usize) -> VdpObject>(&self, part: F) -> VdpState {
        self.inner.compose(part)
    }
}

/// A model variant: the problem's parameters and the observation reading.
#[derive(Debug, Clone)]
struct Variant {
    name: &'static str,
    what: &'static str,
    params: VdpTrackParams,
    reading: Reading,
}

impl Variant {
    /// One model per hypothesis (object 3's mu 1.4, 3.0, 0.75).
    fn models(&self) -> Result<Vec<Read>, String> {
        Ok(VdpTrack::hypotheses(&self.params, &PAPER_OOI_MUS)
            .map_err(|e| format!("{}: {e}", self.name))?
            .into_iter()
            .map(|inner| Read {
                inner,
                reading: self.reading,
            })
            .collect())
    }
}

/// Ours (the Table 1 preset) and the readings of the paper's text that differ from it.
fn variants() -> Vec<Variant> {
    let ours = VdpTrackParams::table1();
    vec![
        Variant {
            name: "ours",
            what: "the Table 1 preset: box [-4, 4]^2, step 0.5, noise once per step, all beams \
                   read the selected object's range, detection observed",
            params: ours.clone(),
            reading: Reading::Ours,
        },
        Variant {
            name: "per-substep",
            what: "process noise after every RK4 substep (the paper's text; `noise_rule: \
                   \"per_substep\"`)",
            params: VdpTrackParams {
                noise_rule: NoiseRule::PerSubstep,
                ..ours.clone()
            },
            reading: Reading::Ours,
        },
        Variant {
            name: "box 0.5",
            what: "the paper's initial box [-0.5, 0)^2 with our step 0.5",
            params: VdpTrackParams {
                initial_box: [-0.5, 0.0],
                ..ours.clone()
            },
            reading: Reading::Ours,
        },
        Variant {
            name: "box05",
            what: "the paper's box and the final code's step 0.1 (`VdpTrackParams::box05`, \
                   `configs/vdptrack-box05.json`)",
            params: VdpTrackParams::box05(),
            reading: Reading::Ours,
        },
        Variant {
            name: "no detection flag",
            what: "the filter is not told whether the object was detected (observation in R^8)",
            params: ours.clone(),
            reading: Reading::DetectionUnobserved,
        },
        Variant {
            name: "active beam only",
            what: "only the beam holding the selected object measures its range; the other \
                   seven read N(0, 2^2) noise",
            params: ours,
            reading: Reading::ActiveBeamOnly,
        },
    ]
}

/// One generated episode: the true hypothesis and the actions and observations of every step.
#[derive(Debug, Clone)]
struct Episode {
    truth: usize,
    steps: Vec<(usize, VdpObservation)>,
}

/// The episodes of one policy: episode `e` draws its truth (uniform prior) and its trajectory
/// from `derive_seed(seed, [0, e])`, so both policies share them, and its observations from
/// `derive_seed(seed, [1 + policy, e])`.
fn episodes(models: &[Read], policy: Policy, n: usize, seed: u64) -> Result<Vec<Episode>, String> {
    let horizon = models[0].inner.params().horizon;
    let p = POLICIES.iter().position(|q| *q == policy).unwrap_or(0) as u64;
    (0..n)
        .map(|e| {
            let mut dyn_rng = rng_from_seed(derive_seed(seed, &[0, e as u64]));
            let mut obs_rng = rng_from_seed(derive_seed(seed, &[1 + p, e as u64]));
            let truth = dyn_rng.random_range(0..H);
            let m = &models[truth];
            let mut s = m.initial_state(&mut dyn_rng);
            let mut steps = Vec::with_capacity(horizon);
            for t in 0..horizon {
                let a = policy.action(t);
                let next = m.transition(&s, &a, &mut dyn_rng);
                let o = m.observation(&s, &a, &next, &mut obs_rng);
                if !o.ranges.iter().all(|r| r.is_finite()) {
                    return Err(format!("episode {e}: a non-finite range at step {t}"));
                }
                steps.push((a, o));
                s = next;
            }
            Ok(Episode { truth, steps })
        })
        .collect()
}

/// A filter of the study.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FilterSpec {
    factored: bool,
    crn: bool,
    particles: usize,
}

impl FilterSpec {
    fn kind(&self) -> &'static str {
        match (self.factored, self.crn) {
            (false, false) => "joint",
            (false, true) => "joint, CRN",
            (true, false) => "factored",
            (true, true) => "factored, CRN",
        }
    }
}

/// `b_H` after every step of one episode, and the particle depletions met.
#[derive(Debug, Clone, Default)]
struct Trace {
    probs: Vec<[f64; H]>,
    depletions: usize,
}

fn trace_of<U: Updater<Model = Read>>(
    mdp: &MdhBmdp<U>,
    ep: &Episode,
    rng: &mut SimRng,
) -> Result<Trace, String> {
    let mut b = mdp.initial_belief(rng).map_err(|e| e.to_string())?;
    let mut out = Trace {
        probs: Vec::with_capacity(ep.steps.len()),
        depletions: 0,
    };
    for (a, o) in &ep.steps {
        let (next, info) = mdp.update(&b, a, o, rng).map_err(|e| e.to_string())?;
        out.depletions += info.recoveries.len();
        b = next;
        let p = b.probs();
        if p.iter().any(|x| !x.is_finite()) {
            return Err(format!("b_H not finite: {p:?}"));
        }
        out.probs.push([p[0], p[1], p[2]]);
    }
    Ok(out)
}

/// Runs `f(0..n)` on `threads` threads (0 = all cores) and returns the results in index order:
/// each result depends only on its index, so the output does not depend on the thread count.
fn parallel_map<T: Send, F: Fn(usize) -> T + Sync>(n: usize, threads: usize, f: F) -> Vec<T> {
    let threads = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |c| c.get())
    } else {
        threads
    }
    .clamp(1, n.max(1));
    let next = AtomicUsize::new(0);
    let mut parts: Vec<(usize, T)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= n {
                            break mine;
                        }
                        mine.push((i, f(i)));
                    }
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_default())
            .collect()
    });
    parts.sort_by_key(|(i, _)| *i);
    parts.into_iter().map(|(_, t)| t).collect()
}

/// Runs one filter over every episode of one policy (episode `e` on the generator
/// `derive_seed(seed, [10 + policy, e, factored, crn, particles])`).
fn run_filter(
    models: &[Read],
    spec: FilterSpec,
    policy: Policy,
    eps: &[Episode],
    seed: u64,
    threads: usize,
) -> Result<Vec<Trace>, String> {
    let config = ParticleFilterConfig {
        particles: spec.particles,
        resample_threshold: 0.5,
    };
    let reward = HypothesisReward::new(
        HypothesisRewardKind::None,
        0.0,
        DecisionRule::new(EPS, TAU).map_err(|e| e.to_string())?,
    )
    .map_err(|e| e.to_string())?;
    let prior = vec![1.0 / H as f64; H];
    let p = POLICIES.iter().position(|q| *q == policy).unwrap_or(0) as u64;
    let rng_of = |e: usize| {
        rng_from_seed(derive_seed(
            seed,
            &[
                10 + p,
                e as u64,
                u64::from(spec.factored),
                u64::from(spec.crn),
                spec.particles as u64,
            ],
        ))
    };
    let traces = if spec.factored {
        let mdp = mm_factored_pf(models.to_vec(), config, prior, reward)
            .map_err(|e| e.to_string())?
            .with_common_random_numbers(spec.crn);
        parallel_map(eps.len(), threads, |e| {
            trace_of(&mdp, &eps[e], &mut rng_of(e))
        })
    } else {
        let mdp = mm_pf(models.to_vec(), config, prior, reward)
            .map_err(|e| e.to_string())?
            .with_common_random_numbers(spec.crn);
        parallel_map(eps.len(), threads, |e| {
            trace_of(&mdp, &eps[e], &mut rng_of(e))
        })
    };
    traces.into_iter().collect()
}

/// One bin of a reliability diagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Bin {
    /// Lower edge (inclusive).
    pub lo: f64,
    /// Upper edge (exclusive, except for the last bin, which includes 1).
    pub hi: f64,
    /// Samples in the bin.
    pub n: usize,
    /// Mean reported confidence (`max b_H`) of the bin's samples.
    pub confidence: f64,
    /// Share of the bin's samples whose argmax is the true hypothesis.
    pub accuracy: f64,
    /// Standard error of `accuracy`, clustered by episode (the samples of one episode are
    /// correlated): the ratio estimator's `sqrt(E / (E - 1) sum_e (c_e - acc n_e)^2) / n`, with
    /// `n_e`, `c_e` episode `e`'s samples and correct samples in the bin; 0 with one episode.
    pub se: f64,
}

/// The reliability diagram of `samples` (per episode, `(confidence, correct)` pairs) over the
/// bins `[edges[i], edges[i + 1])` (the last one closed). Samples outside `[edges[0],
/// edges[last]]` are counted in no bin. Empty bins are returned with `n = 0` and NaN means.
pub(crate) fn reliability(samples: &[Vec<(f64, bool)>], edges: &[f64]) -> Vec<Bin> {
    let bins = edges.len().saturating_sub(1);
    let bin_of = |c: f64| -> Option<usize> {
        let last = *edges.last()?;
        if !(c >= edges[0] && c <= last) {
            return None;
        }
        Some(edges[1..].iter().position(|&hi| c < hi).unwrap_or(bins - 1))
    };
    // per bin: per-episode (n_e, c_e), sum of confidences
    let mut per: Vec<Vec<(f64, f64)>> = vec![vec![(0.0, 0.0); samples.len()]; bins];
    let mut conf = vec![0.0; bins];
    for (e, ep) in samples.iter().enumerate() {
        for &(c, ok) in ep {
            if let Some(b) = bin_of(c) {
                per[b][e].0 += 1.0;
                per[b][e].1 += f64::from(u8::from(ok));
                conf[b] += c;
            }
        }
    }
    (0..bins)
        .map(|b| {
            let n: f64 = per[b].iter().map(|x| x.0).sum();
            let c: f64 = per[b].iter().map(|x| x.1).sum();
            let acc = c / n;
            let clusters = per[b].iter().filter(|x| x.0 > 0.0).count() as f64;
            let ss: f64 = per[b].iter().map(|x| (x.1 - acc * x.0).powi(2)).sum();
            let se = if clusters > 1.0 {
                (clusters / (clusters - 1.0) * ss).sqrt() / n
            } else {
                0.0
            };
            Bin {
                lo: edges[b],
                hi: edges[b + 1],
                n: n as usize,
                confidence: conf[b] / n,
                accuracy: acc,
                se,
            }
        })
        .collect()
}

/// The expected calibration error `sum_b (n_b / N) |accuracy_b - confidence_b|` over the
/// non-empty bins (0 when every bin is empty).
pub(crate) fn ece(bins: &[Bin]) -> f64 {
    let total: usize = bins.iter().map(|b| b.n).sum();
    if total == 0 {
        return 0.0;
    }
    bins.iter()
        .filter(|b| b.n > 0)
        .map(|b| b.n as f64 / total as f64 * (b.accuracy - b.confidence).abs())
        .sum()
}

/// The first crossings of `1 - eps` of a set of `b_H` traces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Crossings {
    /// Episodes.
    pub episodes: usize,
    /// Episodes whose `max b_H` reached the threshold.
    pub crossed: usize,
    /// Crossings whose argmax is the true hypothesis.
    pub correct: usize,
    /// Crossings at step `<= tau`.
    pub in_time: usize,
    /// Correct crossings at step `<= tau`.
    pub correct_in_time: usize,
    /// The crossing step (1-based: the number of updates), mean and SEM over the crossings (mean
    /// 0 when none crossed).
    pub step: MeanSem,
    /// The mean `max b_H` at the crossing: the share of correct crossings a calibrated belief
    /// predicts.
    pub confidence: f64,
}

/// [`Crossings`] of `traces` (`traces[e][t]` is `b_H` after `t + 1` updates) with true
/// hypotheses `truths`, by the decision rule's own test.
pub(crate) fn crossings(
    traces: &[&[[f64; H]]],
    truths: &[usize],
    rule: &DecisionRule,
) -> Crossings {
    let (mut correct, mut in_time, mut correct_in_time) = (0, 0, 0);
    let (mut steps, mut conf) = (Vec::new(), 0.0);
    for (trace, &truth) in traces.iter().zip(truths) {
        let first = trace
            .iter()
            .enumerate()
            .find_map(|(t, p)| rule.test(p, t + 1));
        if let Some(d) = first {
            let ok = d.hypothesis == truth;
            correct += usize::from(ok);
            in_time += usize::from(rule.in_time(&d));
            correct_in_time += usize::from(ok && rule.in_time(&d));
            steps.push(d.t as f64);
            conf += d.probability;
        }
    }
    Crossings {
        episodes: traces.len(),
        crossed: steps.len(),
        correct,
        in_time,
        correct_in_time,
        step: MeanSem::of(&steps),
        confidence: conf / steps.len().max(1) as f64,
    }
}

/// The `(max b_H, argmax is true)` samples of each trace at steps `1..=window`.
fn samples(traces: &[&[[f64; H]]], truths: &[usize], window: usize) -> Vec<Vec<(f64, bool)>> {
    traces
        .iter()
        .zip(truths)
        .map(|(trace, &truth)| {
            trace
                .iter()
                .take(window)
                .map(|p| {
                    let (i, m) = argmax(p);
                    (m, i == truth)
                })
                .collect()
        })
        .collect()
}

/// The first index of the largest entry and its value.
fn argmax(p: &[f64; H]) -> (usize, f64) {
    p.iter()
        .copied()
        .enumerate()
        .fold((0, f64::NEG_INFINITY), |(bi, bv), (i, v)| {
            if v > bv { (i, v) } else { (bi, bv) }
        })
}

/// The mean over episodes and steps `1..=window` of the total-variation distance
/// `0.5 sum_i |a_i - b_i|` between two sets of traces of the same episodes.
pub(crate) fn mean_tv(a: &[&[[f64; H]]], b: &[&[[f64; H]]], window: usize) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for (x, y) in a.iter().zip(b) {
        for (p, q) in x.iter().zip(y.iter()).take(window) {
            sum += 0.5 * p.iter().zip(q).map(|(u, v)| (u - v).abs()).sum::<f64>();
            n += 1;
        }
    }
    sum / n.max(1) as f64
}

/// The measurements of one filter on one policy's episodes.
struct Measured {
    spec: FilterSpec,
    policy: Policy,
    bins: Vec<Bin>,
    ece: f64,
    crossings: Crossings,
    tv_to_reference: f64,
    depletions: usize,
    seconds: f64,
}

/// Runs `specs` (the reference is the last one) on the episodes of `variant` under `policies`.
fn study(
    variant: &Variant,
    specs: &[FilterSpec],
    policies: &[Policy],
    n: usize,
    seed: u64,
    threads: usize,
) -> Result<Vec<Measured>, String> {
    let models = variant.models()?;
    let rule = DecisionRule::new(EPS, TAU).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    for &policy in policies {
        let eps = episodes(&models, policy, n, seed)?;
        let truths: Vec<usize> = eps.iter().map(|e| e.truth).collect();
        let mut runs = Vec::new();
        for spec in specs {
            let start = Instant::now();
            let traces = run_filter(&models, *spec, policy, &eps, seed, threads)?;
            let seconds = start.elapsed().as_secs_f64();
            eprintln!(
                "xtask: calibration: {}, {}, {} {}: {:.1} s",
                variant.name,
                policy.name(),
                spec.kind(),
                spec.particles,
                seconds
            );
            runs.push((*spec, traces, seconds));
        }
        let reference: Vec<&[[f64; H]]> = runs
            .last()
            .map(|(_, t, _)| t.iter().map(|x| x.probs.as_slice()).collect())
            .unwrap_or_default();
        for (spec, traces, seconds) in &runs {
            let probs: Vec<&[[f64; H]]> = traces.iter().map(|x| x.probs.as_slice()).collect();
            let bins = reliability(&samples(&probs, &truths, TAU), &BIN_EDGES);
            out.push(Measured {
                spec: *spec,
                policy,
                ece: ece(&bins),
                bins,
                crossings: crossings(&probs, &truths, &rule),
                tv_to_reference: mean_tv(&probs, &reference, TAU),
                depletions: traces.iter().map(|x| x.depletions).sum(),
                seconds: *seconds,
            });
        }
    }
    Ok(out)
}

/// `text`, or "n/a" when no episode crossed.
fn na(crossed: usize, text: String) -> String {
    if crossed == 0 { "n/a".into() } else { text }
}

/// The binomial standard error (in percentage points) of `k` of `n`.
fn binomial_se_pct(k: usize, n: usize) -> f64 {
    if n == 0 {
        return 0.0;
    }
    let p = k as f64 / n as f64;
    100.0 * (p * (1.0 - p) / n as f64).sqrt()
}

/// The table rows of a study.
fn table(rows: &[Measured], variant: Option<&str>) -> String {
    let mut s = String::new();
    for m in rows {
        let c = &m.crossings;
        let _ = writeln!(
            s,
            "| {}{} | {} | {} | {:.3} | {} | {} | {} | {} | {} | {:.0} | {:.3} | {} | {:.0} |",
            variant.map_or(String::new(), |v| format!("{v} | ")),
            m.policy.name(),
            m.spec.kind(),
            m.spec.particles,
            m.ece,
            c.crossed,
            c.in_time,
            na(c.crossed, format!("{:.1} ({:.1})", c.step.mean, c.step.sem)),
            na(
                c.crossed,
                format!(
                    "{:.0} ({:.0})",
                    100.0 * c.correct as f64 / c.crossed.max(1) as f64,
                    binomial_se_pct(c.correct, c.crossed)
                )
            ),
            na(c.crossed, format!("{:.0}", 100.0 * c.confidence)),
            100.0 * c.correct_in_time as f64 / c.episodes.max(1) as f64,
            m.tv_to_reference,
            m.depletions,
            m.seconds,
        );
    }
    s
}

const TABLE_HEAD: &str = "| policy | filter | particles per hypothesis | ECE, steps 1-30 | \
     crossed 0.8 | of which by step 30 | first crossing step | correct at crossing % (SE) | \
     calibrated would give % | correct in time % of episodes | TV to reference | depletions | \
     filter s |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";

/// A reliability diagram of `rows` (one line per row) with the diagonal.
fn diagram(title: &str, rows: &[(&str, &Measured)]) -> String {
    let mut series = vec![LineSeries {
        label: "calibrated (diagonal)".into(),
        points: vec![(1.0 / 3.0, ms(1.0 / 3.0, 0.0)), (1.0, ms(1.0, 0.0))],
        dashed: true,
    }];
    for (label, m) in rows {
        series.push(LineSeries {
            label: (*label).to_string(),
            points: m
                .bins
                .iter()
                .filter(|b| b.n >= 20)
                .map(|b| (b.confidence, ms(b.accuracy, b.se)))
                .collect(),
            dashed: false,
        });
    }
    lines_panel(
        title,
        "reported max b_H (bin mean, steps 1-30)",
        "rate at which the argmax is the true hypothesis",
        Some((0.0, 1.0)),
        &series,
    )
}

fn ms(mean: f64, sem: f64) -> MeanSem {
    MeanSem { mean, sem, n: 0 }
}

/// `git rev-parse --short HEAD` and the UTC date, for the report ("unknown" when unavailable).
fn commit_and_date() -> (String, String) {
    let run = |cmd: &str, args: &[&str]| {
        std::process::Command::new(cmd)
            .args(args)
            .current_dir(root())
            .output()
            .ok()
            .filter(|o| o.status.success())
            .and_then(|o| String::from_utf8(o.stdout).ok())
            .map(|s| s.trim().to_string())
            .unwrap_or_else(|| "unknown".into())
    };
    (
        run("git", &["rev-parse", "--short", "HEAD"]),
        run("date", &["-u", "+%Y-%m-%d %H:%M UTC"]),
    )
}

/// A particle count per hypothesis, in `1..=MAX_PARTICLES`.
fn particle_count(x: &str) -> Result<usize, String> {
    x.trim()
        .parse::<usize>()
        .ok()
        .filter(|n| (1..=mdh_belief::MAX_PARTICLES).contains(n))
        .ok_or(format!(
            "{x:?} is not a particle count in 1..={}",
            mdh_belief::MAX_PARTICLES
        ))
}

/// An episode count of at least 2 (a standard error needs two).
fn episode_count(x: &str) -> Result<usize, String> {
    x.parse()
        .ok()
        .filter(|n| *n >= 2)
        .ok_or(format!("{x:?} is not a number >= 2"))
}

/// The options of `cargo xtask experiment calibration`.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "cargo xtask experiment calibration",
    about = "Is the MM-PF's hypothesis belief calibrated on VDPTrack? (the real filters, no planner)"
)]
struct CalibrationArgs {
    /// Episodes per policy.
    #[arg(long, default_value_t = EPISODES, value_parser = episode_count)]
    episodes: usize,
    /// Particle counts per hypothesis of the main study, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = PARTICLES, value_parser = particle_count)]
    particles: Vec<usize>,
    /// Also measure the model readings the paper's text leaves open.
    #[arg(long)]
    models: bool,
    /// Only the model readings (implies `--models`).
    #[arg(long)]
    only_models: bool,
    /// Only the paper's joint filter (and the reference).
    #[arg(long)]
    joint_only: bool,
    /// The reference filter's particle count (default: the largest of `--particles`).
    #[arg(long, value_parser = particle_count)]
    reference: Option<usize>,
    /// The action policies, comma-separated.
    #[arg(long, value_delimiter = ',', default_values = ["ooi", "round-robin"])]
    policies: Vec<Policy>,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// The master seed.
    #[arg(long, default_value_t = SEED)]
    seed: u64,
}

/// Entry point of `cargo xtask experiment calibration`: `args` are the options after the
/// command's name (echoed in the report).
pub(crate) fn main(args: &[String]) -> Result<(), String> {
    let name = "cargo xtask experiment calibration".to_string();
    let o = <CalibrationArgs as clap::Parser>::try_parse_from(std::iter::once(&name).chain(args))
        .unwrap_or_else(|e| e.exit());
    let (n, mut particles, threads, seed) = (o.episodes, o.particles, o.threads, o.seed);
    let (models, main_study) = (o.models || o.only_models, !o.only_models);
    let (joint_only, reference, policies) = (o.joint_only, o.reference, o.policies);
    particles.sort_unstable();
    particles.dedup();
    let to_docs = n == EPISODES
        && particles == PARTICLES
        && seed == SEED
        && !joint_only
        && reference.is_none()
        && policies == POLICIES;
    let (fig_dir, fig_link) = if to_docs {
        (
            root()
                .join("docs")
                .join("experiments")
                .join("figures")
                .join("calibration"),
            "figures/calibration",
        )
    } else {
        (root().join("results").join("calibration"), ".")
    };
    std::fs::create_dir_all(&fig_dir).map_err(|e| format!("{}: {e}", fig_dir.display()))?;
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    let (load, (commit, date)) = (load_average(), commit_and_date());
    let start = Instant::now();
    let mut text = String::new();
    let mut figures: Vec<(String, String)> = Vec::new();
    let all = variants();
    if main_study {
        let largest = reference.unwrap_or(*particles.last().unwrap_or(&250));
        let mut specs: Vec<FilterSpec> = Vec::new();
        for factored in [false, true] {
            for &p in &particles {
                specs.push(FilterSpec {
                    factored,
                    crn: factored,
                    particles: p,
                });
            }
            // The effect of each change alone at the two smallest counts: the joint filter
            // with common random numbers, the factored one without.
            for &p in particles.iter().take(2) {
                specs.push(FilterSpec {
                    factored,
                    crn: !factored,
                    particles: p,
                });
            }
        }
        let reference_spec = FilterSpec {
            factored: true,
            crn: true,
            particles: largest,
        };
        // `--joint-only`: the paper's filter and the reference only.
        specs.retain(|s| {
            !(s.factored && s.crn && s.particles > largest)
                && (!joint_only || !(s.factored || s.crn))
        });
        if !specs.contains(&reference_spec) {
            specs.push(reference_spec);
        }
        // Joint before factored, independent before CRN, by particle count: the reference (the
        // factored CRN filter with the most particles) comes last.
        specs.sort_by_key(|s| (s.factored, s.crn, s.particles));
        let rows = study(&all[0], &specs, &policies, n, seed, threads)?;
        let _ = write!(
            text,
            "### Filter convergence (the Table 1 model)\n\n{n} episodes per policy, master seed \
             {seed}; joint = the paper's MM-PF (one particle set over the 6-D state per \
             hypothesis, independent random numbers), factored = one particle set per object \
             per hypothesis with common random numbers (CRN); the joint filter with CRN and \
             the factored one without separate the two changes. Reference: the factored filter at \
             {largest} particles per object and hypothesis.\n\n{TABLE_HEAD}{}\n",
            table(&rows, None)
        );
        for &policy in &policies {
            for factored in [false, true] {
                let chosen: Vec<(String, &Measured)> = rows
                    .iter()
                    .filter(|m| m.policy == policy && m.spec.factored == factored)
                    .filter(|m| m.spec.crn == factored)
                    .map(|m| (format!("{} {}", m.spec.kind(), m.spec.particles), m))
                    .collect();
                let name = format!(
                    "{}-{}",
                    policy.slug(),
                    if factored { "factored" } else { "joint" }
                );
                let refs: Vec<(&str, &Measured)> =
                    chosen.iter().map(|(l, m)| (l.as_str(), *m)).collect();
                figures.push((
                    name,
                    diagram(
                        &format!(
                            "VDPTrack reliability, {}, {} MM-PF",
                            policy.name(),
                            if factored { "factored" } else { "joint" }
                        ),
                        &refs,
                    ),
                ));
            }
        }
        text.push_str(
            "Reliability diagrams (bins of 0.1 with at least 20 samples; error bars: SE \
             clustered by episode):\n\n",
        );
        for (name, _) in &figures {
            let _ = writeln!(text, "![{name}]({fig_link}/{name}.svg)");
        }
        text.push('\n');
    }
    if models {
        let mut specs: Vec<FilterSpec> = Vec::new();
        for factored in [false, true] {
            for p in MODEL_PARTICLES {
                specs.push(FilterSpec {
                    factored,
                    crn: factored,
                    particles: p,
                });
            }
        }
        let _ = write!(
            text,
            "### Model readings\n\n{n} episodes per policy and variant, master seed {seed}; \
             the same filters at {} and {} particles per hypothesis, reference the factored \
             filter at {}. The variants:\n\n",
            MODEL_PARTICLES[0], MODEL_PARTICLES[1], MODEL_PARTICLES[1]
        );
        for v in &all {
            let _ = writeln!(text, "* **{}**: {}", v.name, v.what);
        }
        let head = TABLE_HEAD
            .replacen("| policy", "| model | policy", 1)
            .replacen("|---|", "|---|---|", 1);
        let _ = write!(text, "\n{head}");
        let mut rr_joint: Vec<(String, Measured)> = Vec::new();
        for v in &all {
            let rows = study(v, &specs, &policies, n, seed, threads)?;
            text.push_str(&table(&rows, Some(v.name)));
            rr_joint.extend(
                rows.into_iter()
                    .filter(|m| {
                        m.policy == Policy::RoundRobin
                            && !m.spec.factored
                            && m.spec.particles == MODEL_PARTICLES[0]
                    })
                    .map(|m| (v.name.to_string(), m)),
            );
        }
        let refs: Vec<(&str, &Measured)> = rr_joint.iter().map(|(l, m)| (l.as_str(), m)).collect();
        figures.push((
            "models-round-robin-joint".into(),
            diagram(
                &format!(
                    "VDPTrack reliability by model reading: joint MM-PF {}, objects in turn",
                    MODEL_PARTICLES[0]
                ),
                &refs,
            ),
        ));
        let _ = write!(
            text,
            "\n![models-round-robin-joint]({fig_link}/models-round-robin-joint.svg)\n\n"
        );
    }
    let wall = start.elapsed().as_secs_f64();
    let report = format!(
        "Generated by `cargo xtask experiment calibration{}` on a machine with {cores} cores \
         (load average {load} at the start, the cores shared with other jobs), commit {commit}, \
         {date}; {} thread(s), {:.0} s ({:.1} min) of wall time. \"filter s\" is the wall time \
         of one filter over one policy's episodes. Columns: ECE over the bins of `max b_H` at \
         steps 1-30 (bins of 0.1 from 0.3); the first step at which `max b_H >= 0.8` (the \
         decision rule's test) over the episodes that crossed, mean (SEM); the share of those \
         crossings naming the truth (binomial SE) beside the mean `max b_H` at the crossing (what \
         a calibrated belief would give); correct crossings by step 30 as a share of all \
         episodes; the mean total-variation distance of `b_H` from the reference's over steps \
         1-30.\n\n{text}",
        if args.is_empty() {
            String::new()
        } else {
            format!(" {}", args.join(" "))
        },
        threads,
        wall,
        wall / 60.0
    );
    println!("{report}");
    for (name, svg) in &figures {
        let path = fig_dir.join(format!("{name}.svg"));
        std::fs::write(&path, svg).map_err(|e| format!("{}: {e}", path.display()))?;
        eprintln!("xtask: wrote {}", path.display());
    }
    let block = if main_study {
        "calibration"
    } else {
        "calibration-models"
    };
    if to_docs {
        rewrite_block(
            &root().join("docs").join("experiments").join("vdptrack.md"),
            block,
            &report,
        )
    } else {
        let path: PathBuf = fig_dir.join(format!("{block}.md"));
        std::fs::write(&path, &report).map_err(|e| format!("{}: {e}", path.display()))?;
        eprintln!("xtask: wrote {}", path.display());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vdptrack::BEAMS;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    /// Two episodes, hand-counted: bin [0.5, 1) holds 0.6 (right), 0.9 (wrong) of episode 0 and
    /// 0.7 (right) of episode 1; bin [0, 0.5) holds 0.4 (right) of episode 1; 1.0 falls in the
    /// last, closed bin and -0.1 in none.
    #[test]
    fn reliability_bins_and_ece_match_a_hand_count() {
        let samples = vec![
            vec![(0.6, true), (0.9, false), (-0.1, true)],
            vec![(0.7, true), (0.4, true), (1.0, true)],
        ];
        let bins = reliability(&samples, &[0.0, 0.5, 1.0]);
        assert_eq!(bins.len(), 2);
        assert_eq!((bins[0].n, bins[1].n), (1, 4));
        assert!(close(bins[0].confidence, 0.4, 1e-12));
        assert!(close(bins[0].accuracy, 1.0, 1e-12));
        assert!(close(
            bins[1].confidence,
            (0.6 + 0.9 + 0.7 + 1.0) / 4.0,
            1e-12
        ));
        assert!(close(bins[1].accuracy, 0.75, 1e-12));
        // ECE = 1/5 |1 - 0.4| + 4/5 |0.75 - 0.8| = 0.12 + 0.04
        assert!(close(ece(&bins), 0.16, 1e-12));
        // clustered SE of bin 1: episodes (n, c) = (2, 1) and (2, 2), acc 0.75:
        // sqrt(2 * ((1 - 1.5)^2 + (2 - 1.5)^2)) / 4 = 0.25
        assert!(close(bins[1].se, 0.25, 1e-12));
        // a bin with samples from one episode only has SE 0
        assert_eq!(bins[0].se, 0.0);
    }

    #[test]
    fn ece_of_a_calibrated_and_an_empty_diagram_is_zero() {
        // 10 samples at 0.8 of which 8 right: accuracy equals confidence.
        let samples: Vec<Vec<(f64, bool)>> = (0..10).map(|i| vec![(0.8, i < 8)]).collect();
        let bins = reliability(&samples, &BIN_EDGES);
        assert!(close(ece(&bins), 0.0, 1e-12));
        assert_eq!(bins[5].n, 10); // [0.8, 0.9)
        assert!(bins[0].confidence.is_nan() && bins[0].n == 0);
        assert_eq!(ece(&reliability(&[], &BIN_EDGES)), 0.0);
    }

    #[test]
    fn first_crossing_is_the_decision_rules_first_test() {
        let rule = DecisionRule::new(0.2, 2).unwrap();
        let a: [[f64; H]; 4] = [
            [0.5, 0.3, 0.2],
            [0.1, 0.85, 0.05], // crosses at step 2, wrong (truth 0), in time
            [0.9, 0.05, 0.05],
            [0.9, 0.05, 0.05],
        ];
        let b: [[f64; H]; 4] = [
            [0.4, 0.3, 0.3],
            [0.5, 0.3, 0.2],
            [0.95, 0.03, 0.02], // crosses at step 3, right, late
            [0.5, 0.3, 0.2],
        ];
        let c: [[f64; H]; 4] = [[0.4, 0.3, 0.3]; 4]; // never
        let got = crossings(&[&a, &b, &c], &[0, 0, 1], &rule);
        assert_eq!(
            (got.episodes, got.crossed, got.correct, got.in_time),
            (3, 2, 1, 1)
        );
        assert_eq!(got.correct_in_time, 0);
        assert!(close(got.step.mean, 2.5, 1e-12) && close(got.step.sem, 0.5, 1e-12));
        assert!(close(got.confidence, (0.85 + 0.95) / 2.0, 1e-12));
    }

    #[test]
    fn total_variation_is_half_the_l1_distance() {
        let a: [[f64; H]; 2] = [[1.0, 0.0, 0.0], [0.5, 0.5, 0.0]];
        let b: [[f64; H]; 2] = [[0.0, 1.0, 0.0], [0.5, 0.25, 0.25]];
        // steps: 1.0 and 0.25; over the first step only: 1.0
        assert!(close(mean_tv(&[&a], &[&b], 2), 0.625, 1e-12));
        assert!(close(mean_tv(&[&a], &[&b], 1), 1.0, 1e-12));
        assert_eq!(mean_tv(&[&a], &[&a], 2), 0.0);
    }

    /// Three coins (P(heads) 0.35, 0.5, 0.65), the coin drawn from the uniform prior, 40
    /// tosses, the exact posterior: its reliability diagram is calibrated (ECE below 0.03 and
    /// every well-filled bin within 3 clustered SE of the diagonal; fixed seed), and the
    /// correct share of its first crossings of 0.8 matches the mean confidence at the crossing
    /// (within 3 binomial SE). A posterior that over-counts the evidence (likelihood squared)
    /// fails both checks: the metrics can detect miscalibration.
    #[test]
    fn the_exact_posterior_is_calibrated_and_an_overconfident_one_is_not() {
        let coins = [0.35, 0.5, 0.65];
        let rule = DecisionRule::new(0.2, 40).unwrap();
        let mut rng = rng_from_seed(99);
        let (mut exact, mut over, mut truths) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..3000 {
            let truth = rng.random_range(0..H);
            truths.push(truth);
            let (mut le, mut lo) = ([0.0f64; H], [0.0f64; H]);
            let (mut te, mut to) = (Vec::new(), Vec::new());
            for _ in 0..40 {
                let heads = rng.random::<f64>() < coins[truth];
                for i in 0..H {
                    let l = if heads { coins[i] } else { 1.0 - coins[i] }.ln();
                    le[i] += l;
                    lo[i] += 2.0 * l;
                }
                let norm = |l: &[f64; H]| {
                    let m = l.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    let w = l.map(|x| (x - m).exp());
                    let s: f64 = w.iter().sum();
                    w.map(|x| x / s)
                };
                te.push(norm(&le));
                to.push(norm(&lo));
            }
            exact.push(te);
            over.push(to);
        }
        let check = |traces: &[Vec<[f64; H]>]| {
            let refs: Vec<&[[f64; H]]> = traces.iter().map(|t| t.as_slice()).collect();
            let bins = reliability(&samples(&refs, &truths, 40), &BIN_EDGES);
            let within = bins
                .iter()
                .filter(|b| b.n >= 2000)
                .all(|b| (b.accuracy - b.confidence).abs() <= 3.0 * b.se);
            let c = crossings(&refs, &truths, &rule);
            let share = c.correct as f64 / c.crossed as f64;
            let se = (share * (1.0 - share) / c.crossed as f64).sqrt();
            (ece(&bins), within, (share - c.confidence).abs() <= 3.0 * se)
        };
        let (e, within, crossing_ok) = check(&exact);
        assert!(e < 0.03 && within && crossing_ok, "exact: ECE {e}");
        let (e, within, crossing_ok) = check(&over);
        assert!(
            e > 0.05 && !within && !crossing_ok,
            "overconfident: ECE {e}"
        );
    }

    /// The readings' likelihoods: the mixture of the unobserved detection and the active-beam
    /// ratio against direct evaluation at one point; the observation of `ActiveBeamOnly` keeps
    /// the active beam and subtracts the range from the others.
    #[test]
    fn readings_match_their_definitions() {
        let params = VdpTrackParams::table1();
        let inner = VdpTrack::new(params.clone()).unwrap();
        let p = Vector2::new(1.0, 2.0); // bearing 63.4 degrees: beam 1
        let k = active_beam(&p);
        assert_eq!(k, 1);
        let d = p.norm();
        let s = VdpState::new([Vector2::new(3.0, 0.0), Vector2::zeros(), p], 0);
        let mut ranges = [0.0; BEAMS];
        for (j, r) in ranges.iter_mut().enumerate() {
            *r = d + 0.1 * j as f64 - 0.3;
        }
        let o = VdpObservation {
            ranges,
            detected: false,
        };
        let pd = params.p_detect[2];
        let n = |r: f64, m: f64, sd: f64| {
            (-(r - m).powi(2) / (2.0 * sd * sd)).exp() / (sd * (2.0 * std::f64::consts::PI).sqrt())
        };
        let coarse: f64 = ranges.iter().map(|&r| n(r, d, 2.0)).product();
        let want = pd * coarse / n(ranges[k], d, 2.0) * n(ranges[k], d, 0.5) + (1.0 - pd) * coarse;
        let read = |reading| Read {
            inner: inner.clone(),
            reading,
        };
        let got = read(Reading::DetectionUnobserved).observation_log_likelihood(&s, &2, &s, &o);
        assert!(close(got, want.ln(), 1e-10), "{got} vs {}", want.ln());
        let got = read(Reading::ActiveBeamOnly).observation_log_likelihood(&s, &2, &s, &o);
        let want = ((1.0 - pd) * n(ranges[k], d, 2.0) / n(ranges[k], 0.0, 2.0)).ln();
        assert!(close(got, want, 1e-10));
        // ours is the model's own likelihood, and the factored view agrees with the joint one
        let ours = read(Reading::Ours);
        assert_eq!(
            ours.observation_log_likelihood(&s, &2, &s, &o),
            inner.observation_log_likelihood(&s, &2, &s, &o)
        );
        let obj = VdpObject { pos: p, t: 0 };
        for r in [Reading::DetectionUnobserved, Reading::ActiveBeamOnly] {
            let m = read(r);
            assert_eq!(
                m.factor_log_likelihood(2, &obj, &2, &obj, &o),
                m.observation_log_likelihood(&s, &2, &s, &o)
            );
            assert_eq!(m.factor_log_likelihood(0, &obj, &2, &obj, &o), 0.0);
        }
        // the active-beam observation: same draws, the range removed from the other beams
        let (mut r1, mut r2) = (rng_from_seed(3), rng_from_seed(3));
        let plain = inner.observation(&s, &2, &s, &mut r1);
        let only = read(Reading::ActiveBeamOnly).observation(&s, &2, &s, &mut r2);
        for j in 0..BEAMS {
            let want = if j == k {
                plain.ranges[j]
            } else {
                plain.ranges[j] - d
            };
            assert!(close(only.ranges[j], want, 1e-12));
        }
    }

    #[test]
    fn parallel_map_keeps_the_index_order_for_any_thread_count() {
        let one = parallel_map(50, 1, |i| i * i);
        assert_eq!(one, (0..50).map(|i| i * i).collect::<Vec<_>>());
        assert_eq!(parallel_map(50, 3, |i| i * i), one);
        assert!(parallel_map(0, 2, |i| i).is_empty());
    }

    /// A small study gives the same numbers with one and two threads, and the episodes are the
    /// same for every filter: the reference compared with itself is at distance 0.
    #[test]
    fn a_small_study_does_not_depend_on_the_thread_count() {
        let specs = [
            FilterSpec {
                factored: false,
                crn: false,
                particles: 20,
            },
            FilterSpec {
                factored: true,
                crn: true,
                particles: 20,
            },
        ];
        let mut v = variants().remove(0);
        v.params.horizon = 8;
        let a = study(&v, &specs, &POLICIES, 4, 5, 1).unwrap();
        let b = study(&v, &specs, &POLICIES, 4, 5, 2).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.ece.to_bits(), y.ece.to_bits());
            assert_eq!(x.crossings, y.crossings);
            assert_eq!(x.tv_to_reference.to_bits(), y.tv_to_reference.to_bits());
        }
        assert_eq!(a[1].tv_to_reference, 0.0);
        assert!(a[0].tv_to_reference > 0.0);
    }
}
