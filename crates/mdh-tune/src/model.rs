//! The statistical models of a tune: success in time against `ln w` (logistic regression on a
//! polynomial, its degree chosen by a likelihood-ratio criterion) and base reward against `ln w`
//! (least squares on a polynomial of degree 0 to 2), with intervals at any weight.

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

/// The logistic model of success in time: `P(success | w) = sigmoid(sum_j beta_j x^j)` with
/// `x` the standardised `ln w` (`-1` at the smallest weight of the range, `1` at the largest).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuccessModel {
    /// The polynomial degree in `ln w` (1: monotone by construction).
    pub degree: usize,
    /// The coefficients `beta_0 ..= beta_degree` on the standardised axis.
    pub coefficients: Vec<f64>,
    /// Their covariance (the inverse of the penalised information), by rows.
    pub covariance: Vec<Vec<f64>>,
    /// The model's deviance against the per-weight rates (small: the model explains the rates).
    pub deviance: f64,
    /// Whether the fitted curve is monotone in `w` over the weight range (checked on the grid).
    pub monotone: bool,
    /// `increasing`, `decreasing` or `non-monotone`, over the weight range.
    pub shape: String,
}

impl SuccessModel {
    /// The linear predictor and its standard error at standardised `x`.
    pub(crate) fn eta(&self, x: f64) -> (f64, f64) {
        let phi = basis(x, self.degree);
        let se = quad_form(&self.covariance, &phi).max(0.0).sqrt();
        (dot(&self.coefficients, &phi), se)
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
    /// approximation of the linear predictor).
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
    /// distinct weight than coefficients) and keeps the one of least deviance plus
    /// [`DEGREE_PENALTY`] per coefficient; `grid_x` is where monotonicity is checked.
    pub(crate) fn fit(data: &[Binomial], max_degree: usize, grid_x: &[f64]) -> Option<Self> {
        let distinct = data.iter().filter(|b| b.runs > 0).count();
        let mut best: Option<(f64, Self)> = None;
        for degree in 1..=max_degree {
            if distinct < degree + 2 && degree > 1 {
                break;
            }
            let Some(m) = fit_logistic(data, degree) else {
                continue;
            };
            let score = m.deviance + DEGREE_PENALTY * (degree + 1) as f64;
            if best.as_ref().is_none_or(|(s, _)| score < *s - 1e-12) {
                best = Some((score, m));
            }
        }
        best.map(|(_, mut m)| {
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
        })
    }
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
            let p = sigmoid(dot(&beta, &basis(b.x, degree))).clamp(1e-300, 1.0 - 1e-16);
            let (n, y) = (b.runs as f64, b.hits as f64);
            let term = |obs: f64, fit: f64| {
                if obs > 0.0 {
                    obs * (obs / fit).ln()
                } else {
                    0.0
                }
            };
            2.0 * (term(y, n * p) + term(n - y, n * (1.0 - p)))
        })
        .sum();
    Some(SuccessModel {
        degree,
        coefficients: beta,
        covariance,
        deviance,
        monotone: degree == 1,
        shape: String::new(),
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
        let m = SuccessModel::fit(&data, 3, &grid).unwrap();
        assert_eq!(m.degree, 1);
        assert!((m.coefficients[0] - 0.5).abs() < 0.01, "{m:?}");
        assert!((m.coefficients[1] - 2.0).abs() < 0.01, "{m:?}");
        assert!(m.monotone && m.shape == "increasing");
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
        let m = SuccessModel::fit(&data, 3, &grid).unwrap();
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
        let m = SuccessModel::fit(&data, 3, &[-1.0, 0.0, 1.0]).unwrap();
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
