//! The analysis of a run log: a [`RunLog`] in, an [`Analysis`] out, no disk.
//!
//! * [`span`]: the run's time span; records with timestamps outside it are bad.
//! * [`misses`]: every scheduled period in time, missed, skipped or unknown; the cause
//!   of each miss from its timeline (the rule table is in that module's doc).
//! * [`latency`]: the latency histograms, in total and per one-second interval, in one
//!   pass.
//! * [`health`]: logger losses, bad records and unanswered states, kept apart.
//! * [`station`]: station-keeping quality from the logged states.
//! * [`truth`]: the simulated NMEA vessel's true states (hold figures of a bridge run).
//! * [`faults`]: what failed and when, how soon it was detected and recovered from.
//! * [`alarms`]: the alarms a DP console would have shown, with their times.
//!
//! The writers of `report.json`, the `.hgrm` and `.hlog` files, the SVGs and the text
//! summary live in [`crate::report`].

pub mod alarms;
pub mod faults;
#[cfg(test)]
pub(crate) mod fixture;
pub mod health;
pub mod latency;
pub mod misses;
pub mod span;
pub mod station;
pub mod truth;

use std::collections::HashMap;

pub use faults::{Fault, FaultKind, FaultRules, Startup};
pub use health::{LogHealth, LoggerLost};
pub use latency::{Latencies, LatencyStats, LATENCY_NAMES};
pub use misses::{Budgets, Cause, Miss, MissCauses, MissFlags, Misses, Stage};

use crate::metrics::{Quality, Step};
use crate::recorder::{LogTopic, RunLog};
use shared::Scenario;
use shared::{CommandSample, TickSample, TimingSample};

/// Settings of the analysis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Settings {
    /// Stage budgets as shares of the deadline offset.
    pub budgets: Budgets,
    /// Thresholds of the fault derivation (the position alarm limit among them).
    pub faults: FaultRules,
    /// The heading alarm limits.
    pub alarms: alarms::AlarmLimits,
}

/// The deadline as the run defined it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Deadline {
    /// The plant ran on a schedule (rate or real-time mode), not in lock-step.
    pub timed: bool,
    /// Tick period P (ns); 0 in lock-step.
    pub period_ns: u64,
    /// Deadline offset from each tick's due time (ns): `deadline_fraction · P`.
    pub offset_ns: u64,
    /// `offset_ns / period_ns` (0 in lock-step).
    pub fraction: f64,
}

/// Everything the report says about a run.
#[derive(Debug, Clone)]
pub struct Analysis {
    /// The deadline.
    pub deadline: Deadline,
    /// Tick records logged (good ones).
    pub ticks: u64,
    /// Misses and periods.
    pub misses: Misses,
    /// Histograms.
    pub latency: Latencies,
    /// The log's health.
    pub health: LogHealth,
    /// The scenario of the header, or why there is none.
    pub scenario: Result<Scenario, String>,
    /// Non-dimensional steps of the good states, in seq order.
    pub steps: Vec<Step>,
    /// Station-keeping quality (with a scenario).
    pub control: Option<Quality>,
    /// Faults of the run ([`faults`]), by tick.
    pub faults: Vec<Fault>,
    /// The start-up wait for a first valid state (not a fault), if there was one.
    pub startup: Option<Startup>,
    /// The operator's stop of the run (not a fault), if there was one.
    pub stop: Option<faults::Stop>,
    /// The alarms a DP console would have shown ([`alarms`]).
    pub alarms: Vec<alarms::Alarm>,
    /// Logged states left out of the station figures: the controller rejected them.
    pub states_rejected: u64,
    /// Things the reader should know.
    pub warnings: Vec<String>,
}

/// Lookups between the good records of one log.
pub struct Join<'a> {
    commands: HashMap<u64, &'a CommandSample>,
    commands_by_state: HashMap<(u64, u64), &'a CommandSample>,
    timings: HashMap<u64, &'a TimingSample>,
    ticks: HashMap<u64, &'a TickSample>,
    /// (seq, index into `sorted`) of the commands in seq order, one per seq.
    sorted: Vec<&'a CommandSample>,
    /// seq → the plant's receipt of its command during a later tick's wait (late), and
    /// the start of that wait (the later tick's state publication).
    late: HashMap<u64, (u64, u64)>,
}

