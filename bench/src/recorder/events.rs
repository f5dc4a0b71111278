//! The supervisor record: `faults.jsonl` in a run's output folder, one
//! [`SupervisorEvent`] per line (JSON), each start, end, crash, hang and restart of a
//! process as the supervisor saw it, times on CLOCK_MONOTONIC like the samples'. The
//! supervisor (`run::supervisor`) writes it; the analysis and the report read it. It is
//! part of the run's record, so its format lives with the recorder's.

use std::path::Path;

/// The supervisor record's file name in the output folder.
pub const RECORD_FILE: &str = "faults.jsonl";

/// What happened to a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// Started (first start or restart).
    Started,
    /// Ended cleanly (exit code 0).
    Ended,
    /// Ended before the run by a signal or a non-zero exit code.
    Crashed,
    /// Crashed and will not be restarted (no policy, or restarts used up).
    GaveUp,
    /// No progress (heartbeat) for the hang limit; `stalled_ms` so far.
    Hung,
    /// Progress again after a hang; `stalled_ms` is the stall's length.
    Resumed,
    /// An operator's stop signal reached `bench run` (role `operator`).
    Stopped,
}

/// One line of the supervisor record.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SupervisorEvent {
    /// CLOCK_MONOTONIC (ns).
    pub t_ns: u64,
    /// `plant`, `controller`, `logger`, …
    pub role: String,
    /// What happened.
    pub event: EventKind,
    /// Start number (0 first, n for restart n).
    pub attempt: u32,
    /// The OS process id.
    #[serde(default)]
    pub pid: Option<u32>,
    /// How it ended (`signal 9 (SIGKILL)`, `exit code 1`).
    #[serde(default)]
    pub exit: Option<String>,
    /// The back-off waited before this restart (ms).
    #[serde(default)]
    pub backoff_ms: Option<u64>,
    /// `hung`: ms without progress when declared; `resumed`: the stall's length (ms).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stalled_ms: Option<u64>,
}

/// Reads a supervisor record (missing file: empty; unreadable lines are skipped and
/// counted in the second value).
pub fn read_record(path: &Path) -> (Vec<SupervisorEvent>, usize) {
    let Ok(text) = std::fs::read_to_string(path) else {
        return (Vec::new(), 0);
    };
    let mut bad = 0;
    let events = text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .filter_map(|l| match serde_json::from_str(l) {
            Ok(e) => Some(e),
            Err(_) => {
                bad += 1;
                None
            }
        })
        .collect();
    (events, bad)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a record line that the report could not read back (a renamed field or
    /// kind would silently drop every fault from the report).
    #[test]
    fn the_record_reads_back_and_skips_garbage() {
        let dir = std::env::temp_dir().join(format!("sup-rec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(RECORD_FILE);
        let e = SupervisorEvent {
            t_ns: 5,
            role: "controller".into(),
            event: EventKind::Crashed,
            attempt: 0,
            pid: Some(7),
            exit: Some("signal 9 (SIGKILL)".into()),
            backoff_ms: None,
            stalled_ms: None,
        };
        let line = serde_json::to_string(&e).unwrap();
        std::fs::write(&p, format!("{line}\nnot json\n\n")).unwrap();
        let (events, bad) = read_record(&p);
        assert_eq!(events, vec![e]);
        assert_eq!(bad, 1);
        assert!(
            line.contains("\"crashed\"") && line.contains("SIGKILL"),
            "{line}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
