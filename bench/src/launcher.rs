//! `bench run`: the HIL run. Starts the logger, the controller and the plant as separate
//! OS processes on a fresh iceoryx2 instance, waits for the run, stops them cleanly
//! (SIGINT, then SIGKILL after a grace period) and reaps every child, so no zombie keeps
//! its PID (iceoryx2 would not see a zombie as dead).
//!
//! The children are this same executable re-entered through the `plant`, `controller`
//! and `logger` subcommands, which run exactly the code of the `plant` and `controller`
//! binaries: one build, no search for sibling binaries.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A started child process with its role.
pub struct Proc {
    /// `plant`, `controller`, `logger`.
    pub role: &'static str,
    child: Child,
}

impl Proc {
    /// Spawns `bench <role> <args>`; stdout goes to `out/<role>.out`, stderr is inherited
    /// for the plant (progress line) and goes to `out/<role>.err` for the others.
    pub fn spawn(role: &'static str, args: &[String], out: &Path) -> std::io::Result<Self> {
        let exe = std::env::current_exe()?;
        let stdout = std::fs::File::create(out.join(format!("{role}.out")))?;
        let stderr: Stdio = if role == "plant" {
            Stdio::inherit()
        } else {
            std::fs::File::create(out.join(format!("{role}.err")))?.into()
        };
        let child = Command::new(exe)
            .arg(role)
            .args(args)
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(stderr)
            .spawn()?;
        Ok(Self { role, child })
    }

    /// The OS process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Waits up to `timeout` for the child to exit; `Some(code)` if it did.
    pub fn wait_for(&mut self, timeout: Duration) -> Option<i32> {
        let end = Instant::now() + timeout;
        loop {
            match self.child.try_wait() {
                Ok(Some(status)) => return Some(status.code().unwrap_or(-1)),
                Ok(None) if Instant::now() < end => std::thread::sleep(Duration::from_millis(10)),
                _ => return None,
            }
        }
    }

    /// Sends a signal.
    pub fn signal(&self, sig: i32) {
        // SAFETY: kill with a child's pid and a valid signal number.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, sig);
        }
    }

    /// Stops the child: wait `grace`, then SIGINT, then SIGKILL; always reaps it.
    /// Returns the exit code (−1 if killed by a signal).
    pub fn stop(&mut self, grace: Duration) -> i32 {
        if let Some(c) = self.wait_for(grace) {
            return c;
        }
        self.signal(libc::SIGINT);
        if let Some(c) = self.wait_for(Duration::from_secs(2)) {
            return c;
        }
        let _ = self.child.kill();
        self.child
            .wait()
            .map(|s| s.code().unwrap_or(-1))
            .unwrap_or(-1)
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        // Never leave a child behind, even on an early error.
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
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

/// The run's output files.
pub fn log_path(out: &Path) -> PathBuf {
    out.join("run.dplog")
}
