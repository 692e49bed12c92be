//! The statistical models of a tune: success in time against `ln w` (logistic regression on a
//! polynomial, or a logistic between a fitted floor and ceiling, chosen by a likelihood-ratio
//! criterion) and base reward against `ln w` (least squares on a polynomial of degree 0 to 2),
//! with intervals at any weight.

use serde::{Deserialize, Serialize};

/// The penalty per extra coefficient when choosing a degree: the 95 % quantile of chi-square
/// with one degree of freedom, so a degree is raised only when the data reject the lower one by
/// a likelihood-ratio test at about 5 %.
const DEGREE_PENALTY: f64 = 3.841_458_820_694_124;

/// The ridge penalty on every logistic coefficient (a weak N(0, 10^2) prior on the standardised
/// axis): keeps the fit finite when the data are separated (every run at high w succeeds).
const RIDGE: f64 = 0.01;

/// An estimate with the ends of its interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// The point estimate.
    pub estimate: f64,
    /// The lower end.
    pub low: f64,
    /// The upper end.
    pub high: f64,
}

/// Maps `ln w` on the range to `[-1, 1]` (the polynomial basis is well conditioned there).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct Axis {
    pub ln_min: f64,
    pub ln_max: f64,
}

impl Axis {
    pub fn new(min: f64, max: f64) -> Self {
        Self {
            ln_min: min.ln(),
            ln_max: max.ln(),
        }
    }
    pub fn x(&self, w: f64) -> f64 {
        2.0 * (w.ln() - self.ln_min) / (self.ln_max - self.ln_min) - 1.0
    }
}

/// `[1, x, x^2, ..., x^degree]`.
fn basis(x: f64, degree: usize) -> Vec<f64> {
    let mut v = Vec::with_capacity(degree + 1);
    let mut p = 1.0;
    for _ in 0..=degree {
        v.push(p);
        p *= x;
    }
    v
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `phi^T M phi` for a symmetric matrix `M` stored by rows.
fn quad_form(m: &[Vec<f64>], phi: &[f64]) -> f64 {
    m.iter()
        .zip(phi)
        .map(|(row, p)| p * dot(row, phi))
        .sum::<f64>()
}

/// The inverse of a small symmetric positive definite matrix by Gauss-Jordan elimination with
/// partial pivoting; `None` when it is singular.
fn invert(a: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    let n = a.len();
    let mut m: Vec<Vec<f64>> = a
        .iter()
        .enumerate()
        .map(|(i, row)| {
            let mut r = row.clone();
            r.extend((0..n).map(|j| if i == j { 1.0 } else { 0.0 }));
            r
        })
        .collect();
    let scale = a
        .iter()
        .flatten()
        .fold(0.0f64, |s, x| s.max(x.abs()))
        .max(f64::MIN_POSITIVE);
    for col in 0..n {
        let piv = (col..n).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        if m[piv][col].abs() <= 1e-13 * scale {
            return None;
        }
        m.swap(col, piv);
        let d = m[col][col];
        for v in &mut m[col] {
            *v /= d;
        }
        let pivot_row = m[col].clone();
        for (i, row) in m.iter_mut().enumerate() {
            if i != col {
                let f = row[col];
                if f != 0.0 {
                    for (v, p) in row.iter_mut().zip(&pivot_row) {
                        *v -= f * p;
                    }
                }
            }
        }
    }
    Some(m.into_iter().map(|r| r[n..].to_vec()).collect())
}

/// `M v` for a matrix stored by rows.
fn mat_vec(m: &[Vec<f64>], v: &[f64]) -> Vec<f64> {
    m.iter().map(|row| dot(row, v)).collect()
}

/// The logistic function, without overflow.
pub(crate) fn sigmoid(eta: f64) -> f64 {
    if eta >= 0.0 {
        1.0 / (1.0 + (-eta).exp())
    } else {
        let e = eta.exp();
        e / (1.0 + e)
    }
}

/// `ln(1 + e^eta)`, without overflow.
fn softplus(eta: f64) -> f64 {
    if eta > 0.0 {
        eta + (-eta).exp().ln_1p()
    } else {
        eta.exp().ln_1p()
    }
}

/// The log-odds of `p`.
pub(crate) fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

/// The standard normal distribution function (W. J. Cody's rational approximation of `erfc`
/// through Numerical Recipes' Chebyshev fit, absolute error below 1.2e-7).
pub(crate) fn normal_cdf(z: f64) -> f64 {
    let x = z.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.5 * x);
    let poly = -x * x - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let erfc = t * poly.exp();
    if z >= 0.0 {
        1.0 - 0.5 * erfc
    } else {
        0.5 * erfc
    }
}