impl<'a> Join<'a> {
    /// Indexes the records (the first of each seq wins).
    pub fn new(
        commands: &[&'a CommandSample],
        timings: &[&'a TimingSample],
        ticks: &[&'a TickSample],
    ) -> Self {
        let mut j = Self {
            commands: HashMap::with_capacity(commands.len()),
            commands_by_state: HashMap::with_capacity(commands.len()),
            timings: HashMap::with_capacity(timings.len()),
            ticks: HashMap::with_capacity(ticks.len()),
            sorted: Vec::with_capacity(commands.len()),
            late: HashMap::new(),
        };
        for &c in commands {
            j.commands.entry(c.seq).or_insert(c);
            j.commands_by_state
                .entry((c.seq, c.t_state_pub_ns))
                .or_insert(c);
        }
        for &t in timings {
            j.timings.entry(t.seq).or_insert(t);
        }
        for &t in ticks {
            j.ticks.entry(t.seq).or_insert(t);
            if t.late_recv_ns != 0 && t.late_seq < t.seq {
                j.late
                    .entry(t.late_seq)
                    .or_insert((t.late_recv_ns, t.state_pub_ns));
            }
        }
        j.sorted = j.commands.values().copied().collect();
        j.sorted.sort_unstable_by_key(|c| c.seq);
        j
    }

    /// The command answering tick `t` (the one answering its very publication first:
    /// tick 0's state is republished until answered).
    pub fn command(&self, t: &TickSample) -> Option<&'a CommandSample> {
        self.commands_by_state
            .get(&(t.seq, t.state_pub_ns))
            .or_else(|| self.commands.get(&t.seq))
            .copied()
    }

    /// The first command with this seq.
    pub fn command_by_seq(&self, seq: u64) -> Option<&'a CommandSample> {
        self.commands.get(&seq).copied()
    }

    /// When the plant received tick `seq`'s command late, during a later tick's wait,
    /// and when that wait began.
    pub fn late_receipt(&self, seq: u64) -> Option<(u64, u64)> {
        self.late.get(&seq).copied()
    }

    /// The first timing with this seq.
    pub fn timing(&self, seq: u64) -> Option<&'a TimingSample> {
        self.timings.get(&seq).copied()
    }

    /// The first tick with this seq.
    pub fn tick(&self, seq: u64) -> Option<&'a TickSample> {
        self.ticks.get(&seq).copied()
    }

    /// The command with the largest seq below `seq`.
    pub fn prev_command(&self, seq: u64) -> Option<&'a CommandSample> {
        let i = self.sorted.partition_point(|c| c.seq < seq);
        i.checked_sub(1).map(|i| self.sorted[i])
    }

    /// The command with the smallest seq above `seq`.
    pub fn next_command(&self, seq: u64) -> Option<&'a CommandSample> {
        let i = self.sorted.partition_point(|c| c.seq <= seq);
        self.sorted.get(i).copied()
    }
}

/// Analyses `log` (no supervisor record).
pub fn analyse(log: &RunLog, settings: &Settings) -> Analysis {
    analyse_run(log, &[], settings)
}

