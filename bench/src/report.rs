//! The run report: `bench report DIR` reads `DIR/run.dplog`, writes the report files
//! into `DIR` and prints a summary a person reads at a glance.
//!
//! # Latencies
//!
//! HDR histograms (1 ns … 60 s, 3 significant digits, values in ns) of:
//!
//! | name | from |
//! |---|---|
//! | `train`, `predict`, `optimise`, `core` | the `TimingSample` of each controller step |
//! | `state_to_command` | `command.t_cmd_pub_ns − command.t_state_pub_ns` |
//! | `command_to_plant` | `tick.cmd_recv_ns − command(k).t_cmd_pub_ns`, ticks whose command arrived |
//! | `wake_lateness` | `tick.wake_ns − tick.due_ns`, ticks with `due_ns ≠ 0` (not lock-step) |
//!
//! # Deadline misses and their causes
//!
//! A tick k is missed when its `outcome` is not `IN_TIME`. With the tick's available time
//! `A = tick.deadline_ns − tick.state_pub_ns` (the deadline offset from publication), each
//! missed tick is attributed by the first rule that holds:
//!
//! 0. the plant itself woke late: its wake lateness (`wake_ns − due_ns`, timed modes
//!    only) exceeds half the deadline offset (`deadline_ns − due_ns`), or it published
//!    the state after the deadline → **`late_wakeup`** (whatever the controller did: it
//!    may rightly skip a state that is already stale and answer the next one);
//! 1. no `CommandSample` with `seq = k` in the log → **`controller_absent`**, unless
//!    (1a) the controller answered state k + 1: then it was alive and skipped state k
//!    because a newer one was already pending → **`late_wakeup`**;
//! 2. the `TimingSample` k's `core_cpu_ns > A` (the code alone needed more than the
//!    budget) → **`core_overrun`**;
//! 3. `(command.t_state_recv_ns − command.t_state_pub_ns) + (timing.core_ns −
//!    timing.core_cpu_ns) > A/2` (the controller woke late for the state, or its core was
//!    preempted, for more than half the budget), or the plant's wake lateness of tick k
//!    (`wake_ns − due_ns`, 0 in lock-step) `> A/2` → **`late_wakeup`**;
//! 4. otherwise → **`ipc`** (the command was computed in time but arrived late).
//!
//! Without a `TimingSample` k, rule 2 is skipped and its preemption term counts as 0.
//! Also reported: the longest run of consecutive missed ticks (consecutive `seq`), and
//! the late commands the plant dropped (sum of `tick.late_dropped`).
//!
//! # Files written into DIR
//!
//! `report.json` (keys documented on [`Report`]); `<name>.hgrm` per histogram
//! (HdrHistogram's percentile text format, µs, scaling ratio 1000); `latency.hlog` (V2
//! interval log, one interval per second of the run, deflate-compressed histograms
//! tagged by name, values in ns);
//! `latency.svg` (all distributions), `path.svg` (y vs x, equal aspect) and
//! `actuators.svg` (rudder, thrust and position error vs time).

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::Histogram;
use serde::Serialize;

use shared::sample::outcome;
use shared::{Scenario, VesselConfig};

use crate::metrics::{self, Quality, Step};
use crate::plot::{self, Panel, Series, Style};
use crate::runlog::{
    read_log, CommandRecord, RealtimeSettings, RunLog, RunLogError, TickRecord, TimingRecord,
};

/// The log file inside a run directory.
pub const LOG_FILE: &str = "run.dplog";
/// Histogram names, in print order.
pub const LATENCY_NAMES: [&str; 7] = [
    "train",
    "predict",
    "optimise",
    "core",
    "state_to_command",
    "command_to_plant",
    "wake_lateness",
];
/// Largest value a histogram holds (ns); larger values saturate.
pub const HIST_MAX_NS: u64 = 60_000_000_000;
/// Significant digits of the histograms.
pub const HIST_SIGFIG: u8 = 3;

/// Report failures.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The run log is missing or unreadable (bad input).
    #[error(transparent)]
    Log(#[from] RunLogError),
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
    /// True when the input (the log) is at fault rather than the output.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, ReportError::Log(_))
    }
}

fn write_err(path: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Write {
        path: path.display().to_string(),
        detail: e.to_string(),
    }
}

/// Cause of one deadline miss (see the module doc for the rule).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// The controller's compute (CPU time) exceeded the budget.
    CoreOverrun,
    /// OS scheduling: a late wake-up of the plant or controller, or a preempted core.
    LateWakeup,
    /// The command was ready in time but arrived late.
    Ipc,
    /// No command for the tick at all.
    ControllerAbsent,
}

/// Attributes one missed tick (module doc, rules 1–4).
pub fn attribute(
    tick: &TickRecord,
    command: Option<&CommandRecord>,
    timing: Option<&TimingRecord>,
) -> Cause {
    if tick.due_ns != 0 {
        let plant_late = tick.wake_ns.saturating_sub(tick.due_ns);
        let offset = tick.deadline_ns.saturating_sub(tick.due_ns);
        if plant_late > offset / 2 || tick.state_pub_ns >= tick.deadline_ns {
            return Cause::LateWakeup;
        }
    }
    let Some(cmd) = command else {
        return Cause::ControllerAbsent;
    };
    let available = tick.deadline_ns.saturating_sub(tick.state_pub_ns);
    if let Some(t) = timing {
        if t.core_cpu_ns > available {
            return Cause::CoreOverrun;
        }
    }
    let state_delay = cmd.t_state_recv_ns.saturating_sub(cmd.t_state_pub_ns);
    let preempted = timing.map_or(0, |t| t.core_ns.saturating_sub(t.core_cpu_ns));
    let plant_late = if tick.due_ns == 0 {
        0
    } else {
        tick.wake_ns.saturating_sub(tick.due_ns)
    };
    let half = available / 2;
    if state_delay.saturating_add(preempted) > half || plant_late > half {
        return Cause::LateWakeup;
    }
    Cause::Ipc
}

