//! The VDPTrack POMDP: Van der Pol dynamics integrated with RK4, the 8-beam range sensor and the
//! detection reward.

use crate::params::{NoiseRule, VdpTrackParams, validate_mu};
use mdh_core::{Actions, Error, FactoredPomdp, ObservationModel, Pomdp, Vectorizer};
use nalgebra::Vector2;
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;

/// Number of tracked objects.
pub const OBJECTS: usize = 3;
/// Number of range beams (45-degree sectors).
pub const BEAMS: usize = 8;

/// The action set: object indices 0, 1, 2 (the paper's actions 1, 2, 3).
static ACTIONS: [usize; OBJECTS] = [0, 1, 2];

/// `ln sqrt(2 pi)`.
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;

/// A VDPTrack state: the three objects' positions and the decision step `t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VdpState {
    /// Position of object `k` (index 0..3; the paper's object `k + 1`).
    pub pos: [Vector2<f64>; OBJECTS],
    /// Decision step, 0 at the start; terminal at `t >= horizon`.
    pub t: usize,
}

impl VdpState {
    /// A state from positions and a step.
    pub fn new(pos: [Vector2<f64>; OBJECTS], t: usize) -> Self {
        Self { pos, t }
    }
}

/// One object of a [`VdpState`]: its position and the decision step (the factor of the
/// [`FactoredPomdp`] view, in which each object is filtered on its own).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VdpObject {
    /// Position of the object.
    pub pos: Vector2<f64>,
    /// Decision step, as in [`VdpState::t`].
    pub t: usize,
}

/// One observation: the 8 range readings and whether the selected object was detected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VdpObservation {
    /// Range read by each beam; beam `k` (0-based) covers bearings `(45k, 45(k+1)]` degrees.
    pub ranges: [f64; BEAMS],
    /// Whether the accurate beam detected the selected object.
    pub detected: bool,
}

/// The Van der Pol vector field `(mu (x - x^3/3 - y), x / mu)`.
#[inline]
pub fn vdp_derivative(mu: f64, p: &Vector2<f64>) -> Vector2<f64> {
    let (x, y) = (p.x, p.y);
    Vector2::new(mu * (x - x * x * x / 3.0 - y), x / mu)
}

/// One classic fourth-order Runge-Kutta step of length `dt` of the Van der Pol field.
#[inline]
pub fn rk4_step(mu: f64, p: &Vector2<f64>, dt: f64) -> Vector2<f64> {
    Rk4::new(mu, dt).step(p)
}

/// An RK4 stepper with its constants precomputed (`1 / mu`, `dt / 2`, `dt / 6`), so the hot loop
/// over particles performs no division.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Rk4 {
    mu: f64,
    inv_mu: f64,
    dt: f64,
    half_dt: f64,
    sixth_dt: f64,
}

impl Rk4 {
    #[inline]
    fn new(mu: f64, dt: f64) -> Self {
        Self {
            mu,
            inv_mu: 1.0 / mu,
            dt,
            half_dt: 0.5 * dt,
            sixth_dt: dt / 6.0,
        }
    }

    /// The vector field at `(x, y)`.
    #[inline(always)]
    fn f(&self, x: f64, y: f64) -> (f64, f64) {
        const THIRD: f64 = 1.0 / 3.0;
        (self.mu * (x - x * x * x * THIRD - y), x * self.inv_mu)
    }

    /// One RK4 step of the point `(x, y)`: the one expression every stepping path evaluates, so
    /// that the scalar and the batched paths give the same bits.
    #[inline(always)]
    fn step_xy(&self, x: f64, y: f64) -> (f64, f64) {
        let (h, hh) = (self.dt, self.half_dt);
        let k1 = self.f(x, y);
        let k2 = self.f(x + hh * k1.0, y + hh * k1.1);
        let k3 = self.f(x + hh * k2.0, y + hh * k2.1);
        let k4 = self.f(x + h * k3.0, y + h * k3.1);
        (
            x + self.sixth_dt * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0),
            y + self.sixth_dt * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1),
        )
    }

    #[inline]
    fn step(&self, p: &Vector2<f64>) -> Vector2<f64> {
        let (x, y) = self.step_xy(p.x, p.y);
        Vector2::new(x, y)
    }

    /// One RK4 step of `B` points held as coordinate arrays (structure of arrays): the lanes are
    /// independent and each performs exactly [`step_xy`](Self::step_xy), so the loop vectorises
    /// (two lanes per SSE2 instruction in the portable build, more with wider vector units) and
    /// every lane's result is bit-identical to the scalar step.
    #[inline(always)]
    fn step_lanes<const B: usize>(&self, x: &mut [f64; B], y: &mut [f64; B]) {
        for (xi, yi) in x.iter_mut().zip(y.iter_mut()) {
            (*xi, *yi) = self.step_xy(*xi, *yi);
        }
    }
}

