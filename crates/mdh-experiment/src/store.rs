//! The runs store of an output folder: `config.json`, `runs.jsonl` or `runs-shard-I-of-N.jsonl`
//! (one JSON line per finished run, flushed after each), reading them back with torn-line repair,
//! checking them against a spec, and the per-file writer lock.

use crate::error::ExperimentError;
use crate::files::check_regular;
use crate::record::RunRecord;
use crate::spec::{Spec, check_record};
use mdh_sim::{RunObserver, Shard, Unit};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The name of the resolved config in an output folder.
pub const CONFIG_FILE: &str = "config.json";

/// The runs file of a shard: `runs.jsonl` for the whole experiment, else
/// `runs-shard-I-of-N.jsonl`.
pub fn shard_file_name(shard: Shard) -> String {
    if shard.count == 1 {
        "runs.jsonl".into()
    } else {
        format!("runs-shard-{}-of-{}.jsonl", shard.index, shard.count)
    }
}

/// A runs file opened for appending and locked against a second writer (an advisory lock that
/// the operating system releases when the process ends, however it ends).
#[derive(Debug)]
pub struct LockedRuns {
    path: PathBuf,
    file: std::fs::File,
}

impl LockedRuns {
    /// Opens (creating) `path` and takes its exclusive lock, or fails naming the file when another
    /// process holds it.
    pub fn open(path: &Path) -> Result<Self, ExperimentError> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| ExperimentError::io(path, e))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(ExperimentError::Locked(path.to_path_buf()));
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(ExperimentError::io(path, e)),
        }
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Empties the file (for `--fresh`, after every check has passed).
    pub fn truncate(&mut self) -> Result<(), ExperimentError> {
        self.file
            .set_len(0)
            .map_err(|e| ExperimentError::io(&self.path, e))
    }
}

/// Appends one JSON line per run, flushed after every line, so a killed process loses at most the
/// line being written (which the next run drops and redoes).
impl RunObserver<RunRecord, ExperimentError> for LockedRuns {
    fn on_run(&mut self, _: Unit, r: &RunRecord) -> Result<(), ExperimentError> {
        let mut line = serde_json::to_string(r).map_err(|e| ExperimentError::Json {
            path: self.path.clone(),
            line: 0,
            message: e.to_string(),
        })?;
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .and_then(|()| self.file.flush())
            .map_err(|e| ExperimentError::io(&self.path, e))
    }
}

/// The start of every line `runs.jsonl` holds (the first field of a serialised [`RunRecord`]): a
/// last line that is a prefix of a record starts with (a prefix of) it.
const RECORD_START: &[u8] = b"{\"config_hash\":\"";

/// What [`scan_runs`] found in a runs file.
#[derive(Debug, Clone, Default)]
pub struct RunsScan {
    /// The records, each with its 1-based line number.
    pub records: Vec<(RunRecord, usize)>,
    /// A torn last line (a write cut by a killed process), not counted: its line number and
    /// length in bytes.
    pub torn: Option<(usize, usize)>,
    /// The last record is complete but lacks its newline.
    pub unterminated: bool,
    /// The length of the file up to the end of its last complete record.
    kept_bytes: u64,
}

impl RunsScan {
    /// A message saying what happened to the torn last line, if there was one.
    pub fn torn_message(&self, path: &Path, repaired: bool) -> Option<String> {
        self.torn.map(|(line, bytes)| {
            format!(
                "{}, line {line}: a torn last line of {bytes} bytes (a run cut while being \
                 written) {}",
                path.display(),
                if repaired {
                    "was dropped; its run is redone"
                } else {
                    "is not counted; `run` redoes it"
                }
            )
        })
    }

    /// Makes the file at `path` (the one scanned) end in a complete line, so that appending
    /// starts a new record: cuts the torn last line, or terminates a last record that lacks its
    /// newline. Does nothing to a file that already does.
    pub fn repair(&self, path: &Path) -> Result<(), ExperimentError> {
        let io = |e| ExperimentError::io(path, e);
        if self.torn.is_some() {
            let f = std::fs::OpenOptions::new()
                .write(true)
                .open(path)
                .map_err(io)?;
            f.set_len(self.kept_bytes).map_err(io)?;
        } else if self.unterminated {
            let mut f = std::fs::OpenOptions::new()
                .append(true)
                .open(path)
                .map_err(io)?;
            f.write_all(b"\n").map_err(io)?;
        }
        Ok(())
    }
}