/// Deadline misses per cause.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct MissCauses {
    /// [`Cause::CoreOverrun`].
    pub core_overrun: u64,
    /// [`Cause::LateWakeup`].
    pub late_wakeup: u64,
    /// [`Cause::Ipc`].
    pub ipc: u64,
    /// [`Cause::ControllerAbsent`].
    pub controller_absent: u64,
}

impl MissCauses {
    fn add(&mut self, c: Cause) {
        match c {
            Cause::CoreOverrun => self.core_overrun += 1,
            Cause::LateWakeup => self.late_wakeup += 1,
            Cause::Ipc => self.ipc += 1,
            Cause::ControllerAbsent => self.controller_absent += 1,
        }
    }
}

/// Summary figures of one histogram (ns); the quantiles and mean are `null` when empty.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LatencyStats {
    /// Median.
    pub p50: Option<u64>,
    /// 90th percentile.
    pub p90: Option<u64>,
    /// 99th percentile.
    pub p99: Option<u64>,
    /// 99.9th percentile.
    pub p999: Option<u64>,
    /// Largest value.
    pub max: Option<u64>,
    /// Mean.
    pub mean: Option<f64>,
    /// Values recorded.
    pub count: u64,
}

impl LatencyStats {
    /// The figures of `h`.
    pub fn of(h: &Histogram<u64>) -> Self {
        let some = |v| (!h.is_empty()).then_some(v);
        Self {
            p50: some(h.value_at_quantile(0.5)),
            p90: some(h.value_at_quantile(0.9)),
            p99: some(h.value_at_quantile(0.99)),
            p999: some(h.value_at_quantile(0.999)),
            max: some(h.max()),
            mean: (!h.is_empty()).then(|| h.mean()),
            count: h.len(),
        }
    }
}

/// The log's own health.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct LogHealth {
    /// Records read (trailer excluded).
    pub records: u64,
    /// Samples lost (seq gaps plus known drops).
    pub dropped: u64,
    /// Seq gaps.
    pub seq_gaps: u64,
    /// States without a command in the log (skipped as stale by the controller, or lost).
    pub unanswered: u64,
    /// The log was cut short or not closed (a killed logger).
    pub truncated: bool,
}

/// The report. Serialised as `report.json` with the keys: `steps`, `deadline_misses`,
/// `misses_by_cause.{core_overrun,late_wakeup,ipc,controller_absent}`,
/// `longest_miss_run`, `late_commands_dropped`,
/// `latency_ns.<name>.{p50,p90,p99,p999,max,mean,count}` for each of
/// [`LATENCY_NAMES`], `control` (the [`Quality`], `null` without a usable scenario),
/// `log.{records,dropped,seq_gaps,truncated}`,
/// `realtime.{pinned,fifo,mlock,busy_poll}.{requested,applied,detail}`, plus `run`
/// (what was run) and `warnings`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Where the files went.
    #[serde(skip)]
    pub dir: PathBuf,
    /// What was run.
    pub run: RunInfo,
    /// Plant ticks logged.
    pub steps: u64,
    /// Ticks whose outcome was not `IN_TIME`.
    pub deadline_misses: u64,
    /// Misses per cause.
    pub misses_by_cause: MissCauses,
    /// Longest run of consecutive missed ticks.
    pub longest_miss_run: u64,
    /// Late commands received and dropped by the plant.
    pub late_commands_dropped: u64,
    /// Latency figures per histogram (ns).
    pub latency_ns: BTreeMap<String, LatencyStats>,
    /// Station-keeping quality.
    pub control: Option<Quality>,
    /// The log's health.
    pub log: LogHealth,
    /// Real-time settings from the header.
    pub realtime: RealtimeSettings,
    /// Missed ticks with their causes, in seq order (not in the JSON).
    #[serde(skip)]
    pub misses: Vec<(u64, Cause)>,
    /// Files written (names inside `dir`).
    pub files: Vec<String>,
    /// Things the reader should know (truncation, plots not drawn, …).
    pub warnings: Vec<String>,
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
    /// Tick period (ns).
    pub period_ns: u64,
    /// Deadline offset from publication (ns).
    pub deadline_ns: u64,
    /// Ticks planned.
    pub steps_planned: u64,
    /// Instance.
    pub instance: String,
    /// Version of the crate that wrote the log.
    pub crate_version: String,
    /// Log creation (unix seconds).
    pub created_unix_s: u64,
}

fn new_hist() -> Histogram<u64> {
    // Constant bounds within the crate's limits: this cannot fail for any input.
    Histogram::new_with_bounds(1, HIST_MAX_NS, HIST_SIGFIG).expect("valid constant bounds")
}

/// The seven histograms of a log, in [`LATENCY_NAMES`] order.
pub fn histograms(log: &RunLog) -> Vec<(&'static str, Histogram<u64>)> {
    histograms_where(log, |_| true)
}

