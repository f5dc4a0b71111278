//! The run report: `bench report DIR` reads `DIR/run.dplog`, analyses it
//! ([`crate::analysis`], pure), writes the report files into `DIR` and prints a summary a
//! person reads at a glance.
//!
//! # Files written into DIR
//!
//! * `report.json`: the [`Report`] (keys documented there and in `docs/timing.md`),
//!   with a `schema_version` ([`SCHEMA_VERSION`]);
//! * `<name>.hgrm` per histogram of [`LATENCY_NAMES`] ([`hgrm`]: HdrHistogram's
//!   percentile text, µs, scaling ratio 1000);
//! * `latency.hlog` ([`hlog`]: V2 interval log, one interval per second that holds
//!   samples, deflate-compressed histograms tagged by name, values in ns);
//! * `latency.svg`, `path.svg`, `actuators.svg` ([`plots`]).
//!
//! The text summary is [`text::render`].

pub mod hgrm;
pub mod hlog;
pub mod plots;
pub mod text;
pub mod throttle;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

pub use crate::analysis::latency::{HIST_MAX_NS, HIST_SIGFIG};
pub use crate::analysis::{
    Budgets, Cause, LatencyStats, LogHealth, Miss, MissCauses, MissFlags, Settings, LATENCY_NAMES,
};
pub use hgrm::hgrm_text;
pub use text::{print_report, render};

use crate::analysis::misses::BudgetsNs;
use crate::analysis::{analyse_run, Analysis, Fault};
use crate::metrics::Quality;
use crate::recorder::{RealtimeSettings, RunLog, RunLogError};

/// The log file inside a run directory.
pub const LOG_FILE: &str = "run.dplog";
/// Version of `report.json`'s layout: bumped when a key changes meaning or goes away.
/// 2: misses per scheduled period, attribution from the timeline, logger losses apart.
/// 3: the `preempted` cause; `ipc` only for a delivery over budget to a running receiver; late receipts recorded; wake lateness from each tick's own due; wait overshoot only for ticks that waited.
pub const SCHEMA_VERSION: u32 = 3;

/// Report failures.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The run log is missing or unreadable (bad input).
    #[error(transparent)]
    Log(#[from] RunLogError),
    /// A setting is out of range (bad input).
    #[error("{0}")]
    Setting(String),
    /// An output file could not be written.
    #[error("{path}: {detail}")]
    Write {
        /// File.
        path: String,
        /// What failed.
        detail: String,
    },
}

impl ReportError {
    /// True when the input (the log or a setting) is at fault rather than the output.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, ReportError::Log(_) | ReportError::Setting(_))
    }
}

fn write_err(path: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Write {
        path: path.display().to_string(),
        detail: e.to_string(),
    }
}

/// What was run, from the header.
#[derive(Debug, Clone, Serialize)]
pub struct RunInfo {
    /// Scenario name (empty if the header holds none).
    pub scenario: String,
    /// Controller name.
    pub controller: String,
    /// `rate`, `realtime` or `lockstep`.
    pub mode: String,
    /// Tick period P (ns).
    pub period_ns: u64,
    /// Deadline offset from each tick's **due time** (ns): the deadline is
    /// `due + deadline_fraction · P`.
    pub deadline_ns: u64,
    /// `deadline_ns / period_ns` (0 in lock-step).
    pub deadline_fraction: f64,
    /// The deadline's definition in words.
    pub deadline: String,
    /// Ticks planned.
    pub steps_planned: u64,
    /// Instance.
    pub instance: String,
    /// Version of the crate that wrote the log.
    pub crate_version: String,
    /// Log creation (unix seconds).
    pub created_unix_s: u64,
}