/// Reads a JSONL file of run records without changing it. A last line without its newline that
/// does not parse but is the beginning of a record (a write torn by a killed process) is reported
/// in [`RunsScan::torn`] ([`RunsScan::repair`] cuts it); any other unparsable line, including a
/// last line that is not the beginning of a record, is an error naming the file and line. A path
/// that is not a regular file is refused.
pub fn scan_runs(path: &Path) -> Result<RunsScan, ExperimentError> {
    check_regular(path)?;
    let bytes = std::fs::read(path).map_err(|e| ExperimentError::io(path, e))?;
    let mut scan = RunsScan::default();
    let mut good_end = 0usize;
    let mut start = 0usize;
    let mut line_no = 0usize;
    while start < bytes.len() {
        line_no += 1;
        let (end, complete) = match bytes[start..].iter().position(|b| *b == b'\n') {
            Some(i) => (start + i, true),
            None => (bytes.len(), false),
        };
        let text = &bytes[start..end];
        if text.iter().all(u8::is_ascii_whitespace) {
            start = end + 1;
            if complete {
                good_end = start;
            }
            continue;
        }
        match serde_json::from_slice::<RunRecord>(text) {
            Ok(r) => {
                scan.records.push((r, line_no));
                // A complete record missing only its newline is kept; repair terminates it.
                scan.unterminated = !complete;
                good_end = if complete { end + 1 } else { bytes.len() };
            }
            Err(_) if !complete && is_record_prefix(text) => {
                scan.torn = Some((line_no, bytes.len() - good_end));
                break;
            }
            Err(e) => {
                let message = if complete {
                    e.to_string()
                } else {
                    format!(
                        "the file does not end in a run record: its last {} bytes are neither a \
                         record nor the beginning of one (not a torn write), so nothing was cut; \
                         fix or move the file ({e})",
                        bytes.len() - start
                    )
                };
                return Err(ExperimentError::Json {
                    path: path.to_path_buf(),
                    line: line_no,
                    message,
                });
            }
        }
        start = end + 1;
    }
    scan.kept_bytes = good_end as u64;
    Ok(scan)
}

/// Whether `text` can be the beginning of a serialised [`RunRecord`] cut by a killed process.
fn is_record_prefix(text: &[u8]) -> bool {
    let n = text.len().min(RECORD_START.len());
    text[..n] == RECORD_START[..n]
}

/// The records of a runs file ([`scan_runs`] without the line numbers and the torn-line note),
/// and with `repair`, the file made to end in a complete line ([`RunsScan::repair`]).
pub fn read_runs(path: &Path, repair: bool) -> Result<Vec<RunRecord>, ExperimentError> {
    let scan = scan_runs(path)?;
    if repair {
        scan.repair(path)?;
    }
    Ok(scan.records.into_iter().map(|(r, _)| r).collect())
}

/// Every `runs*.jsonl` file of a folder (sorted by name).
pub fn run_files(folder: &Path) -> Result<Vec<PathBuf>, ExperimentError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(folder)
        .map_err(|e| ExperimentError::io(folder, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("runs") && n.ends_with(".jsonl"))
        })
        .collect();
    files.sort();
    Ok(files)
}

/// The config hashes found in a folder's runs files (without repairing anything), with a file
/// that holds each.
pub fn hashes_in(folder: &Path) -> Result<BTreeMap<String, PathBuf>, ExperimentError> {
    let mut out = BTreeMap::new();
    for f in run_files(folder)? {
        for r in read_runs(&f, false)? {
            out.entry(r.config_hash).or_insert_with(|| f.clone());
        }
    }
    Ok(out)
}

/// A record read from a runs file, with where it came from (for messages).
#[derive(Debug, Clone)]
pub struct Located {
    /// The record.
    pub record: RunRecord,
    /// The file it was read from.
    pub file: PathBuf,
    /// Its 1-based line in the file (0 for a record not read from a file).
    pub line: usize,
}

impl Located {
    fn place(&self) -> String {
        if self.line == 0 {
            self.file.display().to_string()
        } else {
            format!("{}, line {}", self.file.display(), self.line)
        }
    }
}