/// Runs and successes at one weight, on the standardised axis.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Binomial {
    pub x: f64,
    pub runs: usize,
    pub hits: usize,
}

/// The model of success in time: `P(success | w) = floor + (ceiling - floor) sigmoid(sum_j
/// beta_j x^j)` with `x` the standardised `ln w` (`-1` at the smallest weight of the range, `1` at
/// the largest). The plain logistic has `floor = 0` and `ceiling = 1`; the asymptote model
/// (degree 1) fits a floor and a ceiling too, for a success that is flat at both ends of the
/// range away from 0 and 1 (as with the entropy reward: a floor without the hypothesis reward's
/// help, a plateau below 1), which no polynomial under a plain logistic follows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuccessModel {
    /// The polynomial degree in `ln w` (1: monotone by construction).
    pub degree: usize,
    /// The coefficients `beta_0 ..= beta_degree` on the standardised axis.
    pub coefficients: Vec<f64>,
    /// The covariance (the inverse of the penalised information) of the coefficients, then of
    /// the floor and the ceiling where they are fitted, by rows.
    pub covariance: Vec<Vec<f64>>,
    /// The model's deviance against the per-weight rates (small: the model explains the rates).
    pub deviance: f64,
    /// Whether the fitted curve is monotone in `w` over the weight range (checked on the grid).
    pub monotone: bool,
    /// `increasing`, `decreasing` or `non-monotone`, over the weight range.
    pub shape: String,
    /// The success the curve tends to where the polynomial goes to minus infinity (0: plain
    /// logistic).
    #[serde(default)]
    pub floor: f64,
    /// The success the curve tends to where the polynomial goes to plus infinity (1: plain
    /// logistic).
    #[serde(default = "one")]
    pub ceiling: f64,
}

fn one() -> f64 {
    1.0
}

/// The success `floor + (ceiling - floor) sigmoid(eta)` and `1 -` it, each computed without
/// cancellation.
fn scaled(eta: f64, floor: f64, ceiling: f64) -> (f64, f64) {
    let span = ceiling - floor;
    (
        floor + span * sigmoid(eta),
        (1.0 - ceiling) + span * sigmoid(-eta),
    )
}

impl SuccessModel {
    /// The model in words, for the report: `logistic in a degree-2 polynomial of ln w`, or
    /// `logistic in ln w between a floor 0.48 and a ceiling 0.84`.
    pub fn describe(&self) -> String {
        if self.has_asymptotes() {
            format!(
                "logistic in ln w between a floor {:.2} and a ceiling {:.2}",
                self.floor, self.ceiling
            )
        } else {
            format!("logistic in a degree-{} polynomial of ln w", self.degree)
        }
    }

    /// Whether the floor was fitted: above 0 (its variance is then in `covariance`).
    pub fn fitted_floor(&self) -> bool {
        self.floor > 0.0
    }

    /// Whether the ceiling was fitted: below 1 (its variance is then in `covariance`).
    pub fn fitted_ceiling(&self) -> bool {
        self.ceiling < 1.0
    }

    /// Whether the model has a fitted floor or ceiling (else it is the plain logistic).
    pub fn has_asymptotes(&self) -> bool {
        self.fitted_floor() || self.fitted_ceiling()
    }