/// The report. Serialised as `report.json` (`docs/timing.md` lists every key):
/// `schema_version`, `run`, `steps`, `periods_scheduled`, `periods_in_time`,
/// `missed_ticks`, `skipped_periods`, `unknown_periods`, `deadline_misses`,
/// `misses_by_cause.{core_overrun,preempted,late_wakeup,ipc,controller_absent}`,
/// `miss_flags.{plant_wake,controller_wake,state_delivery,core,preemption,command_delivery,plant_wait}`,
/// `budgets.*` (shares), `budgets_ns.*`, `longest_miss_run`, `late_commands_dropped`,
/// `outcome_disagreements`, `latency_ns.<name>.{p50,p90,p99,p999,max,mean,count}` for
/// each of [`LATENCY_NAMES`], `control` (the [`Quality`], `null` without a usable
/// scenario), `log.{records,dropped,seq_gaps,unanswered,logger_lost.{state,command,timing,tick},bad_records,untimed_timings,timings_cut,truncated}`,
/// `faults[].{kind,tick,t_s,detected_after_ticks,recovered_after_ticks,detail}`,
/// `realtime.{pinned,fifo,mlock,busy_poll,pre_spin}.{requested,applied,detail}`, `files`,
/// `warnings`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Where the files went.
    #[serde(skip)]
    pub dir: PathBuf,
    /// What was run.
    pub run: RunInfo,
    /// Plant ticks logged (good records).
    pub steps: u64,
    /// Scheduled periods: 0 to the last logged tick's, plus ticks lost after it.
    pub periods_scheduled: u64,
    /// Periods whose command the plant received by the deadline.
    pub periods_in_time: u64,
    /// Ticks that ran and missed.
    pub missed_ticks: u64,
    /// Periods skipped after a stall (misses).
    pub skipped_periods: u64,
    /// Periods the log cannot tell about (tick lost by the logger, or bad).
    pub unknown_periods: u64,
    /// `missed_ticks + skipped_periods`.
    pub deadline_misses: u64,
    /// Misses per primary cause (sums to `deadline_misses`).
    pub misses_by_cause: MissCauses,
    /// Misses per secondary stage that also overran its share.
    pub miss_flags: MissFlags,
    /// Stage budgets as shares of the deadline offset.
    pub budgets: Budgets,
    /// Stage budgets in ns for this run's deadline offset.
    pub budgets_ns: BudgetsNs,
    /// Longest run of consecutive missed periods.
    pub longest_miss_run: u64,
    /// Late commands received and dropped by the plant.
    pub late_commands_dropped: u64,
    /// Ticks whose recorded outcome disagrees with the strict check.
    pub outcome_disagreements: u64,
    /// Latency figures per histogram (ns).
    pub latency_ns: BTreeMap<String, LatencyStats>,
    /// Station-keeping quality: on the vessel's true states when the run directory holds
    /// a truth file (a bridge run), else on the logged states.
    pub control: Option<Quality>,
    /// What `control` was computed on: `logged states` or `vessel truth (truth.csv)`.
    pub control_source: String,
    /// Logged states left out of `control`: the controller rejected them (counted here,
    /// never as the logger's losses).
    pub control_states_rejected: u64,
    /// A bridge run: the same figures on the states the controller saw (the bridge's).
    pub control_measured: Option<Quality>,
    /// A bridge run: the NMEA link latency (ns), one way, from the vessel's send
    /// (`$PDPTS` stamp, CLOCK_MONOTONIC) to the bridge reader's parse, same host.
    pub nmea_link_ns: Option<LatencyStats>,
    /// A bridge run: the bridge's own summary (line counters, ticks per flag reason,
    /// commands sent), as `sensor-bridge run --stats-out` wrote it.
    pub bridge: Option<serde_json::Value>,
    /// The log's health.
    pub log: LogHealth,
    /// Faults of the run by tick ([`crate::analysis::faults`]): `kind`, `tick`, `t_s`,
    /// `detected_after_ticks`, `recovered_after_ticks`, `detail` (+ `max_excursion_l`,
    /// `end_error_l`, `counts` where they apply).
    pub faults: Vec<Fault>,
    /// The start-up wait for a first valid state, not a fault (`null` if the first state
    /// was accepted): `states_not_valid`, `first_accepted_tick`, `t_s`.
    pub startup: Option<crate::analysis::Startup>,
    /// The operator's stop (SIGINT/SIGTERM to `bench run`), not a fault: `tick`, `t_s`
    /// (`null`: the run was not stopped).
    pub stopped: Option<crate::analysis::faults::Stop>,
    /// Alarms as a DP console lists them ([`crate::analysis::alarms`]): `alarm`, `tick`,
    /// `t_s`, `cleared_tick`, `detail`.
    pub alarms: Vec<crate::analysis::alarms::Alarm>,
    /// Real-time settings (as applied, else as requested in the header).
    pub realtime: RealtimeSettings,
    /// Every miss in period order (not in the JSON).
    #[serde(skip)]
    pub misses: Vec<Miss>,
    /// Files written (names inside `dir`).
    pub files: Vec<String>,
    /// Things the reader should know (truncation, plots not drawn, …).
    pub warnings: Vec<String>,
}