/// The positions of a batch of `B` joint states as coordinate arrays: `x[k][i]`, `y[k][i]` are the
/// coordinates of object `k` in state `i`.
#[derive(Clone, Copy)]
struct Lanes<const B: usize> {
    x: [[f64; B]; OBJECTS],
    y: [[f64; B]; OBJECTS],
}

/// The constants of the likelihood of one action (`Copy`, so that a dispatched closure owns them).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Beams {
    /// `ln P(detected | a)` and `ln P(missed | a)`.
    ln_detect: [f64; 2],
    /// `-ln(sigma) - ln sqrt(2 pi)` for the accurate and the coarse beam.
    ln_norm: [f64; 2],
    /// `1 / sigma^2` for the accurate and the coarse beam.
    inv_var: [f64; 2],
}

impl Beams {
    /// `ln P(detected | a) + sum_k ln N(ranges[k]; d, sigma_k^2)` with the accurate beam
    /// `active` (`BEAMS` for none): the terms added in beam order, the beam's constants selected,
    /// not branched on. The one expression the single and the batched likelihood evaluate.
    #[inline(always)]
    fn sum(&self, o: &VdpObservation, d: f64, active: usize) -> f64 {
        let mut ll = self.ln_detection(o);
        for (k, &r) in o.ranges.iter().enumerate() {
            ll += self.term(k == active, r, d);
        }
        ll
    }

    /// `ln P(detected | a)` or `ln P(missed | a)`, as `o` says: the first term of the sum.
    #[inline(always)]
    fn ln_detection(&self, o: &VdpObservation) -> f64 {
        self.ln_detect[usize::from(!o.detected)]
    }

    /// Beam `k`'s term `ln N(r; d, sigma_k^2)` (`accurate`: beam `k` is the active one).
    #[inline(always)]
    fn term(&self, accurate: bool, r: f64, d: f64) -> f64 {
        let (ln_norm, inv_var) = if accurate {
            (self.ln_norm[0], self.inv_var[0])
        } else {
            (self.ln_norm[1], self.inv_var[1])
        };
        let e = r - d;
        ln_norm - 0.5 * e * e * inv_var
    }
}

impl<const B: usize> Lanes<B> {
    /// The batch's positions, transposed into coordinate arrays.
    #[inline(always)]
    fn gather(s: &[&VdpState; B]) -> Self {
        Self {
            x: std::array::from_fn(|k| std::array::from_fn(|i| s[i].pos[k].x)),
            y: std::array::from_fn(|k| std::array::from_fn(|i| s[i].pos[k].y)),
        }
    }
}

/// `B x N` standard normal draws, row by row: the order of `B` calls that draw `N` each.
#[inline]
fn normals<const B: usize, const N: usize, R: Rng + ?Sized>(rng: &mut R) -> [[f64; N]; B] {
    std::array::from_fn(|_| std::array::from_fn(|_| rng.sample(StandardNormal)))
}

/// The beam (0-based) whose sector `(45k, 45(k+1)]` degrees holds the bearing of `p` seen from the
/// origin: the paper's beam `k + 1` with sector `(45(k-1), 45k]`. Decided by exact comparisons of
/// the coordinates (no `atan2` rounding at sector edges); bearing 0 (and the origin itself) is in
/// the last sector `(315, 360]`.
#[inline]
pub fn active_beam(p: &Vector2<f64>) -> usize {
    let (x, y) = (p.x, p.y);
    // Every comparison is evaluated and the sector selected from them (selects the compiler can
    // lower to conditional moves: the particles of a belief fall in different sectors, which a
    // branch would mispredict). Each comparison and outcome is that of the former decision tree.
    // Bearing in (0, 180): (0, 45] -> 0, (45, 90] -> 1, (90, 135] -> 2, (135, 180) -> 3.
    let q1 = if y <= x { 0 } else { 1 }; // when x > 0
    let q2 = if y >= -x { 2 } else { 3 }; // when x < 0
    // Bearing in (180, 360).
    let q3 = if y >= x { 4 } else { 5 }; // when x < 0
    let q4 = if -y >= x { 6 } else { 7 }; // when x > 0
    let upper = if x > 0.0 {
        q1
    } else if x == 0.0 {
        1
    } else {
        q2
    };
    let lower = if x < 0.0 {
        q3
    } else if x == 0.0 {
        5
    } else {
        q4
    };
    // Bearing 0 (or the origin) -> sector 7; bearing 180 -> sector 3.
    let axis = if x < 0.0 { 3 } else { 7 };
    if y > 0.0 {
        upper
    } else if y == 0.0 {
        axis
    } else {
        lower
    }
}

