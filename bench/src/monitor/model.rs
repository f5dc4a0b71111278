//! What `bench monitor` knows about a running instance, fed one sample at a time: pure
//! (no terminal, no IPC), so recorded runs can drive it in tests.
//!
//! * **Ship**: the latest state's position, heading, rudder and thrust, and a trail of
//!   the last [`TRAIL_LEN`] positions; the controller's mode from the latest command.
//! * **Target**: the scenario's `[target]` from the state source's run description
//!   ([`Model::describe`]), in metres with the vessel's length (scenario files are in
//!   ship lengths L).
//! * **Misses by cause**: each tick is checked as the report checks it
//!   (`0 < cmd_recv ≤ deadline`, [`crate::analysis::misses::in_time`]); a missed tick's
//!   cause is the report's own ([`crate::analysis::misses::count`] over the tick and the
//!   last [`JOIN_KEPT`] commands and timings), skipped periods are `late_wakeup`, as in
//!   the report. Totals for the whole run and for the last [`WINDOW_S`] seconds (by the
//!   ticks' wake-up times). A tick is attributed once its command's timing has arrived,
//!   or after [`TICK_LAG`] later ticks (the timing of a step, or the next command that
//!   tells a busy controller from an absent one, may come after the tick).
//! * **Latencies**: the report's eight stages ([`LATENCY_NAMES`], the same values), HDR
//!   histograms for the whole run and per second; the window merges the last
//!   [`WINDOW_S`] seconds.
//! * **Faults and alarms**: states not valid, degraded, stale or in safe mode, ticks that
//!   applied the safe command, controller rejections by code, and the transitions of
//!   these as events (the last [`EVENTS_KEPT`]).
//! * **Current**: the scenario's current in force at the latest state (speed and the
//!   direction it flows toward). The controller estimates the current on-line but
//!   publishes no estimate (no sample field carries it), so the monitor shows the
//!   scenario's, what the plant applies.
//! * **Logger**: the logger's live counts per topic ([`shared::logstatus`]), read by
//!   the attachment about every [`super::attach::STATUS_EVERY`].
//! * **Losses**: samples this monitor lost (gaps in `seq` of the plant's topics, state
//!   and tick: its subscriber buffer overflowed), and commands missing between those
//!   seen (controller skips or losses), as the logger counts them.
//!
//! A state whose `seq` is below the last one starts a new run: everything but the
//! instance, the count of runs and the run descriptions is reset.

use std::collections::VecDeque;

use hdrhistogram::Histogram;
use serde::Serialize;

use crate::analysis::latency::{new_hist, LATENCY_NAMES};
use crate::analysis::misses::{count, in_time, Budgets};
use crate::analysis::{Cause, Join, LatencyStats};
use crate::recorder::logger::SeqTracker;
use crate::recorder::RealtimeSettings;
use shared::describe::{Role, RunDescription};
use shared::logstatus::LoggerStatus;
use shared::sample::{outcome, rejection, state_flags, Mode};
use shared::{CommandSample, Scenario, StateSample, TickSample, TimingSample, Units, VesselConfig};

/// Positions kept in the trail.
pub const TRAIL_LEN: usize = 4000;
/// The sliding window of misses and percentiles (s).
pub const WINDOW_S: u64 = 10;
/// Fault events kept.
pub const EVENTS_KEPT: usize = 50;
/// Later ticks after which a tick is attributed without its timing.
pub const TICK_LAG: usize = 16;
/// Commands and timings kept for joining with their ticks.
pub const JOIN_KEPT: usize = 256;
const NS: u64 = 1_000_000_000;

/// The five causes in JSON order.
const CAUSES: [Cause; 5] = [
    Cause::CoreOverrun,
    Cause::Preempted,
    Cause::LateWakeup,
    Cause::Ipc,
    Cause::ControllerAbsent,
];

fn cause_index(c: Cause) -> usize {
    match c {
        Cause::CoreOverrun => 0,
        Cause::Preempted => 1,
        Cause::LateWakeup => 2,
        Cause::Ipc => 3,
        Cause::ControllerAbsent => 4,
    }
}

/// The station to keep, in metres and degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TargetView {
    /// Ground x (m).
    pub x_m: f64,
    /// Ground y (m), to starboard.
    pub y_m: f64,
    /// Fixed heading (deg); `None` under weathervane (the controller chooses it).
    pub heading_deg: Option<f64>,
}

/// The water's current in force, as the scenario sets it (what the plant applies). The
/// controller's own estimate is not published on any
/// topic, so the monitor shows the scenario's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CurrentView {
    /// Speed over ground (m/s).
    pub speed_mps: f64,
    /// Speed as a fraction of the vessel's service speed U0.
    pub speed_u0: f64,
    /// Direction the water flows toward (deg; 0 = +x north, 90 = +y east).
    pub toward_deg: f64,
    /// Where the figure comes from: `scenario`.
    pub source: &'static str,
}

