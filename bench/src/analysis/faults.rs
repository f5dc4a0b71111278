//! The faults of a run: what failed, at which tick, how long until it was detected and
//! until the loop recovered, derived from the log and the supervisor's record. Pure.
//!
//! Sources and kinds:
//!
//! | kind | from | tick | detected after | recovered after |
//! |---|---|---|---|---|
//! | `controller_lost` | supervisor `crashed` (else a run of ≥ [`FaultRules::absent_min_run`] `controller_absent` misses) | at the crash | first missed tick | first in-time tick with an `Auto` command |
//! | `controller_restarted` | supervisor `started`, attempt > 0 | at the restart | — | first in-time `Auto` tick |
//! | `plant_lost` | supervisor `crashed` plant (else a log ending without the final state and not truncated) | last tick logged | — | — |
//! | `logger_lost` | supervisor `crashed` logger (else a truncated log) | at the crash | — | first tick logged after the restart |
//! | `logger_restarted` | supervisor `started`, attempt > 0 | at the restart | — | its first logged tick |
//! | `bad_sample` | timings with `rejection ≠ 0` other than `reference_lost`, episodes merged over gaps ≤ [`FaultRules::bad_merge_ticks`] | first rejected | 0 (same tick) | first accepted tick after the episode |
//! | `reference_lost` | timings with `rejection = reference_lost` (the observer's dead-reckoning limit passed; safe orders), episodes as `bad_sample` | first such tick | 0 | first accepted tick after the episode |
//! | `overload` | clusters of non-`controller_absent` misses (gaps ≤ [`FaultRules::overload_window_ticks`]) with ≥ [`FaultRules::overload_min_misses`] misses | first miss | 0 | one past the last miss |
//!
//! Not a fault: the **start-up wait**, states flagged not `VALID` from the run's first
//! state until the first accepted one, if that comes within
//! [`FaultRules::startup_max_s`] (a sensor bridge has no complete state before its first
//! position fix). [`derive`] returns it apart (report key `startup`); a longer wait, or
//! any other cause, is a `bad_sample` from tick 0.
//!
//! Tick numbers of supervisor events are the last tick that woke at or before the event
//! (CLOCK_MONOTONIC, the samples' clock); a controller crash is placed at the first tick
//! the dead controller left unanswered (the supervisor notices a few ms later). `t_s` is seconds since the run's first tick.
//! Controller and plant faults carry the largest distance from the station between the
//! fault and the next fault (or the end of the log) and the distance at that end.

use std::collections::BTreeMap;

use serde::Serialize;

use super::misses::{in_time, Cause, Miss};
use crate::recorder::events::{EventKind, SupervisorEvent};
use shared::sample::{outcome, rejection, Mode};
use shared::{TickSample, TimingSample};

/// What failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// The controller process ended or stopped answering.
    ControllerLost,
    /// The supervisor started a new controller.
    ControllerRestarted,
    /// The plant process ended before its final tick.
    PlantLost,
    /// The logger process ended or the log was cut.
    LoggerLost,
    /// The supervisor started a new logger.
    LoggerRestarted,
    /// The controller rejected states (invalid or implausible samples).
    BadSample,
    /// The position or heading reference was lost past the observer's dead-reckoning
    /// limit: the controller commanded the safe orders (an alarm on a DP console).
    ReferenceLost,
    /// A cluster of deadline misses not caused by an absent controller.
    Overload,
    /// The controller made no progress for the hang limit (supervisor watchdog).
    ControllerHung,
    /// The logger made no progress for the hang limit.
    LoggerHung,
    /// The plant made no progress for the hang limit; `duration_s` is the stall.
    PlantStalled,
    /// The ship went further from the station than the position alarm limit, after it
    /// had first come within it.
    PositionLost,
    /// The run log could not be written (a full disk, an I/O error: the logger ended
    /// with [`shared::cli::EXIT_RECORD_INCOMPLETE`]); the detail gives the ticks that are
    /// not in the record. The loop is not affected.
    LogLost,
}

impl FaultKind {
    /// The JSON name.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::ControllerLost => "controller_lost",
            FaultKind::ControllerRestarted => "controller_restarted",
            FaultKind::PlantLost => "plant_lost",
            FaultKind::LoggerLost => "logger_lost",
            FaultKind::LoggerRestarted => "logger_restarted",
            FaultKind::BadSample => "bad_sample",
            FaultKind::ReferenceLost => "reference_lost",
            FaultKind::Overload => "overload",
            FaultKind::ControllerHung => "controller_hung",
            FaultKind::LoggerHung => "logger_hung",
            FaultKind::PlantStalled => "plant_stalled",
            FaultKind::PositionLost => "position_lost",
            FaultKind::LogLost => "log_lost",
        }
    }
}

/// One fault of the run (an entry of `report.json`'s `faults`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fault {
    /// What failed.
    pub kind: FaultKind,
    /// The tick it happened at.
    pub tick: u64,
    /// Seconds since the run's first tick.
    pub t_s: f64,
    /// Ticks from the fault until the loop noticed it (`null`: not applicable).
    pub detected_after_ticks: Option<u64>,
    /// Ticks from the fault until the loop was back to normal (`null`: never, or not
    /// applicable).
    pub recovered_after_ticks: Option<u64>,
    /// What happened, in words.
    pub detail: String,
    /// Largest distance from the station from the fault to the next fault or the end
    /// of the log (ship lengths), for controller and plant faults.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_excursion_l: Option<f64>,
    /// Distance from the station at the fault's tick (L): the excursion's baseline.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start_error_l: Option<f64>,
    /// Distance from the station at the end of that window (L).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub end_error_l: Option<f64>,
    /// Counts per cause (bad samples: per rejection cause; overload: per miss cause).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub counts: BTreeMap<String, u64>,
    /// Hangs and stalls: how long the process made no progress (s; to the run's end if
    /// it never resumed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
}

/// Thresholds of the derivation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultRules {
    /// Consecutive `controller_absent` misses that make a `controller_lost` when the
    /// supervisor recorded none.
    pub absent_min_run: u64,
    /// Rejected timings this many ticks apart or closer are one `bad_sample` episode.
    pub bad_merge_ticks: u64,
    /// Misses this many periods apart or closer are one cluster.
    pub overload_window_ticks: u64,
    /// Misses a cluster needs to be an `overload`.
    pub overload_min_misses: u64,
    /// At most this many entries per kind; the rest are summed into the last one.
    pub max_per_kind: usize,
    /// Longest start-up wait (s from the first tick to the first accepted state) that is
    /// not a fault.
    pub startup_max_s: f64,
    /// Position alarm limit (L): beyond it, once on station, a `position_lost`.
    pub position_alarm_l: f64,
}

/// The default position alarm limit (ship lengths from the station): beyond it, once on
/// station, a `position_lost` fault (and a `position_alarm` alarm).
pub const POSITION_ALARM_L: f64 = 0.5;

impl Default for FaultRules {
    fn default() -> Self {
        Self {
            absent_min_run: 3,
            bad_merge_ticks: 10,
            overload_window_ticks: 200,
            overload_min_misses: 5,
            max_per_kind: 50,
            startup_max_s: 5.0,
            position_alarm_l: POSITION_ALARM_L,
        }
    }
}

/// What the derivation reads.
pub struct FaultInput<'a> {
    /// Good tick records.
    pub ticks: &'a [&'a TickSample],
    /// Good timing records.
    pub timings: &'a [&'a TimingSample],
    /// The mode of the command answering each tick (by seq).
    pub command_mode: &'a dyn Fn(u64) -> Option<u32>,
    /// The misses, in period order.
    pub misses: &'a [Miss],
    /// (seq, distance from the station in L) of the good states, in seq order.
    pub station_error: &'a [(u64, f64)],
    /// The supervisor's record (empty for a run started by hand).
    pub events: &'a [SupervisorEvent],
    /// The run's time origin (ns).
    pub origin_ns: u64,
    /// The log has no End trailer.
    pub truncated: bool,
    /// A state with the FINAL flag was logged.
    pub final_seen: bool,
}

/// The name of a rejection cause (the contract's own names, [`rejection::name`]).
pub fn rejection_name(r: u32) -> &'static str {
    rejection::name(r)
}

struct Timeline<'a> {
    /// Good ticks sorted by seq.
    ticks: Vec<&'a TickSample>,
    input: &'a FaultInput<'a>,
}