/// The VDPTrack POMDP (one dynamics hypothesis: one value of `mu`).
///
/// * State [`VdpState`]; action `usize` in `0..3`, the object the accurate beam points at (the
///   paper's `a` in `{1, 2, 3}` is the index + 1); observation [`VdpObservation`].
/// * Transition: each object moves `substeps` RK4 steps of `dt`; Gaussian noise of
///   `process_noise_std` per coordinate is added per [`NoiseRule`]; `t` increases by 1.
/// * Observation: with `d = |p'_a|`, `detected ~ Bernoulli(p_detect[a])`, the active beam of `p'_a`
///   reads `N(d, accurate^2)` if detected else `N(d, coarse^2)`; the other 7 read `N(d, coarse^2)`.
/// * Reward `detected * |p_a|` (range of the selected object before the move), 0 from a terminal
///   state: that is [`Pomdp::sampled_reward`]; [`Pomdp::reward`], which beliefs are scored with,
///   is its exact conditional mean over detection, `p_detect[a] * |p_a|`.
#[derive(Debug, Clone, PartialEq)]
pub struct VdpTrack {
    params: VdpTrackParams,
    /// The likelihood's constants when object `k` is looked at.
    beams: [Beams; OBJECTS],
    /// One RK4 stepper per object.
    rk4: [Rk4; OBJECTS],
    /// The vector level the batched paths run at (`MDH_SIMD`; never changes a result).
    simd: Vectorizer,
}

impl VdpTrack {
    /// Builds the problem after [`VdpTrackParams::validate`].
    pub fn new(params: VdpTrackParams) -> Result<Self, Error> {
        params.validate()?;
        let stds = [params.accurate_beam_std, params.coarse_beam_std];
        let (ln_norm, inv_var) = (
            stds.map(|s| -s.ln() - LN_SQRT_2PI),
            stds.map(|s| 1.0 / (s * s)),
        );
        Ok(Self {
            beams: params.p_detect.map(|p| Beams {
                ln_detect: [p.ln(), (1.0 - p).ln()],
                ln_norm,
                inv_var,
            }),
            rk4: params.mu.map(|mu| Rk4::new(mu, params.dt)),
            simd: Vectorizer::from_env()?,
            params,
        })
    }

    /// One model per hypothesis on object 3's mu (e.g. [`crate::PAPER_OOI_MUS`]); objects 1 and 2
    /// keep `params.mu[0]` and `params.mu[1]` under every hypothesis. `params.mu[2]` is ignored.
    pub fn hypotheses(params: &VdpTrackParams, ooi_mus: &[f64]) -> Result<Vec<VdpTrack>, Error> {
        if ooi_mus.is_empty() {
            return Err(Error::invalid(
                "ooi_mus",
                "[]",
                "at least one hypothesis is needed",
            ));
        }
        ooi_mus
            .iter()
            .enumerate()
            .map(|(i, &m)| {
                validate_mu(&format!("ooi_mus[{i}]"), m)?;
                let mut p = params.clone();
                p.mu[2] = m;
                Self::new(p)
            })
            .collect()
    }

    /// The same model with its batched paths run at vector level `simd` instead of `MDH_SIMD`'s
    /// (the results are the same bits; for tests and measurements).
    pub fn with_vectorizer(mut self, simd: Vectorizer) -> Self {
        self.simd = simd;
        self
    }

    /// The parameters.
    pub fn params(&self) -> &VdpTrackParams {
        &self.params
    }

    /// Checks that `a` is an object index (for actions that come from user input).
    pub fn check_action(&self, a: usize) -> Result<(), Error> {
        if a < OBJECTS {
            Ok(())
        } else {
            Err(Error::invalid(
                "action",
                a,
                "must be an object index 0, 1 or 2 (the paper's 1, 2, 3)",
            ))
        }
    }

    /// The noise-free move of one decision step (all substeps, no noise; `t` increases).
    pub fn mean_step(&self, s: &VdpState) -> VdpState {
        let mut pos = s.pos;
        for _ in 0..self.params.substeps {
            self.substep(&mut pos);
        }
        VdpState { pos, t: s.t + 1 }
    }

    /// One RK4 substep of every object; the three independent objects are stepped together so
    /// that their dependency chains overlap.
    #[inline]
    fn substep(&self, pos: &mut [Vector2<f64>; OBJECTS]) {
        for (rk4, p) in self.rk4.iter().zip(pos.iter_mut()) {
            *p = rk4.step(p);
        }
    }

    /// `sigma * N(0, 1)` on both coordinates.
    #[inline]
    fn noise<R: Rng + ?Sized>(&self, rng: &mut R) -> Vector2<f64> {
        let s = self.params.process_noise_std;
        let x: f64 = rng.sample(StandardNormal);
        let y: f64 = rng.sample(StandardNormal);
        Vector2::new(s * x, s * y)
    }

    /// `ln p(o | a, p'_a)`: the observation log-likelihood given the selected object's position
    /// after the move (what both the joint and the factored likelihood evaluate).
    #[inline]
    fn position_log_likelihood(&self, a: usize, p: &Vector2<f64>, o: &VdpObservation) -> f64 {
        let d = p.norm();
        // One test for the whole observation (any non-finite reading gives -inf, wherever it is).
        if !(d.is_finite() && o.ranges.iter().all(|r| r.is_finite())) {
            return f64::NEG_INFINITY;
        }
        let active = if o.detected { active_beam(p) } else { BEAMS };
        self.beams[a].sum(o, d, active)
    }