/// One fault or alarm transition.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultEvent {
    /// The state's (or tick's) `seq`.
    pub tick: u64,
    /// Simulated time (s) of the latest state.
    pub t_s: f64,
    /// What happened, e.g. `safe mode on`, `mode auto -> hold`.
    pub what: String,
}

/// Fault and alarm counts of the run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FaultCounts {
    /// States not flagged `VALID`.
    pub invalid_states: u64,
    /// States flagged `DEGRADED`.
    pub degraded_states: u64,
    /// States flagged `STALE`.
    pub stale_states: u64,
    /// States flagged `SAFE_MODE`.
    pub safe_mode_states: u64,
    /// Ticks that applied the safe command (`MISSED_SAFE`).
    pub safe_ticks: u64,
    /// Controller steps rejected, by [`rejection::name`] (codes other than `none`).
    pub rejections: std::collections::BTreeMap<&'static str, u64>,
}

/// Misses per cause.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[allow(missing_docs)]
pub struct CauseCounts {
    pub core_overrun: u64,
    pub preempted: u64,
    pub late_wakeup: u64,
    pub ipc: u64,
    pub controller_absent: u64,
}

impl CauseCounts {
    fn of(a: [u64; 5]) -> Self {
        Self {
            core_overrun: a[0],
            preempted: a[1],
            late_wakeup: a[2],
            ipc: a[3],
            controller_absent: a[4],
        }
    }

    /// Sum over causes.
    pub fn total(&self) -> u64 {
        self.core_overrun + self.preempted + self.late_wakeup + self.ipc + self.controller_absent
    }
}

/// Period counts (as the report's `periods`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct PeriodCounts {
    /// Periods from the first to the last attributed tick's.
    pub scheduled: u64,
    /// Commands received by the deadline.
    pub in_time: u64,
    /// Ticks that ran and missed.
    pub missed_ticks: u64,
    /// Periods in which no tick ran.
    pub skipped: u64,
    /// Periods with no tick seen (lost by the monitor).
    pub unknown: u64,
}

/// Samples seen and lost by the monitor.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Losses {
    /// State samples the monitor lost (gaps in `seq`).
    pub state: u64,
    /// Tick samples the monitor lost.
    pub tick: u64,
    /// Commands missing between those seen (the controller skipped a state, or lost).
    pub command_gaps: u64,
    /// Samples received per topic: state, command, timing, tick.
    pub received: [u64; 4],
}

/// One snapshot of everything the monitor shows (`bench monitor --once --json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Snapshot {
    /// The iceoryx2 instance.
    pub instance: String,
    /// Runs seen on it (a new run restarts `seq`).
    pub runs_seen: u64,
    /// `seq` of the latest state (`None` before the first).
    pub tick: Option<u64>,
    /// Simulated time of the latest state (s).
    pub t_sim_s: Option<f64>,
    /// The latest state was the run's last (`FINAL`).
    pub ended: bool,
    /// The controller's mode (`warming_up`, `auto`, `hold`, `safe`), from the latest
    /// command.
    pub mode: Option<&'static str>,
    /// Latest position (m), `[x, y]`.
    pub position: Option<[f64; 2]>,
    /// Latest heading (deg).
    pub heading_deg: Option<f64>,
    /// Applied rudder (deg).
    pub rudder_deg: Option<f64>,
    /// Applied thrust increase (X°).
    pub thrust: Option<f64>,
    /// Distance from the target (m), with a target.
    pub distance_m: Option<f64>,
    /// The station to keep (from the run description).
    pub target: Option<TargetView>,
    /// The current in force at the latest state (from the run description's scenario).
    pub current: Option<CurrentView>,
    /// Ship length (m) the target was converted with.
    pub ship_length_m: f64,
    /// Positions in the trail.
    pub trail_len: usize,
    /// Periods.
    pub periods: PeriodCounts,
    /// Misses per cause, whole run (sums to `deadline_misses`).
    pub misses_by_cause: CauseCounts,
    /// Deadline misses, whole run.
    pub deadline_misses: u64,
    /// Misses per cause in the last [`WINDOW_S`] s.
    pub misses_last_10s: CauseCounts,
    /// Latency figures per stage (ns), whole run.
    pub latency_ns: std::collections::BTreeMap<&'static str, LatencyStats>,
    /// Latency figures per stage (ns), last [`WINDOW_S`] s.
    pub latency_window_ns: std::collections::BTreeMap<&'static str, LatencyStats>,
    /// Fault and alarm counts.
    pub faults: FaultCounts,
    /// Alarms active at the latest state.
    pub alarms: Vec<&'static str>,
    /// The latest fault events, oldest first.
    pub events: Vec<FaultEvent>,
    /// The monitor's own losses.
    pub monitor: Losses,
    /// The logger's live counts (received and lost per topic), `None` while no logger
    /// publishes them.
    pub logger: Option<LoggerStatus>,
    /// Real-time settings of plant and controller (from their run descriptions).
    pub realtime: Option<RealtimeSettings>,
}