impl Report {
    /// The report value of an analysis (no files yet).
    pub fn new(log: &RunLog, a: &Analysis, settings: &Settings, dir: &Path) -> Self {
        let h = &log.header;
        let d = &a.deadline;
        let m = &a.misses;
        let p = &m.periods;
        Self {
            schema_version: SCHEMA_VERSION,
            dir: dir.to_path_buf(),
            run: RunInfo {
                scenario: a
                    .scenario
                    .as_ref()
                    .map(|s| s.scenario.name.clone())
                    .unwrap_or_default(),
                controller: h.controller.clone(),
                mode: h.mode.clone(),
                period_ns: h.period_ns,
                deadline_ns: h.deadline_ns,
                deadline_fraction: d.fraction,
                deadline: text::deadline_words(d),
                steps_planned: h.steps_planned,
                instance: h.instance.clone(),
                crate_version: h.crate_version.clone(),
                created_unix_s: h.created_unix_s,
            },
            steps: a.ticks,
            periods_scheduled: p.scheduled,
            periods_in_time: p.in_time,
            missed_ticks: p.missed_ticks,
            skipped_periods: p.skipped,
            unknown_periods: p.unknown,
            deadline_misses: p.missed_ticks + p.skipped,
            misses_by_cause: m.by_cause,
            miss_flags: m.flags,
            budgets: settings.budgets,
            budgets_ns: settings.budgets.ns(h.deadline_ns),
            longest_miss_run: p.longest_miss_run,
            late_commands_dropped: p.late_dropped,
            outcome_disagreements: p.outcome_disagreements,
            latency_ns: a
                .latency
                .totals
                .iter()
                .map(|(n, h)| (n.to_string(), LatencyStats::of(h)))
                .collect(),
            control: a.control,
            control_source: "logged states the controller accepted".to_string(),
            control_states_rejected: a.states_rejected,
            control_measured: None,
            nmea_link_ns: None,
            bridge: None,
            log: a.health,
            faults: a.faults.clone(),
            startup: a.startup,
            stopped: a.stop,
            alarms: a.alarms.clone(),
            realtime: h.realtime.clone(),
            misses: m.list.clone(),
            files: Vec::new(),
            warnings: a.warnings.clone(),
        }
    }
}

/// Reads `dir/run.dplog` (or `dir` itself if it is a file), writes the report files into
/// the log's directory, and returns the report.
pub fn build_report(dir: &Path, settings: &Settings) -> Result<Report, ReportError> {
    let run_dir = run_dir_of(dir);
    build_report_to(dir, Some(&run_dir), settings)
}

/// The run folder of `dir` (the folder itself, or a log file's folder).
pub fn run_dir_of(dir: &Path) -> PathBuf {
    if dir.is_file() {
        dir.parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."))
            .to_path_buf()
    } else {
        dir.to_path_buf()
    }
}

/// As [`build_report`], with the report files written into `out` (created if needed)
/// instead of the run folder, or, with `None`, nowhere (the report is only returned:
/// a run folder that cannot be written can still be reported).
pub fn build_report_to(
    dir: &Path,
    out: Option<&Path>,
    settings: &Settings,
) -> Result<Report, ReportError> {
    let run_dir = run_dir_of(dir);
    let log_path = if dir.is_file() {
        dir.to_path_buf()
    } else {
        dir.join(LOG_FILE)
    };
    // A restarted logger's later segments (run.1.dplog, …) are joined to the first.
    let (log, joined) = crate::recorder::segments::read_segments(&log_path)?;
    let mut report = report_in(&log, &run_dir, out, settings)?;
    if joined.unreadable > 0 {
        report.warnings.push(format!(
            "{} later log segments could not be read (no header: a restarted logger that could not write) and are left out",
            joined.unreadable
        ));
        if out.is_some() {
            rewrite_json(&report)?;
        }
    }
    if joined.segments > 1 {
        report.warnings.push(format!(
            "the log is joined from {} segments (the logger was restarted); {} ticks between them were not logged and count as lost by the logger",
            joined.segments, joined.gap_ticks
        ));
        if out.is_some() {
            rewrite_json(&report)?;
        }
    }
    Ok(report)
}

