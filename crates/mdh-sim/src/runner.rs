//! The seeded Monte-Carlo runner: (sweep point, run) units, their seeds, shards, and parallel
//! execution on a rayon pool with run-level observers, generic over what a unit runs.
//!
//! A unit's seed is `derive_seed(master, [point, run])` ([`SeedScheme::PerPoint`], the default), or
//! `derive_seed(master, [run])` when the sweep points share their runs' seeds
//! ([`SeedScheme::Common`]: common random numbers, so two points are compared run by run). It
//! depends on nothing else, so results are identical whatever the thread count, the shard split or
//! the order of completion. Resuming is the caller's part: it passes only the units that are not
//! finished yet.

use crate::SimError;
use mdh_core::derive_seed;
use std::fmt;
use std::str::FromStr;

/// One unit of work: run `run` of sweep point `point`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Unit {
    /// Sweep point index.
    pub point: usize,
    /// Run index within the point.
    pub run: usize,
}

/// The seed of a unit: a pure function of the master seed, the point and the run.
pub fn unit_seed(master: u64, unit: Unit) -> u64 {
    derive_seed(master, &[unit.point as u64, unit.run as u64])
}

/// How a unit's seed follows from the master seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SeedScheme {
    /// Every (point, run) its own seed, [`unit_seed`]: the points' runs are independent.
    #[default]
    PerPoint,
    /// Run `r` of every point has the same seed, `derive_seed(master, [r])`: the points are
    /// compared on common random numbers (the same true hypothesis, initial state and random
    /// streams per run), so a difference between two points can be estimated run by run, with a
    /// smaller standard error where their runs are correlated.
    Common,
}

impl SeedScheme {
    /// The seed of `unit` under this scheme.
    pub fn seed(self, master: u64, unit: Unit) -> u64 {
        match self {
            Self::PerPoint => unit_seed(master, unit),
            Self::Common => derive_seed(master, &[unit.run as u64]),
        }
    }
}

/// Every unit of `points` sweep points with `runs` runs each, in (point, run) order.
pub fn all_units(points: usize, runs: usize) -> Vec<Unit> {
    (0..points)
        .flat_map(|point| (0..runs).map(move |run| Unit { point, run }))
        .collect()
}

/// A share `index` of `count` (1-based) of the units: every `count`-th unit of [`all_units`],
/// starting at `index - 1` (round robin, so every shard gets a mix of sweep points).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, `1..=count`.
    pub index: usize,
    /// Number of shards, `>= 1`.
    pub count: usize,
}

/// A `--shard` value that is not `I/N` with `1 <= I <= N`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("shard {0:?}: expected I/N with 1 <= I <= N")]
pub struct ShardParseError(pub String);

impl Shard {
    /// The whole experiment.
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// Whether the unit with flat index `k` (its position in [`all_units`]) belongs to this shard.
    pub fn contains(&self, k: usize) -> bool {
        k % self.count == self.index - 1
    }

    /// The units of this shard among `units` (in [`all_units`] order).
    pub fn select(&self, units: &[Unit]) -> Vec<Unit> {
        units
            .iter()
            .enumerate()
            .filter(|(k, _)| self.contains(*k))
            .map(|(_, u)| *u)
            .collect()
    }
}

