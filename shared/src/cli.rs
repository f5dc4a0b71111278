//! The command-line failure every binary reports: one line on stderr and an exit code
//! (2 for bad input: arguments, files, a busy instance; 1 for anything else).

use crate::config::ConfigError;

/// A command failure, classified for the exit code.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Bad input: exit code 2.
    #[error("{0}")]
    BadInput(String),
    /// Anything else: exit code 1.
    #[error("{0}")]
    Failed(String),
}

impl CliError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::BadInput(_) => 2,
            CliError::Failed(_) => 1,
        }
    }
}

/// Restores the default action of SIGPIPE, as every Unix filter has it: a binary whose
/// output is piped into `head` then ends quietly when `head` closes the pipe, instead of
/// panicking on the failed write (Rust ignores SIGPIPE by default). Call first in `main`.
pub fn default_sigpipe() {
    // SAFETY: signal() with a valid signal number and SIG_DFL has no preconditions.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

impl From<ConfigError> for CliError {
    fn from(e: ConfigError) -> Self {
        CliError::BadInput(e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_input_exits_2_and_failures_1() {
        assert_eq!(CliError::BadInput("x".into()).exit_code(), 2);
        assert_eq!(CliError::Failed("x".into()).exit_code(), 1);
        let e: CliError = ConfigError::Invalid {
            field: "f".into(),
            reason: "r".into(),
        }
        .into();
        assert_eq!((e.exit_code(), e.to_string()), (2, "f: r".to_string()));
    }
}