    /// The log-odds of the success and its standard error at standardised `x` (for the plain
    /// logistic, the polynomial itself; with asymptotes, by the delta method through the
    /// coefficients, the floor and the ceiling).
    pub(crate) fn eta(&self, x: f64) -> (f64, f64) {
        let phi = basis(x, self.degree);
        let poly = dot(&self.coefficients, &phi);
        if !self.has_asymptotes() {
            let se = quad_form(&self.covariance, &phi).max(0.0).sqrt();
            return (poly, se);
        }
        let (p, q) = scaled(poly, self.floor, self.ceiling);
        let (p, q) = (p.max(1e-12), q.max(1e-12));
        let g = asymptote_gradient(&phi, poly, self.floor, self.ceiling);
        let se_p = quad_form(&self.covariance, &g).max(0.0).sqrt();
        ((p / q).ln(), se_p / (p * q))
    }

    /// The fitted success at standardised `x`, with the interval `sigmoid(eta -/+ z se)`.
    pub(crate) fn at(&self, x: f64, z: f64) -> Interval {
        let (eta, se) = self.eta(x);
        Interval {
            estimate: sigmoid(eta),
            low: sigmoid(eta - z * se),
            high: sigmoid(eta + z * se),
        }
    }

    /// The model's probability that the success at `x` reaches `target` (the normal
    /// approximation of the log-odds).
    pub(crate) fn p_reaches(&self, x: f64, target: f64) -> f64 {
        let (eta, se) = self.eta(x);
        let d = eta - logit(target);
        if se > 0.0 {
            normal_cdf(d / se)
        } else if d >= 0.0 {
            1.0
        } else {
            0.0
        }
    }

    /// Fits every degree from 1 to `max_degree` that the data can carry (at least one more
    /// distinct weight than coefficients), and the asymptote model (degree 1 with a fitted floor
    /// and ceiling, [`fit_asymptotes`]), and keeps the one of least deviance plus
    /// [`DEGREE_PENALTY`] per polynomial coefficient (a likelihood-ratio test at about 5 % per
    /// extra degree). A floor and a ceiling both inside (0, 1) are not counted: a success curve
    /// here is expected to have both (the success without the hypothesis reward is not 0, a
    /// planner's rarely reaches 1), so the four-parameter logistic is preferred to the plain
    /// logistic, its special case, whenever it fits better; the price of its two extra
    /// parameters is paid in its covariance (wider intervals where the ends are uncertain). A
    /// fit with only one end inside (0, 1) counts that end as one more parameter. `grid_x` is
    /// where monotonicity is checked (of either model, never assumed). Returns the selected
    /// model and the best of the other family (plain or with asymptotes), if any: the search
    /// keeps a weight open to runs while either gives it a chance.
    pub(crate) fn fit(
        data: &[Binomial],
        max_degree: usize,
        grid_x: &[f64],
    ) -> Option<(Self, Option<Self>)> {
        let distinct = data.iter().filter(|b| b.runs > 0).count();
        let score = |m: &Self| {
            // Both ends inside (0, 1): the four-parameter logistic, its ends not penalised; one
            // end on its bound: that end is absent and the other is one more parameter.
            let ends = usize::from(m.fitted_floor() != m.fitted_ceiling());
            m.deviance + DEGREE_PENALTY * (m.coefficients.len() + ends) as f64
        };
        let mut plain: Option<(f64, Self)> = None;
        for degree in 1..=max_degree {
            if distinct < degree + 2 && degree > 1 {
                break;
            }
            if let Some(m) = fit_logistic(data, degree) {
                let sc = score(&m);
                if plain.as_ref().is_none_or(|(s, _)| sc < *s - 1e-12) {
                    plain = Some((sc, m));
                }
            }
        }
        let a = fit_asymptotes(data).map(|m| (score(&m), m));
        let (best, other) = match (plain, a) {
            (Some(p), Some(a)) => {
                if a.0 < p.0 - 1e-12 {
                    (a, Some(p.1))
                } else {
                    (p, Some(a.1))
                }
            }
            (Some(p), None) => (p, None),
            (None, Some(a)) => (a, None),
            (None, None) => return None,
        };
        let check = |mut m: Self| {
            let ps: Vec<f64> = grid_x.iter().map(|x| m.eta(*x).0).collect();
            let tol = 1e-9;
            let up = ps.windows(2).all(|w| w[1] >= w[0] - tol);
            let down = ps.windows(2).all(|w| w[1] <= w[0] + tol);
            m.monotone = up || down;
            m.shape = match (up, down) {
                (true, true) => "flat",
                (true, false) => "increasing",
                (false, true) => "decreasing",
                (false, false) => "non-monotone",
            }
            .to_string();
            m
        };
        Some((check(best.1), other.map(check)))
    }
}