impl<'a> Timeline<'a> {
    fn t_s(&self, t_ns: u64) -> f64 {
        t_ns.saturating_sub(self.input.origin_ns) as f64 / 1e9
    }

    /// The last tick that woke at or before `t_ns` (the first tick if none did).
    fn tick_at(&self, t_ns: u64) -> u64 {
        let i = self.ticks.partition_point(|t| t.wake_ns <= t_ns);
        match i.checked_sub(1) {
            Some(i) => self.ticks[i].seq,
            None => self.ticks.first().map_or(0, |t| t.seq),
        }
    }

    fn wake_of(&self, seq: u64) -> u64 {
        let i = self.ticks.partition_point(|t| t.seq < seq);
        self.ticks.get(i).map_or(0, |t| t.wake_ns)
    }

    fn ticks_from(&self, seq: u64) -> impl Iterator<Item = &&'a TickSample> {
        let i = self.ticks.partition_point(|t| t.seq < seq);
        self.ticks[i..].iter()
    }

    /// First tick ≥ `seq` that missed.
    fn first_miss(&self, seq: u64) -> Option<u64> {
        self.ticks_from(seq).find(|t| !in_time(t)).map(|t| t.seq)
    }

    /// First tick ≥ `seq` on the safe command.
    fn first_safe(&self, seq: u64) -> Option<u64> {
        self.ticks_from(seq)
            .find(|t| t.outcome == outcome::MISSED_SAFE)
            .map(|t| t.seq)
    }

    /// First tick ≥ `seq` in time with an `Auto` command.
    fn first_auto(&self, seq: u64) -> Option<u64> {
        self.ticks_from(seq)
            .find(|t| in_time(t) && (self.input.command_mode)(t.seq) == Some(Mode::Auto as u32))
            .map(|t| t.seq)
    }

    /// First tick ≥ `seq` in time (any mode).
    fn first_in_time(&self, seq: u64) -> Option<u64> {
        self.ticks_from(seq).find(|t| in_time(t)).map(|t| t.seq)
    }

    /// (first, largest, last) distance from the station over seqs `from..to`.
    fn excursion(&self, from: u64, to: u64) -> Option<(f64, f64, f64)> {
        let e = self.input.station_error;
        let i = e.partition_point(|&(s, _)| s < from);
        let j = e.partition_point(|&(s, _)| s < to);
        let w = e.get(i..j).filter(|w| !w.is_empty())?;
        let max = w.iter().map(|&(_, d)| d).fold(0.0, f64::max);
        Some((w[0].1, max, w[w.len() - 1].1))
    }
}

/// The start-up wait: the run's first states, flagged not `VALID` (no position fix yet),
/// held on until the first accepted state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Startup {
    /// States rejected as not valid before the first accepted one.
    pub states_not_valid: u64,
    /// The first accepted state's tick.
    pub first_accepted_tick: u64,
    /// Seconds from the run's first tick to it.
    pub t_s: f64,
}

/// The start-up wait: the run's first states rejected as not valid only, and an accepted
/// state within [`FaultRules::startup_max_s`].
fn startup_of(tl: &Timeline, rules: &FaultRules) -> Option<Startup> {
    let mut timings: Vec<&TimingSample> = tl.input.timings.to_vec();
    timings.sort_by_key(|t| t.seq);
    let first = timings.first()?;
    if first.rejection != rejection::NOT_VALID {
        return None;
    }
    let lead = timings
        .iter()
        .take_while(|t| t.rejection == rejection::NOT_VALID)
        .count();
    let accepted = timings
        .get(lead)
        .filter(|t| t.rejection == rejection::NONE)?;
    let t_s = tl.t_s(tl.wake_of(accepted.seq));
    (t_s <= rules.startup_max_s).then_some(Startup {
        states_not_valid: lead as u64,
        first_accepted_tick: accepted.seq,
        t_s,
    })
}

fn fault(kind: FaultKind, tick: u64, t_s: f64, detail: String) -> Fault {
    Fault {
        kind,
        tick,
        t_s,
        detected_after_ticks: None,
        recovered_after_ticks: None,
        detail,
        max_excursion_l: None,
        start_error_l: None,
        end_error_l: None,
        counts: BTreeMap::new(),
        duration_s: None,
    }
}

/// The sensor bridge's own `reference_lost` episodes (its summary, `bridge.json`:
/// `reference_lost.ranges[] = {first_tick, last_tick, last_usable_t_s, t_s}`) as
/// `reference_lost` faults: no usable state for the bridge's hold limit, so the bridge
/// itself sent the safe orders from `first_tick` to `last_tick`. Recovered the tick
/// after `last_tick` unless that is the run's last tick (`last_run_tick`). Episodes the
/// summary could not list (`not_listed`) are named in the last fault's detail.
/// `t_of` gives a tick's time since the run's first tick (s).
pub fn bridge_reference_lost(
    bridge: &serde_json::Value,
    last_run_tick: Option<u64>,
    t_of: &dyn Fn(u64) -> f64,
) -> Vec<Fault> {
    let lost = &bridge["reference_lost"];
    let limit = lost["hold_limit_s"].as_f64().unwrap_or(f64::NAN);
    let mut out: Vec<Fault> = lost["ranges"]
        .as_array()
        .map(Vec::as_slice)
        .unwrap_or_default()
        .iter()
        .filter_map(|r| {
            let (first, last) = (r["first_tick"].as_u64()?, r["last_tick"].as_u64()?);
            let last = last.max(first);
            let held = r["t_s"].as_f64().unwrap_or(f64::NAN)
                - r["last_usable_t_s"].as_f64().unwrap_or(f64::NAN);
            let mut f = fault(
                FaultKind::ReferenceLost,
                first,
                t_of(first),
                format!(
                    "sensor bridge: no usable state for {held:.2} s (hold limit {limit} s); safe orders sent ticks {first}-{last}"
                ),
            );
            f.detected_after_ticks = Some(0);
            f.recovered_after_ticks = match last_run_tick {
                Some(end) if last < end => Some(last + 1 - first),
                _ => None,
            };
            f.counts.insert("safe_order_ticks".into(), last + 1 - first);
            Some(f)
        })
        .collect();
    let not_listed = lost["not_listed"].as_u64().unwrap_or(0);
    if let (Some(f), true) = (out.last_mut(), not_listed > 0) {
        f.detail
            .push_str(&format!("; {not_listed} later episodes not listed"));
    }
    out
}

/// Test helpers for other analysis modules.
#[cfg(test)]
pub(crate) mod tests_support {
    use super::*;

    /// A bare fault of `kind` at `tick`.
    pub fn fault_of(kind: FaultKind, tick: u64) -> Fault {
        fault(kind, tick, tick as f64, String::new())
    }
}

fn counts_text(c: &BTreeMap<String, u64>) -> String {
    c.iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The faults of a run, sorted by tick, and its start-up wait (not a fault) if it had one.
pub fn derive(input: &FaultInput, rules: &FaultRules) -> (Vec<Fault>, Option<Startup>) {
    let mut ticks = input.ticks.to_vec();
    ticks.sort_by_key(|t| t.seq);
    ticks.dedup_by_key(|t| t.seq);
    let tl = Timeline { ticks, input };
    let mut out = Vec::new();
    process_events(&tl, &mut out);
    position_lost(&tl, rules, &mut out);
    absent_runs(&tl, rules, &mut out);
    let startup = startup_of(&tl, rules);
    bad_samples(&tl, startup, &mut out, rules);
    overload(&tl, rules, &mut out);
    out.sort_by(|a, b| a.tick.cmp(&b.tick).then(a.kind.cmp(&b.kind)));
    excursions(&tl, &mut out);
    (cap(out, rules.max_per_kind), startup)
}

/// The operator's stop of the run (a SIGINT or SIGTERM to `bench run`): not a fault.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stop {
    /// The last tick that ran before it.
    pub tick: u64,
    /// Seconds since the run's first tick.
    pub t_s: f64,
}

/// The operator's stop in the supervisor's record, if there is one.
pub fn operator_stop(input: &FaultInput) -> Option<Stop> {
    let e = input
        .events
        .iter()
        .find(|e| e.role == "operator" && e.event == EventKind::Stopped)?;
    let mut ticks = input.ticks.to_vec();
    ticks.sort_by_key(|t| t.seq);
    let tl = Timeline { ticks, input };
    Some(Stop {
        tick: tl.tick_at(e.t_ns),
        t_s: tl.t_s(e.t_ns),
    })
}

