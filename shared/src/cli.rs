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
    /// The job ran, but its record is incomplete (a run log that could not be written,
    /// ticks missing from it): exit code [`EXIT_RECORD_INCOMPLETE`].
    #[error("{0}")]
    RecordIncomplete(String),
}

/// The exit code of a job whose record is incomplete (a logger that could not write the
/// run log; a `bench run` whose log misses ticks), distinct from a failure (1) and bad
/// input (2).
pub const EXIT_RECORD_INCOMPLETE: i32 = 3;

impl CliError {
    /// The process exit code for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::BadInput(_) => 2,
            CliError::Failed(_) => 1,
            CliError::RecordIncomplete(_) => EXIT_RECORD_INCOMPLETE,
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

/// Runs one role's command line inside another binary (`bench plant ARGS…` as the
/// `plant` binary would run `plant ARGS…`): `args` parsed by `C` under the name `name`
/// (help and version go to stdout with success; a usage error is bad input, exit 2, in
/// clap's own words), then `run`; the role's exit 2 stays bad input, anything else is a
/// failure. The one dispatch for every role `bench` re-enters itself as.
pub fn run_role<C: clap::Parser>(
    name: &str,
    args: Vec<String>,
    run: impl FnOnce(C) -> Result<(), CliError>,
) -> Result<(), CliError> {
    let cli = match C::try_parse_from(std::iter::once(name.to_string()).chain(args)) {
        Ok(c) => c,
        Err(e) if !e.use_stderr() => {
            let _ = e.print();
            return Ok(());
        }
        Err(e) => {
            let text = e.to_string();
            let text = text.strip_prefix("error: ").unwrap_or(&text);
            return Err(CliError::BadInput(text.trim_end().to_string()));
        }
    };
    run(cli).map_err(|e| match e.exit_code() {
        2 => CliError::BadInput(e.to_string()),
        _ => CliError::Failed(e.to_string()),
    })
}

impl From<ConfigError> for CliError {
    fn from(e: ConfigError) -> Self {
        CliError::BadInput(e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, clap::Parser)]
    struct Role {
        #[arg(long)]
        fail: Option<i32>,
    }

    fn role(r: Role) -> Result<(), CliError> {
        match r.fail {
            Some(2) => Err(CliError::BadInput("bad".into())),
            Some(_) => Err(CliError::Failed("failed".into())),
            None => Ok(()),
        }
    }

    /// Catches a role whose arguments are not handed over, a usage error or a role's
    /// bad input that does not exit 2, a role's failure that does, and `--help` taken
    /// as an error.
    #[test]
    fn a_role_runs_with_its_own_command_line_and_exit_codes() {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        assert!(run_role("role", s(&[]), role).is_ok());
        let code = |v: &[&str]| run_role("role", s(v), role).map_err(|e| e.exit_code());
        assert_eq!(code(&["--fail", "2"]), Err(2));
        assert_eq!(code(&["--fail", "1"]), Err(1));
        assert_eq!(code(&["--no-such-flag"]), Err(2));
        assert_eq!(code(&["--help"]), Ok(()));
        let e = run_role("role", s(&["--bogus"]), role)
            .unwrap_err()
            .to_string();
        assert!(e.contains("--bogus") && !e.starts_with("error:"), "{e}");
    }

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