/// Checks records (each with where it came from) against the spec (hash, then content: see
/// [`check_record`]) and drops duplicate units, keeping the first; a duplicate with different
/// content is an error naming both places. Every run is kept whatever its run index: runs beyond
/// the config's count belong to a larger experiment of the same config (the hash ignores `runs`)
/// and are never dropped; [`counted`] picks the ones a summary counts.
pub fn dedupe_checked(
    spec: &Spec,
    records: Vec<Located>,
) -> Result<Vec<RunRecord>, ExperimentError> {
    let mut seen: BTreeMap<Unit, Located> = BTreeMap::new();
    for l in records {
        let r = &l.record;
        if r.config_hash != spec.hash {
            return Err(ExperimentError::Mismatch(format!(
                "{}: run (point {}, run {}) has config hash {} but the config's is {}: the folder \
                 holds runs of a different config (use another output folder)",
                l.place(),
                r.point,
                r.run,
                r.config_hash,
                spec.hash
            )));
        }
        match seen.get(&r.unit()) {
            Some(prev) if !same_run(&prev.record, r) => {
                return Err(ExperimentError::Mismatch(format!(
                    "run (point {}, run {}) appears twice with different results: in {} and in {}",
                    r.point,
                    r.run,
                    prev.place(),
                    l.place()
                )));
            }
            Some(_) => {}
            None => {
                if let Err(why) = check_record(spec, r) {
                    return Err(ExperimentError::Mismatch(format!(
                        "{}: run (point {}, run {}) cannot belong to this config: {why}; nothing \
                         was rewritten (fix or remove the line)",
                        l.place(),
                        r.point,
                        r.run
                    )));
                }
                seen.insert(r.unit(), l);
            }
        }
    }
    Ok(seen.into_values().map(|l| l.record).collect())
}

/// Whether two records of one unit hold the same run: equal but for the timings, and but for the
/// action counts when one of them predates them (an empty map).
fn same_run(a: &RunRecord, b: &RunRecord) -> bool {
    let (mut a, mut b) = (a.without_timings(), b.without_timings());
    if a.action_counts.is_empty() || b.action_counts.is_empty() {
        a.action_counts.clear();
        b.action_counts.clear();
    }
    a == b
}

/// The runs a summary of `spec` counts: those with `run < runs`.
pub fn counted(spec: &Spec, records: Vec<RunRecord>) -> Vec<RunRecord> {
    records
        .into_iter()
        .filter(|r| r.run < spec.runs())
        .collect()
}

/// Every valid run of a folder's runs files, checked against `spec` and deduplicated (whatever
/// their run index), and a note per runs file that ends in a torn line.
pub fn read_folder_all(
    folder: &Path,
    spec: &Spec,
) -> Result<(Vec<RunRecord>, Vec<String>), ExperimentError> {
    let mut all = Vec::new();
    let mut notes = Vec::new();
    for f in run_files(folder)? {
        let scan = scan_runs(&f)?;
        notes.extend(scan.torn_message(&f, false));
        all.extend(scan.records.into_iter().map(|(record, line)| Located {
            record,
            file: f.clone(),
            line,
        }));
    }
    Ok((dedupe_checked(spec, all)?, notes))
}

/// The runs of a folder that a summary of `spec` counts ([`read_folder_all`], then
/// [`counted`]).
pub fn read_folder_runs(folder: &Path, spec: &Spec) -> Result<Vec<RunRecord>, ExperimentError> {
    Ok(counted(spec, read_folder_all(folder, spec)?.0))
}

/// The units of `spec` missing from `records`.
pub fn missing_units(spec: &Spec, records: &[RunRecord]) -> Vec<Unit> {
    let have: std::collections::BTreeSet<Unit> = records.iter().map(RunRecord::unit).collect();
    spec.units()
        .into_iter()
        .filter(|u| !have.contains(u))
        .collect()
}

/// `(point P, run R), ...` for up to ten units.
pub fn list_units(units: &[Unit]) -> String {
    let mut s: Vec<String> = units
        .iter()
        .take(10)
        .map(|u| format!("(point {}, run {})", u.point, u.run))
        .collect();
    if units.len() > 10 {
        s.push(format!("... ({} more)", units.len() - 10));
    }
    s.join(", ")
}