    /// [`position_log_likelihood`](Self::position_log_likelihood) of a batch of positions given
    /// as coordinate arrays, the lanes computed in lock-step at the dispatched vector level: each
    /// lane evaluates the single rule's expressions in its order, so every value is the same, bit
    /// for bit, whatever the batch size or the vector level. The loops run beam by beam over the
    /// lanes (distances and active beams first, the non-finite distances set to `-inf` last), so
    /// that each beam's term is one vector operation over the batch.
    #[inline]
    fn position_log_likelihoods<const B: usize>(
        &self,
        a: usize,
        x: [f64; B],
        y: [f64; B],
        o: &VdpObservation,
    ) -> [f64; B] {
        if !o.ranges.iter().all(|r| r.is_finite()) {
            return [f64::NEG_INFINITY; B];
        }
        // Values moved into the closure, as in `transitions`.
        let (beams, o) = (self.beams[a], *o);
        self.simd.run(
            #[inline(always)]
            move || {
                let d: [f64; B] = std::array::from_fn(|i| Vector2::new(x[i], y[i]).norm());
                let active: [usize; B] = if o.detected {
                    std::array::from_fn(|i| active_beam(&Vector2::new(x[i], y[i])))
                } else {
                    [BEAMS; B]
                };
                let mut ll = [beams.ln_detection(&o); B];
                for (k, &r) in o.ranges.iter().enumerate() {
                    for ((ll, &d), &active) in ll.iter_mut().zip(&d).zip(&active) {
                        // Both terms, then the lane's one selected: no branch, so the lanes
                        // vectorise.
                        let (accurate, coarse) = (beams.term(true, r, d), beams.term(false, r, d));
                        *ll += if k == active { accurate } else { coarse };
                    }
                }
                for (ll, d) in ll.iter_mut().zip(d) {
                    if !d.is_finite() {
                        *ll = f64::NEG_INFINITY;
                    }
                }
                ll
            },
        )
    }

    /// One decision step of object `k` alone: `substeps` RK4 steps and the process noise per
    /// [`NoiseRule`] (the joint [`Pomdp::transition`] steps the three objects together).
    #[inline]
    fn object_transition<R: Rng + ?Sized>(
        &self,
        k: usize,
        p: &Vector2<f64>,
        rng: &mut R,
    ) -> Vector2<f64> {
        let per_substep = self.params.noise_rule == NoiseRule::PerSubstep;
        let rk4 = &self.rk4[k];
        let mut p = *p;
        for _ in 0..self.params.substeps {
            p = rk4.step(&p);
            if per_substep {
                p += self.noise(rng);
            }
        }
        if !per_substep {
            p += self.noise(rng);
        }
        p
    }

    /// The exact expected reward `p_detect[a] * |p_a|` (0 from a terminal state).
    pub fn expected_reward(&self, s: &VdpState, a: usize) -> f64 {
        if self.is_terminal(s) {
            0.0
        } else {
            self.params.p_detect[a] * s.pos[a].norm()
        }
    }
}

impl Pomdp for VdpTrack {
    type State = VdpState;
    type Action = usize;
    type Observation = VdpObservation;

    fn discount(&self) -> f64 {
        self.params.discount
    }

    fn is_terminal(&self, s: &VdpState) -> bool {
        s.t >= self.params.horizon
    }

    fn initial_state<R: Rng + ?Sized>(&self, rng: &mut R) -> VdpState {
        let [lo, hi] = self.params.initial_box;
        let pos = std::array::from_fn(|_| {
            let x = rng.random_range(lo..hi);
            let y = rng.random_range(lo..hi);
            Vector2::new(x, y)
        });
        VdpState { pos, t: 0 }
    }

