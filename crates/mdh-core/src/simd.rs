//! Runtime dispatch of hot loops to the widest vector unit the CPU has, for problems' batched
//! paths ([`Pomdp::transitions`](crate::Pomdp::transitions) and the like).
//!
//! The default build stays portable (x86-64 baseline, SSE2: two `f64` lanes per instruction), so
//! a binary built on one machine runs on any cluster node. [`Vectorizer::run`] compiles a closure
//! a second and third time with AVX2 + FMA (x86-64-v3, four lanes) and AVX-512 (x86-64-v4, eight
//! lanes) enabled and calls the version the CPU supports. The dispatch is done by
//! [`pulp`](https://docs.rs/pulp), a crate made for exactly this, which keeps the `unsafe`
//! `target_feature` calls out of this workspace (`unsafe_code = "forbid"`).
//!
//! Results do not depend on the level: the compiler never fuses a multiply and an add into an FMA
//! on its own (Rust does not allow floating-point contraction), and every other IEEE operation
//! gives the same bits in every lane width, so a vectorised loop of the same expression is
//! bit-identical to the scalar one. Calls into a library (`exp`, `ln`) stay scalar calls.
//!
//! The level is chosen once per process from the environment variable `MDH_SIMD`: `auto` (the
//! default: AVX2 where the CPU has it, else portable), `avx512`, `avx2`, or `portable` (the
//! baseline build, for before/after measurements). A level the CPU lacks, or an unknown value, is an error naming the
//! variable.

use crate::{Error, Result};
use std::sync::OnceLock;

/// The environment variable that selects the vector level ([module documentation](self)).
pub const SIMD_ENV: &str = "MDH_SIMD";

/// A vector instruction level and the means to run a closure compiled for it.
///
/// Cheap to copy; all values compare equal, since the level never changes a result (only its
/// speed).
#[derive(Debug, Clone, Copy)]
pub struct Vectorizer(pulp::Arch);

impl PartialEq for Vectorizer {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl Vectorizer {
    /// The level selected by `MDH_SIMD` (read once per process; unset means `auto`).
    pub fn from_env() -> Result<Self> {
        static LEVEL: OnceLock<std::result::Result<Vectorizer, (String, String)>> = OnceLock::new();
        LEVEL
            .get_or_init(|| {
                let value = std::env::var(SIMD_ENV).unwrap_or_else(|_| "auto".to_owned());
                Self::named(&value).map_err(|reason| (value, reason))
            })
            .clone()
            .map_err(|(value, reason)| Error::invalid(SIMD_ENV, value, reason))
    }

    /// The level called `name` (`auto`, `avx512`, `avx2`, `portable`), if this CPU has it.
    pub fn named(name: &str) -> std::result::Result<Self, String> {
        let level = match name.trim().to_ascii_lowercase().as_str() {
            // AVX2 where the CPU has it: AVX-512 measured no faster on VDPTrack and slower on
            // SDA's sigma points (docs/experiments/results.md, "Speed"), so it is opt-in.
            #[cfg(target_arch = "x86_64")]
            "" | "auto" => pulp::x86::V3::try_new().map_or(pulp::Arch::Scalar, pulp::Arch::V3),
            #[cfg(not(target_arch = "x86_64"))]
            "" | "auto" => pulp::Arch::Scalar,
            "portable" | "scalar" => pulp::Arch::Scalar,
            #[cfg(target_arch = "x86_64")]
            "avx2" | "v3" => match pulp::x86::V3::try_new() {
                Some(v3) => pulp::Arch::V3(v3),
                None => return Err("this CPU has no AVX2 + FMA (x86-64-v3)".to_owned()),
            },
            #[cfg(target_arch = "x86_64")]
            "avx512" | "v4" => match pulp::x86::V4::try_new() {
                Some(v4) => pulp::Arch::V4(v4),
                None => return Err("this CPU has no AVX-512 (x86-64-v4)".to_owned()),
            },
            _ => {
                return Err(
                    "must be one of auto, avx512, avx2, portable (x86-64 levels need an x86-64 CPU)"
                        .to_owned(),
                );
            }
        };
        Ok(Self(level))
    }

    /// The baseline build's level (no dispatch).
    pub fn portable() -> Self {
        Self(pulp::Arch::Scalar)
    }

    /// Every level this CPU can run, portable first (for tests that compare them).
    pub fn available() -> Vec<Self> {
        ["portable", "avx2", "avx512"]
            .into_iter()
            .filter_map(|n| Self::named(n).ok())
            .collect()
    }

    /// The level's name, as `MDH_SIMD` spells it.
    pub fn name(&self) -> &'static str {
        match self.0 {
            #[cfg(target_arch = "x86_64")]
            pulp::Arch::V4(_) => "avx512",
            #[cfg(target_arch = "x86_64")]
            pulp::Arch::V3(_) => "avx2",
            _ => "portable",
        }
    }

    /// Runs `f` compiled for this level. What `f` calls is compiled for the level too only where
    /// it is inlined into `f`: mark the hot helpers `#[inline(always)]`.
    #[inline(always)]
    pub fn run<R>(self, f: impl FnOnce() -> R) -> R {
        self.0.dispatch(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_bad_names_are_refused() {
        for v in Vectorizer::available() {
            assert_eq!(Vectorizer::named(v.name()).unwrap().name(), v.name());
        }
        assert_eq!(Vectorizer::portable().name(), "portable");
        let err = Vectorizer::named("sse9").unwrap_err();
        assert!(err.contains("auto, avx512, avx2, portable"), "{err}");
    }

    #[test]
    fn every_level_gives_the_same_bits() {
        // A loop of the shape the problems vectorise: independent lanes, no library calls.
        let run = |v: Vectorizer| {
            let mut x: [f64; 16] = std::array::from_fn(|i| 0.37 * i as f64 - 2.0);
            v.run(|| {
                for _ in 0..50 {
                    for xi in &mut x {
                        *xi = *xi + 0.1 * (*xi - *xi * *xi * *xi / 3.0).abs().sqrt();
                    }
                }
            });
            x.map(f64::to_bits)
        };
        let want = run(Vectorizer::portable());
        for v in Vectorizer::available() {
            assert_eq!(run(v), want, "{}", v.name());
        }
    }
}