/// [`histograms`] of the ticks whose `seq` satisfies `keep` (for interval logs).
pub fn histograms_where(
    log: &RunLog,
    keep: impl Fn(u64) -> bool,
) -> Vec<(&'static str, Histogram<u64>)> {
    let mut h: Vec<(&'static str, Histogram<u64>)> =
        LATENCY_NAMES.iter().map(|&n| (n, new_hist())).collect();
    for t in log.timings.iter().filter(|t| keep(t.seq)) {
        h[0].1.saturating_record(t.train_ns);
        h[1].1.saturating_record(t.predict_ns);
        h[2].1.saturating_record(t.optimise_ns);
        h[3].1.saturating_record(t.core_ns);
    }
    let cmds = first_by_seq(&log.commands, |c| c.seq);
    for c in log.commands.iter().filter(|c| keep(c.seq)) {
        if c.t_state_pub_ns != 0 && c.t_cmd_pub_ns >= c.t_state_pub_ns {
            h[4].1.saturating_record(c.t_cmd_pub_ns - c.t_state_pub_ns);
        }
    }
    for t in log.ticks.iter().filter(|t| keep(t.seq)) {
        if t.cmd_recv_ns != 0 {
            if let Some(c) = cmds.get(&t.seq) {
                if c.t_cmd_pub_ns != 0 && t.cmd_recv_ns >= c.t_cmd_pub_ns {
                    h[5].1.saturating_record(t.cmd_recv_ns - c.t_cmd_pub_ns);
                }
            }
        }
        if t.due_ns != 0 {
            h[6].1.saturating_record(t.wake_ns.saturating_sub(t.due_ns));
        }
    }
    h
}

fn first_by_seq<T>(v: &[T], seq: impl Fn(&T) -> u64) -> HashMap<u64, &T> {
    let mut m = HashMap::with_capacity(v.len());
    for x in v {
        m.entry(seq(x)).or_insert(x);
    }
    m
}

/// Deadline-miss figures of a log.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Misses {
    /// Total.
    pub total: u64,
    /// Per cause.
    pub by_cause: MissCauses,
    /// Longest run of consecutive missed ticks.
    pub longest_run: u64,
    /// Sum of `late_dropped`.
    pub late_dropped: u64,
    /// (seq, cause) per missed tick, in seq order.
    pub list: Vec<(u64, Cause)>,
}

/// Counts and attributes the deadline misses of a log.
pub fn misses(log: &RunLog) -> Misses {
    let cmds = first_by_seq(&log.commands, |c| c.seq);
    let timings = first_by_seq(&log.timings, |t| t.seq);
    let mut ticks: Vec<&TickRecord> = log.ticks.iter().collect();
    ticks.sort_by_key(|t| t.seq);
    ticks.dedup_by_key(|t| t.seq);
    let mut m = Misses::default();
    // Seq of the previous tick if it was missed, and the length of the current run.
    let (mut run, mut prev_missed) = (0u64, None::<u64>);
    for t in ticks {
        m.late_dropped += u64::from(t.late_dropped);
        if t.outcome == outcome::IN_TIME {
            prev_missed = None;
            continue;
        }
        let mut cause = attribute(t, cmds.get(&t.seq).copied(), timings.get(&t.seq).copied());
        if cause == Cause::ControllerAbsent && cmds.contains_key(&(t.seq + 1)) {
            // Rule 1a: the controller answered the next state, so it was alive and skipped
            // this one as stale: it woke too late for it.
            cause = Cause::LateWakeup;
        }
        m.total += 1;
        m.by_cause.add(cause);
        m.list.push((t.seq, cause));
        run = match prev_missed {
            Some(p) if p + 1 == t.seq => run + 1,
            _ => 1,
        };
        m.longest_run = m.longest_run.max(run);
        prev_missed = Some(t.seq);
    }
    m
}

/// The vessel of a run: the `vessel_toml` the launcher put into the header's config, or
/// the built-in Mariner.
pub fn vessel_of(log: &RunLog) -> VesselConfig {
    serde_json::from_str::<serde_json::Value>(&log.header.config)
        .ok()
        .and_then(|c| {
            c.get("vessel_toml")
                .and_then(|v| v.as_str())
                .map(str::to_string)
        })
        .and_then(|t| VesselConfig::from_toml_str(&t, "run log header").ok())
        .unwrap_or_else(VesselConfig::mariner)
}

/// Non-dimensional steps of the logged states, in seq order.
pub fn steps_of(log: &RunLog) -> Vec<Step> {
    let u = vessel_of(log).units();
    let mut states = log.states.clone();
    states.sort_by_key(|s| s.seq);
    states.dedup_by_key(|s| s.seq);
    states
        .iter()
        .map(|s| Step {
            t: u.time_to_nd(s.t_sim),
            x: u.length_to_nd(s.x),
            y: u.length_to_nd(s.y),
            psi: s.psi,
            u: u.speed_to_nd(s.u),
            v: u.speed_to_nd(s.v),
            r: u.yaw_rate_to_nd(s.r),
            rudder: s.rudder,
            thrust: s.thrust,
        })
        .collect()
}

/// Reads `dir/run.dplog` (or `dir` itself if it is a file), writes the report files into
/// the log's directory, and returns the report.
pub fn build_report(dir: &Path) -> Result<Report, ReportError> {
    let (log_path, out_dir) = if dir.is_file() {
        let parent = dir
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        (dir.to_path_buf(), parent.to_path_buf())
    } else {
        (dir.join(LOG_FILE), dir.to_path_buf())
    };
    let log = read_log(&log_path)?;
    report_from_log(&log, &out_dir)
}