/// Analyses `log` with the supervisor's record of the run's processes.
pub fn analyse_run(
    log: &RunLog,
    events: &[crate::recorder::events::SupervisorEvent],
    settings: &Settings,
) -> Analysis {
    let h = &log.header;
    let timed = h.period_ns > 0 && h.mode != "lockstep";
    let deadline = Deadline {
        timed,
        period_ns: if timed { h.period_ns } else { 0 },
        offset_ns: h.deadline_ns,
        fraction: if timed {
            h.deadline_ns as f64 / h.period_ns as f64
        } else {
            0.0
        },
    };
    let mut warnings = Vec::new();
    if log.truncated {
        warnings.push(
            "the log is truncated (no End trailer: the logger was killed or is still running); \
             figures cover what it holds"
                .to_string(),
        );
    }
    let span = span::Span::of(log);
    let origin = span.map_or(0, |s| s.origin);
    let ticks: Vec<&TickSample> = log
        .ticks
        .iter()
        .filter(|t| span.is_some_and(|s| s.tick_ok(t)))
        .collect();
    let commands: Vec<&CommandSample> = log
        .commands
        .iter()
        .filter(|c| span.is_none_or(|s| s.command_ok(c)))
        .collect();
    let timings: Vec<&TimingSample> = log
        .timings
        .iter()
        .filter(|t| span.is_none_or(|s| s.timing_ok(t)))
        .collect();
    let states: Vec<_> = log
        .states
        .iter()
        .filter(|s| span.is_none_or(|sp| sp.state_ok(s)))
        .collect();
    let bad = (log.ticks.len() - ticks.len())
        + (log.commands.len() - commands.len())
        + (log.timings.len() - timings.len())
        + (log.states.len() - states.len());
    if bad > 0 {
        warnings.push(format!(
            "{bad} bad records (a timestamp outside the run's span, or an unset or \
             inconsistent tick field) left out of every figure; their periods count as unknown"
        ));
    }
    let j = Join::new(&commands, &timings, &ticks);
    let dropped_after = log
        .dropped
        .iter()
        .filter(|(t, _)| *t == LogTopic::Tick)
        .map(|&(_, c)| c)
        .sum();
    let m = misses::count(&ticks, &j, &settings.budgets, timed, dropped_after);
    let lat = latency::collect(&ticks, &commands, &timings, &j, deadline.period_ns, origin);
    if log.bad_records > 0 {
        warnings.push(format!(
            "{} bad records in the file (failed their CRC-32 check: damaged bytes{}) skipped; \
             the records after them were read",
            log.bad_records,
            log.first_bad_offset
                .map_or(String::new(), |o| format!(", the first at byte {o}"))
        ));
    }
    // A controller's abnormal end (killed, crashed, killed hung): the timing record of its
    // last command may never have been published.
    let controller_ends: Vec<u64> = events
        .iter()
        .filter(|e| e.role == "controller")
        .filter(|e| {
            matches!(
                e.event,
                crate::recorder::events::EventKind::Crashed
                    | crate::recorder::events::EventKind::GaveUp
            )
        })
        .map(|e| e.t_ns)
        .collect();
    let cut = health::cut_timings(&commands, &controller_ends, |seq| j.timing(seq).is_some());
    let health = health::of(
        log,
        &m.unanswered,
        &cut,
        bad as u64 + log.bad_records,
        lat.untimed_timings,
    );
    if health.dropped > 0 {
        warnings.push(format!(
            "the logger lost {} plant samples ({} seq gaps in all topics): their periods count as unknown",
            health.dropped, health.seq_gaps
        ));
    }
    if m.periods.outcome_disagreements > 0 {
        warnings.push(format!(
            "{} ticks' recorded outcome disagrees with the strict check 0 < cmd_recv_ns ≤ deadline_ns; the check is reported",
            m.periods.outcome_disagreements
        ));
    }
    let scenario = station::scenario_of(log);
    if let Err(e) = &scenario {
        warnings.push(format!("no station-keeping figures: {e}"));
    }
    let vessel = station::vessel_of(log);
    // Station figures (and the position alarm) from the states the controller accepted:
    // a state whose seq it rejected (non-finite, out of range, a jump, out of sequence,
    // no valid fix, reference lost) is no position of the ship. States never answered
    // (no timing record) are the plant's own and count.
    let mut rejected_seqs: Vec<u64> = timings
        .iter()
        .filter(|t| t.rejection != shared::sample::rejection::NONE)
        .map(|t| t.seq)
        .collect();
    rejected_seqs.sort_unstable();
    rejected_seqs.dedup();
    let all_states = states.len();
    let states: Vec<_> = states
        .into_iter()
        .filter(|s| rejected_seqs.binary_search(&s.seq).is_err())
        .collect();
    let states_rejected = (all_states - states.len()) as u64;
    if states_rejected > 0 {
        warnings.push(format!(
            "{states_rejected} logged states the controller rejected are left out of the \
             station-keeping figures (they are no loss of the logger's)"
        ));
    }
    let steps = station::steps_of(&states, &vessel);
    let control = scenario.as_ref().ok().map(|s| station::quality(&steps, s));
    let station_error = scenario
        .as_ref()
        .map(|sc| station::station_error(&states, &vessel, sc))
        .unwrap_or_default();
    let heading_error = scenario
        .as_ref()
        .map(|sc| station::heading_error(&states, &vessel, sc))
        .unwrap_or_default();
    let command_mode = |seq: u64| j.command_by_seq(seq).map(|c| c.mode);
    let fault_input = faults::FaultInput {
        ticks: &ticks,
        timings: &timings,
        command_mode: &command_mode,
        misses: &m.list,
        station_error: &station_error,
        events,
        origin_ns: origin,
        truncated: log.truncated,
        final_seen: log
            .states
            .iter()
            .any(|s| s.flags & shared::sample::state_flags::FINAL != 0),
    };
    let (faults, startup) = faults::derive(&fault_input, &settings.faults);
    let stop = faults::operator_stop(&fault_input);
    let wake_of = |seq: u64| {
        j.tick(seq)
            .map_or(f64::NAN, |t| t.wake_ns.saturating_sub(origin) as f64 / 1e9)
    };
    let alarms = alarms::derive(
        &faults,
        &alarms::Excursions {
            position_l: &station_error,
            heading_deg: &heading_error,
        },
        settings.faults.position_alarm_l * (alarms::POSITION_WARNING_L / alarms::POSITION_ALARM_L),
        &settings.alarms,
        &wake_of,
    );
    Analysis {
        deadline,
        ticks: ticks.len() as u64,
        misses: m,
        latency: lat,
        health,
        scenario,
        steps,
        control,
        faults,
        startup,
        stop,
        alarms,
        states_rejected,
        warnings,
    }
}
