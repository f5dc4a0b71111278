//! `bench repeat N -- run …`: the same `bench run` N times, one after the other, and the
//! median with min–max of its timing figures, so that a timing table reproduces (a
//! single run on a shared machine does not).
//!
//! Run i writes into `OUT/run-i` (`--out`, default `out/repeat`; the passed arguments
//! must not hold their own `--out`). A run that fails (exit ≠ 0: a fault, a position
//! alarm) still counts if it wrote `report.json`; its exit code is listed. The summary
//! is printed as a Markdown table (figure, median, min–max, every run's value) and
//! written to `OUT/repeat.json`.

use clap::Args;
use std::path::{Path, PathBuf};
use std::process::Command;

use super::CliError;

/// `bench repeat` arguments.
#[derive(Debug, Args)]
pub struct RepeatArgs {
    /// How many runs (≥ 1).
    #[arg(value_name = "N")]
    pub n: u32,
    /// Where the runs go: `OUT/run-1` … `OUT/run-N`, and `OUT/repeat.json`.
    #[arg(long, default_value = "out/repeat")]
    pub out: PathBuf,
    /// The command to repeat: `run` and its arguments (after `--`).
    #[arg(last = true, required = true, value_name = "run ARGS")]
    pub command: Vec<String>,
}

/// The figures summarised, as JSON pointers into `report.json`, with their names.
pub const FIGURES: &[(&str, &str)] = &[
    ("deadline_misses", "/deadline_misses"),
    ("skipped_periods", "/skipped_periods"),
    ("core_overrun", "/misses_by_cause/core_overrun"),
    ("preempted", "/misses_by_cause/preempted"),
    ("late_wakeup", "/misses_by_cause/late_wakeup"),
    ("ipc", "/misses_by_cause/ipc"),
    ("controller_absent", "/misses_by_cause/controller_absent"),
    ("core p50 µs", "/latency_ns/core/p50"),
    ("core p99 µs", "/latency_ns/core/p99"),
    (
        "state_to_command p50 µs",
        "/latency_ns/state_to_command/p50",
    ),
    (
        "state_to_command p99 µs",
        "/latency_ns/state_to_command/p99",
    ),
    (
        "command_to_plant p50 µs",
        "/latency_ns/command_to_plant/p50",
    ),
    (
        "command_to_plant p99 µs",
        "/latency_ns/command_to_plant/p99",
    ),
    ("wake_lateness p50 µs", "/latency_ns/wake_lateness/p50"),
    ("wake_lateness p99 µs", "/latency_ns/wake_lateness/p99"),
    ("wake_lateness max µs", "/latency_ns/wake_lateness/max"),
];

/// Median (of the middle two for an even count, their mean), min and max; `None` when
/// empty.
pub fn median_min_max(values: &[f64]) -> Option<(f64, f64, f64)> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let med = if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    };
    Some((med, v[0], v[n - 1]))
}

/// One figure over the runs: its values (a latency in µs), `None` where a run lacks it.
pub fn figure(reports: &[serde_json::Value], pointer: &str) -> Vec<Option<f64>> {
    let scale = if pointer.starts_with("/latency_ns/") {
        1e-3
    } else {
        1.0
    };
    reports
        .iter()
        .map(|r| {
            r.pointer(pointer)
                .and_then(|v| v.as_f64())
                .map(|x| x * scale)
        })
        .collect()
}

fn fmt(x: f64) -> String {
    if x.fract() == 0.0 && x.abs() < 1e12 {
        format!("{x:.0}")
    } else {
        format!("{x:.1}")
    }
}

/// The Markdown table of `reports` (one column per run).
pub fn table(reports: &[serde_json::Value]) -> (String, serde_json::Value) {
    let mut s = String::from("| figure | median | min–max | runs |\n|---|---|---|---|\n");
    let mut json = serde_json::Map::new();
    for &(name, ptr) in FIGURES {
        let vals = figure(reports, ptr);
        let present: Vec<f64> = vals.iter().flatten().copied().collect();
        let runs: Vec<String> = vals.iter().map(|v| v.map_or("-".into(), fmt)).collect();
        match median_min_max(&present) {
            Some((m, lo, hi)) => {
                s += &format!(
                    "| {name} | {} | {}–{} | {} |\n",
                    fmt(m),
                    fmt(lo),
                    fmt(hi),
                    runs.join(", ")
                );
                json.insert(
                    name.to_string(),
                    serde_json::json!({"median": m, "min": lo, "max": hi, "runs": vals}),
                );
            }
            None => {
                s += &format!("| {name} | - | - | {} |\n", runs.join(", "));
            }
        }
    }
    (s, serde_json::Value::Object(json))
}