/// Computes the report of `log` and writes its files into `dir`.
pub fn report_from_log(log: &RunLog, dir: &Path) -> Result<Report, ReportError> {
    let h = &log.header;
    let mut warnings = Vec::new();
    if log.truncated {
        warnings.push(
            "the log is truncated (no End trailer: the logger was killed or is still running); \
             figures cover what it holds"
                .to_string(),
        );
    }
    let scenario = if h.scenario_toml.trim().is_empty() {
        warnings.push("no station-keeping figures: the log's header holds no scenario".into());
        None
    } else {
        match Scenario::from_toml_str(&h.scenario_toml, "header.scenario_toml") {
            Ok(s) => Some(s),
            Err(e) => {
                warnings.push(format!("no station-keeping figures: {e}"));
                None
            }
        }
    };
    let steps = steps_of(log);
    let control = scenario.as_ref().map(|s| {
        let t = s.target;
        metrics::quality(&steps, (t.x, t.y, t.psi_deg.to_radians()))
    });
    let hists = histograms(log);
    let m = misses(log);
    let gaps = log.end.map_or(log.gaps.len() as u64, |e| e.seq_gaps);
    let mut report = Report {
        dir: dir.to_path_buf(),
        run: RunInfo {
            scenario: scenario
                .as_ref()
                .map(|s| s.scenario.name.clone())
                .unwrap_or_default(),
            controller: h.controller.clone(),
            mode: h.mode.clone(),
            period_ns: h.period_ns,
            deadline_ns: h.deadline_ns,
            steps_planned: h.steps_planned,
            instance: h.instance.clone(),
            crate_version: h.crate_version.clone(),
            created_unix_s: h.created_unix_s,
        },
        steps: log.ticks.len() as u64,
        deadline_misses: m.total,
        misses_by_cause: m.by_cause,
        longest_miss_run: m.longest_run,
        late_commands_dropped: m.late_dropped,
        latency_ns: hists
            .iter()
            .map(|(n, h)| (n.to_string(), LatencyStats::of(h)))
            .collect(),
        control,
        log: LogHealth {
            records: log.records,
            dropped: log.lost(),
            seq_gaps: gaps,
            unanswered: log.unanswered(),
            truncated: log.truncated,
        },
        // What the processes reported applying (written by the launcher after the run)
        // takes precedence over the header's request.
        realtime: std::fs::read_to_string(dir.join("realtime.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_else(|| h.realtime.clone()),
        misses: m.list,
        files: Vec::new(),
        warnings,
    };
    if report.log.dropped > 0 {
        report.warnings.push(format!(
            "{} plant samples never reached the logger ({} seq gaps in all topics): figures miss them",
            report.log.dropped, report.log.seq_gaps
        ));
    }
    std::fs::create_dir_all(dir).map_err(|e| write_err(dir, e))?;
    write_outputs(&mut report, log, &hists, &steps)?;
    Ok(report)
}

/// Sub-bucket count of a histogram with `sigfig` digits (HdrHistogram's rule).
fn sub_bucket_count(sigfig: u8) -> u64 {
    (2 * 10u64.pow(u32::from(sigfig))).next_power_of_two()
}

/// HdrHistogram's percentile distribution text (`outputPercentileDistribution`, 5 ticks
/// per half distance), values divided by `scale` (1000: ns → µs).
pub fn hgrm_text(h: &Histogram<u64>, scale: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>12} {:>14} {:>10} {:>14}\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    if !h.is_empty() {
        let mut total = 0u64;
        for v in h.iter_quantiles(5) {
            total += v.count_since_last_iteration();
            let q = v.quantile_iterated_to();
            let value = v.value_iterated_to() as f64 / scale;
            if q < 1.0 {
                let _ = writeln!(
                    s,
                    "{value:12.3} {q:2.12} {total:10} {:14.2}",
                    1.0 / (1.0 - q)
                );
            } else {
                let _ = writeln!(s, "{value:12.3} {q:2.12} {total:10}");
            }
        }
    }
    let (mean, sd, max) = if h.is_empty() {
        (0.0, 0.0, 0.0)
    } else {
        (h.mean() / scale, h.stdev() / scale, h.max() as f64 / scale)
    };
    let _ = writeln!(s, "#[Mean    = {mean:12.3}, StdDeviation   = {sd:12.3}]");
    let _ = writeln!(
        s,
        "#[Max     = {max:12.3}, Total count    = {:12}]",
        h.len()
    );
    let _ = writeln!(
        s,
        "#[Buckets = {:12}, SubBuckets     = {:12}]",
        h.buckets(),
        sub_bucket_count(h.sigfig())
    );
    s
}

fn write_file(report: &mut Report, name: &str, bytes: &[u8]) -> Result<(), ReportError> {
    let p = report.dir.join(name);
    std::fs::write(&p, bytes).map_err(|e| write_err(&p, e))?;
    report.files.push(name.to_string());
    Ok(())
}

/// The V2 interval log: one interval per second of the run (by the plant's state
/// publication time of each tick), each holding one tagged histogram per latency.
fn hlog_bytes(log: &RunLog) -> Result<Vec<u8>, String> {
    const INTERVAL_NS: u64 = 1_000_000_000;
    let created = std::time::UNIX_EPOCH + std::time::Duration::from_secs(log.header.created_unix_s);
    let pub_ns: HashMap<u64, u64> = log
        .ticks
        .iter()
        .filter(|t| t.state_pub_ns > 0)
        .map(|t| (t.seq, t.state_pub_ns))
        .collect();
    let t0 = pub_ns.values().copied().min().unwrap_or(0);
    let t1 = pub_ns.values().copied().max().unwrap_or(0);
    let windows = (t1 - t0) / INTERVAL_NS + 1;
    let mut buf = Vec::new();
    let mut ser = V2DeflateSerializer::new();
    let mut w = IntervalLogWriterBuilder::new()
        .add_comment("DP run latencies; values in ns; one interval per second, one tag per latency")
        .with_start_time(created)
        .with_base_time(created)
        .begin_log_with(&mut buf, &mut ser)
        .map_err(|e| e.to_string())?;
    for k in 0..windows {
        let (lo, hi) = (t0 + k * INTERVAL_NS, t0 + (k + 1) * INTERVAL_NS);
        let hists = histograms_where(log, |seq| {
            pub_ns.get(&seq).is_some_and(|&t| t >= lo && t < hi)
        });
        let start = std::time::Duration::from_nanos(k * INTERVAL_NS);
        let span = std::time::Duration::from_nanos(INTERVAL_NS);
        for (name, h) in &hists {
            w.write_histogram(h, start, span, Tag::new(name))
                .map_err(|e| format!("{e}"))?;
        }
    }
    drop(w);
    Ok(buf)
}

fn plot_warning(report: &mut Report, name: &str, r: Result<(), plot::PlotError>) {
    match r {
        Ok(()) => report.files.push(name.to_string()),
        Err(e) => report.warnings.push(format!("{name} not drawn: {e}")),
    }
}

fn write_outputs(
    report: &mut Report,
    log: &RunLog,
    hists: &[(&'static str, Histogram<u64>)],
    steps: &[Step],
) -> Result<(), ReportError> {
    for (name, h) in hists {
        write_file(
            report,
            &format!("{name}.hgrm"),
            hgrm_text(h, 1000.0).as_bytes(),
        )?;
    }
    let hlog = hlog_bytes(log).map_err(|e| write_err(&report.dir.join("latency.hlog"), e))?;
    write_file(report, "latency.hlog", &hlog)?;

    // Plots: a failure is a warning, not an error.
    let curves: Vec<(&str, Vec<(f64, f64)>)> = hists
        .iter()
        .filter(|(_, h)| !h.is_empty())
        .map(|(n, h)| {
            let pts = h
                .iter_quantiles(5)
                .map(|v| {
                    (
                        v.quantile_iterated_to(),
                        v.value_iterated_to() as f64 / 1000.0,
                    )
                })
                .collect();
            (*n, pts)
        })
        .collect();
    let p = report.dir.join("latency.svg");
    let r = plot::percentile_svg(&p, "Latency distributions", "latency (µs)", &curves);
    plot_warning(report, "latency.svg", r);

    if let Ok(s) = Scenario::from_toml_str(&log.header.scenario_toml, "header") {
        let path: Vec<(f64, f64)> = steps.iter().map(|s| (s.x, s.y)).collect();
        let start: Vec<(f64, f64)> = steps.first().map(|s| (s.x, s.y)).into_iter().collect();
        let series = [
            Series {
                label: "path",
                points: path,
                style: Style::Solid,
            },
            Series {
                label: "start",
                points: start,
                style: Style::Markers,
            },
            Series {
                label: "target",
                points: vec![(s.target.x, s.target.y)],
                style: Style::Markers,
            },
        ];
        let p = report.dir.join("path.svg");
        let r = plot::xy_svg(&p, "Ship path", "x (L)", "y (L)", &series, true);
        plot_warning(report, "path.svg", r);
        let u = vessel_of(log).units();
        let t = |st: &Step| u.time_to_si(st.t);
        let (tx, ty) = (s.target.x, s.target.y);
        let panels = [
            Panel {
                y_label: "rudder (deg)",
                series: vec![Series {
                    label: "",
                    points: steps
                        .iter()
                        .map(|st| (t(st), st.rudder.to_degrees()))
                        .collect(),
                    style: Style::Solid,
                }],
            },
            Panel {
                y_label: "thrust X°",
                series: vec![Series {
                    label: "",
                    points: steps.iter().map(|st| (t(st), st.thrust)).collect(),
                    style: Style::Solid,
                }],
            },
            Panel {
                y_label: "position error (L)",
                series: vec![Series {
                    label: "",
                    points: steps
                        .iter()
                        .map(|st| (t(st), (st.x - tx).hypot(st.y - ty)))
                        .collect(),
                    style: Style::Solid,
                }],
            },
        ];
        let p = report.dir.join("actuators.svg");
        let r = plot::panels_svg(&p, "Actuators and position error", "t (s)", &panels);
        plot_warning(report, "actuators.svg", r);
    }

    report.files.push("report.json".to_string());
    let json = serde_json::to_string_pretty(report)
        .map_err(|e| write_err(&report.dir.join("report.json"), e))?;
    let p = report.dir.join("report.json");
    std::fs::write(&p, json + "\n").map_err(|e| write_err(&p, e))?;
    Ok(())
}

fn us(v: Option<u64>) -> String {
    v.map_or("-".to_string(), |v| format!("{:.1}", v as f64 / 1000.0))
}

fn ms(ns: u64) -> String {
    format!("{:.3} ms", ns as f64 / 1e6)
}

/// The report as the text [`print_report`] prints.
pub fn render(r: &Report) -> String {
    let mut s = String::new();
    let run = &r.run;
    let _ = writeln!(
        s,
        "DP run report: {} (scenario {}, controller {}, mode {}, period {}, deadline {} after publication)",
        r.dir.display(),
        if run.scenario.is_empty() { "?" } else { &run.scenario },
        if run.controller.is_empty() { "?" } else { &run.controller },
        if run.mode.is_empty() { "?" } else { &run.mode },
        ms(run.period_ns),
        ms(run.deadline_ns),
    );
    let _ = writeln!(
        s,
        "steps: {} of {} planned; log: {} records, {} plant samples lost, {} states unanswered (stale, skipped), {}",
        r.steps,
        run.steps_planned,
        r.log.records,
        r.log.dropped,
        r.log.unanswered,
        if r.log.truncated {
            "TRUNCATED"
        } else {
            "complete"
        }
    );
    let c = &r.misses_by_cause;
    let pct = if r.steps > 0 {
        100.0 * r.deadline_misses as f64 / r.steps as f64
    } else {
        0.0
    };
    let _ = writeln!(
        s,
        "deadline misses: {} ({pct:.2}%): core overrun {}, late wake-up {}, ipc {}, controller absent {}; longest run {}; late commands dropped {}",
        r.deadline_misses, c.core_overrun, c.late_wakeup, c.ipc, c.controller_absent,
        r.longest_miss_run, r.late_commands_dropped
    );
    if !r.misses.is_empty() {
        let first: Vec<String> = r
            .misses
            .iter()
            .take(8)
            .map(|(k, c)| {
                format!(
                    "{k}:{}",
                    serde_json::to_value(c)
                        .ok()
                        .and_then(|v| v.as_str().map(str::to_string))
                        .unwrap_or_default()
                )
            })
            .collect();
        let more = if r.misses.len() > 8 { " …" } else { "" };
        let _ = writeln!(s, "  missed ticks: {}{more}", first.join(", "));
    }
    let _ = writeln!(
        s,
        "\n{:<18} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "latency (µs)", "p50", "p90", "p99", "p99.9", "max", "mean", "count"
    );
    for name in LATENCY_NAMES {
        if let Some(l) = r.latency_ns.get(name) {
            let _ = writeln!(
                s,
                "{:<18} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
                name,
                us(l.p50),
                us(l.p90),
                us(l.p99),
                us(l.p999),
                us(l.max),
                l.mean.map_or("-".into(), |m| format!("{:.1}", m / 1000.0)),
                l.count
            );
        }
    }
    match &r.control {
        Some(q) => {
            let _ = writeln!(
                s,
                "\nstation keeping: final error {:.4} L, {:.2}°; settled {}; hold (last third) RMS {:.4} L, max {:.4} L, max heading {:.2}°; E = {:.4}; max |rudder| {:.1}°, {} reversals",
                q.final_pos_err_l,
                q.final_heading_err_deg,
                q.settling_time.map_or("never".to_string(), |t| format!("at t = {t:.2} L/U0")),
                q.hold_rms_pos_err_l,
                q.hold_max_pos_err_l,
                q.hold_max_heading_err_deg,
                q.mean_pose_error_e,
                q.max_abs_rudder_deg,
                q.rudder_reversals
            );
        }
        None => {
            let _ = writeln!(s, "\nstation keeping: no figures (no scenario in the log)");
        }
    }
    let rt = &r.realtime;
    let _ = writeln!(
        s,
        "real time: pinned {}; SCHED_FIFO {}; mlockall {}; busy-poll {}",
        rt.pinned.summary(),
        rt.fifo.summary(),
        rt.mlock.summary(),
        rt.busy_poll.summary()
    );
    for w in &r.warnings {
        let _ = writeln!(s, "warning: {w}");
    }
    let _ = writeln!(s, "files in {}: {}", r.dir.display(), r.files.join(", "));
    s
}

/// Prints the report to stdout.
pub fn print_report(r: &Report) {
    print!("{}", render(r));
}

#[cfg(test)]
mod tests {

    #[test]
    fn the_interval_log_has_one_interval_per_second_and_latency() {
        let mut log = synthetic();
        // Spread the ticks over 2.5 s of publication times: three one-second intervals.
        let n = log.ticks.len() as u64;
        for (i, t) in log.ticks.iter_mut().enumerate() {
            t.state_pub_ns = 1_000 + i as u64 * 2_500_000_000 / (n - 1);
        }
        let bytes = hlog_bytes(&log).unwrap();
        let intervals = hdrhistogram::serialization::interval_log::IntervalLogIterator::new(&bytes)
            .filter(|e| {
                matches!(
                    e,
                    Ok(hdrhistogram::serialization::interval_log::LogEntry::Interval(_))
                )
            })
            .count();
        assert_eq!(intervals, 3 * LATENCY_NAMES.len());
    }

    #[test]
    fn a_state_skipped_by_a_live_controller_is_its_late_wakeup() {
        // Rule 1a: no command 7, but the controller answered 8.
        let mut log = synthetic();
        let t8 = log
            .ticks
            .iter()
            .find(|t| t.seq == 8)
            .copied()
            .unwrap_or_default();
        log.commands.push(CommandRecord {
            seq: 8,
            t_state_pub_ns: t8.state_pub_ns,
            ..Default::default()
        });
        let m = misses(&log);
        assert_eq!(m.by_cause.controller_absent, 0, "{:?}", m.by_cause);
        assert!(m.list.contains(&(7, Cause::LateWakeup)), "{:?}", m.list);
    }

    #[test]
    fn a_plant_that_wakes_past_its_deadline_is_a_late_wakeup_even_without_a_command() {
        // Due at 1 ms, deadline at 5 ms, the plant wakes and publishes at 9 ms: the
        // controller rightly skips the stale state, so there is no command k.
        let tick = TickRecord {
            seq: 7,
            due_ns: 1_000_000,
            wake_ns: 9_000_000,
            state_pub_ns: 9_000_100,
            deadline_ns: 5_000_000,
            outcome: shared::sample::outcome::MISSED_HOLD,
            ..Default::default()
        };
        assert_eq!(attribute(&tick, None, None), Cause::LateWakeup);
        // The same tick on time and without a command is the controller's absence.
        let on_time = TickRecord {
            wake_ns: 1_000_050,
            state_pub_ns: 1_000_100,
            ..tick
        };
        assert_eq!(attribute(&on_time, None, None), Cause::ControllerAbsent);
    }

    use super::*;
    use crate::runlog::{Header, Knob, LogWriter, Record, StateRecord};

    const P: u64 = 1_000_000; // period 1 ms
    const D: u64 = 500_000; // deadline 0.5 ms after publication

    /// Tick k at base + k·P, published 10 µs after due, deadline D after that.
    fn tick(k: u64, outcome: u32) -> TickRecord {
        let due = 1_000_000_000 + k * P;
        TickRecord {
            seq: k,
            due_ns: due,
            wake_ns: due + 5_000,
            state_pub_ns: due + 10_000,
            deadline_ns: due + 10_000 + D,
            cmd_recv_ns: if outcome == outcome::IN_TIME {
                due + 110_000
            } else {
                0
            },
            outcome,
            late_dropped: u32::from(outcome != outcome::IN_TIME),
            ..Default::default()
        }
    }

    fn command(t: &TickRecord, recv_delay: u64, pub_delay: u64) -> CommandRecord {
        CommandRecord {
            seq: t.seq,
            t_state_pub_ns: t.state_pub_ns,
            t_state_recv_ns: t.state_pub_ns + recv_delay,
            t_cmd_pub_ns: t.state_pub_ns + pub_delay,
            ..Default::default()
        }
    }

    fn timing(seq: u64, core: u64, cpu: u64) -> TimingRecord {
        TimingRecord {
            seq,
            train_ns: core / 2,
            predict_ns: core / 4,
            optimise_ns: core / 3,
            core_ns: core,
            core_cpu_ns: cpu,
            ..Default::default()
        }
    }

    /// 10 ticks: in time except 3 (core overrun), 5 (late wake-up: preempted core),
    /// 6 (ipc), 7 (controller absent), 8 (late wake-up: plant woke late; no command).
    fn synthetic() -> RunLog {
        let mut log = RunLog::default();
        let mut h = Header::new("t-report");
        h.scenario_toml = Scenario::builtin("dp-calm")
            .map(|s| s.to_toml_string())
            .unwrap_or_default();
        h.controller = "arma".into();
        h.mode = "rate".into();
        h.period_ns = P;
        h.deadline_ns = D;
        h.steps_planned = 10;
        h.realtime.fifo = Knob::refused("Operation not permitted");
        h.realtime.mlock = Knob::applied("");
        log.header = h;
        let u = VesselConfig::mariner().units();
        for k in 0..10u64 {
            let missed = [3, 5, 6, 7, 8].contains(&k);
            let mut t = tick(
                k,
                if missed {
                    outcome::MISSED_HOLD
                } else {
                    outcome::IN_TIME
                },
            );
            let (mut c, mut tm) = (command(&t, 20_000, 100_000), timing(k, 60_000, 55_000));
            match k {
                3 => {
                    c = command(&t, 20_000, 700_000);
                    tm = timing(k, 680_000, 650_000);
                }
                5 => {
                    c = command(&t, 20_000, 600_000);
                    tm = timing(k, 580_000, 100_000);
                }
                6 => c = command(&t, 20_000, 100_000),
                8 => {
                    t.wake_ns = t.due_ns + 300_000;
                    c = command(&t, 20_000, 100_000);
                }
                _ => {}
            }
            // The controller is gone for 7 and 8 (8 is also late on the plant's side).
            if k != 7 && k != 8 {
                log.commands.push(c);
                log.timings.push(tm);
            }
            log.ticks.push(t);
            log.states.push(StateRecord {
                seq: k,
                t_sim: u.time_to_si(k as f64 * 0.1),
                t_pub_ns: t.state_pub_ns,
                x: u.length_to_si(5.0 + 0.01 * k as f64),
                y: 0.0,
                u: u.speed_to_si(1.0),
                ..Default::default()
            });
        }
        log.records =
            (log.ticks.len() + log.states.len() + log.commands.len() + log.timings.len()) as u64;
        log
    }

    fn test_dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("report-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn misses_are_attributed_by_cause() {
        let log = synthetic();
        let m = misses(&log);
        assert_eq!(m.total, 5);
        assert_eq!(
            m.by_cause,
            MissCauses {
                core_overrun: 1,
                late_wakeup: 2,
                ipc: 1,
                controller_absent: 1
            }
        );
        assert_eq!(
            m.list,
            vec![
                (3, Cause::CoreOverrun),
                (5, Cause::LateWakeup),
                (6, Cause::Ipc),
                (7, Cause::ControllerAbsent),
                (8, Cause::LateWakeup)
            ]
        );
        assert_eq!(m.longest_run, 4); // 5, 6, 7, 8
        assert_eq!(m.late_dropped, 5);
    }

    #[test]
    fn report_json_has_every_documented_key() {
        let dir = test_dir("json");
        // Through a real log file, truncated (no End).
        let log = synthetic();
        {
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
            w.flush().unwrap();
        }
        let r = build_report(&dir).unwrap();
        assert_eq!(r.deadline_misses, 5);
        assert!(r.log.truncated);
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap())
                .unwrap();
        for k in [
            "steps",
            "deadline_misses",
            "longest_miss_run",
            "control",
            "late_commands_dropped",
        ] {
            assert!(v.get(k).is_some(), "missing {k}");
        }
        for k in ["core_overrun", "late_wakeup", "ipc", "controller_absent"] {
            assert!(
                v["misses_by_cause"].get(k).is_some(),
                "missing misses_by_cause.{k}"
            );
        }
        for n in LATENCY_NAMES {
            for k in ["p50", "p90", "p99", "p999", "max", "mean", "count"] {
                assert!(
                    v["latency_ns"][n].get(k).is_some(),
                    "missing latency_ns.{n}.{k}"
                );
            }
        }
        for k in ["records", "dropped", "seq_gaps", "truncated"] {
            assert!(v["log"].get(k).is_some(), "missing log.{k}");
        }
        for k in ["pinned", "fifo", "mlock", "busy_poll"] {
            assert!(
                v["realtime"][k].get("applied").is_some(),
                "missing realtime.{k}"
            );
        }
        assert_eq!(v["misses_by_cause"]["late_wakeup"], 2);
        assert_eq!(v["longest_miss_run"], 4);
        assert_eq!(v["log"]["truncated"], true);
        assert_eq!(v["latency_ns"]["core"]["count"], 8);
        assert_eq!(v["latency_ns"]["command_to_plant"]["count"], 5);
        assert_eq!(v["latency_ns"]["wake_lateness"]["count"], 10);
        assert!(v["control"]["final_pos_err_L"].is_number());
        for f in [
            "core.hgrm",
            "wake_lateness.hgrm",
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
        assert!(
            text.contains("SCHED_FIFO REFUSED: Operation not permitted"),
            "{text}"
        );
        // The interval log holds one compressed, tagged histogram per name.
        let hlog = std::fs::read(dir.join("latency.hlog")).unwrap();
        let text = String::from_utf8_lossy(&hlog);
        for n in LATENCY_NAMES {
            assert!(text.contains(&format!("Tag={n},")), "no interval for {n}");
        }
        let mut count = 0;
        for item in hdrhistogram::serialization::interval_log::IntervalLogIterator::new(&hlog) {
            if let Ok(hdrhistogram::serialization::interval_log::LogEntry::Interval(i)) = item {
                let bytes = base64_decode(i.encoded_histogram());
                let h: Histogram<u64> = hdrhistogram::serialization::Deserializer::new()
                    .deserialize(&mut &bytes[..])
                    .unwrap();
                if i.tag().map(|t| t.as_str()) == Some("core") {
                    assert_eq!(h.len(), 8);
                }
                count += 1;
            }
        }
        assert_eq!(count, LATENCY_NAMES.len());
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Minimal base64 decoder for the test (standard alphabet, padding).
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

    #[test]
    fn hgrm_has_hdrhistogram_lines() {
        let mut h = new_hist();
        for v in 1..=1000u64 {
            h.saturating_record(v * 1000); // 1..1000 µs
        }
        let t = hgrm_text(&h, 1000.0);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(
            lines[0],
            "       Value     Percentile TotalCount 1/(1-Percentile)"
        );
        assert_eq!(lines[1], "");
        // First row: smallest value, quantile 0, count 1.
        let first: Vec<&str> = lines[2].split_whitespace().collect();
        assert_eq!(first, ["1.000", "0.000000000000", "1", "1.00"]);
        assert_eq!(lines[2].len(), 12 + 1 + 14 + 1 + 10 + 1 + 14);
        // Last data row: quantile 1, the whole count, no 1/(1-q) column.
        let last = lines.iter().rev().find(|l| !l.starts_with('#')).unwrap();
        let f: Vec<&str> = last.split_whitespace().collect();
        assert_eq!(f.len(), 3, "{last}");
        assert_eq!(f[1], "1.000000000000");
        assert_eq!(f[2], "1000");
        let n = lines.len();
        assert!(lines[n - 3].starts_with("#[Mean    = "), "{}", lines[n - 3]);
        assert!(lines[n - 3].contains(", StdDeviation   = "));
        assert!(lines[n - 2].starts_with("#[Max     = "));
        assert!(
            lines[n - 2].ends_with("Total count    =         1000]"),
            "{}",
            lines[n - 2]
        );
        assert!(lines[n - 1].starts_with("#[Buckets = "));
        assert!(
            lines[n - 1].ends_with("SubBuckets     =         2048]"),
            "{}",
            lines[n - 1]
        );
        let mean: f64 = lines[n - 3][12..24].trim().parse().unwrap();
        assert!((mean - 500.5).abs() < 1.0, "{mean}");
        // Empty histogram: header and footer only.
        let e = hgrm_text(&new_hist(), 1000.0);
        assert_eq!(e.lines().count(), 5);
    }
}