/// One second of latency samples.
struct Bin {
    second: u64,
    hists: Vec<Histogram<u64>>,
}

/// The monitor's model of one instance (module doc).
pub struct Model {
    instance: String,
    runs_seen: u64,
    budgets: Budgets,
    trail: VecDeque<[f64; 2]>,
    state: Option<StateSample>,
    command: Option<CommandSample>,
    commands: VecDeque<CommandSample>,
    timings: VecDeque<TimingSample>,
    pending: VecDeque<TickSample>,
    next_period: Option<u64>,
    periods: PeriodCounts,
    misses: [u64; 5],
    recent: VecDeque<(u64, usize, u64)>,
    newest_wake_ns: u64,
    totals: Vec<Histogram<u64>>,
    bins: VecDeque<Bin>,
    faults: FaultCounts,
    alarms: Vec<&'static str>,
    events: VecDeque<FaultEvent>,
    last_rejection: u32,
    seq: [SeqTracker; 4],
    losses: Losses,
    target: Option<TargetView>,
    scenario: Option<Scenario>,
    units: Units,
    logger: Option<LoggerStatus>,
    length_m: f64,
    source_rt: Option<shared::rt::RtReport>,
    controller_rt: Option<shared::rt::RtReport>,
    period_ns: Option<u64>,
    last_tick: Option<TickSample>,
}

impl Model {
    /// An empty model of `instance`, with the report's default budgets.
    pub fn new(instance: &str) -> Self {
        Self {
            instance: instance.to_string(),
            runs_seen: 0,
            budgets: Budgets::default(),
            trail: VecDeque::with_capacity(TRAIL_LEN),
            state: None,
            command: None,
            commands: VecDeque::with_capacity(JOIN_KEPT),
            timings: VecDeque::with_capacity(JOIN_KEPT),
            pending: VecDeque::new(),
            next_period: None,
            periods: PeriodCounts::default(),
            misses: [0; 5],
            recent: VecDeque::new(),
            newest_wake_ns: 0,
            totals: LATENCY_NAMES.iter().map(|_| new_hist()).collect(),
            bins: VecDeque::new(),
            faults: FaultCounts::default(),
            alarms: Vec::new(),
            events: VecDeque::new(),
            last_rejection: rejection::NONE,
            seq: [SeqTracker::default(); 4],
            losses: Losses::default(),
            target: None,
            scenario: None,
            units: VesselConfig::mariner().units(),
            logger: None,
            length_m: VesselConfig::mariner().vessel.length_m,
            source_rt: None,
            controller_rt: None,
            period_ns: None,
            last_tick: None,
        }
    }

    /// Forgets the run (a new one started on the instance).
    /// The run descriptions are kept: the new run's are read again as they change.
    fn new_run(&mut self) {
        let mut fresh = Self::new(&self.instance);
        fresh.runs_seen = self.runs_seen;
        fresh.target = self.target;
        fresh.scenario = self.scenario.take();
        fresh.units = self.units;
        fresh.length_m = self.length_m;
        fresh.period_ns = self.period_ns;
        fresh.source_rt = self.source_rt.take();
        fresh.controller_rt = self.controller_rt.take();
        *self = fresh;
    }

    /// The trail of positions (m), oldest first.
    pub fn trail(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        self.trail.iter().copied()
    }

    /// Reads a process's run description: the target and vessel of the state source,
    /// the real-time settings of both.
    pub fn describe(&mut self, d: &RunDescription) {
        match d.role {
            Role::Plant | Role::Bridge => {
                if let Ok(v) = VesselConfig::from_toml_str(&d.vessel_toml, "vessel_toml") {
                    self.length_m = v.vessel.length_m;
                    self.units = v.units();
                }
                if let Ok(sc) = Scenario::from_toml_str(&d.scenario_toml, "scenario_toml") {
                    let t = sc.target;
                    self.target = Some(TargetView {
                        x_m: t.x * self.length_m,
                        y_m: t.y * self.length_m,
                        heading_deg: (!t.is_weathervane()).then_some(t.psi_deg),
                    });
                    self.scenario = Some(sc);
                }
                self.source_rt = Some(d.realtime.clone());
                self.period_ns = d.pacing.as_ref().map(|p| p.period_ns);
            }
            Role::Controller => self.controller_rt = Some(d.realtime.clone()),
        }
    }

    /// The logger's live counts ([`shared::logstatus`]).
    pub fn logger_status(&mut self, s: &LoggerStatus) {
        self.logger = Some(*s);
    }

    /// The current in force at the latest state (at the start before any state).
    fn current(&self) -> Option<CurrentView> {
        let sc = self.scenario.as_ref()?;
        let t = self.state.map_or(0.0, |s| self.units.time_to_nd(s.t_sim));
        let (speed, toward) = sc.current_at(t);
        Some(CurrentView {
            speed_mps: self.units.speed_to_si(speed),
            speed_u0: speed,
            toward_deg: toward,
            source: "scenario",
        })
    }