/// The derivative of `floor + (ceiling - floor) sigmoid(poly)` with respect to the coefficients
/// (`phi` the basis at the point), then the floor and the ceiling where they are fitted (a floor
/// above 0, a ceiling below 1).
fn asymptote_gradient(phi: &[f64], poly: f64, floor: f64, ceiling: f64) -> Vec<f64> {
    let (s, r) = (sigmoid(poly), sigmoid(-poly));
    let d = (ceiling - floor) * s * r;
    let mut g: Vec<f64> = phi.iter().map(|p| d * p).collect();
    if floor > 0.0 {
        g.push(r);
    }
    if ceiling < 1.0 {
        g.push(s);
    }
    g
}

/// The floor and ceiling the asymptote model is profiled over: a coarse grid of this step, then a
/// fine one of [`ASYMPTOTE_FINE`] about the best coarse pair.
const ASYMPTOTE_COARSE: f64 = 0.1;
/// The fine step of the profile over the floor and the ceiling.
const ASYMPTOTE_FINE: f64 = 0.02;
/// The least gap between ceiling and floor (a narrower band is a flat success, the plain
/// logistic's degree 1 with a small slope).
const ASYMPTOTE_GAP: f64 = 0.1;

/// The penalised log-likelihood of a degree-1 logistic between `floor` and `ceiling`, maximised
/// over its two coefficients by Fisher scoring with step halving from `start`; `None` if it does
/// not converge.
fn fit_between(
    data: &[Binomial],
    floor: f64,
    ceiling: f64,
    start: [f64; 2],
) -> Option<([f64; 2], f64)> {
    let objective = |b: [f64; 2]| -> f64 {
        let ll: f64 = data
            .iter()
            .map(|d| {
                let (p, q) = scaled(b[0] + b[1] * d.x, floor, ceiling);
                let (y, n) = (d.hits as f64, d.runs as f64);
                let term = |k: f64, v: f64| if k > 0.0 { k * v.max(1e-300).ln() } else { 0.0 };
                term(y, p) + term(n - y, q)
            })
            .sum();
        ll - 0.5 * RIDGE * (b[0] * b[0] + b[1] * b[1])
    };
    let mut beta = start;
    let mut value = objective(beta);
    for _ in 0..100 {
        let (mut g, mut h) = ([-RIDGE * beta[0], -RIDGE * beta[1]], [RIDGE, 0.0, RIDGE]);
        for d in data {
            let eta = beta[0] + beta[1] * d.x;
            let (p, q) = scaled(eta, floor, ceiling);
            let (p, q) = (p.max(1e-300), q.max(1e-300));
            let dp = (ceiling - floor) * sigmoid(eta) * sigmoid(-eta);
            let (y, n) = (d.hits as f64, d.runs as f64);
            let r = (y - n * p) / (p * q) * dp;
            let w = n * dp * dp / (p * q);
            g[0] += r;
            g[1] += r * d.x;
            h[0] += w;
            h[1] += w * d.x;
            h[2] += w * d.x * d.x;
        }
        let det = h[0] * h[2] - h[1] * h[1];
        if det.is_nan() || det <= 0.0 {
            return None;
        }
        let step = [
            (h[2] * g[0] - h[1] * g[1]) / det,
            (h[0] * g[1] - h[1] * g[0]) / det,
        ];
        let mut t = 1.0;
        loop {
            let next = [beta[0] + t * step[0], beta[1] + t * step[1]];
            let v = objective(next);
            if v.is_finite() && v >= value - 1e-12 {
                let gain = v - value;
                beta = next;
                value = v;
                if gain < 1e-10 {
                    return Some((beta, value));
                }
                break;
            }
            t *= 0.5;
            if t < 1e-10 {
                return Some((beta, value));
            }
        }
    }
    None
}