fn rewrite_json(report: &Report) -> Result<(), ReportError> {
    let p = report.dir.join("report.json");
    let json = serde_json::to_string_pretty(report).map_err(|e| write_err(&p, e))?;
    std::fs::write(&p, json + "\n").map_err(|e| write_err(&p, e))
}

/// Analyses `log` with the files of its run folder `dir` (the supervisor's record, the
/// real-time settings, a bridge run's truth and summary) and writes the report files
/// into `out` (none with `None`).
fn report_in(
    log: &RunLog,
    dir: &Path,
    out: Option<&Path>,
    settings: &Settings,
) -> Result<Report, ReportError> {
    settings.budgets.validate().map_err(ReportError::Setting)?;
    // The supervisor's record of the run's processes, when `bench run` wrote one.
    let (events, bad) =
        crate::recorder::events::read_record(&dir.join(crate::recorder::events::RECORD_FILE));
    let a = analyse_run(log, &events, settings);
    let mut report = Report::new(log, &a, settings, dir);
    if bad > 0 {
        report.warnings.push(format!(
            "{bad} unreadable lines in {} left out of the faults",
            crate::recorder::events::RECORD_FILE
        ));
    }
    // What the processes reported applying (written by the launcher after the run)
    // takes precedence over the header's request.
    if let Some(rt) = std::fs::read_to_string(dir.join("realtime.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
    {
        report.realtime = rt;
    }
    if let Some(w) = throttle::warning(&report.realtime, throttle::read_limit()) {
        report.warnings.push(w);
    }
    add_bridge_run(&mut report, log, &a, dir);
    if let Some(out) = out {
        std::fs::create_dir_all(out).map_err(|e| write_err(out, e))?;
        report.dir = out.to_path_buf();
        write_outputs(&mut report, log, &a)?;
    }
    Ok(report)
}

/// The bridge summary's file name in a run directory (`sensor-bridge run --stats-out`).
pub const BRIDGE_FILE: &str = "bridge.json";

/// A bridge run's extras, from the files beside the log: the hold figures on the
/// vessel's truth (the logged ones move to `control_measured`), the NMEA link latency
/// and the bridge's summary. A file that is present but unreadable is a warning.
fn add_bridge_run(report: &mut Report, log: &RunLog, a: &Analysis, dir: &Path) {
    use crate::analysis::{station, truth};
    if let Ok(text) = std::fs::read_to_string(dir.join(truth::TRUTH_FILE)) {
        let steps = truth::steps_of_truth(&text, &station::vessel_of(log));
        match (steps, a.scenario.as_ref()) {
            (Ok(steps), Ok(sc)) if !steps.is_empty() => {
                report.control_measured = report.control;
                report.control = Some(station::quality(&steps, sc));
                report.control_source = format!("vessel truth ({})", truth::TRUTH_FILE);
            }
            (Err(e), _) => report.warnings.push(e),
            _ => report
                .warnings
                .push(format!("{}: no usable rows", truth::TRUTH_FILE)),
        }
    }
    if let Ok(text) = std::fs::read_to_string(dir.join(BRIDGE_FILE)) {
        match serde_json::from_str::<serde_json::Value>(&text) {
            Ok(v) => {
                let l = &v["nmea_link_ns"];
                let n = |k: &str| l[k].as_u64();
                let count = n("count").unwrap_or(0);
                let some = |k: &str| if count > 0 { n(k) } else { None };
                report.nmea_link_ns = Some(LatencyStats {
                    p50: some("p50"),
                    p90: some("p90"),
                    p99: some("p99"),
                    p999: some("p999"),
                    max: some("max"),
                    mean: l["mean"].as_f64().filter(|_| count > 0),
                    count,
                });
                add_bridge_faults(report, log, &v);
                report.bridge = Some(v);
            }
            Err(e) => report.warnings.push(format!("{BRIDGE_FILE}: {e}")),
        }
    }
}

/// The bridge's `reference_lost` episodes as faults and alarms of the report.
fn add_bridge_faults(report: &mut Report, log: &RunLog, bridge: &serde_json::Value) {
    use crate::analysis::{alarms, faults};
    let first = log.ticks.iter().map(|t| t.wake_ns).min().unwrap_or(0);
    let t_of = |seq: u64| {
        log.ticks
            .iter()
            .find(|t| t.seq == seq)
            .map_or(f64::NAN, |t| t.wake_ns.saturating_sub(first) as f64 / 1e9)
    };
    let last = log.ticks.iter().map(|t| t.seq).max();
    let lost = faults::bridge_reference_lost(bridge, last, &t_of);
    let no_excursions = alarms::Excursions {
        position_l: &[],
        heading_deg: &[],
    };
    report.alarms.extend(alarms::derive(
        &lost,
        &no_excursions,
        0.0,
        &alarms::AlarmLimits::default(),
        &t_of,
    ));
    report
        .alarms
        .sort_by(|a, b| a.tick.cmp(&b.tick).then(a.alarm.cmp(b.alarm)));
    report.faults.extend(lost);
    report.faults.sort_by_key(|f| f.tick);
}

fn write_file(report: &mut Report, name: &str, bytes: &[u8]) -> Result<(), ReportError> {
    let p = report.dir.join(name);
    std::fs::write(&p, bytes).map_err(|e| write_err(&p, e))?;
    report.files.push(name.to_string());
    Ok(())
}

fn write_outputs(report: &mut Report, log: &RunLog, a: &Analysis) -> Result<(), ReportError> {
    for (name, h) in &a.latency.totals {
        write_file(
            report,
            &format!("{name}.hgrm"),
            hgrm_text(h, 1000.0).as_bytes(),
        )?;
    }
    let hlog = hlog::hlog_bytes(&a.latency.intervals, log.header.created_unix_s)
        .map_err(|e| write_err(&report.dir.join("latency.hlog"), e))?;
    write_file(report, "latency.hlog", &hlog)?;
    plots::draw(
        report,
        log,
        a.scenario.as_ref().ok(),
        &a.latency.totals,
        &a.steps,
    );
    report.files.push("report.json".to_string());
    let json = serde_json::to_string_pretty(report)
        .map_err(|e| write_err(&report.dir.join("report.json"), e))?;
    let p = report.dir.join("report.json");
    std::fs::write(&p, json + "\n").map_err(|e| write_err(&p, e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::fixture::*;
    use crate::recorder::{Knob, LogTopic, LogWriter, Record};
    use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};
    use hdrhistogram::Histogram;
    use shared::Scenario;

    fn test_dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("report-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// The fixture run with a scenario, a core overrun at 3 and the controller gone for
    /// 7–9.
    fn synthetic() -> RunLog {
        let mut log = run_with(|k| k);
        log.header.scenario_toml = Scenario::builtin("dp-calm")
            .map(|s| s.to_toml_string())
            .unwrap_or_default();
        log.header.controller = "arma".into();
        log.header.realtime.fifo = Knob::refused("Operation not permitted");
        log.header.realtime.mlock = Knob::applied("");
        let t = timing(&mut log, 3);
        (t.core_cpu_ns, t.core_ns) = (790_000, 800_000);
        let at = cmd(&mut log, 3).t_state_recv_ns + 805_000;
        publish_at(&mut log, 3, at);
        for k in 7..N {
            unanswered(&mut log, k);
        }
        plant_outcomes(&mut log);
        log
    }

    /// Catches a bridge run judged on the bridge's (measured) states instead of the
    /// vessel's truth, the measured figures lost, or the NMEA link latency not reaching
    /// report.json: the truth file puts the ship on the dp-calm target for the whole
    /// run, so its figures are zero while the logged states' are not.
    #[test]
    fn a_bridge_run_is_judged_on_the_truth_and_shows_the_link() {
        let log = synthetic();
        let dir = write_log("bridge", &log);
        let sc = Scenario::builtin("dp-calm").unwrap();
        let v = shared::VesselConfig::mariner();
        let (l, u0) = (v.vessel.length_m, v.vessel.speed_mps);
        let mut truth = String::from("seq,t_sim,x,y,psi,u,v,r,rudder,thrust\n");
        for k in 0..200 {
            let _ = std::fmt::Write::write_fmt(
                &mut truth,
                format_args!(
                    "{k},{},{},{},{},{u0},0,0,0,0\n",
                    k as f64 * 0.5,
                    sc.target.x * l,
                    sc.target.y * l,
                    sc.target.psi_deg.to_radians()
                ),
            );
        }
        std::fs::write(dir.join("truth.csv"), truth).unwrap();
        std::fs::write(
            dir.join(BRIDGE_FILE),
            r#"{"nmea_link_ns": {"count": 10, "p50": 41000, "p90": 50000, "p99": 90000, "p999": 90000, "max": 90000, "mean": 43000.0}}"#,
        )
        .unwrap();
        let r = build_report(&dir, &Settings::default()).unwrap();
        assert_eq!(r.control_source, "vessel truth (truth.csv)");
        let q = r.control.unwrap();
        assert!(q.hold_rms_pos_err_l < 1e-9, "{q:?}");
        let m = r.control_measured.unwrap();
        assert!(m.hold_rms_pos_err_l > 1e-3, "{m:?}");
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap())
                .unwrap();
        assert_eq!(v["nmea_link_ns"]["p50"], 41000);
        assert_eq!(v["control_source"], "vessel truth (truth.csv)");
        assert!(render(&r).contains("NMEA link (one way"));
    }

    /// Per-tag sample counts of an interval log, and its interval count.
    fn hlog_counts(bytes: &[u8]) -> (BTreeMap<String, u64>, usize) {
        let mut counts = BTreeMap::new();
        let mut intervals = 0;
        for item in IntervalLogIterator::new(bytes) {
            if let Ok(LogEntry::Interval(i)) = item {
                let raw = base64_decode(i.encoded_histogram());
                let h: Histogram<u64> = hdrhistogram::serialization::Deserializer::new()
                    .deserialize(&mut &raw[..])
                    .unwrap();
                let tag = i.tag().map(|t| t.as_str().to_string()).unwrap_or_default();
                *counts.entry(tag).or_insert(0) += h.len();
                intervals += 1;
            }
        }
        (counts, intervals)
    }

    fn json_counts(v: &serde_json::Value) -> BTreeMap<String, u64> {
        LATENCY_NAMES
            .iter()
            .map(|&n| (n.to_string(), v["latency_ns"][n]["count"].as_u64().unwrap()))
            .collect()
    }

    /// Writes `log` as a real, unclosed log file in a fresh directory.
    fn write_log(tag: &str, log: &RunLog) -> PathBuf {
        let dir = test_dir(tag);
        let mut w = LogWriter::create(&dir.join(LOG_FILE), &log.header).unwrap();
        for s in &log.states {
            w.write(&Record::State(*s)).unwrap();
        }
        for c in &log.commands {
            w.write(&Record::Command(*c)).unwrap();
        }
        for t in &log.timings {
            w.write(&Record::Timing(*t)).unwrap();
        }
        for t in &log.ticks {
            w.write(&Record::Tick(*t)).unwrap();
        }
        for &(topic, from, to) in &log.gaps {
            w.write(&Record::SeqGap { topic, from, to }).unwrap();
        }
        w.flush().unwrap();
        dir
    }

    /// Catches a key of report.json going missing or changing meaning (the e2e test and
    /// the docs list them), the text report printing its file list twice, and a lost
    /// `schema_version`.
    #[test]
    fn report_json_has_every_documented_key() {
        let dir = write_log("json", &synthetic());
        let r = build_report(&dir, &Settings::default()).unwrap();
        assert_eq!(r.deadline_misses, 4);
        assert!(r.log.truncated);
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap())
                .unwrap();
        assert_eq!(v["schema_version"], SCHEMA_VERSION);
        for k in [
            "steps",
            "periods_scheduled",
            "periods_in_time",
            "missed_ticks",
            "skipped_periods",
            "unknown_periods",
            "deadline_misses",
            "longest_miss_run",
            "late_commands_dropped",
            "outcome_disagreements",
        ] {
            assert!(v[k].is_u64(), "missing {k}");
        }
        assert!(v["control"]["final_pos_err_L"].is_number());
        for k in [
            "core_overrun",
            "preempted",
            "late_wakeup",
            "ipc",
            "controller_absent",
        ] {
            assert!(v["misses_by_cause"][k].is_u64(), "misses_by_cause.{k}");
        }
        for s in crate::analysis::Stage::ALL {
            assert!(
                v["miss_flags"][s.name()].is_u64(),
                "miss_flags.{}",
                s.name()
            );
        }
        for k in [
            "plant_wake",
            "state_delivery",
            "core",
            "command_delivery",
            "plant_wait",
        ] {
            assert!(v["budgets"][k].is_number(), "budgets.{k}");
            assert!(v["budgets_ns"][k].is_u64(), "budgets_ns.{k}");
        }
        assert_eq!(v["budgets_ns"]["core"], 400_000);
        for n in LATENCY_NAMES {
            for k in ["p50", "p90", "p99", "p999", "max", "mean", "count"] {
                assert!(v["latency_ns"][n].get(k).is_some(), "latency_ns.{n}.{k}");
            }
        }
        for k in [
            "records",
            "dropped",
            "seq_gaps",
            "unanswered",
            "bad_records",
            "untimed_timings",
            "timings_cut",
            "truncated",
        ] {
            assert!(v["log"].get(k).is_some(), "log.{k}");
        }
        for k in ["state", "command", "timing", "tick"] {
            assert!(v["log"]["logger_lost"][k].is_u64(), "log.logger_lost.{k}");
        }
        for k in ["pinned", "fifo", "mlock", "busy_poll", "pre_spin"] {
            assert!(v["realtime"][k].get("applied").is_some(), "realtime.{k}");
        }
        assert_eq!(v["run"]["deadline_ns"], D);
        assert_eq!(v["run"]["deadline_fraction"], 0.8);
        assert!(v["run"]["deadline"]
            .as_str()
            .unwrap()
            .starts_with("due + 0.80·P"));
        assert_eq!(v["misses_by_cause"]["core_overrun"], 1);
        assert_eq!(v["misses_by_cause"]["controller_absent"], 3);
        assert_eq!(v["longest_miss_run"], 3);
        assert_eq!(v["log"]["unanswered"], 3);
        assert_eq!(v["periods_scheduled"], N);
        // Truncated log and a 3-tick controller gap: two faults with every key.
        let kinds: Vec<&str> = v["faults"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["kind"].as_str().unwrap())
            .collect();
        assert_eq!(kinds, ["controller_lost", "logger_lost"], "{}", v["faults"]);
        for f in v["faults"].as_array().unwrap() {
            for k in [
                "kind",
                "tick",
                "t_s",
                "detected_after_ticks",
                "recovered_after_ticks",
                "detail",
            ] {
                assert!(f.get(k).is_some(), "faults[].{k}");
            }
        }
        assert_eq!(v["latency_ns"]["core"]["count"], N - 3);
        assert_eq!(v["latency_ns"]["command_to_plant"]["count"], N - 4);
        assert_eq!(v["latency_ns"]["wait_overshoot"]["count"], 4);
        // Tick 0 (the handshake) has no due time.
        assert_eq!(v["latency_ns"]["wake_lateness"]["count"], N - 1);
        for f in [
            "core.hgrm",
            "wait_overshoot.hgrm",
            "latency.hlog",
            "latency.svg",
            "path.svg",
            "actuators.svg",
        ] {
            assert!(dir.join(f).is_file(), "missing {f}");
        }
        let text = render(&r);
        assert!(
            text.contains("TRUNCATED") && text.contains("core overrun 1"),
            "{text}"
        );
        assert!(text.contains("deadline: due + 0.80·P = 0.800 ms after each tick's due time"));
        assert!(!text.contains("after publication"), "{text}");
        assert!(
            text.contains("SCHED_FIFO REFUSED: Operation not permitted"),
            "{text}"
        );
        assert_eq!(text.matches("files in").count(), 1, "{text}");
        assert!(
            text.contains("faults: 2\n  controller_lost at tick 7"),
            "{text}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    /// A 3 s run: ticks 1000–1099 lost by the logger (their commands and timings kept),
    /// a miss every 500 ticks.
    fn three_seconds() -> RunLog {
        let mut log = run_n(3000, |k| k);
        for k in (250..3000).step_by(500) {
            let t = tick(&mut log, k);
            t.cmd_recv_ns = t.deadline_ns + 30_000;
            t.wait_end_ns = t.cmd_recv_ns;
        }
        log.ticks.retain(|t| !(1000..1100).contains(&t.seq));
        log.states.retain(|t| !(1000..1100).contains(&t.seq));
        log.gaps.push((LogTopic::Tick, 1000, 1099));
        log.gaps.push((LogTopic::State, 1000, 1099));
        plant_outcomes(&mut log);
        log
    }

    /// Catches an interval log that drops samples (the old one kept only samples whose
    /// seq had a tick record) or counts one twice: per tag, the hlog's counts equal
    /// report.json's, and every timing of the lost ticks is in both.
    #[test]
    fn hlog_counts_equal_report_counts() {
        let log = three_seconds();
        let dir = write_log("hlog", &log);
        let r = build_report(&dir, &Settings::default()).unwrap();
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap())
                .unwrap();
        let (counts, intervals) = hlog_counts(&std::fs::read(dir.join("latency.hlog")).unwrap());
        assert_eq!(counts, json_counts(&v));
        assert_eq!(counts["core"], 3000, "timings of lost ticks are kept");
        assert_eq!(counts["state_to_command"], 3000);
        assert_eq!(counts["wake_lateness"], 3000 - 100 - 1);
        assert_eq!(counts["wait_overshoot"], 6);
        // About 3 s of samples: 3 or 4 one-second intervals, each with every tag.
        assert!(
            (3 * LATENCY_NAMES.len()..=4 * LATENCY_NAMES.len()).contains(&intervals),
            "{intervals}"
        );
        assert_eq!(r.unknown_periods, 100);
        assert_eq!(r.log.unanswered, 0);
        assert_eq!(r.log.logger_lost.tick, 100);
        assert_eq!(r.deadline_misses, 6);
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Catches a report whose cost grows with the time span instead of the samples: one
    /// tick published at 10¹⁸ ns (≈ 10⁹ one-second intervals away). The report runs on a
    /// worker thread; an O(span) regression hangs or exhausts memory there and this test
    /// fails at the timeout instead of finishing. It also checks the bad record is
    /// counted, its period is unknown, and the counts still match the hlog's.
    #[test]
    fn a_corrupted_timestamp_is_a_bad_record_not_a_hang() {
        let mut log = three_seconds();
        tick(&mut log, 2000).state_pub_ns = 1_000_000_000_000_000_000;
        let dir = write_log("corrupt", &log);
        let (tx, rx) = std::sync::mpsc::channel();
        let d = dir.clone();
        std::thread::spawn(move || {
            let _ = tx.send(build_report(&d, &Settings::default()).map_err(|e| e.to_string()));
        });
        let r = rx
            .recv_timeout(std::time::Duration::from_secs(60))
            .expect("the report did not finish: its cost follows the corrupted time span")
            .unwrap();
        assert_eq!(r.log.bad_records, 1);
        assert_eq!(r.unknown_periods, 101);
        assert!(r.warnings.iter().any(|w| w.contains("1 bad records")));
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap())
                .unwrap();
        let (counts, _) = hlog_counts(&std::fs::read(dir.join("latency.hlog")).unwrap());
        assert_eq!(counts, json_counts(&v));
        std::fs::remove_dir_all(&dir).ok();
    }

    /// A logger stalled for a while loses the same seqs on every topic: those are logger
    /// losses and unknown periods, never unanswered states (the old report counted the
    /// command gap as states the controller skipped).
    #[test]
    fn a_stalled_logger_is_not_an_unanswering_controller() {
        let mut log = run_n(3000, |k| k);
        let lost = 1000..1937;
        log.ticks.retain(|t| !lost.contains(&t.seq));
        log.states.retain(|t| !lost.contains(&t.seq));
        log.commands.retain(|t| !lost.contains(&t.seq));
        log.timings.retain(|t| !lost.contains(&t.seq));
        for topic in LogTopic::ALL {
            log.gaps.push((topic, 1000, 1936));
        }
        plant_outcomes(&mut log);
        let a = crate::analysis::analyse(&log, &Settings::default());
        assert_eq!(a.health.unanswered, 0);
        assert_eq!(a.health.logger_lost.command, 937);
        assert_eq!(a.health.logger_lost.tick, 937);
        assert_eq!(a.misses.periods.unknown, 937);
        assert_eq!(a.misses.list, vec![]);
    }

    fn base64_decode(s: &str) -> Vec<u8> {
        let val = |c: u8| match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            _ => 63,
        };
        let bytes: Vec<u8> = s.bytes().filter(|&c| c != b'=').collect();
        let mut out = Vec::new();
        for chunk in bytes.chunks(4) {
            let mut n = 0u32;
            for (i, &c) in chunk.iter().enumerate() {
                n |= u32::from(val(c)) << (18 - 6 * i);
            }
            for i in 0..chunk.len().saturating_sub(1) {
                out.push((n >> (16 - 8 * i)) as u8);
            }
        }
        out
    }
}