    fn event(&mut self, tick: u64, what: String) {
        if self.events.len() == EVENTS_KEPT {
            self.events.pop_front();
        }
        let t_s = self.state.map_or(0.0, |s| s.t_sim);
        self.events.push_back(FaultEvent { tick, t_s, what });
    }

    /// One state sample.
    pub fn state(&mut self, s: &StateSample) {
        // The plant sends its last state again flagged FINAL (same seq): not a new run.
        if self.state.is_some_and(|p| s.seq < p.seq) {
            self.new_run();
        }
        if self.state.is_none() {
            self.runs_seen += 1;
        }
        self.losses.received[0] += 1;
        if let Some((from, to)) = self.seq[0].observe(s.seq) {
            self.losses.state += to - from + 1;
        }
        let f = s.flags;
        let alarms: Vec<&'static str> = [
            (f & state_flags::VALID == 0, "invalid"),
            (f & state_flags::DEGRADED != 0, "degraded"),
            (f & state_flags::STALE != 0, "stale"),
            (f & state_flags::SAFE_MODE != 0, "safe_mode"),
        ]
        .into_iter()
        .filter(|a| a.0)
        .map(|a| a.1)
        .collect();
        let c = &mut self.faults;
        c.invalid_states += u64::from(f & state_flags::VALID == 0);
        c.degraded_states += u64::from(f & state_flags::DEGRADED != 0);
        c.stale_states += u64::from(f & state_flags::STALE != 0);
        c.safe_mode_states += u64::from(f & state_flags::SAFE_MODE != 0);
        let before = std::mem::take(&mut self.alarms);
        self.state = Some(*s);
        for a in &alarms {
            if !before.contains(a) {
                self.event(s.seq, format!("{a} on"));
            }
        }
        for a in &before {
            if !alarms.contains(a) {
                self.event(s.seq, format!("{a} off"));
            }
        }
        self.alarms = alarms;
        if s.missing & shared::sample::quantity::POSITION == 0 {
            if self.trail.len() == TRAIL_LEN {
                self.trail.pop_front();
            }
            self.trail.push_back([s.x, s.y]);
        }
    }

    /// One command sample.
    pub fn command(&mut self, c: &CommandSample) {
        self.losses.received[1] += 1;
        if let Some((from, to)) = self.seq[1].observe(c.seq) {
            self.losses.command_gaps += to - from + 1;
        }
        let old = self.command.map(|p| p.mode);
        if old.is_some_and(|m| m != c.mode) {
            let what = format!(
                "mode {} -> {}",
                old.map_or("?", mode_name),
                mode_name(c.mode)
            );
            self.event(c.seq, what);
        }
        self.command = Some(*c);
        if c.t_state_pub_ns != 0 && c.t_cmd_pub_ns >= c.t_state_pub_ns {
            self.record(4, c.t_cmd_pub_ns, c.t_cmd_pub_ns - c.t_state_pub_ns);
        }
        if self.commands.len() == JOIN_KEPT {
            self.commands.pop_front();
        }
        self.commands.push_back(*c);
        self.attribute_ready(false);
    }

    /// One timing sample.
    pub fn timing(&mut self, t: &TimingSample) {
        self.losses.received[2] += 1;
        self.seq[2].observe(t.seq);
        let ts = self
            .command_of(t.seq)
            .map(|c| c.t_state_recv_ns)
            .filter(|&x| x != 0)
            .or(Some(t.wait_start_ns).filter(|&x| x != 0));
        if let Some(ts) = ts {
            self.record(0, ts, t.train_ns);
            self.record(1, ts, t.predict_ns);
            self.record(2, ts, t.optimise_ns);
            self.record(3, ts, t.core_ns);
        }
        if t.rejection != rejection::NONE {
            *self
                .faults
                .rejections
                .entry(rejection::name(t.rejection))
                .or_insert(0) += 1;
        }
        if t.rejection != self.last_rejection {
            let what = if t.rejection == rejection::NONE {
                format!("rejection {} ended", rejection::name(self.last_rejection))
            } else {
                format!("rejected: {}", rejection::name(t.rejection))
            };
            self.event(t.seq, what);
            self.last_rejection = t.rejection;
        }
        if self.timings.len() == JOIN_KEPT {
            self.timings.pop_front();
        }
        self.timings.push_back(*t);
        self.attribute_ready(false);
    }

    /// One tick sample (attributed when its timing is in, see the module doc).
    pub fn tick(&mut self, t: &TickSample) {
        self.losses.received[3] += 1;
        if let Some((from, to)) = self.seq[3].observe(t.seq) {
            self.losses.tick += to - from + 1;
        }
        if t.outcome == outcome::MISSED_SAFE {
            self.faults.safe_ticks += 1;
        }
        // As the report: lateness from the tick's own due, overshoot of ticks that waited.
        if t.due_ns != 0 && self.period_ns(t).is_some() {
            self.record(6, t.wake_ns, t.wake_ns.saturating_sub(t.due_ns));
        }
        if !in_time(t)
            && t.state_pub_ns <= t.deadline_ns
            && t.wait_end_ns != 0
            && t.wait_end_ns >= t.deadline_ns
        {
            self.record(7, t.wait_end_ns, t.wait_end_ns - t.deadline_ns);
        }
        self.last_tick = Some(*t);
        self.pending.push_back(*t);
        self.attribute_ready(false);
    }

    /// Attributes every tick still waiting for its timing (end of a recorded run, or
    /// before a snapshot of a run that ended).
    pub fn flush(&mut self) {
        self.attribute_ready(true);
    }

    /// The schedule's period: the state source's described pacing, else the spacing of
    /// this tick's and the previous tick's due times over their period indices.
    fn period_ns(&self, t: &TickSample) -> Option<u64> {
        if let Some(p) = self.period_ns.filter(|&p| p > 0) {
            return Some(p);
        }
        let p = self.last_tick.as_ref()?;
        (t.period > p.period && t.due_ns > p.due_ns)
            .then(|| (t.due_ns - p.due_ns) / (t.period - p.period))
    }

    fn command_of(&self, seq: u64) -> Option<&CommandSample> {
        self.commands.iter().rev().find(|c| c.seq == seq)
    }

    fn record(&mut self, stage: usize, ts: u64, value: u64) {
        self.totals[stage].saturating_record(value);
        let second = ts / NS;
        let newest = self.bins.back().map_or(0, |b| b.second);
        if second + WINDOW_S <= newest {
            return; // older than the window: in the totals only
        }
        let at = match self.bins.iter().position(|b| b.second == second) {
            Some(i) => i,
            None => {
                self.bins.push_back(Bin {
                    second,
                    hists: LATENCY_NAMES.iter().map(|_| new_hist()).collect(),
                });
                self.bins.make_contiguous().sort_by_key(|b| b.second);
                let newest = self.bins.back().map_or(0, |b| b.second);
                while self
                    .bins
                    .front()
                    .is_some_and(|b| b.second + WINDOW_S <= newest)
                {
                    self.bins.pop_front();
                }
                match self.bins.iter().position(|b| b.second == second) {
                    Some(i) => i,
                    None => return,
                }
            }
        };
        self.bins[at].hists[stage].saturating_record(value);
    }

    fn attribute_ready(&mut self, all: bool) {
        while let Some(t) = self.pending.front().copied() {
            // Its timing is in, and so is its command if the plant received one (the
            // logger may write a step's timing before its command).
            let ready = all
                || self.pending.len() > TICK_LAG
                || (self.timings.back().is_some_and(|x| x.seq >= t.seq)
                    && (t.cmd_recv_ns == 0
                        || self.commands.back().is_some_and(|c| c.seq >= t.seq)));
            if !ready {
                break;
            }
            self.pending.pop_front();
            self.attribute_tick(&t);
        }
    }

    fn miss(&mut self, wake_ns: u64, cause: Cause, n: u64) {
        let i = cause_index(cause);
        self.misses[i] += n;
        self.recent.push_back((wake_ns, i, n));
    }

    fn attribute_tick(&mut self, t: &TickSample) {
        // The hand-over to the plant, once the command is in (the logger may write a
        // tick before its command): as the report, the command answering this very
        // publication, else the first with the tick's seq.
        if t.cmd_recv_ns != 0 {
            let answer = self
                .commands
                .iter()
                .find(|c| c.seq == t.seq && c.t_state_pub_ns == t.state_pub_ns)
                .or_else(|| self.commands.iter().find(|c| c.seq == t.seq))
                .map(|c| c.t_cmd_pub_ns)
                .filter(|&p| p != 0 && t.cmd_recv_ns >= p);
            if let Some(p) = answer {
                self.record(5, t.cmd_recv_ns, t.cmd_recv_ns - p);
            }
        }
        let timed = t.due_ns != 0;
        let period = if timed { t.period } else { t.seq };
        let next = self.next_period.unwrap_or(if timed { 0 } else { period });
        if period < next {
            return; // a duplicate
        }
        let skipped = if timed {
            t.skipped_before.min(period - next)
        } else {
            0
        };
        self.periods.unknown += period - skipped - next;
        self.newest_wake_ns = self.newest_wake_ns.max(t.wake_ns);
        if skipped > 0 {
            self.periods.skipped += skipped;
            self.miss(t.wake_ns, Cause::LateWakeup, skipped);
        }
        if in_time(t) {
            self.periods.in_time += 1;
        } else {
            self.periods.missed_ticks += 1;
            let cause = self.cause_of(t);
            self.miss(t.wake_ns, cause, 1);
        }
        self.next_period = Some(period + 1);
        self.periods.scheduled = period + 1;
        let newest = self.newest_wake_ns;
        while self
            .recent
            .front()
            .is_some_and(|&(w, _, _)| w + WINDOW_S * NS <= newest)
        {
            self.recent.pop_front();
        }
    }

    /// The cause of missed tick `t`: the report's own attribution
    /// ([`crate::analysis::misses::count`]) over the commands and timings kept.
    fn cause_of(&self, t: &TickSample) -> Cause {
        let commands: Vec<&CommandSample> = self.commands.iter().collect();
        let timings: Vec<&TimingSample> = self.timings.iter().collect();
        // The later ticks kept: a command received late is recorded in a later tick.
        let ticks: Vec<&TickSample> = std::iter::once(t)
            .chain(self.pending.iter().filter(|k| k.seq > t.seq))
            .collect();
        let j = Join::new(&commands, &timings, &ticks);
        // Untimed (each tick its own period): the tick's own miss is looked up.
        let m = count(&ticks, &j, &self.budgets, false, 0);
        m.list
            .iter()
            .find(|x| x.seq == Some(t.seq))
            .map_or(Cause::LateWakeup, |x| x.cause)
    }

    /// The window's latency histograms merged, one per stage.
    fn window(&self) -> Vec<Histogram<u64>> {
        let mut out: Vec<Histogram<u64>> = LATENCY_NAMES.iter().map(|_| new_hist()).collect();
        for b in &self.bins {
            for (o, h) in out.iter_mut().zip(&b.hists) {
                // Same bounds on both sides: adding cannot fail.
                let _ = o.add(h);
            }
        }
        out
    }

    /// Everything the monitor shows, now.
    pub fn snapshot(&self) -> Snapshot {
        let s = self.state.as_ref();
        let mut recent = [0u64; 5];
        for &(_, i, n) in &self.recent {
            recent[i] += n;
        }
        let stats =
            |hs: &[Histogram<u64>]| -> std::collections::BTreeMap<&'static str, LatencyStats> {
                LATENCY_NAMES
                    .iter()
                    .zip(hs)
                    .map(|(&n, h)| (n, LatencyStats::of(h)))
                    .collect()
            };
        let realtime = (self.source_rt.is_some() || self.controller_rt.is_some()).then(|| {
            RealtimeSettings::from_reports(self.source_rt.as_ref(), self.controller_rt.as_ref())
        });
        let position = s
            .filter(|s| s.missing & shared::sample::quantity::POSITION == 0)
            .map(|s| [s.x, s.y]);
        Snapshot {
            instance: self.instance.clone(),
            runs_seen: self.runs_seen,
            tick: s.map(|s| s.seq),
            t_sim_s: s.map(|s| s.t_sim),
            ended: s.is_some_and(|s| s.flags & state_flags::FINAL != 0),
            mode: self.command.map(|c| mode_name(c.mode)),
            position,
            heading_deg: s
                .filter(|s| s.missing & shared::sample::quantity::HEADING == 0)
                .map(|s| s.psi.to_degrees()),
            rudder_deg: s.map(|s| s.rudder.to_degrees()),
            thrust: s.map(|s| s.thrust),
            distance_m: position
                .zip(self.target)
                .map(|(p, t)| (p[0] - t.x_m).hypot(p[1] - t.y_m)),
            target: self.target,
            current: self.current(),
            ship_length_m: self.length_m,
            trail_len: self.trail.len(),
            periods: self.periods,
            misses_by_cause: CauseCounts::of(self.misses),
            deadline_misses: self.misses.iter().sum(),
            misses_last_10s: CauseCounts::of(recent),
            latency_ns: stats(&self.totals),
            latency_window_ns: stats(&self.window()),
            faults: self.faults.clone(),
            alarms: self.alarms.clone(),
            events: self.events.iter().cloned().collect(),
            monitor: self.losses,
            logger: self.logger,
            realtime,
        }
    }
}

