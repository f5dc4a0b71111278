//! The files a `bench run` writes into its output folder, and removing an earlier run's
//! before a new one starts.
//!
//! A reused `--out` folder would otherwise mix two runs: a stale `run.1.dplog` from a
//! longer run whose logger was restarted is joined to the new log as its next segment,
//! a stale `controller.1.err` looks like a restart, a stale `truth.csv` turns a plain
//! run into a bridge run in the report. [`clear_previous`] removes exactly the set of
//! names a run itself writes ([`is_run_output`]) and nothing else.

use std::path::{Path, PathBuf};

use super::plan::Role;

/// Every role whose output files (`<role>.out`, `<role>.err`, `<role>.<n>.…`) a run
/// writes.
const ROLES: [Role; 5] = [
    Role::Logger,
    Role::Controller,
    Role::Plant,
    Role::Vessel,
    Role::SensorBridge,
];

/// Files with a fixed name that a run (launcher, children, report) writes.
fn fixed_names() -> Vec<String> {
    let mut v: Vec<String> = [
        crate::report::LOG_FILE,
        "header.json",
        "realtime.json",
        "rt-plant.json",
        "rt-controller.json",
        crate::recorder::events::RECORD_FILE,
        crate::analysis::truth::TRUTH_FILE,
        crate::report::BRIDGE_FILE,
        "report.json",
        "latency.hlog",
        "latency.svg",
        "path.svg",
        "actuators.svg",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    v.extend(
        crate::analysis::LATENCY_NAMES
            .iter()
            .map(|n| format!("{n}.hgrm")),
    );
    v
}

/// `<prefix>.<digits>.<ext>` (a numbered segment or restart output).
fn is_numbered(name: &str, prefix: &str, ext: &str) -> bool {
    name.strip_prefix(prefix)
        .and_then(|r| r.strip_prefix('.'))
        .and_then(|r| r.strip_suffix(ext))
        .and_then(|r| r.strip_suffix('.'))
        .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
}

/// True for a file name a run writes into its output folder: the run log and its
/// segments (`run.dplog`, `run.1.dplog`, …), the launcher's and children's files, the
/// children's `<role>[.<n>].out` / `.err`, and the report's files.
pub fn is_run_output(name: &str) -> bool {
    if fixed_names().iter().any(|f| f == name) {
        return true;
    }
    if is_numbered(name, "run", "dplog") {
        return true;
    }
    ROLES.iter().any(|r| {
        let role = r.name();
        ["out", "err"]
            .iter()
            .any(|ext| name == format!("{role}.{ext}") || is_numbered(name, role, ext))
    })
}

/// Removes every file of an earlier run from `out` ([`is_run_output`]; regular files
/// and links only, never a folder or any other name) and returns the paths removed. A
/// missing folder has nothing to remove.
pub fn clear_previous(out: &Path) -> std::io::Result<Vec<PathBuf>> {
    let entries = match std::fs::read_dir(out) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e),
    };
    let mut removed = Vec::new();
    for entry in entries {
        let entry = entry?;
        let Some(name) = entry.file_name().to_str().map(str::to_string) else {
            continue;
        };
        if !is_run_output(&name) || entry.file_type()?.is_dir() {
            continue;
        }
        let p = entry.path();
        match std::fs::remove_file(&p) {
            Ok(()) => removed.push(p),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
    }
    removed.sort();
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a run output the clean-up misses (a later segment, a restart's output, a
    /// report file) and, worse, a user's file it removes because its name is close.
    #[test]
    fn the_run_outputs_and_only_those_are_removed() {
        for n in [
            "run.dplog",
            "run.1.dplog",
            "run.12.dplog",
            "controller.err",
            "controller.3.err",
            "logger.out",
            "sensor-bridge.2.out",
            "vessel.err",
            "faults.jsonl",
            "core.hgrm",
            "wait_overshoot.hgrm",
            "report.json",
            "path.svg",
            "truth.csv",
            "bridge.json",
            "header.json",
        ] {
            assert!(is_run_output(n), "{n}");
        }
        for n in [
            "notes.txt",
            "run.dplog.bak",
            "run.x.dplog",
            "run..dplog",
            "old-run.dplog",
            "controller.err.txt",
            "controller.a.err",
            "my.svg",
            "report.json~",
            "run",
        ] {
            assert!(!is_run_output(n), "{n}");
        }
        let dir = std::env::temp_dir().join(format!("outputs-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("run.2.dplog")).unwrap();
        for n in ["run.dplog", "run.1.dplog", "controller.1.err", "notes.txt"] {
            std::fs::write(dir.join(n), "x").unwrap();
        }
        let removed = clear_previous(&dir).unwrap();
        assert_eq!(removed.len(), 3, "{removed:?}");
        assert!(dir.join("notes.txt").exists());
        assert!(
            dir.join("run.2.dplog").is_dir(),
            "a folder is never removed"
        );
        assert!(clear_previous(&dir.join("missing")).unwrap().is_empty());
        std::fs::remove_dir_all(&dir).ok();
    }
}