/// A crash the watchdog caused by killing a hung process (its hang is the fault).
fn killed_as_hung(e: &SupervisorEvent) -> bool {
    e.exit
        .as_deref()
        .is_some_and(|x| x.contains("killed by the supervisor"))
}

impl Timeline<'_> {
    /// The first tick the controller left unanswered at or before `seen` (the tick at
    /// which the supervisor saw it gone or hung).
    fn first_unanswered(&self, seen: u64) -> u64 {
        self.ticks
            .iter()
            .rev()
            .skip_while(|t| t.seq > seen)
            .find(|t| (self.input.command_mode)(t.seq).is_some())
            .map_or(seen, |t| (t.seq + 1).min(seen))
    }

    /// Appends to `f` how the loop rode out a controller outage from tick `k`: the hold,
    /// the safe command, the return of commands and of automatic control.
    fn controller_outage(&self, f: &mut Fault, k: u64) {
        let Some(m) = self.first_miss(k) else {
            return;
        };
        f.detail += &format!("; the plant held from tick {m}");
        if let Some(s) = self.first_safe(m) {
            f.detail += &format!(", safe command from tick {s}");
        }
        if let Some(b) = self.first_in_time(m) {
            f.detail += &format!("; commands in time again at tick {b}");
        }
        let auto = self.first_auto(m);
        match auto {
            Some(a) => f.detail += &format!(", automatic control at tick {a}"),
            None => f.detail += "; automatic control never resumed",
        }
        f.recovered_after_ticks = auto.map(|a| a - k);
    }
}

fn process_events(tl: &Timeline, out: &mut Vec<Fault>) {
    let all = tl.input.events;
    // After an operator's stop, every end is the stop's.
    let ev = match all
        .iter()
        .position(|e| e.role == "operator" && e.event == EventKind::Stopped)
    {
        Some(i) => &all[..i],
        None => all,
    };
    let stopped = ev.len() < all.len();
    let end_ns = tl.ticks.last().map_or(0, |t| t.wake_ns);
    for (n, e) in ev.iter().enumerate() {
        let k = tl.tick_at(e.t_ns);
        let t_s = tl.t_s(e.t_ns);
        let exit = e.exit.clone().unwrap_or_default();
        let later = &ev[n + 1..];
        let next_start = |role: &str| {
            later
                .iter()
                .find(|x| x.role == role && x.event == EventKind::Started)
        };
        // The resumption of this hang, if the process resumed (same start).
        let resumed = || {
            later
                .iter()
                .find(|x| x.role == e.role && x.pid == e.pid && x.event == EventKind::Resumed)
        };
        let stall_ms = e.stalled_ms.unwrap_or(0);
        let stall_ns = stall_ms.saturating_mul(1_000_000);
        match (e.role.as_str(), e.event) {
            ("controller", EventKind::Crashed) if !killed_as_hung(e) => {
                // The supervisor notices within its poll; the controller died after the
                // last tick it answered: the fault is the first tick it left unanswered.
                let seen = k;
                let k = tl.first_unanswered(seen);
                let mut f = fault(
                    FaultKind::ControllerLost,
                    k,
                    tl.t_s(tl.wake_of(k)),
                    format!(
                        "the controller (pid {}) ended by {exit}, last answer before tick {k}, seen by the supervisor at tick {seen}",
                        e.pid.unwrap_or(0)
                    ),
                );
                f.detected_after_ticks = tl.first_miss(k).map(|m| m - k);
                tl.controller_outage(&mut f, k);
                if next_start("controller").is_none() {
                    f.detail += "; not restarted";
                }
                out.push(f);
            }
            ("controller", EventKind::Hung) => {
                // Declared hung now, after `stalled_ms` without progress: the fault is
                // the first tick it left unanswered; detected when the watchdog said so.
                let seen = k;
                let k = tl.first_unanswered(seen);
                let mut f = fault(
                    FaultKind::ControllerHung,
                    k,
                    tl.t_s(tl.wake_of(k)),
                    format!(
                        "the controller (pid {}) made no progress for {stall_ms} ms: declared hung at tick {seen}",
                        e.pid.unwrap_or(0)
                    ),
                );
                f.detected_after_ticks = Some(seen.saturating_sub(k));
                let killed = later
                    .iter()
                    .find(|x| x.role == "controller" && x.pid == e.pid && killed_as_hung(x));
                match (killed, resumed()) {
                    (Some(_), _) => {
                        f.detail += "; killed";
                        if next_start("controller").is_some() {
                            f.detail += " and restarted";
                        }
                        f.duration_s = Some(stall_ms as f64 / 1e3);
                    }
                    (None, Some(r)) => {
                        let len = r.stalled_ms.unwrap_or(0);
                        f.detail += &format!("; progressed again after {len} ms");
                        f.duration_s = Some(len as f64 / 1e3);
                    }
                    (None, None) => {
                        f.detail += "; never progressed again";
                        f.duration_s =
                            Some((end_ns.saturating_sub(e.t_ns) + stall_ns) as f64 / 1e9);
                    }
                }
                tl.controller_outage(&mut f, k);
                out.push(f);
            }
            ("controller", EventKind::Started) if e.attempt > 0 => {
                let mut f = fault(
                    FaultKind::ControllerRestarted,
                    k,
                    t_s,
                    format!(
                        "restart {} (pid {}) after a back-off of {} ms",
                        e.attempt,
                        e.pid.unwrap_or(0),
                        e.backoff_ms.unwrap_or(0)
                    ),
                );
                let auto = tl.first_auto(k);
                if let Some(b) = tl.first_in_time(k) {
                    f.detail += &format!("; first in-time command at tick {b}");
                }
                if let Some(a) = auto {
                    f.detail += &format!(", warmed up and automatic at tick {a}");
                }
                f.detected_after_ticks = Some(0);
                f.recovered_after_ticks = auto.map(|a| a - k);
                out.push(f);
            }
            ("plant" | "sensor-bridge", EventKind::Crashed) => {
                let last = tl.ticks.last().map_or(0, |t| t.seq);
                let mut f = fault(
                    FaultKind::PlantLost,
                    last,
                    t_s,
                    format!(
                        "the {} (pid {}) ended by {exit} after tick {last}",
                        e.role,
                        e.pid.unwrap_or(0)
                    ),
                );
                f.detected_after_ticks = Some(0);
                out.push(f);
            }
            ("plant" | "sensor-bridge", EventKind::Hung) => {
                // The last tick before the stall; no tick runs during it.
                let k0 = tl.tick_at(e.t_ns.saturating_sub(stall_ns));
                let mut f = fault(
                    FaultKind::PlantStalled,
                    k0,
                    tl.t_s(e.t_ns.saturating_sub(stall_ns)),
                    format!(
                        "the {} (pid {}) made no progress after tick {k0}: declared stalled after {stall_ms} ms",
                        e.role,
                        e.pid.unwrap_or(0)
                    ),
                );
                f.detected_after_ticks = Some(k.saturating_sub(k0));
                match resumed() {
                    Some(r) => {
                        let len = r.stalled_ms.unwrap_or(0);
                        let back = tl
                            .ticks
                            .iter()
                            .find(|t| t.wake_ns >= r.t_ns.saturating_sub(5_000_000).max(e.t_ns))
                            .map(|t| t.seq);
                        f.detail += &format!("; ticking again after {len} ms");
                        if let Some(b) = back {
                            f.detail += &format!(" (tick {b})");
                        }
                        f.duration_s = Some(len as f64 / 1e3);
                        f.recovered_after_ticks = back.map(|b| b.saturating_sub(k0));
                    }
                    None => {
                        f.detail += "; never ticked again";
                        f.duration_s =
                            Some((end_ns.saturating_sub(e.t_ns) + stall_ns) as f64 / 1e9);
                    }
                }
                out.push(f);
            }
            ("logger", EventKind::Crashed) if !killed_as_hung(e) => {
                let write_failed = e.exit.as_deref()
                    == Some(format!("exit code {}", shared::cli::EXIT_RECORD_INCOMPLETE).as_str());
                let mut f = if write_failed {
                    fault(
                        FaultKind::LogLost,
                        k,
                        t_s,
                        format!(
                            "the logger (pid {}) could not write the run log after tick {k} ({exit}: a full disk or an I/O error)",
                            e.pid.unwrap_or(0)
                        ),
                    )
                } else {
                    fault(
                        FaultKind::LoggerLost,
                        k,
                        t_s,
                        format!("the logger (pid {}) ended by {exit}", e.pid.unwrap_or(0)),
                    )
                };
                f.detected_after_ticks = Some(0);
                let back = next_start("logger")
                    .and_then(|s| tl.ticks.iter().find(|t| t.wake_ns >= s.t_ns))
                    .map(|t| t.seq);
                match back {
                    Some(b) if write_failed => {
                        f.detail += &format!(
                            "; logging resumed at tick {b}: ticks {}–{} are not in the record",
                            k + 1,
                            b.saturating_sub(1)
                        );
                    }
                    Some(b) => f.detail += &format!("; logging resumed at tick {b}"),
                    None if next_start("logger").is_some() => {}
                    None if write_failed => {
                        f.detail += &format!(
                            "; not logged again: ticks {} to the end of the run are not in the record",
                            k + 1
                        );
                    }
                    None => f.detail += "; not restarted: later ticks are not in the log",
                }
                f.recovered_after_ticks = back.map(|b| b.saturating_sub(k));
                out.push(f);
            }
            ("logger", EventKind::Hung) => {
                let k0 = tl.tick_at(e.t_ns.saturating_sub(stall_ns));
                let mut f = fault(
                    FaultKind::LoggerHung,
                    k0,
                    tl.t_s(e.t_ns.saturating_sub(stall_ns)),
                    format!(
                        "the logger (pid {}) made no progress for {stall_ms} ms: declared hung at tick {k}",
                        e.pid.unwrap_or(0)
                    ),
                );
                f.detected_after_ticks = Some(k.saturating_sub(k0));
                let back_at = match resumed() {
                    Some(r) => {
                        let len = r.stalled_ms.unwrap_or(0);
                        f.detail += &format!("; progressed again after {len} ms");
                        f.duration_s = Some(len as f64 / 1e3);
                        Some(r.t_ns)
                    }
                    None => {
                        f.duration_s = Some(stall_ms as f64 / 1e3);
                        next_start("logger").map(|s| {
                            f.detail += "; killed and restarted";
                            s.t_ns
                        })
                    }
                };
                if let Some(at) = back_at {
                    let back = tl.ticks.iter().find(|t| t.wake_ns >= at).map(|t| t.seq);
                    if let Some(b) = back {
                        f.detail += &format!("; logging again from tick {b}");
                    }
                    f.recovered_after_ticks = back.map(|b| b.saturating_sub(k0));
                }
                out.push(f);
            }
            ("logger", EventKind::Started) if e.attempt > 0 => {
                let back = tl.ticks.iter().find(|t| t.wake_ns >= e.t_ns).map(|t| t.seq);
                let mut f = fault(
                    FaultKind::LoggerRestarted,
                    k,
                    t_s,
                    format!(
                        "restart {} (pid {}) after a back-off of {} ms, new log segment",
                        e.attempt,
                        e.pid.unwrap_or(0),
                        e.backoff_ms.unwrap_or(0)
                    ),
                );
                f.detected_after_ticks = Some(0);
                f.recovered_after_ticks = back.map(|b| b.saturating_sub(k));
                out.push(f);
            }
            _ => {}
        }
    }
    if stopped {
        return;
    }
    // Without a supervisor record of it: the log's own evidence.
    let recorded = |role: &str| {
        ev.iter()
            .any(|e| e.role == role && e.event == EventKind::Crashed)
    };
    let last = tl.ticks.last();
    if tl.input.truncated && !recorded("logger") {
        if let Some(t) = last {
            let mut f = fault(
                FaultKind::LoggerLost,
                t.seq,
                tl.t_s(t.wake_ns),
                format!(
                    "the log has no End trailer: the logger stopped after tick {}",
                    t.seq
                ),
            );
            f.detected_after_ticks = Some(0);
            out.push(f);
        }
    }
    if !tl.input.final_seen && !tl.input.truncated && !recorded("plant") {
        if let Some(t) = last {
            let mut f = fault(
                FaultKind::PlantLost,
                t.seq,
                tl.t_s(t.wake_ns),
                format!(
                    "the log ends at tick {} without the plant's final state",
                    t.seq
                ),
            );
            f.detected_after_ticks = Some(0);
            out.push(f);
        }
    }
}

