//! The errors of the experiment layer: [`ConfigError`], a config value that is wrong (naming the
//! field), and [`ExperimentError`], anything else a command can fail with.

use std::fmt;
use std::path::{Path, PathBuf};

/// A config value that is wrong, with the field path, the value and what is allowed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("config field `{field}` = {value}: {reason}")]
pub struct ConfigError {
    /// Path of the field, e.g. `planner.tree_queries`.
    pub field: String,
    /// The offending value, as written (or a short description).
    pub value: String,
    /// What is allowed.
    pub reason: String,
}

impl ConfigError {
    /// Builds an error for `field` with `value` and the allowed range `reason`.
    pub fn new(
        field: impl Into<String>,
        value: impl fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        Self {
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// A library error under the config path `prefix`: an invalid parameter `f` becomes the
    /// field `prefix.f`; any other error is reported at `prefix`.
    pub fn from_core(prefix: impl Into<String>, e: mdh_core::Error) -> Self {
        let prefix = prefix.into();
        match e {
            mdh_core::Error::InvalidParameter {
                field,
                value,
                reason,
            } => Self::new(format!("{prefix}.{field}"), value, reason),
            other => Self::new(prefix, "", other.to_string()),
        }
    }
}

/// Errors of the experiment layer.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// A config value is wrong.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A config file is wrong.
    #[error("{}: {source}", path.display())]
    ConfigFile {
        /// The file.
        path: PathBuf,
        /// What is wrong in it.
        #[source]
        source: ConfigError,
    },
    /// A model, filter or planner failed.
    #[error(transparent)]
    Core(#[from] mdh_core::Error),
    /// The loop or the runner failed.
    #[error(transparent)]
    Sim(#[from] mdh_sim::SimError),
    /// One run failed.
    #[error("run {run} of sweep point {point} failed: {source}")]
    Run {
        /// Sweep point.
        point: usize,
        /// Run index.
        run: usize,
        /// What went wrong.
        #[source]
        source: Box<ExperimentError>,
    },
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A results file is malformed.
    #[error("{}, line {line}: {message}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// 1-based line number (0 when unknown).
        line: usize,
        /// The parse error.
        message: String,
    },
    /// Results do not belong to the config, or are incomplete.
    #[error("{0}")]
    Mismatch(String),
    /// Another process is writing the same runs file.
    #[error(
        "{}: another mdh process is writing this file (its lock is held); wait for it to finish \
         or use another output folder or shard",
        .0.display()
    )]
    Locked(PathBuf),
    /// A command-line usage error.
    #[error("{0}")]
    Usage(String),
}

impl ExperimentError {
    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