/// The asymptote model: a degree-1 logistic between a floor and a ceiling, fitted by maximum
/// likelihood, the pair profiled over a grid (steps [`ASYMPTOTE_COARSE`] then
/// [`ASYMPTOTE_FINE`], floor from 0, ceiling up to 1, at least [`ASYMPTOTE_GAP`] apart). A
/// floor of 0 or a ceiling of 1 is not a fitted parameter (at 0 and 1 the model is the plain
/// logistic); the covariance is the inverse of the penalised information of the coefficients and
/// the fitted ends. `None` when the data cannot carry it (fewer than five weights tried, or a
/// singular information).
fn fit_asymptotes(data: &[Binomial]) -> Option<SuccessModel> {
    if data.iter().filter(|b| b.runs > 0).count() < 5 {
        return None;
    }
    let mut best: Option<(f64, f64, f64, [f64; 2])> = None;
    let mut start = [0.0, 0.0];
    let mut search =
        |floors: &[f64], ceilings: &[f64], best: &mut Option<(f64, f64, f64, [f64; 2])>| {
            for &lo in floors {
                for &hi in ceilings {
                    if hi - lo < ASYMPTOTE_GAP - 1e-9 || lo < 0.0 || hi > 1.0 {
                        continue;
                    }
                    if let Some((b, v)) = fit_between(data, lo, hi, start) {
                        start = b;
                        if best.is_none_or(|(bv, ..)| v > bv + 1e-12) {
                            *best = Some((v, lo, hi, b));
                        }
                    }
                }
            }
        };
    let steps = |from: f64, to: f64, step: f64| -> Vec<f64> {
        let n = ((to - from) / step).round() as i64;
        (0..=n)
            .map(|i| ((from + step * i as f64) * 1e6).round() / 1e6)
            .filter(|v| (0.0..=1.0).contains(v))
            .collect()
    };
    let coarse = steps(0.0, 1.0, ASYMPTOTE_COARSE);
    search(&coarse, &coarse, &mut best);
    let (_, lo, hi, _) = best?;
    let half = ASYMPTOTE_COARSE - ASYMPTOTE_FINE;
    search(
        &steps(lo - half, lo + half, ASYMPTOTE_FINE),
        &steps(hi - half, hi + half, ASYMPTOTE_FINE),
        &mut best,
    );
    let (_, floor, ceiling, beta) = best?;
    let k = 2 + usize::from(floor > 0.0) + usize::from(ceiling < 1.0);
    let mut info = vec![vec![0.0; k]; k];
    info[0][0] = RIDGE;
    info[1][1] = RIDGE;
    let mut deviance = 0.0;
    for d in data.iter().filter(|b| b.runs > 0) {
        let phi = [1.0, d.x];
        let poly = beta[0] + beta[1] * d.x;
        let (p, q) = scaled(poly, floor, ceiling);
        let (p, q) = (p.max(1e-300), q.max(1e-300));
        let g = asymptote_gradient(&phi, poly, floor, ceiling);
        let n = d.runs as f64;
        for i in 0..k {
            for j in 0..k {
                info[i][j] += n * g[i] * g[j] / (p * q);
            }
        }
        deviance += binomial_deviance(d.hits as f64, n, p);
    }
    Some(SuccessModel {
        degree: 1,
        coefficients: beta.to_vec(),
        covariance: invert(&info)?,
        deviance,
        monotone: true,
        shape: String::new(),
        floor,
        ceiling,
    })
}

/// The deviance of `y` successes in `n` runs against success probability `p`.
fn binomial_deviance(y: f64, n: f64, p: f64) -> f64 {
    let p = p.clamp(1e-300, 1.0 - 1e-16);
    let term = |obs: f64, fit: f64| {
        if obs > 0.0 {
            obs * (obs / fit).ln()
        } else {
            0.0
        }
    };
    2.0 * (term(y, n * p) + term(n - y, n * (1.0 - p)))
}