/// The share of the position alarm limit within which the ship is *on station* and the
/// alarm armed: half (the position warning limit, 0.25 L, with the default 0.5 L).
pub const POSITION_ARM_SHARE: f64 = 0.5;

/// The ship further from the station than the position alarm limit, once on station:
/// one fault per excursion beyond the limit. On station = first within
/// [`POSITION_ARM_SHARE`] of the limit, as a DP console arms its position alarm only
/// once the vessel is on position: an approach that crosses the limit and, on the
/// measured (noisy) position, grazes back over it before it has arrived is no loss of
/// position (GNSS noise of σ 1 m did that on 4 of 20 GNSS + gyro runs).
fn position_lost(tl: &Timeline, rules: &FaultRules, out: &mut Vec<Fault>) {
    let limit = rules.position_alarm_l;
    let e = tl.input.station_error;
    let Some(arm) = e.iter().position(|&(_, d)| d <= POSITION_ARM_SHARE * limit) else {
        return;
    };
    let mut i = arm;
    while i < e.len() {
        if e[i].1 <= limit || e[i].1.is_nan() {
            i += 1;
            continue;
        }
        let (first, _) = e[i];
        let j = e[i..].iter().position(|&(_, d)| d <= limit).map(|n| i + n);
        let max = e[i..j.unwrap_or(e.len())]
            .iter()
            .map(|&(_, d)| d)
            .fold(0.0, f64::max);
        let mut f = fault(
            FaultKind::PositionLost,
            first,
            tl.t_s(tl.wake_of(first)),
            format!("the ship went {max:.3} L from the station, beyond the position alarm limit of {limit} L"),
        );
        f.detected_after_ticks = Some(0);
        f.max_excursion_l = Some(max);
        match j {
            Some(j) => {
                f.detail += &format!("; back within it at tick {}", e[j].0);
                f.recovered_after_ticks = Some(e[j].0 - first);
                i = j;
            }
            None => {
                f.detail += "; never back within it";
                i = e.len();
            }
        }
        out.push(f);
    }
}

/// The controller outages among `faults` (`controller_lost`, `controller_hung`) as tick
/// ranges from the fault to automatic control again (`u64::MAX`: never).
fn controller_outages(faults: &[Fault]) -> Vec<(u64, u64)> {
    faults
        .iter()
        .filter(|f| {
            matches!(
                f.kind,
                FaultKind::ControllerLost | FaultKind::ControllerHung
            )
        })
        .map(|f| {
            (
                f.tick,
                f.recovered_after_ticks
                    .map_or(u64::MAX, |r| f.tick.saturating_add(r)),
            )
        })
        .collect()
}

/// Runs of `controller_absent` misses not explained by a recorded controller crash.
fn absent_runs(tl: &Timeline, rules: &FaultRules, out: &mut Vec<Fault>) {
    // Outages already explained, as tick (seq) ranges.
    let mut known = controller_outages(out);
    let mut runs: Vec<(u64, u64, u64)> = Vec::new(); // first period, last period, misses
    for m in tl
        .input
        .misses
        .iter()
        .filter(|m| m.cause == Cause::ControllerAbsent)
    {
        let last = m.period + m.count - 1;
        match runs.last_mut() {
            Some(r) if m.period <= r.1 + 1 => {
                r.1 = last;
                r.2 += m.count;
            }
            _ => runs.push((m.period, last, m.count)),
        }
    }
    // Periods equal seqs until periods are skipped; the tick of a period is the first
    // tick that ran in it or after it (the closest the log can say).
    let seq_of = |period: u64| {
        tl.ticks
            .iter()
            .find(|t| t.period >= period)
            .map_or(period, |t| t.seq)
    };
    for (first, last, n) in runs {
        let (seq, seq_last) = (seq_of(first), seq_of(last));
        // Compared in ticks, not periods: after skipped periods a period index runs ahead
        // of its tick, and a run inside a recorded outage must not count as a new one.
        if n < rules.absent_min_run || known.iter().any(|&(a, b)| seq <= b && seq_last >= a) {
            continue;
        }
        let mut f = fault(
            FaultKind::ControllerLost,
            seq,
            tl.t_s(tl.wake_of(seq)),
            format!(
                "no controller answered periods {first}–{last} ({n} misses; no supervisor record)"
            ),
        );
        f.detected_after_ticks = Some(0);
        let auto = tl.first_auto(seq_last);
        if let Some(a) = auto {
            f.detail += &format!("; automatic control at tick {a}");
        }
        f.recovered_after_ticks = auto.map(|a| a - seq);
        known.push((seq, auto.unwrap_or(u64::MAX)));
        out.push(f);
    }
}