    fn actions(&self) -> Actions<'_, usize> {
        Actions::Finite(&ACTIONS)
    }

    /// The action points the sensor; the objects move the same whatever it does.
    fn transition_ignores_action(&self) -> bool {
        true
    }

    fn transition<R: Rng + ?Sized>(&self, s: &VdpState, _a: &usize, rng: &mut R) -> VdpState {
        let per_substep = self.params.noise_rule == NoiseRule::PerSubstep;
        let mut pos = s.pos;
        for _ in 0..self.params.substeps {
            self.substep(&mut pos);
            if per_substep {
                for p in &mut pos {
                    *p += self.noise(rng);
                }
            }
        }
        if !per_substep {
            for p in &mut pos {
                *p += self.noise(rng);
            }
        }
        VdpState { pos, t: s.t + 1 }
    }

    /// With the per-step noise rule, integrates the batch in lock-step (the objects' RK4 chains
    /// of all `B` states interleave), then adds the noise state by state, object by object: the
    /// same random numbers, in the same order, as one `transition` per state.
    fn transitions<R: Rng + ?Sized, const B: usize>(
        &self,
        s: [&VdpState; B],
        a: &usize,
        rng: &mut R,
    ) -> [VdpState; B] {
        if self.params.noise_rule == NoiseRule::PerSubstep {
            return s.map(|s| self.transition(s, a, rng));
        }
        // The closure owns copies of the steppers and the lanes (values, not references), so the
        // compiler knows that the stores to the lanes alias nothing and keeps them in registers.
        // It writes the next states into the array that is returned (so the batch is not copied
        // out of the dispatched function).
        let (rk4s, substeps) = (self.rk4, self.params.substeps);
        let sigma = self.params.process_noise_std;
        // The batch's normals first, in one tight loop and in the per-call order (state by
        // state, object by object, x before y), so the generator's state stays in registers.
        let z = &normals::<B, { 2 * OBJECTS }, R>(rng);
        let mut next = [VdpState::new([Vector2::zeros(); OBJECTS], 0); B];
        let out = &mut next;
        self.simd.run(
            #[inline(always)]
            move || {
                let mut lanes = Lanes::gather(&s);
                for _ in 0..substeps {
                    for ((rk4, x), y) in rk4s.iter().zip(&mut lanes.x).zip(&mut lanes.y) {
                        rk4.step_lanes(x, y);
                    }
                }
                for (i, ((n, s), z)) in out.iter_mut().zip(s).zip(z).enumerate() {
                    for (k, p) in n.pos.iter_mut().enumerate() {
                        let (nx, ny) = (z[2 * k], z[2 * k + 1]);
                        *p = Vector2::new(lanes.x[k][i] + sigma * nx, lanes.y[k][i] + sigma * ny);
                    }
                    n.t = s.t + 1;
                }
            },
        );
        next
    }

    fn observation<R: Rng + ?Sized>(
        &self,
        _s: &VdpState,
        a: &usize,
        next_state: &VdpState,
        rng: &mut R,
    ) -> VdpObservation {
        let p = &next_state.pos[*a];
        let d = p.norm();
        let detected = rng.random::<f64>() < self.params.p_detect[*a];
        let active = active_beam(p);
        let ranges = std::array::from_fn(|k| {
            let sigma = if detected && k == active {
                self.params.accurate_beam_std
            } else {
                self.params.coarse_beam_std
            };
            let z: f64 = rng.sample(StandardNormal);
            d + sigma * z
        });
        VdpObservation { ranges, detected }
    }

    /// The exact conditional mean over detection, [`VdpTrack::expected_reward`]
    /// `p_detect[a] * |p_a|`.
    fn reward(&self, s: &VdpState, a: &usize, _next: &VdpState) -> f64 {
        self.expected_reward(s, *a)
    }

    /// The realised reward `detected * |p_a|` (0 from a terminal state).
    fn sampled_reward(&self, s: &VdpState, a: &usize, _next: &VdpState, o: &VdpObservation) -> f64 {
        if o.detected && !self.is_terminal(s) {
            s.pos[*a].norm()
        } else {
            0.0
        }
    }
}

impl ObservationModel for VdpTrack {
    /// `ln P(detected | a) + sum_k ln N(ranges[k]; |p'_a|, sigma_k^2)`; `-inf` when a reading is
    /// not finite (never NaN).
    fn observation_log_likelihood(
        &self,
        _s: &VdpState,
        a: &usize,
        next_state: &VdpState,
        o: &VdpObservation,
    ) -> f64 {
        self.position_log_likelihood(*a, &next_state.pos[*a], o)
    }

    /// The batch in lock-step (`position_log_likelihoods`): the same values, bit for bit.
    fn observation_log_likelihoods<const B: usize>(
        &self,
        _s: [&VdpState; B],
        a: &usize,
        next_states: &[VdpState; B],
        o: &VdpObservation,
    ) -> [f64; B] {
        let x = std::array::from_fn(|i| next_states[i].pos[*a].x);
        let y = std::array::from_fn(|i| next_states[i].pos[*a].y);
        self.position_log_likelihoods(*a, x, y, o)
    }
}

/// The factored view: the three objects move independently, an observation is about the selected
/// object only (the other objects' likelihood terms are 0), and the reward is the selected
/// object's. A factored particle filter over this view keeps one particle set per object.
impl FactoredPomdp for VdpTrack {
    type Factor = VdpObject;

    fn factor_count(&self) -> usize {
        OBJECTS
    }

    fn initial_factor<R: Rng + ?Sized>(&self, _k: usize, rng: &mut R) -> VdpObject {
        let [lo, hi] = self.params.initial_box;
        let x = rng.random_range(lo..hi);
        let y = rng.random_range(lo..hi);
        VdpObject {
            pos: Vector2::new(x, y),
            t: 0,
        }
    }