/// The penalised maximum-likelihood logistic fit of one degree by Newton's method with step
/// halving; `None` if it does not converge.
fn fit_logistic(data: &[Binomial], degree: usize) -> Option<SuccessModel> {
    let k = degree + 1;
    let runs: usize = data.iter().map(|b| b.runs).sum();
    let hits: usize = data.iter().map(|b| b.hits).sum();
    if runs == 0 {
        return None;
    }
    let rate = ((hits as f64 + 0.5) / (runs as f64 + 1.0)).clamp(1e-3, 1.0 - 1e-3);
    let mut beta = vec![0.0; k];
    beta[0] = logit(rate);
    let objective = |beta: &[f64]| -> f64 {
        let ll: f64 = data
            .iter()
            .map(|b| {
                let eta = dot(beta, &basis(b.x, degree));
                b.hits as f64 * eta - b.runs as f64 * softplus(eta)
            })
            .sum();
        ll - 0.5 * RIDGE * dot(beta, beta)
    };
    let information = |beta: &[f64]| -> (Vec<Vec<f64>>, Vec<f64>) {
        let mut h = vec![vec![0.0; k]; k];
        let mut g: Vec<f64> = beta.iter().map(|b| -RIDGE * b).collect();
        for (i, row) in h.iter_mut().enumerate() {
            row[i] = RIDGE;
        }
        for b in data {
            let phi = basis(b.x, degree);
            let p = sigmoid(dot(beta, &phi));
            let w = b.runs as f64 * p * (1.0 - p);
            let r = b.hits as f64 - b.runs as f64 * p;
            for i in 0..k {
                g[i] += r * phi[i];
                for j in 0..k {
                    h[i][j] += w * phi[i] * phi[j];
                }
            }
        }
        (h, g)
    };
    let mut value = objective(&beta);
    let mut converged = false;
    for _ in 0..200 {
        let (h, g) = information(&beta);
        let step = mat_vec(&invert(&h)?, &g);
        let mut t = 1.0;
        let mut moved = false;
        while t > 1e-10 {
            let next: Vec<f64> = beta.iter().zip(&step).map(|(b, s)| b + t * s).collect();
            let v = objective(&next);
            if v.is_finite() && v >= value - 1e-12 {
                let gain = v - value;
                beta = next;
                value = v;
                moved = true;
                if gain.abs() < 1e-10 && t == 1.0 {
                    converged = true;
                }
                break;
            }
            t *= 0.5;
        }
        if converged || !moved {
            converged = true;
            break;
        }
    }
    if !converged || beta.iter().any(|b| !b.is_finite()) {
        return None;
    }
    let (h, _) = information(&beta);
    let covariance = invert(&h)?;
    let deviance = data
        .iter()
        .filter(|b| b.runs > 0)
        .map(|b| {
            let p = sigmoid(dot(&beta, &basis(b.x, degree)));
            binomial_deviance(b.hits as f64, b.runs as f64, p)
        })
        .sum();
    Some(SuccessModel {
        degree,
        coefficients: beta,
        covariance,
        deviance,
        monotone: degree == 1,
        shape: String::new(),
        floor: 0.0,
        ceiling: 1.0,
    })
}

/// The least-squares model of the base reward: `E[base | w] = sum_j gamma_j x^j` on the
/// standardised axis, degree 0 to 2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaseModel {
    /// The polynomial degree in `ln w`.
    pub degree: usize,
    /// The coefficients on the standardised axis.
    pub coefficients: Vec<f64>,
    /// Their covariance (residual variance times `(X^T X)^-1`), by rows.
    pub covariance: Vec<Vec<f64>>,
    /// The residual standard deviation of one run.
    pub residual_sd: f64,
}