fn bad_samples(tl: &Timeline, wait: Option<Startup>, out: &mut Vec<Fault>, rules: &FaultRules) {
    rejection_episodes(tl, wait, out, rules, false);
    rejection_episodes(tl, wait, out, rules, true);
}

/// Episodes of rejected states: the `reference_lost` ones (`lost`) or all others.
fn rejection_episodes(
    tl: &Timeline,
    wait: Option<Startup>,
    out: &mut Vec<Fault>,
    rules: &FaultRules,
    lost: bool,
) {
    let mut rejected: Vec<&TimingSample> = tl
        .input
        .timings
        .iter()
        .copied()
        .filter(|t| t.rejection != rejection::NONE)
        .filter(|t| (t.rejection == rejection::REFERENCE_LOST) == lost)
        .filter(|t| wait.is_none_or(|w| t.seq >= w.first_accepted_tick))
        .collect();
    rejected.sort_by_key(|t| t.seq);
    let mut accepted: Vec<u64> = tl
        .input
        .timings
        .iter()
        .filter(|t| t.rejection == rejection::NONE)
        .map(|t| t.seq)
        .collect();
    accepted.sort_unstable();
    let mut episodes: Vec<(u64, u64, BTreeMap<String, u64>)> = Vec::new();
    for t in rejected {
        match episodes.last_mut() {
            Some(e) if t.seq <= e.1 + rules.bad_merge_ticks => {
                e.1 = t.seq;
                *e.2.entry(rejection_name(t.rejection).into()).or_insert(0) += 1;
            }
            _ => episodes.push((
                t.seq,
                t.seq,
                BTreeMap::from([(rejection_name(t.rejection).to_string(), 1)]),
            )),
        }
    }
    for (first, last, counts) in episodes {
        let n: u64 = counts.values().sum();
        let back = accepted
            .get(accepted.partition_point(|&s| s <= last))
            .copied();
        let text = if lost {
            format!(
                "position or heading reference lost past the dead-reckoning limit on {n} \
                 ticks over {first}–{last}; the safe orders were commanded"
            )
        } else {
            format!(
                "{n} states rejected over ticks {first}–{last} ({}); the last valid command was held",
                counts_text(&counts)
            )
        };
        let kind = if lost {
            FaultKind::ReferenceLost
        } else {
            FaultKind::BadSample
        };
        let mut f = fault(kind, first, tl.t_s(tl.wake_of(first)), text);
        f.detected_after_ticks = Some(0);
        f.recovered_after_ticks = back.map(|b| b - first);
        f.counts = counts;
        out.push(f);
    }
}

fn overload(tl: &Timeline, rules: &FaultRules, out: &mut Vec<Fault>) {
    // Misses inside a controller outage (lost or hung, until automatic control again)
    // are that fault's, not the machine's: a SIGSTOPped controller is still "running",
    // so its misses read as late wake-ups.
    let outages = controller_outages(out);
    let in_outage = |m: &Miss| {
        m.seq
            .is_some_and(|s| outages.iter().any(|&(a, b)| s >= a && s <= b))
    };
    // (first period, last period, first tick seq, misses per cause)
    type Cluster = (u64, u64, Option<u64>, BTreeMap<String, u64>);
    let mut clusters: Vec<Cluster> = Vec::new();
    for m in tl
        .input
        .misses
        .iter()
        .filter(|m| m.cause != Cause::ControllerAbsent && !in_outage(m))
    {
        let last = m.period + m.count - 1;
        match clusters.last_mut() {
            Some(c) if m.period <= c.1 + rules.overload_window_ticks => {
                c.1 = last;
                c.2 = c.2.or(m.seq);
                *c.3.entry(m.cause.name().into()).or_insert(0) += m.count;
            }
            _ => clusters.push((
                m.period,
                last,
                m.seq,
                BTreeMap::from([(m.cause.name().to_string(), m.count)]),
            )),
        }
    }
    for (first, last, seq, counts) in clusters {
        let n: u64 = counts.values().sum();
        if n < rules.overload_min_misses {
            continue;
        }
        let tick = seq.unwrap_or(first);
        let mut f = fault(
            FaultKind::Overload,
            tick,
            tl.t_s(tl.wake_of(tick)),
            format!(
                "{n} deadline misses over periods {first}–{last} ({}); the plant held the last command on each",
                counts_text(&counts)
            ),
        );
        f.detected_after_ticks = Some(0);
        f.recovered_after_ticks = Some(last + 1 - first);
        f.counts = counts;
        out.push(f);
    }
}

/// Station excursion of controller and plant faults, up to the next fault of those
/// kinds (or the end of the log).
fn excursions(tl: &Timeline, out: &mut [Fault]) {
    let main = |k: FaultKind| {
        matches!(
            k,
            FaultKind::ControllerLost
                | FaultKind::ControllerHung
                | FaultKind::PlantLost
                | FaultKind::PlantStalled
        )
    };
    let starts: Vec<u64> = out
        .iter()
        .filter(|f| main(f.kind))
        .map(|f| f.tick)
        .collect();
    for f in out.iter_mut().filter(|f| main(f.kind)) {
        let end = starts
            .iter()
            .copied()
            .find(|&s| s > f.tick)
            .unwrap_or(u64::MAX);
        if let Some((first, max, last)) = tl.excursion(f.tick, end) {
            f.start_error_l = Some(first);
            f.max_excursion_l = Some(max);
            f.end_error_l = Some(last);
        }
    }
}