impl FromStr for Shard {
    type Err = ShardParseError;
    /// Parses `I/N` with `1 <= I <= N`.
    fn from_str(s: &str) -> Result<Self, ShardParseError> {
        let bad = || ShardParseError(s.to_string());
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (
            i.trim().parse::<usize>().map_err(|_| bad())?,
            n.trim().parse::<usize>().map_err(|_| bad())?,
        );
        if count == 0 || index == 0 || index > count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Receives each finished unit's result, on the calling thread, in completion order.
pub trait RunObserver<T, E> {
    /// Called once per finished unit; an error stops the run.
    fn on_run(&mut self, unit: Unit, result: &T) -> Result<(), E>;
}

/// Collects the finished results with their units (in the order they finished, which depends on
/// the threads); [`Collector::into_sorted`] puts them in unit order.
#[derive(Debug)]
pub struct Collector<T>(pub Vec<(Unit, T)>);

impl<T> Default for Collector<T> {
    fn default() -> Self {
        Self(Vec::new())
    }
}

impl<T> Collector<T> {
    /// The results in unit order (whatever the threads' order of finishing).
    pub fn into_sorted(mut self) -> Vec<T> {
        self.0.sort_by_key(|(u, _)| *u);
        self.0.into_iter().map(|(_, r)| r).collect()
    }
}

impl<T: Clone, E> RunObserver<T, E> for Collector<T> {
    fn on_run(&mut self, unit: Unit, r: &T) -> Result<(), E> {
        self.0.push((unit, r.clone()));
        Ok(())
    }
}

/// The stack of each worker thread: 1 GiB of address space, touched only as deep as a search
/// recurses, so that a tree search 10,000 levels deep (a DPW level of an unoptimised build takes
/// over 13 KB of stack; the 2 MiB default overflowed below 5,000) does not overflow it.
pub const WORKER_STACK_BYTES: usize = 1 << 30;

/// The most worker threads [`execute`] starts: more than any machine this runs on has cores, few
/// enough that the operating system can start them.
pub const MAX_THREADS: usize = 1024;

/// Runs `run` on every unit on a pool of `threads` worker threads (0 = one per core; never more
/// than there are units) and passes each result to every observer on the calling thread. The
/// first error (of a unit or an observer) stops further work and is returned; results that
/// finished before it have been passed to the observers.
pub fn execute<T, E, F>(
    units: &[Unit],
    threads: usize,
    run: F,
    observers: &mut [&mut dyn RunObserver<T, E>],
) -> Result<(), E>
where
    T: Send,
    E: Send + From<SimError>,
    F: Fn(Unit) -> Result<T, E> + Sync,
{
    use rayon::prelude::*;
    if threads > MAX_THREADS {
        return Err(SimError::Threads(threads).into());
    }
    let threads = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    }
    .min(units.len().max(1));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .stack_size(WORKER_STACK_BYTES)
        .build()
        .map_err(|e| SimError::Pool(e.to_string()))?;
    let stop = std::sync::atomic::AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::channel::<(Unit, Result<T, E>)>();
    std::thread::scope(|scope| {
        let (stop, run) = (&stop, &run);
        scope.spawn(move || {
            pool.install(|| {
                units.par_iter().for_each_with(tx, |tx, u| {
                    if stop.load(std::sync::atomic::Ordering::Relaxed) {
                        return;
                    }
                    let _ = tx.send((*u, run(*u)));
                });
            });
        });
        let mut first_error = None;
        for (unit, result) in rx {
            if first_error.is_some() {
                continue;
            }
            let outcome =
                result.and_then(|r| observers.iter_mut().try_for_each(|o| o.on_run(unit, &r)));
            if let Err(e) = outcome {
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
                first_error = Some(e);
            }
        }
        first_error.map_or(Ok(()), Err)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_parsing_and_membership() {
        assert_eq!("2/3".parse::<Shard>(), Ok(Shard { index: 2, count: 3 }));
        for bad in ["0/3", "4/3", "1/0", "x/2", "3", "1/2/3"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        let s = Shard { index: 2, count: 3 };
        let mine: Vec<usize> = (0..9).filter(|k| s.contains(*k)).collect();
        assert_eq!(mine, vec![1, 4, 7]);
        assert_eq!(s.to_string(), "2/3");
    }

    #[test]
    fn shards_partition_the_units() {
        let all = all_units(3, 5);
        let mut joined: Vec<Unit> = (1..=4)
            .flat_map(|i| Shard { index: i, count: 4 }.select(&all))
            .collect();
        joined.sort();
        assert_eq!(joined, all);
    }

    #[test]
    fn common_seeds_are_shared_across_points_only() {
        let common = |point, run| SeedScheme::Common.seed(9, Unit { point, run });
        assert_eq!(common(0, 3), common(5, 3));
        assert_ne!(common(0, 3), common(0, 4));
        assert_ne!(
            common(0, 3),
            SeedScheme::Common.seed(10, Unit { point: 0, run: 3 })
        );
        // Not any point's own seed either, and the default scheme is the per-point one.
        for point in 0..8 {
            assert_ne!(common(point, 3), unit_seed(9, Unit { point, run: 3 }));
            let u = Unit { point, run: 3 };
            assert_eq!(SeedScheme::default().seed(9, u), unit_seed(9, u));
        }
    }

    #[test]
    fn unit_seeds_are_distinct_and_pure() {
        let a = unit_seed(1, Unit { point: 0, run: 1 });
        assert_eq!(a, unit_seed(1, Unit { point: 0, run: 1 }));
        assert_ne!(a, unit_seed(1, Unit { point: 1, run: 0 }));
        assert_ne!(a, unit_seed(2, Unit { point: 0, run: 1 }));
    }

    #[test]
    fn execute_passes_every_result_and_stops_at_the_first_error() {
        let units = all_units(2, 10);
        let mut got: Collector<usize> = Collector::default();
        execute::<_, SimError, _>(&units, 2, |u| Ok(u.point * 100 + u.run), &mut [&mut got])
            .unwrap();
        let want: Vec<usize> = units.iter().map(|u| u.point * 100 + u.run).collect();
        assert_eq!(got.into_sorted(), want);

        let err = execute::<usize, SimError, _>(
            &units,
            2,
            |u| {
                if u.run == 3 {
                    Err(SimError::Pool("boom".into()))
                } else {
                    Ok(0)
                }
            },
            &mut [],
        )
        .unwrap_err();
        assert!(err.to_string().contains("boom"), "{err}");
        assert!(matches!(
            execute::<usize, SimError, _>(&units, MAX_THREADS + 1, |_| Ok(0), &mut []),
            Err(SimError::Threads(_))
        ));
    }
}
