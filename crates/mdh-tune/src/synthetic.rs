//! A synthetic evaluator with known curves, for tests and demonstrations: run `r` at weight `w`
//! succeeds with probability `success(w)` and has base reward `base(w) + noise_sd * N(0, 1)`,
//! drawn from a seed that is a pure function of `(seed, point, run)`.

use crate::{Evaluator, RunOutcome, Trial};

/// The evaluator of known curves (see the module documentation).
pub struct Synthetic<S, B> {
    /// The true success rate in time at a weight.
    pub success: S,
    /// The true mean base reward at a weight.
    pub base: B,
    /// The standard deviation of a run's base reward around its mean.
    pub noise_sd: f64,
    /// The seed of every draw.
    pub seed: u64,
    /// Runs made (fresh evaluations), for tests of budgets.
    pub evaluations: usize,
}

impl<S: Fn(f64) -> f64, B: Fn(f64) -> f64> Synthetic<S, B> {
    /// An evaluator of these curves.
    pub fn new(success: S, base: B, noise_sd: f64, seed: u64) -> Self {
        Self {
            success,
            base,
            noise_sd,
            seed,
            evaluations: 0,
        }
    }
}

/// SplitMix64's finaliser: a well-mixed 64-bit value of `x`.
fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// A uniform draw in (0, 1) from the seed, point, run and stream.
fn uniform(seed: u64, point: usize, run: usize, stream: u64) -> f64 {
    let h = mix(mix(mix(seed ^ mix(point as u64)) ^ run as u64) ^ stream);
    ((h >> 11) as f64 + 0.5) / (1u64 << 53) as f64
}

impl<S: Fn(f64) -> f64, B: Fn(f64) -> f64> Evaluator for Synthetic<S, B> {
    type Error = std::convert::Infallible;

    fn evaluate(&mut self, t: Trial) -> Result<RunOutcome, Self::Error> {
        self.evaluations += 1;
        let u = uniform(self.seed, t.point, t.run, 1);
        let (u1, u2) = (
            uniform(self.seed, t.point, t.run, 2),
            uniform(self.seed, t.point, t.run, 3),
        );
        let normal = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos();
        Ok(RunOutcome {
            success_in_time: u < (self.success)(t.weight),
            base_reward: (self.base)(t.weight) + self.noise_sd * normal,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_pure_and_rates_match() {
        let mut e = Synthetic::new(|_| 0.3, |w: f64| -w, 1.0, 9);
        let t = Trial {
            point: 2,
            weight: 5.0,
            run: 7,
        };
        assert_eq!(e.evaluate(t), e.evaluate(t));
        let n = 20_000;
        let (mut hits, mut sum, mut sq) = (0, 0.0, 0.0);
        for run in 0..n {
            let o = e.evaluate(Trial { run, ..t }).unwrap();
            hits += o.success_in_time as usize;
            sum += o.base_reward;
            sq += (o.base_reward + 5.0).powi(2);
        }
        let rate = hits as f64 / n as f64;
        // 4.5 binomial SEs (0.0032) and 4.5 SEs of the mean and of the variance
        assert!((rate - 0.3).abs() < 0.015, "{rate}");
        assert!((sum / n as f64 + 5.0).abs() < 0.032, "{}", sum / n as f64);
        assert!((sq / n as f64 - 1.0).abs() < 0.045, "{}", sq / n as f64);
    }
}