fn cap(faults: Vec<Fault>, max: usize) -> Vec<Fault> {
    let mut seen: BTreeMap<FaultKind, usize> = BTreeMap::new();
    let mut out: Vec<Fault> = Vec::with_capacity(faults.len().min(8 * max));
    let mut extra: BTreeMap<FaultKind, (usize, u64)> = BTreeMap::new();
    for f in faults {
        let n = seen.entry(f.kind).or_insert(0);
        *n += 1;
        if *n <= max {
            out.push(f);
        } else {
            let e = extra.entry(f.kind).or_insert((0, f.tick));
            e.0 += 1;
        }
    }
    for (kind, (n, tick)) in extra {
        let mut f = fault(
            kind,
            tick,
            0.0,
            format!(
                "{n} more {} entries from tick {tick} on, not listed",
                kind.name()
            ),
        );
        f.t_s = f64::NAN;
        out.push(f);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::fixture::*;
    use crate::analysis::Settings;
    use crate::recorder::RunLog;

    fn ev(t_ns: u64, role: &str, event: EventKind, attempt: u32) -> SupervisorEvent {
        SupervisorEvent {
            t_ns,
            role: role.into(),
            event,
            attempt,
            pid: Some(42),
            exit: (event == EventKind::Crashed).then(|| "signal 9 (SIGKILL)".into()),
            stalled_ms: None,
            backoff_ms: (attempt > 0).then_some(100),
        }
    }

    fn faults_of(log: &RunLog, events: &[SupervisorEvent]) -> Vec<Fault> {
        analyse_with(log, events).faults
    }

    fn analyse_with(log: &RunLog, events: &[SupervisorEvent]) -> crate::analysis::Analysis {
        crate::analysis::analyse_run(log, events, &Settings::default())
    }

    fn due(k: u64) -> u64 {
        T0 + k * P
    }

    /// A 100-tick run whose controller is gone for ticks 30–49, then warms up
    /// (hold commands) for 50–54 and is automatic from 55.
    fn controller_gap() -> RunLog {
        controller_gap_with(|k| k)
    }

    /// [`controller_gap`] with tick k run in scheduled period `period(k)`.
    fn controller_gap_with(period: impl Fn(u64) -> u64) -> RunLog {
        let mut log = run_n(100, period);
        for k in 30..50 {
            unanswered(&mut log, k);
        }
        for k in 40..50 {
            tick(&mut log, k).outcome = outcome::MISSED_SAFE;
        }
        for k in 50..55 {
            cmd(&mut log, k).mode = Mode::WarmingUp as u32;
        }
        for s in &mut log.states {
            // 1 L = 160.93 m for the Mariner: drift away during the gap, then back.
            let d = match s.seq {
                0..30 => 0.0,
                30..60 => (s.seq - 29) as f64 * 10.0,
                _ => (300.0 - (s.seq - 59) as f64 * 10.0).max(0.0),
            };
            s.x = d;
        }
        plant_outcomes(&mut log);
        log.header.scenario_toml = shared::Scenario::builtin("dp-calm")
            .map(|s| s.to_toml_string())
            .unwrap_or_default();
        for s in &mut log.states {
            let t = shared::Scenario::builtin("dp-calm").unwrap().target;
            s.x += t.x * 160.93;
            s.y = t.y * 160.93;
            s.psi = t.psi_deg.to_radians();
        }
        log.states.last_mut().unwrap().flags |= shared::sample::state_flags::FINAL;
        log
    }

    /// Catches a controller crash that is not placed at its tick, a detection or
    /// recovery counted from the wrong tick (recovery must wait for automatic control,
    /// not the warming-up commands), or a missing excursion.
    #[test]
    fn a_recorded_controller_crash_and_restart_are_timed_from_the_log() {
        let log = controller_gap();
        let events = [
            ev(due(32) + 500_000, "controller", EventKind::Crashed, 0),
            ev(due(45) + 20_000, "controller", EventKind::Started, 1),
        ];
        let f = faults_of(&log, &events);
        let kinds: Vec<FaultKind> = f.iter().map(|f| f.kind).collect();
        // The drift to 1.86 L passes the 0.5 L position alarm limit at tick 38.
        assert_eq!(
            kinds,
            [
                FaultKind::ControllerLost,
                FaultKind::PositionLost,
                FaultKind::ControllerRestarted
            ],
            "{f:#?}"
        );
        assert_eq!(f[1].tick, 38);
        let f = [f[0].clone(), f[2].clone()];
        let lost = &f[0];
        // Last answered 29: lost from 30, where the plant missed at once.
        assert_eq!(lost.tick, 30);
        assert_eq!(lost.detected_after_ticks, Some(0));
        assert_eq!(lost.recovered_after_ticks, Some(55 - 30));
        assert!(lost.detail.contains("supervisor at tick 32"), "{lost:?}");
        assert!(
            lost.detail.contains("safe command from tick 40"),
            "{lost:?}"
        );
        assert!(lost.detail.contains("in time again at tick 50"), "{lost:?}");
        assert!(lost.detail.contains("SIGKILL"), "{lost:?}");
        let max = lost.max_excursion_l.unwrap();
        assert!((max - 300.0 / 160.93).abs() < 0.01, "{max}");
        assert!(lost.end_error_l.unwrap() < 0.01);
        assert!((lost.start_error_l.unwrap() - 10.0 / 160.93).abs() < 0.01);
        // Seconds since tick 0 woke (half a period before T0).
        // Tick 30's wake-up, 10 µs after its due time.
        assert!((lost.t_s - (30 * P + 10_000 + P / 2) as f64 / 1e9).abs() < 1e-9);
        let re = &f[1];
        assert_eq!(re.tick, 45);
        assert_eq!(re.recovered_after_ticks, Some(10));
        assert_eq!(re.detected_after_ticks, Some(0));
    }

    /// Catches a controller gap in a run without a supervisor (started by hand) going
    /// unreported, or a recorded one being reported twice.
    #[test]
    fn an_unrecorded_controller_gap_is_found_in_the_misses_once() {
        let log = controller_gap();
        let f = faults_of(&log, &[]);
        let f: Vec<Fault> = f
            .into_iter()
            .filter(|f| f.kind != FaultKind::PositionLost)
            .collect();
        assert_eq!(f.len(), 1, "{f:#?}");
        assert_eq!(f[0].kind, FaultKind::ControllerLost);
        assert_eq!(f[0].tick, 30);
        assert_eq!(f[0].recovered_after_ticks, Some(25));
        let with = faults_of(
            &log,
            &[ev(due(29) + 900_000, "controller", EventKind::Crashed, 0)],
        );
        assert_eq!(
            with.iter()
                .filter(|f| f.kind == FaultKind::ControllerLost)
                .count(),
            1,
            "{with:#?}"
        );
    }

    /// Catches one controller outage reported as many when periods were skipped before
    /// it (a loaded machine): the misses' period indices then run ahead of the ticks, and
    /// runs of misses inside the recorded outage must still be recognised as that outage.
    #[test]
    fn a_recorded_outage_after_skipped_periods_is_one_fault() {
        let log = controller_gap_with(|k| if k < 20 { k } else { k + 300 });
        let due = |k: u64| T0 + (k + 300) * P;
        let events = [
            ev(due(32) + 500_000, "controller", EventKind::Crashed, 0),
            ev(due(45) + 20_000, "controller", EventKind::Started, 1),
        ];
        let f = faults_of(&log, &events);
        let lost: Vec<&Fault> = f
            .iter()
            .filter(|f| f.kind == FaultKind::ControllerLost)
            .collect();
        assert_eq!(lost.len(), 1, "{f:#?}");
        assert_eq!(lost[0].tick, 30);
        assert_eq!(lost[0].recovered_after_ticks, Some(25));
    }

    /// Catches rejected states that are not reported, not counted per cause, or whose
    /// episodes are not split when good samples come back for long.
    #[test]
    fn rejected_states_are_episodes_counted_per_cause() {
        let mut log = run_n(100, |k| k);
        for k in [10, 11, 13] {
            timing(&mut log, k).rejection = rejection::NON_FINITE;
        }
        timing(&mut log, 12).rejection = rejection::OUT_OF_SEQUENCE;
        timing(&mut log, 70).rejection = rejection::IMPLAUSIBLE_JUMP;
        log.states.last_mut().unwrap().flags |= shared::sample::state_flags::FINAL;
        let f = faults_of(&log, &[]);
        assert_eq!(f.len(), 2, "{f:#?}");
        assert!(f.iter().all(|f| f.kind == FaultKind::BadSample));
        assert_eq!(f[0].tick, 10);
        assert_eq!(f[0].counts["non_finite"], 3);
        assert_eq!(f[0].counts["out_of_sequence"], 1);
        assert_eq!(f[0].recovered_after_ticks, Some(4));
        assert_eq!(f[1].tick, 70);
        assert_eq!(f[1].counts["implausible_jump"], 1);
        assert_eq!(f[1].recovered_after_ticks, Some(1));
    }

    /// Catches a lost reference reported as a bad sample, merged with one, or not at all:
    /// a run of `reference_lost` steps is its own `reference_lost` fault with its tick
    /// range and recovery, beside a separate `bad_sample` episode.
    #[test]
    fn a_lost_reference_is_its_own_fault() {
        let mut log = run_n(100, |k| k);
        for k in 40..60 {
            timing(&mut log, k).rejection = rejection::REFERENCE_LOST;
        }
        timing(&mut log, 38).rejection = rejection::NON_FINITE;
        log.states.last_mut().unwrap().flags |= shared::sample::state_flags::FINAL;
        let f = faults_of(&log, &[]);
        let lost: Vec<_> = f
            .iter()
            .filter(|f| f.kind == FaultKind::ReferenceLost)
            .collect();
        assert_eq!(lost.len(), 1, "{f:#?}");
        assert_eq!(
            (lost[0].tick, lost[0].recovered_after_ticks),
            (40, Some(20))
        );
        assert_eq!(lost[0].counts["reference_lost"], 20);
        assert_eq!(lost[0].kind.name(), "reference_lost");
        let bad: Vec<_> = f
            .iter()
            .filter(|f| f.kind == FaultKind::BadSample)
            .collect();
        assert_eq!(bad.len(), 1, "{f:#?}");
        assert_eq!(
            (bad[0].tick, bad[0].counts.get("reference_lost")),
            (38, None)
        );
    }

    /// Catches the bridge's `reference_lost` episodes left out of the report's faults, or
    /// given the wrong tick range or recovery: two episodes from a bridge summary become
    /// two faults at their first ticks, the first recovered the tick after its last, the
    /// second (to the run's end) never.
    #[test]
    fn the_bridges_reference_lost_episodes_become_faults_with_their_ticks() {
        let b = serde_json::json!({"reference_lost": {"hold_limit_s": 2.0, "episodes": 2,
            "ticks": 31, "not_listed": 0, "ranges": [
            {"first_tick": 100, "last_tick": 119, "last_usable_t_s": 1.0, "t_s": 3.02},
            {"first_tick": 140, "last_tick": 150, "last_usable_t_s": 4.0, "t_s": 6.0}]}});
        let f = bridge_reference_lost(&b, Some(150), &|k| k as f64 * 0.02);
        assert_eq!(f.len(), 2, "{f:#?}");
        assert!(f.iter().all(|f| f.kind == FaultKind::ReferenceLost));
        assert_eq!((f[0].tick, f[0].recovered_after_ticks), (100, Some(20)));
        assert_eq!((f[1].tick, f[1].recovered_after_ticks), (140, None));
        assert_eq!(f[0].counts["safe_order_ticks"], 20);
        assert!((f[0].t_s - 2.0).abs() < 1e-12);
        assert!(f[0].detail.contains("ticks 100-119"), "{}", f[0].detail);
        assert!(bridge_reference_lost(&serde_json::json!({}), None, &|_| 0.0).is_empty());
    }

    /// Catches a healthy sensor-bridge run reported with a fault: its first states have
    /// no position fix yet (not `VALID`); held on until the first accepted state within
    /// the start-up limit, they are the start-up wait, not a `bad_sample`. A later
    /// not-valid episode is still a fault.
    #[test]
    fn a_first_fix_wait_is_start_up_not_a_fault() {
        let mut log = run_n(100, |k| k);
        for k in [0, 1, 2] {
            timing(&mut log, k).rejection = rejection::NOT_VALID;
        }
        timing(&mut log, 60).rejection = rejection::NOT_VALID;
        log.states.last_mut().unwrap().flags |= shared::sample::state_flags::FINAL;
        let a = analyse_with(&log, &[]);
        let w = a.startup.expect("a start-up wait");
        assert_eq!((w.states_not_valid, w.first_accepted_tick), (3, 3));
        assert_eq!(a.faults.len(), 1, "{:#?}", a.faults);
        assert_eq!(a.faults[0].kind, FaultKind::BadSample);
        assert_eq!(a.faults[0].tick, 60);
    }

    /// Catches the start-up rule hiding real faults: a first-fix wait longer than
    /// `startup_max_s` (here ~6 s), or first states rejected for another cause, are a
    /// `bad_sample` from tick 0 and no start-up wait.
    #[test]
    fn a_long_wait_or_another_cause_at_start_is_a_fault() {
        let mut slow = run_n(100, |k| k * 100);
        for k in 0..60 {
            timing(&mut slow, k).rejection = rejection::NOT_VALID;
        }
        slow.states.last_mut().unwrap().flags |= shared::sample::state_flags::FINAL;
        let a = analyse_with(&slow, &[]);
        assert!(a.startup.is_none(), "{:?}", a.startup);
        assert_eq!(a.faults[0].kind, FaultKind::BadSample);
        assert_eq!(a.faults[0].tick, 0);
        assert_eq!(a.faults[0].counts["not_valid"], 60);

        let mut bad = run_n(100, |k| k);
        timing(&mut bad, 0).rejection = rejection::NON_FINITE;
        timing(&mut bad, 1).rejection = rejection::NOT_VALID;
        bad.states.last_mut().unwrap().flags |= shared::sample::state_flags::FINAL;
        let a = analyse_with(&bad, &[]);
        assert!(a.startup.is_none());
        assert_eq!(a.faults.len(), 1, "{:#?}", a.faults);
        assert_eq!(a.faults[0].tick, 0);
    }

    /// Catches an overload that is not reported, one reported for a couple of isolated
    /// misses, or its misses not counted by cause.
    #[test]
    fn a_cluster_of_late_wake_ups_is_an_overload_and_isolated_misses_are_not() {
        let mut log = run_n(2000, |k| k);
        for k in [100, 1500] {
            let t = tick(&mut log, k);
            t.cmd_recv_ns = t.deadline_ns + 30_000;
            t.wait_end_ns = t.cmd_recv_ns;
        }
        for k in (600..700).step_by(10) {
            // The plant woke 0.9 ms late: late wake-up.
            let t = tick(&mut log, k);
            t.wake_ns = t.due_ns + 900_000;
            t.state_pub_ns = t.wake_ns + 5_000;
            let pubd = t.state_pub_ns;
            let c = cmd(&mut log, k);
            c.t_state_pub_ns = pubd;
            c.t_state_recv_ns = pubd + 5_000;
            c.t_cmd_pub_ns = pubd + 50_000;
            let t = tick(&mut log, k);
            t.cmd_recv_ns = pubd + 55_000;
            t.wait_end_ns = t.cmd_recv_ns;
        }
        plant_outcomes(&mut log);
        log.states.last_mut().unwrap().flags |= shared::sample::state_flags::FINAL;
        let a = analyse_with(&log, &[]);
        assert_eq!(a.misses.by_cause.late_wakeup, 10, "{:?}", a.misses.by_cause);
        let f = a.faults;
        assert_eq!(f.len(), 1, "{f:#?}");
        assert_eq!(f[0].kind, FaultKind::Overload);
        assert_eq!(f[0].tick, 600);
        assert_eq!(f[0].counts["late_wakeup"], 10);
        assert_eq!(f[0].recovered_after_ticks, Some(91));
    }

    /// Catches a killed logger, a restarted one, or a plant that died before its final
    /// tick going unreported (from the record, and from the log alone).
    #[test]
    fn logger_and_plant_losses_are_reported() {
        let mut log = run_n(100, |k| k);
        log.truncated = true;
        let f = faults_of(&log, &[]);
        assert_eq!(f.len(), 1, "{f:#?}");
        assert_eq!((f[0].kind, f[0].tick), (FaultKind::LoggerLost, 99));
        log.truncated = false;
        let f = faults_of(&log, &[]);
        assert_eq!(f.len(), 1, "{f:#?}");
        assert_eq!(f[0].kind, FaultKind::PlantLost);
        let events = [
            ev(due(20) + 1, "logger", EventKind::Crashed, 0),
            ev(due(40) + 1, "logger", EventKind::Started, 1),
            ev(due(99) + 1, "plant", EventKind::Crashed, 0),
        ];
        let f = faults_of(&log, &events);
        let kinds: Vec<FaultKind> = f.iter().map(|f| f.kind).collect();
        assert_eq!(
            kinds,
            [
                FaultKind::LoggerLost,
                FaultKind::LoggerRestarted,
                FaultKind::PlantLost
            ],
            "{f:#?}"
        );
        assert_eq!(f[0].recovered_after_ticks, Some(21));
        assert_eq!(f[1].recovered_after_ticks, Some(1));
        assert!(f[2].detail.contains("SIGKILL"), "{:?}", f[2]);
    }

    fn with_stall(mut e: SupervisorEvent, ms: u64, exit: Option<&str>) -> SupervisorEvent {
        e.stalled_ms = Some(ms);
        e.exit = exit.map(str::to_string);
        e
    }

    /// Catches a hung controller reported as an ordinary crash (or twice: once hung, once
    /// for the watchdog's own kill), detected at the wrong tick (the watchdog's
    /// declaration, not the first miss), or without its outage's recovery.
    #[test]
    fn a_hung_controller_killed_by_the_watchdog_is_one_hang() {
        let log = controller_gap();
        let events = [
            with_stall(
                ev(due(34) + 500_000, "controller", EventKind::Hung, 0),
                100,
                None,
            ),
            with_stall(
                ev(due(34) + 600_000, "controller", EventKind::Crashed, 0),
                0,
                Some("signal 9 (SIGKILL): killed by the supervisor, hung"),
            ),
            ev(due(45) + 20_000, "controller", EventKind::Started, 1),
        ];
        let f = faults_of(&log, &events);
        let kinds: Vec<FaultKind> = f
            .iter()
            .map(|f| f.kind)
            .filter(|k| *k != FaultKind::PositionLost)
            .collect();
        assert_eq!(
            kinds,
            [FaultKind::ControllerHung, FaultKind::ControllerRestarted],
            "{f:#?}"
        );
        let h = &f[0];
        assert_eq!(h.tick, 30);
        assert_eq!(h.detected_after_ticks, Some(4), "declared at tick 34");
        assert_eq!(h.recovered_after_ticks, Some(25));
        assert_eq!(h.duration_s, Some(0.1));
        assert!(h.detail.contains("killed and restarted"), "{h:?}");
        assert!(h.max_excursion_l.is_some());
    }

    /// Catches a plant stall that is not its own fault, has no length, or is not timed
    /// from the last tick before it to the first tick after it.
    #[test]
    fn a_plant_stall_is_its_own_fault_with_its_length() {
        let mut log = run_n(100, |k| k);
        log.states.last_mut().unwrap().flags |= shared::sample::state_flags::FINAL;
        // No tick woke between tick 50 and tick 51 for 3 s.
        for k in 51..100 {
            let t = tick(&mut log, k);
            t.wake_ns += 3_000_000_000;
        }
        let events = [
            with_stall(
                ev(due(50) + 101_000_000, "plant", EventKind::Hung, 0),
                100,
                None,
            ),
            with_stall(
                ev(due(51) + 3_000_000_000, "plant", EventKind::Resumed, 0),
                3_000,
                None,
            ),
        ];
        let f = faults_of(&log, &events);
        assert_eq!(f.len(), 1, "{f:#?}");
        assert_eq!(f[0].kind, FaultKind::PlantStalled);
        assert_eq!(f[0].tick, 50);
        assert_eq!(f[0].duration_s, Some(3.0));
        assert_eq!(f[0].detected_after_ticks, Some(0));
        assert_eq!(f[0].recovered_after_ticks, Some(1));
    }

    /// Catches an operator's stop reported as faults (the ends of every process after
    /// it, a log without the planned final tick) or not reported at all; and a controller
    /// that exits 0 before the plant's final state not being a loss.
    #[test]
    fn an_operator_stop_is_no_fault_but_an_early_clean_exit_is() {
        let log = run_n(100, |k| k);
        let stop = ev(due(60) + 100_000, "operator", EventKind::Stopped, 0);
        let mut crashed = ev(due(61), "plant", EventKind::Crashed, 0);
        crashed.exit = Some("signal 2 (SIGINT)".into());
        let events = [stop.clone(), crashed];
        assert_eq!(
            faults_of(&log, &events),
            vec![],
            "no End, no final: still a stop"
        );
        let a = analyse_with(&log, &events);
        assert_eq!(a.stop.map(|s| s.tick), Some(60));
        let mut early = controller_gap();
        for t in &mut early.timings {
            t.rejection = rejection::NONE;
        }
        let mut e = ev(due(30), "controller", EventKind::Crashed, 0);
        e.exit = Some("exit code 0 before the plant's final state".into());
        let f = faults_of(&early, &[e]);
        assert_eq!(f[0].kind, FaultKind::ControllerLost, "{f:#?}");
        assert!(f[0].detail.contains("exit code 0 before"), "{:?}", f[0]);
    }

    /// Catches a position alarm raised during the approach to the station, missed when
    /// the ship leaves it, or without its largest distance and return.
    #[test]
    fn position_lost_is_armed_on_station() {
        let log = controller_gap();
        let f = faults_of(&log, &[]);
        let p: Vec<&Fault> = f
            .iter()
            .filter(|f| f.kind == FaultKind::PositionLost)
            .collect();
        assert_eq!(p.len(), 1, "{f:#?}");
        assert_eq!(p[0].tick, 38);
        assert!((p[0].max_excursion_l.unwrap() - 300.0 / 160.93).abs() < 0.01);
        assert!(p[0].recovered_after_ticks.is_some());
        // Starting far away and arriving is no loss of position.
        let rules = FaultRules {
            position_alarm_l: 5.0,
            ..FaultRules::default()
        };
        let a = crate::analysis::analyse_run(
            &log,
            &[],
            &Settings {
                faults: rules,
                ..Settings::default()
            },
        );
        assert!(a.faults.iter().all(|f| f.kind != FaultKind::PositionLost));
    }

    /// Catches a position alarm armed at the first entry into its limit: an approach
    /// whose measured position crosses 0.5 L and grazes back over it (noise) before the
    /// ship has come within half the limit is no fault; once on station (within 0.25 L)
    /// the same excursion is one. Distances are the shapes a GNSS + gyro run recorded
    /// (0.494 L at entry, 0.5013 L a tick later).
    #[test]
    fn the_position_alarm_arms_on_station_not_at_the_limit() {
        let shape = |d: &dyn Fn(u64) -> f64| {
            let mut log = controller_gap();
            let t = shared::Scenario::builtin("dp-calm").unwrap().target;
            for s in &mut log.states {
                s.x = (t.x + d(s.seq)) * 160.93;
            }
            faults_of(&log, &[])
                .into_iter()
                .filter(|f| f.kind == FaultKind::PositionLost)
                .collect::<Vec<_>>()
        };
        // Approaching from 0.8 L: in at 0.494, out to 0.5013 on the next state, then on in.
        let graze = |k: u64| match k {
            0..20 => 0.8 - 0.015 * k as f64,
            20 => 0.494,
            21 => 0.5013,
            _ => (0.49 - 0.01 * (k - 22) as f64).max(0.05),
        };
        assert!(shape(&graze).is_empty(), "the approach's graze is a fault");
        // The same graze after the ship had been at 0.2 L: a loss of position.
        let lost = |k: u64| match k {
            0..10 => 0.2,
            10..20 => 0.45,
            20 => 0.494,
            21 => 0.5013,
            _ => 0.1,
        };
        let f = shape(&lost);
        assert_eq!(f.len(), 1, "{f:#?}");
        assert!((f[0].max_excursion_l.unwrap() - 0.5013).abs() < 1e-6);
    }

    /// Catches station figures and the position alarm computed from a state the
    /// controller rejected (an injected 1000 m jump made the hold max the jump, a NaN
    /// made the hold RMS NaN, and would now raise a `position_lost`).
    #[test]
    fn rejected_states_are_left_out_of_the_station_figures() {
        let mut log = controller_gap();
        let t = shared::Scenario::builtin("dp-calm").unwrap().target;
        for s in &mut log.states {
            s.x = t.x * 160.93;
        }
        log.states[80].x += 1000.0;
        log.states[90].y = f64::NAN;
        timing(&mut log, 80).rejection = rejection::IMPLAUSIBLE_JUMP;
        timing(&mut log, 90).rejection = rejection::NON_FINITE;
        let a = analyse_with(&log, &[]);
        assert_eq!(a.states_rejected, 2);
        assert!(
            a.faults.iter().all(|f| f.kind != FaultKind::PositionLost),
            "{:#?}",
            a.faults
        );
        let q = a.control.expect("figures");
        assert!(
            q.hold_rms_pos_err_l.is_finite() && q.hold_max_pos_err_l < 0.01,
            "{q:?}"
        );
    }

    /// Catches heading excursions of a logged run that never reach the report's alarms
    /// (the derivation fed no headings), limits not taken from the settings, or a
    /// heading the controller rejected raising an alarm: the ship turns 7° off the
    /// reference heading for ticks 60–69 (a warning and an alarm at the defaults, 3° and
    /// 5°, cleared at 70); a rejected state at tick 80 is 30° off.
    #[test]
    fn heading_excursions_of_a_run_are_its_alarms() {
        let mut log = controller_gap();
        for s in &mut log.states {
            if (60..70).contains(&s.seq) {
                s.psi += 7f64.to_radians();
            }
            if s.seq == 80 {
                s.psi += 30f64.to_radians();
            }
        }
        timing(&mut log, 80).rejection = rejection::IMPLAUSIBLE_JUMP;
        let heading = |a: &crate::analysis::Analysis| -> Vec<(&str, u64, Option<u64>)> {
            a.alarms
                .iter()
                .filter(|a| a.alarm.starts_with("heading"))
                .map(|a| (a.alarm, a.tick, a.cleared_tick))
                .collect()
        };
        let a = analyse_with(&log, &[]);
        assert_eq!(
            heading(&a),
            vec![
                ("heading_alarm", 60, Some(70)),
                ("heading_warning", 60, Some(70))
            ],
            "{:#?}",
            a.alarms
        );
        // Through the settings only: this module never names the alarms module.
        let mut limits = Settings::default().alarms;
        limits.heading_warning_deg = 6.0;
        limits.heading_alarm_deg = 8.0;
        let wide = Settings {
            alarms: limits,
            ..Settings::default()
        };
        let a = crate::analysis::analyse_run(&log, &[], &wide);
        assert_eq!(heading(&a), vec![("heading_warning", 60, Some(70))]);
    }

    /// Catches a clean run reporting faults.
    #[test]
    fn a_clean_run_has_no_faults() {
        let mut log = run_n(100, |k| k);
        log.states.last_mut().unwrap().flags |= shared::sample::state_flags::FINAL;
        let events = [
            ev(1, "logger", EventKind::Started, 0),
            ev(due(99) + 10, "controller", EventKind::Ended, 0),
        ];
        assert_eq!(faults_of(&log, &events), vec![]);
    }
}