/// The snake_case name of a wire mode (`unknown` for values not listed).
pub fn mode_name(mode: u32) -> &'static str {
    match Mode::from_wire(mode) {
        Some(Mode::WarmingUp) => "warming_up",
        Some(Mode::Auto) => "auto",
        Some(Mode::Hold) => "hold",
        Some(Mode::Safe) => "safe",
        None => "unknown",
    }
}

/// The cause names in JSON order (for the terminal's table).
pub fn cause_names() -> impl Iterator<Item = &'static str> {
    CAUSES.into_iter().map(Cause::name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::{analyse, Settings};
    use crate::recorder::{LogReader, Record, RunLog};
    use std::path::{Path, PathBuf};

    /// A real `bench run --rate-hz 400 --duration 1` (arma, debug build, loaded
    /// machine): 400 ticks, misses (late ticks and skipped periods), descriptions.
    fn fixture() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("src/monitor/testdata/run-400hz.dplog")
    }

    /// The fixture's records in file order.
    fn records() -> Vec<Record> {
        let r = LogReader::open(&fixture()).expect("fixture opens");
        r.map(|x| x.expect("fixture record")).collect()
    }

    fn log() -> RunLog {
        crate::recorder::read_log(&fixture()).expect("fixture reads")
    }

    /// Feeds records as the monitor would receive them.
    fn feed(m: &mut Model, recs: &[Record]) {
        for r in recs {
            match r {
                Record::State(s) => m.state(s),
                Record::Command(c) => m.command(c),
                Record::Timing(t) => m.timing(t),
                Record::Tick(t) => m.tick(t),
                Record::Description { json } => {
                    if let Ok(d) = serde_json::from_str::<RunDescription>(json) {
                        m.describe(&d);
                    }
                }
                _ => {}
            }
        }
        m.flush();
    }

    fn fed() -> Model {
        let mut m = Model::new("fixture");
        feed(&mut m, &records());
        m
    }

    /// Catches a monitor whose miss counts or causes drift from the report's (the
    /// in-time check, the skipped periods, the cause rules) on a real run with misses.
    #[test]
    fn misses_by_cause_match_the_report_on_a_recorded_run() {
        let a = analyse(&log(), &Settings::default());
        let s = fed().snapshot();
        assert!(
            a.misses.by_cause.total() > 0,
            "the fixture must hold misses"
        );
        let b = a.misses.by_cause;
        assert_eq!(
            s.misses_by_cause,
            CauseCounts {
                core_overrun: b.core_overrun,
                preempted: b.preempted,
                late_wakeup: b.late_wakeup,
                ipc: b.ipc,
                controller_absent: b.controller_absent
            }
        );
        assert_eq!(s.deadline_misses, b.total());
        let p = a.misses.periods;
        assert_eq!(
            (s.periods.in_time, s.periods.missed_ticks, s.periods.skipped),
            (p.in_time, p.missed_ticks, p.skipped)
        );
        assert_eq!(s.periods.scheduled, p.scheduled);
    }

    /// Catches stage values that differ from the report's (a wrong difference, a
    /// missing stage, samples counted twice): every stage's count, p50, p99 and max equal
    /// the report's histograms of the same run.
    #[test]
    fn whole_run_percentiles_match_the_report() {
        let a = analyse(&log(), &Settings::default());
        let s = fed().snapshot();
        for (name, h) in &a.latency.totals {
            let want = LatencyStats::of(h);
            let got = s.latency_ns[*name];
            assert_eq!(
                (got.count, got.p50, got.p99, got.max),
                (want.count, want.p50, want.p99, want.max),
                "{name}"
            );
        }
        assert!(s.latency_ns["core"].count > 0);
    }

    /// Catches a window that keeps old samples or loses new ones: the 1 s run is all
    /// inside the window; a tick 20 s later empties the misses' window, not the totals.
    #[test]
    fn the_window_holds_the_last_ten_seconds_only() {
        let mut m = fed();
        let s = m.snapshot();
        assert_eq!(s.misses_last_10s, s.misses_by_cause);
        assert_eq!(
            s.latency_window_ns["core"].count,
            s.latency_ns["core"].count
        );
        let last = *log().ticks.iter().max_by_key(|t| t.seq).expect("ticks");
        let mut later = last;
        later.seq += 1;
        later.period += 1;
        later.skipped_before = 0;
        for ns in [
            &mut later.due_ns,
            &mut later.wake_ns,
            &mut later.state_pub_ns,
            &mut later.deadline_ns,
            &mut later.wait_end_ns,
        ] {
            *ns += 20 * NS;
        }
        later.cmd_recv_ns = later.deadline_ns - 1;
        m.tick(&later);
        m.flush();
        let s2 = m.snapshot();
        assert_eq!(s2.misses_last_10s.total(), 0);
        assert_eq!(s2.misses_by_cause, s.misses_by_cause);
        assert_eq!(s2.periods.in_time, s.periods.in_time + 1);
        assert_eq!(s2.latency_window_ns["wake_lateness"].count, 1);
    }

    /// Catches a wrong ship view: the position, heading, rudder, mode and the trail
    /// come from the latest samples; the target is the scenario's in metres.
    #[test]
    fn ship_target_and_mode_follow_the_latest_samples() {
        let l = log();
        let s = fed().snapshot();
        let last = l.states.iter().max_by_key(|s| s.seq).expect("states");
        assert_eq!(s.tick, Some(last.seq));
        assert_eq!(s.position, Some([last.x, last.y]));
        assert_eq!(s.heading_deg, Some(last.psi.to_degrees()));
        assert_eq!(s.rudder_deg, Some(last.rudder.to_degrees()));
        assert!(s.ended, "the fixture's last state is FINAL");
        let placed = l
            .states
            .iter()
            .filter(|s| s.has(shared::sample::quantity::POSITION))
            .count();
        assert_eq!(s.trail_len, placed.min(TRAIL_LEN));
        let cmd = l.commands.last().expect("commands");
        assert_eq!(s.mode, Some(mode_name(cmd.mode)));
        let sc = crate::analysis::station::scenario_of(&l).expect("scenario");
        let len = crate::analysis::station::vessel_of(&l).vessel.length_m;
        let t = s.target.expect("target from the description");
        assert_eq!((t.x_m, t.y_m), (sc.target.x * len, sc.target.y * len));
        assert!(s.realtime.is_some());
    }

    /// Catches a monitor that does not count the samples it lost: every third state and
    /// tick left out is counted, per topic.
    #[test]
    fn lost_samples_are_counted() {
        let mut m = Model::new("lossy");
        let mut dropped = (0u64, 0u64);
        let recs: Vec<Record> = records()
            .into_iter()
            .filter(|r| match r {
                // Not the last samples: a loss at the very end shows as no gap.
                Record::State(s) if s.seq % 3 == 1 && s.seq < 300 => {
                    dropped.0 += 1;
                    false
                }
                Record::Tick(t) if t.seq % 3 == 1 && t.seq < 300 => {
                    dropped.1 += 1;
                    false
                }
                _ => true,
            })
            .collect();
        feed(&mut m, &recs);
        let s = m.snapshot();
        assert!(dropped.0 > 0);
        assert_eq!((s.monitor.state, s.monitor.tick), dropped);
        assert!(s.periods.unknown > 0, "lost ticks are unknown periods");
    }

    /// Catches a monitor that adds a second run to the first (or keeps the old trail):
    /// the same run fed twice is two runs, each counted alone.
    #[test]
    fn a_new_run_restarts_the_figures() {
        let once = fed().snapshot();
        let mut m = fed();
        feed(&mut m, &records());
        let twice = m.snapshot();
        assert_eq!(twice.runs_seen, 2);
        assert_eq!(twice.misses_by_cause, once.misses_by_cause);
        assert_eq!(twice.trail_len, once.trail_len);
        assert_eq!(
            twice.latency_ns["core"].count,
            once.latency_ns["core"].count
        );
        assert_eq!(twice.target, once.target);
    }

    /// Catches alarms that are not raised or not cleared: safe mode on a state raises
    /// the alarm and an event, a normal state clears it with a second event.
    #[test]
    fn alarms_rise_and_clear_with_events() {
        let mut m = Model::new("alarm");
        let mut s = StateSample {
            seq: 1,
            flags: state_flags::VALID | state_flags::SOURCE_SIM,
            ..StateSample::default()
        };
        m.state(&s);
        assert!(m.snapshot().alarms.is_empty());
        s.seq = 2;
        s.flags |= state_flags::SAFE_MODE | state_flags::STALE;
        m.state(&s);
        let snap = m.snapshot();
        assert_eq!(snap.alarms, vec!["stale", "safe_mode"]);
        assert_eq!(snap.faults.safe_mode_states, 1);
        s.seq = 3;
        s.flags = state_flags::VALID;
        m.state(&s);
        let snap = m.snapshot();
        assert!(snap.alarms.is_empty());
        let what: Vec<&str> = snap.events.iter().map(|e| e.what.as_str()).collect();
        assert_eq!(
            what,
            ["stale on", "safe_mode on", "stale off", "safe_mode off"]
        );
    }

    /// Catches a current taken from the wrong time or in the wrong units: a scenario
    /// whose current changes at t = 10 L/U0 shows the first current before and the new
    /// one after, in m/s with the vessel's units.
    #[test]
    fn the_current_follows_the_scenario_in_force() {
        let mut sc = Scenario::builtin("dp-calm").expect("built-in");
        sc.current = shared::scenario::Current {
            speed: 0.2,
            direction_deg: 90.0,
        };
        sc.current_change = vec![shared::scenario::CurrentChange {
            t: 10.0,
            speed: 0.5,
            direction_deg: 200.0,
        }];
        let mut d = RunDescription::new(Role::Plant, "cur");
        d.scenario_toml = sc.to_toml_string();
        let mut m = Model::new("cur");
        m.describe(&d);
        let u = VesselConfig::mariner().units();
        let c = m.snapshot().current.expect("current from the description");
        assert_eq!((c.speed_u0, c.toward_deg), (0.2, 90.0));
        assert!((c.speed_mps - u.speed_to_si(0.2)).abs() < 1e-12);
        let mut s = StateSample {
            seq: 1,
            t_sim: u.time_to_si(10.5),
            flags: state_flags::VALID,
            ..StateSample::default()
        };
        m.state(&s);
        let c = m.snapshot().current.expect("current");
        assert_eq!((c.speed_u0, c.toward_deg), (0.5, 200.0));
        s.seq = 2;
        s.t_sim = u.time_to_si(9.0);
        m.state(&s);
        assert_eq!(m.snapshot().current.map(|c| c.speed_u0), Some(0.2));
    }
}
