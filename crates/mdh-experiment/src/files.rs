//! Files written whole and read safely: [`write_atomic`] (a reader never sees half a file) and
//! [`check_regular`] (no device, FIFO or folder is opened as a config or runs file).

use crate::error::ExperimentError;
use std::path::{Path, PathBuf};

/// Writes `text` to `path` through a temporary file and a rename, so a reader never sees half a
/// file. The temporary name is per process: shards of a cluster job may write the same file.
pub fn write_atomic(path: &Path, text: &str) -> Result<(), ExperimentError> {
    let tmp = path.with_extension(format!("tmp.{}", std::process::id()));
    std::fs::write(&tmp, text).map_err(|e| ExperimentError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| ExperimentError::io(path, e))
}

/// Writes each `(path, text)` with [`write_atomic`] and returns the paths, in order.
pub fn write_all(files: Vec<(PathBuf, String)>) -> Result<Vec<PathBuf>, ExperimentError> {
    files
        .into_iter()
        .map(|(path, text)| write_atomic(&path, &text).map(|()| path))
        .collect()
}

/// Refuses a path that exists but is not a regular file (a FIFO would block a reader, a device
/// such as `/dev/zero` would be read until memory runs out), naming it.
pub fn check_regular(path: &Path) -> Result<(), ExperimentError> {
    match std::fs::metadata(path) {
        Ok(m) if !m.is_file() => Err(ExperimentError::Mismatch(format!(
            "{} is not a regular file (a folder, a pipe, a device or a link to one): mdh reads \
             and writes only regular files; move it away",
            path.display()
        ))),
        _ => Ok(()),
    }
}