/// Runs `bench repeat`.
pub fn run(a: RepeatArgs) -> Result<(), CliError> {
    if a.n == 0 {
        return Err(CliError::BadInput(
            "N: 0 is outside 1.. (runs to make)".into(),
        ));
    }
    if a.command.first().map(String::as_str) != Some("run") {
        return Err(CliError::BadInput(format!(
            "the command after `--` must be `run …` (got {:?})",
            a.command.first()
        )));
    }
    if a.command
        .iter()
        .any(|x| x == "--out" || x.starts_with("--out="))
    {
        return Err(CliError::BadInput(
            "--out after `--`: give it to `bench repeat` (runs go to OUT/run-i)".into(),
        ));
    }
    let exe = std::env::current_exe()
        .map_err(|e| CliError::Failed(format!("the bench executable: {e}")))?;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| CliError::Failed(format!("{}: {e}", a.out.display())))?;
    let mut reports = Vec::new();
    let mut codes = Vec::new();
    for i in 1..=a.n {
        let dir = a.out.join(format!("run-{i}"));
        eprintln!("bench repeat: run {i}/{} → {}", a.n, dir.display());
        let status = Command::new(&exe)
            .args(&a.command)
            .arg("--out")
            .arg(&dir)
            .status()
            .map_err(|e| CliError::Failed(format!("run {i}: {e}")))?;
        codes.push(status.code().unwrap_or(-1));
        match read_report(&dir) {
            Ok(r) => reports.push(r),
            Err(e) => {
                return Err(CliError::Failed(format!(
                    "run {i} (exit {:?}) left no report: {e}",
                    status.code()
                )))
            }
        }
    }
    let (md, mut json) = table(&reports);
    let warnings: Vec<usize> = reports
        .iter()
        .map(|r| r["warnings"].as_array().map_or(0, Vec::len))
        .collect();
    if let Some(o) = json.as_object_mut() {
        o.insert("exit_codes".into(), serde_json::json!(codes));
        o.insert("warnings_per_run".into(), serde_json::json!(warnings));
        o.insert("command".into(), serde_json::json!(a.command));
    }
    let p = a.out.join("repeat.json");
    let text = serde_json::to_string_pretty(&json).unwrap_or_default();
    std::fs::write(&p, text + "\n")
        .map_err(|e| CliError::Failed(format!("{}: {e}", p.display())))?;
    println!(
        "{} runs of `bench {}` (exit codes {codes:?}; warnings per run {warnings:?}):\n\n{md}",
        a.n,
        a.command.join(" ")
    );
    Ok(())
}

fn read_report(dir: &Path) -> Result<serde_json::Value, String> {
    let p = dir.join("report.json");
    let t = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
    serde_json::from_str(&t).map_err(|e| format!("{}: {e}", p.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a median of an even count taken as one of the middle values, an unsorted
    /// min/max, and NaNs counted.
    #[test]
    fn median_with_min_and_max() {
        assert_eq!(median_min_max(&[5.0, 1.0, 3.0]), Some((3.0, 1.0, 5.0)));
        assert_eq!(
            median_min_max(&[4.0, 1.0, 3.0, 10.0]),
            Some((3.5, 1.0, 10.0))
        );
        assert_eq!(median_min_max(&[f64::NAN, 2.0]), Some((2.0, 2.0, 2.0)));
        assert_eq!(median_min_max(&[]), None);
    }

    /// Catches latencies not converted to µs, counts converted, and a run without a
    /// figure dropped from the per-run list rather than shown as missing.
    #[test]
    fn the_table_reads_each_figure_of_each_run() {
        let r = |m: u64, p50: Option<u64>| serde_json::json!({"deadline_misses": m, "latency_ns": {"core": {"p50": p50}}});
        let reports = [r(10, Some(25_000)), r(2, None), r(7, Some(30_000))];
        assert_eq!(
            figure(&reports, "/latency_ns/core/p50"),
            vec![Some(25.0), None, Some(30.0)]
        );
        let (md, json) = table(&reports);
        assert!(
            md.contains("| deadline_misses | 7 | 2–10 | 10, 2, 7 |"),
            "{md}"
        );
        assert!(
            md.contains("| core p50 µs | 27.5 | 25–30 | 25, -, 30 |"),
            "{md}"
        );
        assert_eq!(json["deadline_misses"]["median"], 7.0);
    }
}