    fn factor_transition<R: Rng + ?Sized>(
        &self,
        k: usize,
        s_k: &VdpObject,
        _a: &usize,
        rng: &mut R,
    ) -> VdpObject {
        VdpObject {
            pos: self.object_transition(k, &s_k.pos, rng),
            t: s_k.t + 1,
        }
    }

    /// With the per-step noise rule, integrates the batch in lock-step (the RK4 chains of
    /// different particles interleave), then adds the noise particle by particle in order: the
    /// same random numbers, in the same order, as one `factor_transition` per particle.
    fn factor_transitions<R: Rng + ?Sized, const B: usize>(
        &self,
        k: usize,
        s: [&VdpObject; B],
        a: &usize,
        rng: &mut R,
    ) -> [VdpObject; B] {
        if self.params.noise_rule == NoiseRule::PerSubstep {
            return s.map(|s_k| self.factor_transition(k, s_k, a, rng));
        }
        // The batch as coordinate arrays, stepped in lock-step at the dispatched vector level.
        // (values moved into the closure, as in the joint `transitions`)
        let (rk4, substeps) = (self.rk4[k], self.params.substeps);
        let x: [f64; B] = std::array::from_fn(|i| s[i].pos.x);
        let y: [f64; B] = std::array::from_fn(|i| s[i].pos.y);
        let (x, y) = self.simd.run(
            #[inline(always)]
            move || {
                let (mut x, mut y) = (x, y);
                for _ in 0..substeps {
                    rk4.step_lanes(&mut x, &mut y);
                }
                (x, y)
            },
        );
        std::array::from_fn(|i| VdpObject {
            pos: Vector2::new(x[i], y[i]) + self.noise(rng),
            t: s[i].t + 1,
        })
    }

    fn factor_log_likelihood(
        &self,
        k: usize,
        _s_k: &VdpObject,
        a: &usize,
        next_k: &VdpObject,
        o: &VdpObservation,
    ) -> f64 {
        if *a == k {
            self.position_log_likelihood(k, &next_k.pos, o)
        } else {
            0.0
        }
    }

    /// The batch in lock-step (`position_log_likelihoods`): the same values, bit for bit.
    fn factor_log_likelihoods<const B: usize>(
        &self,
        k: usize,
        _s: [&VdpObject; B],
        a: &usize,
        next: &[VdpObject; B],
        o: &VdpObservation,
    ) -> [f64; B] {
        if *a != k {
            return [0.0; B];
        }
        let x = std::array::from_fn(|i| next[i].pos.x);
        let y = std::array::from_fn(|i| next[i].pos.y);
        self.position_log_likelihoods(k, x, y, o)
    }

    fn factor_reward(&self, k: usize, s_k: &VdpObject, a: &usize, _next_k: &VdpObject) -> f64 {
        if *a == k && s_k.t < self.params.horizon {
            self.params.p_detect[k] * s_k.pos.norm()
        } else {
            0.0
        }
    }

    fn factor_is_terminal(&self, _k: usize, s_k: &VdpObject) -> bool {
        s_k.t >= self.params.horizon
    }

    fn compose<F: FnMut(usize) -> VdpObject>(&self, mut part: F) -> VdpState {
        let first = part(0);
        let pos = [first.pos, part(1).pos, part(2).pos];
        VdpState { pos, t: first.t }
    }
}

#[cfg(test)]
mod tests {
    //! Bit-identity of the batched (structure-of-arrays) paths, at every vector level the CPU has,
    //! with a verbatim copy of the per-particle code they replaced.
    use super::*;
    use mdh_core::rng_from_seed;

