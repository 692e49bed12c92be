//! The one error type of the interfaces.

/// Errors raised by models, updaters, planners and the MDH-BMDP construction.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A user-facing parameter is outside its allowed range.
    #[error("invalid {field} = {value}: {reason}")]
    InvalidParameter {
        /// Name of the parameter, as in the config files (e.g. `prior`, `particles`).
        field: String,
        /// The offending value, formatted.
        value: String,
        /// What is allowed.
        reason: String,
    },
    /// A belief update failed in a way the filter could not recover from (e.g. a covariance that
    /// stays non-positive-definite after the bounded jitter retries).
    #[error("filter failure{}: {message}", hypothesis.map(|h| format!(" in hypothesis {h}")).unwrap_or_default())]
    Filter {
        /// The hypothesis whose updater failed, when known.
        hypothesis: Option<usize>,
        /// What went wrong.
        message: String,
    },
    /// A generative model could not produce a result (e.g. a state outside its domain).
    #[error("model error: {0}")]
    Model(String),
    /// A planner failed (e.g. no action available).
    #[error("planner error: {0}")]
    Planner(String),
}

impl Error {
    /// Shorthand for [`Error::InvalidParameter`].
    pub fn invalid(
        field: impl Into<String>,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        Self::InvalidParameter {
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// Shorthand for [`Error::Filter`] without a hypothesis index.
    pub fn filter(message: impl Into<String>) -> Self {
        Self::Filter {
            hypothesis: None,
            message: message.into(),
        }
    }

    /// Attaches a hypothesis index to a filter error (other errors are returned unchanged).
    pub fn in_hypothesis(self, index: usize) -> Self {
        match self {
            Self::Filter { message, .. } => Self::Filter {
                hypothesis: Some(index),
                message,
            },
            other => other,
        }
    }
}

impl From<mdh_reward::RewardError> for Error {
    fn from(e: mdh_reward::RewardError) -> Self {
        match e {
            mdh_reward::RewardError::InvalidParameter {
                field,
                value,
                reason,
            } => Self::invalid(field, value, reason),
            mdh_reward::RewardError::InvalidDistribution(msg) => Self::invalid("prior", "", msg),
        }
    }
}

/// Result alias for this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