impl BaseModel {
    /// The fitted mean base reward at standardised `x`, with the interval `mean -/+ z se`.
    pub(crate) fn at(&self, x: f64, z: f64) -> Interval {
        let phi = basis(x, self.degree);
        let mean = dot(&self.coefficients, &phi);
        let se = quad_form(&self.covariance, &phi).max(0.0).sqrt();
        Interval {
            estimate: mean,
            low: mean - z * se,
            high: mean + z * se,
        }
    }

    /// Fits the degrees 0 to 2 that the data can carry and keeps the one of least
    /// `n ln(RSS / n)` plus [`DEGREE_PENALTY`] per coefficient. `points` are `(x, base reward)`
    /// of every run.
    pub(crate) fn fit(points: &[(f64, f64)]) -> Option<Self> {
        let n = points.len();
        let mut xs: Vec<f64> = points.iter().map(|p| p.0).collect();
        xs.sort_by(f64::total_cmp);
        xs.dedup();
        let distinct = xs.len();
        let mut best: Option<(f64, Self)> = None;
        for degree in 0..=2usize {
            let k = degree + 1;
            if (degree > 0 && distinct < degree + 2) || n <= k {
                break;
            }
            let mut xtx = vec![vec![0.0; k]; k];
            let mut xty = vec![0.0; k];
            for (x, y) in points {
                let phi = basis(*x, degree);
                for i in 0..k {
                    xty[i] += phi[i] * y;
                    for j in 0..k {
                        xtx[i][j] += phi[i] * phi[j];
                    }
                }
            }
            let Some(inv) = invert(&xtx) else { continue };
            let gamma = mat_vec(&inv, &xty);
            let rss: f64 = points
                .iter()
                .map(|(x, y)| (y - dot(&gamma, &basis(*x, degree))).powi(2))
                .sum();
            let var = rss / (n - k) as f64;
            // A perfect fit (no noise) scores as a tiny residual, not as -inf.
            let score = n as f64 * (rss / n as f64).max(1e-300).ln() + DEGREE_PENALTY * k as f64;
            let m = Self {
                degree,
                coefficients: gamma,
                covariance: inv
                    .iter()
                    .map(|row| row.iter().map(|v| v * var).collect())
                    .collect(),
                residual_sd: var.sqrt(),
            };
            if best.as_ref().is_none_or(|(s, _)| score < *s - 1e-9) {
                best = Some((score, m));
            }
        }
        best.map(|(_, m)| m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_cdf_matches_known_values() {
        assert!((normal_cdf(0.0) - 0.5).abs() < 1e-7);
        assert!((normal_cdf(1.644_853_6) - 0.95).abs() < 1e-6);
        assert!((normal_cdf(-1.959_964) - 0.025).abs() < 1e-6);
    }

    #[test]
    fn invert_by_hand() {
        let a = vec![vec![4.0, 2.0], vec![2.0, 3.0]];
        let inv = invert(&a).unwrap();
        // det 8; inverse [[3, -2], [-2, 4]] / 8
        assert!((inv[0][0] - 0.375).abs() < 1e-15 && (inv[0][1] + 0.25).abs() < 1e-15);
        assert!((inv[1][1] - 0.5).abs() < 1e-15);
        assert!(invert(&[vec![1.0, 2.0], vec![2.0, 4.0]]).is_none());
    }

    /// Exact logistic rates are recovered, and the degree stays 1 for them.
    #[test]
    fn logistic_fit_recovers_exact_rates() {
        let truth = |x: f64| sigmoid(0.5 + 2.0 * x);
        let data: Vec<Binomial> = (0..5)
            .map(|i| {
                let x = -1.0 + 0.5 * i as f64;
                let runs = 100_000;
                Binomial {
                    x,
                    runs,
                    hits: (truth(x) * runs as f64).round() as usize,
                }
            })
            .collect();
        let grid: Vec<f64> = (0..9).map(|i| -1.0 + 0.25 * i as f64).collect();
        let m = SuccessModel::fit(&data, 3, &grid).unwrap().0;
        assert_eq!(m.degree, 1);
        assert!((m.coefficients[0] - 0.5).abs() < 0.01, "{m:?}");
        assert!((m.coefficients[1] - 2.0).abs() < 0.01, "{m:?}");
        assert!(m.monotone && m.shape == "increasing");
    }

    /// Exact rates of a logistic between a floor and a ceiling are recovered (to the profile's
    /// step, 0.02), that model is selected over the plain logistic, and its intervals contain
    /// the truth; the best plain polynomial (up to degree 3) fits the same rates worse.
    #[test]
    fn floor_and_ceiling_are_recovered() {
        let truth = |x: f64| 0.3 + 0.6 * sigmoid(0.5 + 4.0 * x);
        let data: Vec<Binomial> = (0..7)
            .map(|i| {
                let x = -1.0 + i as f64 / 3.0;
                let runs = 20_000;
                Binomial {
                    x,
                    runs,
                    hits: (truth(x) * runs as f64).round() as usize,
                }
            })
            .collect();
        let grid: Vec<f64> = (0..13).map(|i| -1.0 + i as f64 / 6.0).collect();
        let (m, other) = SuccessModel::fit(&data, 3, &grid).unwrap();
        assert!(
            m.has_asymptotes() && m.monotone && m.shape == "increasing",
            "{m:?}"
        );
        assert!(
            (m.floor - 0.3).abs() <= 0.021 && (m.ceiling - 0.9).abs() <= 0.021,
            "{m:?}"
        );
        let plain = other.unwrap();
        assert!(
            !plain.has_asymptotes() && plain.deviance > m.deviance + 10.0,
            "{plain:?} {m:?}"
        );
        for b in &data {
            let i = m.at(b.x, 3.0);
            assert!(
                i.low <= truth(b.x) && truth(b.x) <= i.high,
                "{i:?} at {}",
                b.x
            );
            assert!((i.estimate - truth(b.x)).abs() < 0.01, "{i:?} at {}", b.x);
        }
    }

    /// A rise and fall is fitted with a higher degree and reported as non-monotone.
    #[test]
    fn a_bump_needs_a_higher_degree() {
        let rates = [0.2, 0.7, 0.95, 0.7, 0.2];
        let data: Vec<Binomial> = rates
            .iter()
            .enumerate()
            .map(|(i, p)| Binomial {
                x: -1.0 + 0.5 * i as f64,
                runs: 40,
                hits: (p * 40.0) as usize,
            })
            .collect();
        let grid: Vec<f64> = (0..9).map(|i| -1.0 + 0.25 * i as f64).collect();
        let m = SuccessModel::fit(&data, 3, &grid).unwrap().0;
        assert!(
            m.degree >= 2 && !m.monotone && m.shape == "non-monotone",
            "{m:?}"
        );
    }

    /// Separated data (all fail below, all succeed above) give a finite fit.
    #[test]
    fn separated_data_give_a_finite_fit() {
        let data = [
            Binomial {
                x: -1.0,
                runs: 8,
                hits: 0,
            },
            Binomial {
                x: 0.0,
                runs: 8,
                hits: 8,
            },
            Binomial {
                x: 1.0,
                runs: 8,
                hits: 8,
            },
        ];
        let m = SuccessModel::fit(&data, 3, &[-1.0, 0.0, 1.0]).unwrap().0;
        assert!(m.coefficients.iter().all(|c| c.is_finite()));
        assert!(m.at(1.0, 1.645).estimate > 0.9 && m.at(-1.0, 1.645).estimate < 0.1);
    }

    /// A straight line through exact points is recovered with a near-zero residual.
    #[test]
    fn base_fit_recovers_a_line() {
        let pts: Vec<(f64, f64)> = (0..20)
            .map(|i| {
                let x = -1.0 + 0.1 * i as f64;
                (x, 3.0 - 2.0 * x + if i % 2 == 0 { 0.01 } else { -0.01 })
            })
            .collect();
        let m = BaseModel::fit(&pts).unwrap();
        assert_eq!(m.degree, 1);
        assert!((m.coefficients[0] - 3.0).abs() < 0.01 && (m.coefficients[1] + 2.0).abs() < 0.01);
        let at = m.at(0.0, 1.645);
        assert!(at.low < at.estimate && at.estimate < at.high);
    }
}
