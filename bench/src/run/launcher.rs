//! Spawning, stopping and reaping the processes of a run.
//!
//! The children are this same executable re-entered through the `plant`, `controller`
//! and `logger` subcommands, which run exactly the code of the `plant` and `controller`
//! binaries: one build, no search for sibling binaries. Every child is reaped (waitpid),
//! so no zombie keeps its PID: iceoryx2 would not see a zombie as dead and would never
//! clean up its resources. Each child is asked to receive SIGTERM when the launcher
//! dies (`PR_SET_PDEATHSIG`), so a killed `bench run` leaves no process behind.

use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// How a child ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Exit {
    /// It exited with this code.
    Code(i32),
    /// It was killed by this signal.
    Signal(i32),
}

impl Exit {
    fn of(s: ExitStatus) -> Self {
        match (s.code(), s.signal()) {
            (Some(c), _) => Exit::Code(c),
            (None, Some(sig)) => Exit::Signal(sig),
            (None, None) => Exit::Code(-1),
        }
    }

    /// True for exit code 0.
    pub fn success(self) -> bool {
        self == Exit::Code(0)
    }

    /// The exit code, −1 for a signal (the old convention of [`Proc::stop`]).
    pub fn code(self) -> i32 {
        match self {
            Exit::Code(c) => c,
            Exit::Signal(_) => -1,
        }
    }
}

impl std::fmt::Display for Exit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Exit::Code(c) => write!(f, "exit code {c}"),
            Exit::Signal(s) => write!(f, "signal {} ({})", s, signal_name(*s)),
        }
    }
}

/// The usual name of a signal number (`SIGKILL`), or `signal N`.
pub fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGHUP => "SIGHUP",
        libc::SIGINT => "SIGINT",
        libc::SIGQUIT => "SIGQUIT",
        libc::SIGILL => "SIGILL",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        libc::SIGKILL => "SIGKILL",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGPIPE => "SIGPIPE",
        libc::SIGTERM => "SIGTERM",
        _ => "another signal",
    }
}

/// Where a child's stderr goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stderr {
    /// The launcher's own stderr (the plant's progress line).
    Inherit,
    /// `out/<role>.err` (`<role>.<n>.err` for restart n).
    File,
}

/// A started child process with its role.
pub struct Proc {
    /// `plant`, `controller`, `logger`, …
    pub role: &'static str,
    child: Child,
    exit: Option<Exit>,
}

/// The file name of a role's output for a start: `controller.err`, then
/// `controller.1.err` for the first restart.
pub fn output_name(role: &str, attempt: u32, ext: &str) -> String {
    if attempt == 0 {
        format!("{role}.{ext}")
    } else {
        format!("{role}.{attempt}.{ext}")
    }
}

impl Proc {
    /// Spawns `bench <role> <args>`; stdout goes to `out/<role>.out`, stderr is inherited
    /// for the plant (progress line) and goes to `out/<role>.err` for the others.
    pub fn spawn(role: &'static str, args: &[String], out: &Path) -> std::io::Result<Self> {
        let stderr = if role == "plant" {
            Stderr::Inherit
        } else {
            Stderr::File
        };
        Self::spawn_with(role, args, out, stderr, 0, None)
    }

    /// Spawns `bench <role> <args>` for start number `attempt` (0 first, then restarts),
    /// with stdout in `out/<role>[.<attempt>].out` and stderr as `stderr` says. With
    /// `heartbeat`, the child inherits that descriptor (its close-on-exec flag cleared
    /// in the child only) and finds its number in [`shared::heartbeat::ENV`].
    pub fn spawn_with(
        role: &'static str,
        args: &[String],
        out: &Path,
        stderr: Stderr,
        attempt: u32,
        heartbeat: Option<i32>,
    ) -> std::io::Result<Self> {
        let exe = std::env::current_exe()?;
        let stdout = std::fs::File::create(out.join(output_name(role, attempt, "out")))?;
        let stderr: Stdio = match stderr {
            Stderr::Inherit => Stdio::inherit(),
            Stderr::File => {
                std::fs::File::create(out.join(output_name(role, attempt, "err")))?.into()
            }
        };
        let mut cmd = Command::new(exe);
        cmd.arg(role)
            .args(args)
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(stderr);
        if let Some(fd) = heartbeat {
            cmd.env(shared::heartbeat::ENV, fd.to_string());
        } else {
            cmd.env_remove(shared::heartbeat::ENV);
        }
        // SAFETY: prctl and fcntl are async-signal-safe and touch only the child's own
        // state (its copy of the heartbeat descriptor).
        unsafe {
            cmd.pre_exec(move || {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                if let Some(fd) = heartbeat {
                    if libc::fcntl(fd, libc::F_SETFD, 0) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                }
                Ok(())
            });
        }
        let child = cmd.spawn()?;
        Ok(Self {
            role,
            child,
            exit: None,
        })
    }

    /// The OS process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// How the child ended, if it has (reaps it; never blocks).
    pub fn try_exit(&mut self) -> Option<Exit> {
        if self.exit.is_none() {
            if let Ok(Some(s)) = self.child.try_wait() {
                self.exit = Some(Exit::of(s));
            }
        }
        self.exit
    }

    /// Waits up to `timeout` for the child to end.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<Exit> {
        let end = Instant::now() + timeout;
        loop {
            if let Some(e) = self.try_exit() {
                return Some(e);
            }
            if Instant::now() >= end {
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Waits up to `timeout` for the child to exit; `Some(code)` if it did (−1 for a
    /// signal).
    pub fn wait_for(&mut self, timeout: Duration) -> Option<i32> {
        self.wait_exit(timeout).map(Exit::code)
    }

    /// Sends a signal (nothing once the child is reaped: its PID may be reused).
    pub fn signal(&mut self, sig: i32) {
        if self.try_exit().is_some() {
            return;
        }
        // SAFETY: kill with a live (unreaped) child's pid and a valid signal number.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, sig);
        }
    }

    /// Stops the child: wait `grace`, then SIGINT, then SIGKILL; always reaps it.
    pub fn stop_exit(&mut self, grace: Duration) -> Exit {
        if let Some(e) = self.wait_exit(grace) {
            return e;
        }
        self.signal(libc::SIGINT);
        if let Some(e) = self.wait_exit(Duration::from_secs(2)) {
            return e;
        }
        let _ = self.child.kill();
        let e = self.child.wait().map(Exit::of).unwrap_or(Exit::Code(-1));
        self.exit = Some(e);
        e
    }

    /// [`Proc::stop_exit`] as an exit code (−1 if killed by a signal).
    pub fn stop(&mut self, grace: Duration) -> i32 {
        self.stop_exit(grace).code()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        // Never leave a child behind, even on an early error.
        if self.try_exit().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Waits until `path` exists (or `timeout` passes).
pub fn wait_for_file(path: &Path, timeout: Duration) -> bool {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if path.exists() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    path.exists()
}

/// A unique instance name for this run.
pub fn unique_instance(prefix: &str) -> String {
    format!(
        "{prefix}-{}-{}",
        std::process::id(),
        shared::clock::monotonic_ns() % 1_000_000_007
    )
}

/// The run's log file.
pub fn log_path(out: &Path) -> PathBuf {
    out.join("run.dplog")
}