    /// The RK4 step as it was written before the batched paths (`Vector2` arithmetic).
    fn reference_step(rk4: &Rk4, p: &Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (p.x, p.y);
        let (h, hh) = (rk4.dt, rk4.half_dt);
        let k1 = rk4.f(x, y);
        let k2 = rk4.f(x + hh * k1.0, y + hh * k1.1);
        let k3 = rk4.f(x + hh * k2.0, y + hh * k2.1);
        let k4 = rk4.f(x + h * k3.0, y + h * k3.1);
        Vector2::new(
            x + rk4.sixth_dt * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0),
            y + rk4.sixth_dt * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1),
        )
    }

    /// The branching sector rule as it was written before.
    fn reference_beam(p: &Vector2<f64>) -> usize {
        let (x, y) = (p.x, p.y);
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
        } else if y == 0.0 {
            if x < 0.0 { 3 } else { 7 }
        } else if x < 0.0 {
            if y >= x { 4 } else { 5 }
        } else if x == 0.0 {
            5
        } else if -y >= x {
            6
        } else {
            7
        }
    }

    /// The likelihood as it was written before.
    fn reference_ll(m: &VdpTrack, a: usize, p: &Vector2<f64>, o: &VdpObservation) -> f64 {
        let d = p.norm();
        if !d.is_finite() {
            return f64::NEG_INFINITY;
        }
        let active = if o.detected { reference_beam(p) } else { BEAMS };
        let c = &m.beams[a];
        let mut ll = c.ln_detect[usize::from(!o.detected)];
        for (k, &r) in o.ranges.iter().enumerate() {
            if !r.is_finite() {
                return f64::NEG_INFINITY;
            }
            let j = usize::from(k != active);
            let e = r - d;
            ll += c.ln_norm[j] - 0.5 * e * e * c.inv_var[j];
        }
        ll
    }

    /// One joint transition as it was computed before (noise drawn object by object).
    fn reference_transition(m: &VdpTrack, s: &VdpState, rng: &mut mdh_core::SimRng) -> VdpState {
        let per_substep = m.params.noise_rule == NoiseRule::PerSubstep;
        let mut pos = s.pos;
        for _ in 0..m.params.substeps {
            for (rk4, p) in m.rk4.iter().zip(pos.iter_mut()) {
                *p = reference_step(rk4, p);
            }
            if per_substep {
                for p in &mut pos {
                    *p += m.noise(rng);
                }
            }
        }
        if !per_substep {
            for p in &mut pos {
                *p += m.noise(rng);
            }
        }
        VdpState { pos, t: s.t + 1 }
    }

    fn models() -> Vec<VdpTrack> {
        let mut per_substep = VdpTrackParams::table1();
        per_substep.noise_rule = NoiseRule::PerSubstep;
        [
            VdpTrackParams::table1(),
            VdpTrackParams::box05(),
            per_substep,
        ]
        .into_iter()
        .flat_map(|p| {
            // every vector level this CPU has: each must give the scalar code's bits
            let m = VdpTrack::new(p).unwrap();
            Vectorizer::available()
                .into_iter()
                .map(move |v| m.clone().with_vectorizer(v))
        })
        .collect()
    }

    fn same(a: &Vector2<f64>, b: &Vector2<f64>) -> bool {
        a.x.to_bits() == b.x.to_bits() && a.y.to_bits() == b.y.to_bits()
    }

    #[test]
    fn batched_transitions_are_bit_identical_to_the_per_particle_code() {
        for m in models() {
            let mut rng = rng_from_seed(11);
            let states: Vec<VdpState> = (0..64).map(|_| m.initial_state(&mut rng)).collect();
            for (seed, batch) in states.chunks_exact(8).enumerate() {
                let batch: [&VdpState; 8] = std::array::from_fn(|i| &batch[i]);
                let mut r1 = rng_from_seed(seed as u64);
                let mut r2 = rng_from_seed(seed as u64);
                let got = m.transitions(batch, &1, &mut r1);
                for (g, s) in got.iter().zip(batch) {
                    let want = reference_transition(&m, s, &mut r2);
                    assert_eq!(g.t, want.t);
                    assert!(g.pos.iter().zip(&want.pos).all(|(a, b)| same(a, b)));
                    let single = m.transition(s, &1, &mut rng_from_seed(99));
                    let again = reference_transition(&m, s, &mut rng_from_seed(99));
                    assert!(single.pos.iter().zip(&again.pos).all(|(a, b)| same(a, b)));
                }
                // the factored batch: the same draws as one reference object step per particle
                for k in 0..OBJECTS {
                    let objs: [VdpObject; 8] = std::array::from_fn(|i| VdpObject {
                        pos: batch[i].pos[k],
                        t: batch[i].t,
                    });
                    let mut r1 = rng_from_seed(100 + seed as u64);
                    let mut r2 = rng_from_seed(100 + seed as u64);
                    let got = m.factor_transitions(k, objs.each_ref(), &1, &mut r1);
                    for (g, s) in got.iter().zip(&objs) {
                        let mut p = s.pos;
                        let per_substep = m.params.noise_rule == NoiseRule::PerSubstep;
                        for _ in 0..m.params.substeps {
                            p = reference_step(&m.rk4[k], &p);
                            if per_substep {
                                p += m.noise(&mut r2);
                            }
                        }
                        if !per_substep {
                            p += m.noise(&mut r2);
                        }
                        assert!(same(&g.pos, &p));
                    }
                }
                assert_eq!(r1.random::<u64>(), r2.random::<u64>());
            }
        }
    }

    /// Joint batches of `B` against one reference transition per state: the same positions and
    /// the generator in the same state afterwards (the batch's normals are drawn up front).
    fn check_joint_batches<const B: usize>(m: &VdpTrack, states: &[VdpState]) {
        for (seed, batch) in states.chunks_exact(B).enumerate() {
            let batch: [&VdpState; B] = std::array::from_fn(|i| &batch[i]);
            let mut r1 = rng_from_seed(200 + seed as u64);
            let mut r2 = rng_from_seed(200 + seed as u64);
            for (g, s) in m.transitions(batch, &0, &mut r1).iter().zip(batch) {
                let want = reference_transition(m, s, &mut r2);
                assert_eq!(g.t, want.t);
                assert!(g.pos.iter().zip(&want.pos).all(|(a, b)| same(a, b)));
            }
            assert_eq!(r1.random::<u64>(), r2.random::<u64>());
        }
    }

    /// The filters' batch sizes (32, 8, 1) at every vector level, every noise rule.
    #[test]
    fn joint_batches_of_every_size_draw_the_per_particle_normals() {
        for m in models() {
            let mut rng = rng_from_seed(12);
            let states: Vec<VdpState> = (0..96).map(|_| m.initial_state(&mut rng)).collect();
            check_joint_batches::<32>(&m, &states);
            check_joint_batches::<8>(&m, &states);
            check_joint_batches::<1>(&m, &states[..5]);
        }
    }

    /// Positions with every edge case of the sector rule and the likelihood (signed zeros,
    /// infinities, NaN), then random ones.
    fn test_points() -> Vec<Vector2<f64>> {
        let edge = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            2.5,
            -2.5,
            f64::MIN_POSITIVE,
            // finite coordinates whose norm overflows
            1e200,
            -1e200,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        let mut points: Vec<Vector2<f64>> = Vec::new();
        for &x in &edge {
            for &y in &edge {
                points.push(Vector2::new(x, y));
            }
        }
        let mut rng = rng_from_seed(5);
        for _ in 0..2000 {
            points.push(Vector2::new(
                rng.random_range(-6.0..6.0),
                rng.random_range(-6.0..6.0),
            ));
        }
        points
    }

    /// Observations of every action, then two with a non-finite reading.
    fn test_observations(m: &VdpTrack) -> Vec<VdpObservation> {
        let mut rng = rng_from_seed(6);
        let s = m.initial_state(&mut rng);
        let mut observations: Vec<VdpObservation> = (0..40)
            .map(|i| {
                let sp = m.transition(&s, &(i % OBJECTS), &mut rng);
                m.observation(&s, &(i % OBJECTS), &sp, &mut rng)
            })
            .collect();
        let mut bad = observations[0];
        bad.ranges[5] = f64::NAN;
        observations.push(bad);
        bad.ranges[5] = f64::INFINITY;
        observations.push(bad);
        observations
    }

    fn same_ll(g: f64, w: f64) -> bool {
        g.to_bits() == w.to_bits() || (g.is_nan() && w.is_nan())
    }

    #[test]
    fn beam_and_likelihood_are_bit_identical_to_the_branching_code() {
        let m = VdpTrack::new(VdpTrackParams::table1()).unwrap();
        let (points, observations) = (test_points(), test_observations(&m));
        for p in &points {
            assert_eq!(active_beam(p), reference_beam(p), "{p:?}");
            for o in &observations {
                for a in 0..OBJECTS {
                    let (g, w) = (
                        m.position_log_likelihood(a, p, o),
                        reference_ll(&m, a, p, o),
                    );
                    assert!(same_ll(g, w));
                }
            }
        }
    }

    /// The lock-step likelihoods (joint batches of 32, factored batches of 8) at every vector
    /// level give the scalar rule's bits for every lane.
    #[test]
    fn batched_likelihoods_are_bit_identical_to_the_scalar_rule() {
        let points = test_points();
        for m in models() {
            let observations = test_observations(&m);
            for o in &observations {
                for a in 0..OBJECTS {
                    for batch in points.chunks_exact(32) {
                        let next: [VdpState; 32] = std::array::from_fn(|i| {
                            let mut pos = [Vector2::zeros(); OBJECTS];
                            pos[a] = batch[i];
                            VdpState { pos, t: 1 }
                        });
                        let prior = [&next[0]; 32];
                        let got = m.observation_log_likelihoods(prior, &a, &next, o);
                        for (g, p) in got.iter().zip(batch) {
                            assert!(same_ll(*g, reference_ll(&m, a, p, o)), "{p:?}");
                        }
                        // a batch of one (the filters' remainder) through the same path
                        let [one] = m.observation_log_likelihoods([&next[5]], &a, &[next[5]], o);
                        assert!(same_ll(one, reference_ll(&m, a, &batch[5], o)));
                    }
                    for batch in points.chunks_exact(8) {
                        let next: [VdpObject; 8] = std::array::from_fn(|i| VdpObject {
                            pos: batch[i],
                            t: 1,
                        });
                        let prior = [&next[0]; 8];
                        for k in 0..OBJECTS {
                            let got = m.factor_log_likelihoods(k, prior, &a, &next, o);
                            for (g, p) in got.iter().zip(batch) {
                                let want = if k == a {
                                    reference_ll(&m, a, p, o)
                                } else {
                                    0.0
                                };
                                assert!(same_ll(*g, want), "{p:?}");
                            }
                        }
                    }
                }
            }
        }
    }
}
