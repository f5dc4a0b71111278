//! Deadline misses per scheduled period, and the cause of each, read from its timeline.
//!
//! # What counts
//!
//! The plant's schedule is the truth. Period `p` is due at `t0 + p·P`; its deadline is
//! **`due + deadline_fraction·P`** (0.8·P by default), measured from the due time, not
//! from the state's publication. Tick records carry the period they ran in (`period`)
//! and how many periods were skipped just before them (`skipped_before`). Every period
//! from 0 to the last logged tick's period is exactly one of:
//!
//! * **in time**: its tick's command was received by the plant by the deadline,
//!   `0 < cmd_recv_ns ≤ deadline_ns` (checked here, not read from the tick's `outcome`;
//!   disagreements are counted);
//! * **missed tick**: its tick ran but the command was not received by the deadline;
//! * **skipped**: no tick ran in it (the plant ran late and the period's deadline passed
//!   before it could run it); a miss;
//! * **unknown**: no tick record for it and no tick says it was skipped: the logger lost
//!   the record (a seq gap) or the record is bad. Never counted as in time nor as a miss.
//!
//! Ticks the logger lost after its last received tick (`Dropped` records) are scheduled
//! and unknown too. In lock-step mode (no schedule) every tick is its own period.
//! `deadline_misses = missed ticks + skipped periods`.
//!
//! # Stages and budgets
//!
//! `D` = the tick's deadline offset, `deadline − due` (lock-step and the tick-0
//! handshake: `deadline − state_pub`). Each stage of the tick's timeline has a share of
//! `D` ([`Budgets`], settings with defaults) and *overran* when it took more:
//!
//! | stage | time | share (default) |
//! |---|---|---|
//! | `plant_wake` | `state_pub − due` (timed modes) | 0.25 |
//! | `controller_wake` | `t_state_recv − state_pub` over its share, the controller **not** waiting when the state was published, or waiting but not running (its run-queue delay during the wait brings the rest under the share, or it was stopped: `wait_extra_switches > 0`) | 0.125 |
//! | `state_delivery` | `t_state_recv − state_pub` over its share, the controller waiting (`wait_start ≤ state_pub`) and running: the delivery less its run-queue delay still over the share, no stop | 0.125 |
//! | `core` | the code's own time: `min(core_cpu_ns, core_ns − core_run_delay_ns)` (also: the controller was busy, when the state came, with a step whose CPU time overran) | 0.5 |
//! | `preemption` | the core's wall time `core_ns` over the `core` share while its own time was not | 0.5 |
//! | `command_delivery` | `cmd_recv − t_cmd_pub`, the receipt during the tick's own wait or — late — during a later tick's (`late_seq`/`late_recv_ns`); or published by the deadline and never received | 0.125 |
//! | `plant_wait` | the plant's wait overshoot `wait_end − deadline`, only if it waited (`state_pub ≤ deadline`) | 0.25 |
//!
//! Without `wait_end_ns` (0, older logs) the command's receipt stands in for the end of
//! the plant's wait (the wait ends at the receipt). Without preemption evidence
//! (`TimingSample::evidence` 0: an older controller) the code's own time is the CPU
//! time and a waiting controller counts as running.
//!
//! The controller was *waiting* when `wait_start_ns` (end of its previous step) is at or
//! before the state's publication; without `wait_start_ns` the previous command's
//! publication time stands in for it; with neither, it was not known to be waiting.
//!
//! # Rule table (first rule that holds is the primary cause)
//!
//! One rule per cause, from measured times only, the same for plant and controller:
//! **transport** (`ipc`) iff a sample was published in time and its delivery, with the
//! receiver waiting and running, took longer than its budget; **scheduling**
//! (`late_wakeup`) for a process (plant or controller) woken or run late; **core
//! overrun** only where the code's own time exceeded its budget; **preempted** where the
//! core's wall time did and the kernel says the CPU was taken from it; **controller
//! absent** where no controller was running.
//!
//! | # | the missed tick's timeline | primary cause | stage |
//! |---|---|---|---|
//! | 1 | no command for it was published (none in the log, no receipt) and no controller was running: not waiting at the state's publication and not busy with an earlier step (see below) | `controller_absent` | – |
//! | 2 | no command published, but a controller was running (it woke late, was busy, or answered a newer state) | `late_wakeup` | controller_wake |
//! | 3 | command published by the deadline (`t_cmd_pub ≤ deadline`), and the plant, which waited, overslept its wait (`plant_wait` overran): the receiver was not running | `late_wakeup` | plant_wait |
//! | 4 | command published by the deadline and its delivery over budget (received late, or never) | `ipc` | command_delivery |
//! | 5 | the code's own time over the core share | `core_overrun` | core |
//! | 6 | the plant published late (`plant_wake` overran) | `late_wakeup` | plant_wake |
//! | 7 | the controller got the state late while not waiting or not running (`controller_wake`) | `late_wakeup` | controller_wake |
//! | 8 | the core's wall time over its share (`preemption`): with a run-queue delay or an involuntary switch in the core → `preempted`; else (stopped: a voluntary switch, or not measured) → `late_wakeup` | as listed | preemption |
//! | 9 | the state slow to a waiting, running controller (`state_delivery`) | `ipc` | state_delivery |
//! | 10 | none of these (the time was lost outside the timed stages) | `late_wakeup` | – |
//! | 11 | a skipped period | `late_wakeup` | plant_wake |
//!
//! Rules 3–4 come before the core: a command that was out by the deadline missed
//! because of its delivery, whatever the core took (its overrun is a flag). Rule 5
//! comes before the wake-ups: an overrunning core is the code's fault even when the
//! plant was late too (a flag). A command computed late on a late-woken or preempted
//! thread is never transport. Skipped periods (rule 11) are the plant's own stall: the
//! plant never waits for a command past its deadline, so a period is skipped only when
//! the plant itself ran late (stopped, descheduled, or its step overran) and the
//! period's deadline had passed.
//!
//! **Controller running** (rules 1–2) for tick k without a command: the controller was
//! busy if the last command before k was published after state k; it was waiting if the
//! next answered command's `wait_start_ns` is at or before state k's publication (it
//! waited, then answered a newer state). A controller restarted after k has
//! `wait_start_ns` after state k, so each absent tick up to its first answer, the last
//! one included, is `controller_absent`. Without `wait_start_ns` (0, older logs), a
//! controller that answers again is taken as running unless that next command is in
//! warm-up mode while the one before k was not (a fresh process warms up: a restart);
//! with no later command at all it is absent.
//!
//! Every miss also carries **flags**: every other stage that overran its share (the
//! primary cause's own stage excluded). `misses_by_cause` sums to `deadline_misses`.

use serde::Serialize;

use super::Join;
use shared::sample::Mode;
use shared::{TickSample, TimingSample};

/// Shares of the deadline offset `D` per stage (module doc). Each in (0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Budgets {
    /// `plant_wake`: the plant's wake-up and publication after the due time.
    pub plant_wake: f64,
    /// `controller_wake` and `state_delivery`: the state's path to the controller.
    pub state_delivery: f64,
    /// `core` and `preemption`: the controller's core.
    pub core: f64,
    /// `command_delivery`: the command's path to the plant.
    pub command_delivery: f64,
    /// `plant_wait`: the plant's wait overshoot past the deadline.
    pub plant_wait: f64,
}

impl Default for Budgets {
    fn default() -> Self {
        Self {
            plant_wake: 0.25,
            state_delivery: 0.125,
            core: 0.5,
            command_delivery: 0.125,
            plant_wait: 0.25,
        }
    }
}

impl Budgets {
    /// Checks every share is in (0, 1]; the error names the field and the range.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("--budget-plant-wake", self.plant_wake),
            ("--budget-state-delivery", self.state_delivery),
            ("--budget-core", self.core),
            ("--budget-command-delivery", self.command_delivery),
            ("--budget-plant-wait", self.plant_wait),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 1.0) {
                return Err(format!(
                    "{name}: {v} is outside (0, 1] (a share of the deadline offset)"
                ));
            }
        }
        Ok(())
    }

    /// The budgets in ns for a deadline offset of `d` ns.
    pub fn ns(&self, d: u64) -> BudgetsNs {
        let f = |x: f64| (x * d as f64) as u64;
        BudgetsNs {
            plant_wake: f(self.plant_wake),
            state_delivery: f(self.state_delivery),
            core: f(self.core),
            command_delivery: f(self.command_delivery),
            plant_wait: f(self.plant_wait),
        }
    }
}

/// [`Budgets`] in ns for one deadline offset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[allow(missing_docs)]
pub struct BudgetsNs {
    pub plant_wake: u64,
    pub state_delivery: u64,
    pub core: u64,
    pub command_delivery: u64,
    pub plant_wait: u64,
}

/// Primary cause of one deadline miss (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// The code's own time in the core (its CPU time, less any run-queue delay) exceeded
    /// its budget.
    CoreOverrun,
    /// The core's wall time exceeded its budget, its own time did not, and the kernel
    /// says why: the thread waited on the run queue or was switched out involuntarily.
    Preempted,
    /// OS scheduling: a late wake-up of the plant or controller, or a preempted core.
    LateWakeup,
    /// The command was published in time but received late, or the state was slow to
    /// reach a waiting controller.
    Ipc,
    /// No controller was running.
    ControllerAbsent,
}

impl Cause {
    /// The JSON name.
    pub fn name(self) -> &'static str {
        match self {
            Cause::CoreOverrun => "core_overrun",
            Cause::Preempted => "preempted",
            Cause::LateWakeup => "late_wakeup",
            Cause::Ipc => "ipc",
            Cause::ControllerAbsent => "controller_absent",
        }
    }
}

/// A stage of a tick's timeline (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[allow(missing_docs)]
pub enum Stage {
    PlantWake,
    ControllerWake,
    StateDelivery,
    Core,
    Preemption,
    CommandDelivery,
    PlantWait,
}

impl Stage {
    /// Every stage in timeline order.
    pub const ALL: [Stage; 7] = [
        Stage::PlantWake,
        Stage::ControllerWake,
        Stage::StateDelivery,
        Stage::Core,
        Stage::Preemption,
        Stage::CommandDelivery,
        Stage::PlantWait,
    ];

    /// The JSON name.
    pub fn name(self) -> &'static str {
        match self {
            Stage::PlantWake => "plant_wake",
            Stage::ControllerWake => "controller_wake",
            Stage::StateDelivery => "state_delivery",
            Stage::Core => "core",
            Stage::Preemption => "preemption",
            Stage::CommandDelivery => "command_delivery",
            Stage::PlantWait => "plant_wait",
        }
    }
}

/// A set of [`Stage`]s.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StageSet(u8);

impl StageSet {
    /// Adds `s`.
    pub fn insert(&mut self, s: Stage) {
        self.0 |= 1 << s as u8;
    }
    /// Removes `s`.
    pub fn remove(&mut self, s: Stage) {
        self.0 &= !(1 << s as u8);
    }
    /// Holds `s`.
    pub fn contains(self, s: Stage) -> bool {
        self.0 & (1 << s as u8) != 0
    }
    /// The stages held, in timeline order.
    pub fn iter(self) -> impl Iterator<Item = Stage> {
        Stage::ALL.into_iter().filter(move |&s| self.contains(s))
    }
    /// The set of `stages`.
    pub fn of(stages: &[Stage]) -> Self {
        let mut s = Self::default();
        for &x in stages {
            s.insert(x);
        }
        s
    }
}

/// One miss: a missed tick, or a run of `count` skipped periods.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Miss {
    /// The (first) period.
    pub period: u64,
    /// Periods this entry stands for (1 for a tick; the run's length for skipped ones).
    pub count: u64,
    /// The tick's seq; `None` for skipped periods.
    pub seq: Option<u64>,
    /// Primary cause.
    pub cause: Cause,
    /// The stage the primary cause was read from (`None`: no controller, or time lost
    /// outside the timed core).
    pub stage: Option<Stage>,
    /// Other stages that overran their share.
    pub flags: StageSet,
}

/// Deadline misses per cause (sums to `deadline_misses`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[allow(missing_docs)]
pub struct MissCauses {
    pub core_overrun: u64,
    pub preempted: u64,
    pub late_wakeup: u64,
    pub ipc: u64,
    pub controller_absent: u64,
}

impl MissCauses {
    fn add(&mut self, c: Cause, n: u64) {
        let slot = match c {
            Cause::CoreOverrun => &mut self.core_overrun,
            Cause::Preempted => &mut self.preempted,
            Cause::LateWakeup => &mut self.late_wakeup,
            Cause::Ipc => &mut self.ipc,
            Cause::ControllerAbsent => &mut self.controller_absent,
        };
        *slot += n;
    }

    /// Sum over causes.
    pub fn total(&self) -> u64 {
        self.core_overrun + self.preempted + self.late_wakeup + self.ipc + self.controller_absent
    }
}

/// Misses flagged per secondary stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[allow(missing_docs)]
pub struct MissFlags {
    pub plant_wake: u64,
    pub controller_wake: u64,
    pub state_delivery: u64,
    pub core: u64,
    pub preemption: u64,
    pub command_delivery: u64,
    pub plant_wait: u64,
}

impl MissFlags {
    fn add(&mut self, set: StageSet, n: u64) {
        for s in set.iter() {
            let slot = match s {
                Stage::PlantWake => &mut self.plant_wake,
                Stage::ControllerWake => &mut self.controller_wake,
                Stage::StateDelivery => &mut self.state_delivery,
                Stage::Core => &mut self.core,
                Stage::Preemption => &mut self.preemption,
                Stage::CommandDelivery => &mut self.command_delivery,
                Stage::PlantWait => &mut self.plant_wait,
            };
            *slot += n;
        }
    }
}

/// Period counts of a run (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Periods {
    /// Periods from 0 to the last logged tick's, plus ticks dropped after it.
    pub scheduled: u64,
    /// Periods whose command was received by the deadline.
    pub in_time: u64,
    /// Ticks that ran and missed.
    pub missed_ticks: u64,
    /// Periods skipped (no tick ran).
    pub skipped: u64,
    /// Periods whose outcome the log cannot tell (record lost or bad).
    pub unknown: u64,
    /// Longest run of consecutive missed periods (an unknown period ends a run).
    pub longest_miss_run: u64,
    /// Late commands the plant received and dropped (sum of `late_dropped`).
    pub late_dropped: u64,
    /// Ticks whose `outcome` disagrees with the strict check.
    pub outcome_disagreements: u64,
}

/// The miss figures of a log.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Misses {
    /// Period counts.
    pub periods: Periods,
    /// Per primary cause.
    pub by_cause: MissCauses,
    /// Per flagged secondary stage.
    pub flags: MissFlags,
    /// Every miss in period order.
    pub list: Vec<Miss>,
    /// Seqs of logged ticks no command answered (none published: the controller skipped
    /// or was absent), sorted.
    pub unanswered: Vec<u64>,
}

/// The strict in-time check: received while the plant waited, by the deadline.
pub fn in_time(t: &TickSample) -> bool {
    t.cmd_recv_ns != 0 && t.cmd_recv_ns <= t.deadline_ns
}

/// The controller's part of a tick without a published command (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Presence {
    /// No controller was running.
    Absent,
    /// A controller was running; `busy_overrun`: it was busy with a step whose CPU time
    /// overran.
    Running {
        /// The step it was busy with overran its core share.
        busy_overrun: bool,
    },
}

/// The state's path to the controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateLeg {
    /// `t_state_recv − state_pub` (ns).
    pub delay: u64,
    /// The controller was waiting when the state was published.
    pub waiting: bool,
    /// Not waiting, and the step it was busy with overran its core share.
    pub busy_overrun: bool,
    /// What the kernel says of the controller during its wait (`None`: not measured).
    pub wait: Option<WaitEvidence>,
}

/// The controller thread's scheduling during its wait for the state (the step's
/// `TimingSample`, measured by `controller::preempt`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WaitEvidence {
    /// Run-queue delay during the wait (ns): woken but not yet run.
    pub run_delay_ns: u64,
    /// Voluntary switches beyond one per blocking wait call: stopped or blocked.
    pub extra_switches: u32,
}

/// The step's core: its times and what the kernel says about it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CoreLeg {
    /// Thread-CPU time of the core (ns).
    pub cpu_ns: u64,
    /// Wall time of the core (ns).
    pub wall_ns: u64,
    /// Preemption evidence, `None` when the controller did not measure it.
    pub evidence: Option<CoreEvidence>,
}

/// Preemption evidence of one core (`TimingSample`, `controller::preempt`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CoreEvidence {
    /// Run-queue delay during the core (ns); 0 if not measured.
    pub run_delay_ns: u64,
    /// Involuntary context switches during the core.
    pub invol: u32,
    /// Voluntary switches during the core (the core never blocks: stopped or blocked).
    pub vol: u32,
}

impl CoreLeg {
    /// The code's own time: the thread-CPU time, and with a measured run-queue delay no
    /// more than the wall time less it (time spent runnable but not running is not the
    /// code's).
    pub fn own_ns(&self) -> u64 {
        match self.evidence {
            Some(e) => self.cpu_ns.min(self.wall_ns.saturating_sub(e.run_delay_ns)),
            None => self.cpu_ns,
        }
    }

    /// The kernel took the CPU from the core: run-queue delay or an involuntary switch.
    pub fn preempted(&self) -> bool {
        self.evidence
            .is_some_and(|e| e.run_delay_ns > 0 || e.invol > 0)
    }
}

/// What attribution reads of one missed tick (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timeline {
    /// Absolute deadline (ns).
    pub deadline: u64,
    /// Deadline offset `D` (ns).
    pub offset: u64,
    /// `state_pub − due` (timed modes).
    pub plant_wake: Option<u64>,
    /// The plant published the state by the deadline, so it waited for the command.
    pub plant_waited: bool,
    /// The state's path (needs the command record).
    pub state: Option<StateLeg>,
    /// The step's core (needs the timing record).
    pub core: Option<CoreLeg>,
    /// The command's publication (needs the command record).
    pub cmd_pub: Option<u64>,
    /// The plant's receipt of this tick's command during its own wait (`cmd_recv_ns`, in
    /// time or late); 0 if not received in it.
    pub cmd_recv: u64,
    /// Its late receipt during a later tick's wait (`late_seq`/`late_recv_ns`), with the
    /// start of that wait (the later tick's `state_pub_ns`).
    pub late_recv: Option<(u64, u64)>,
    /// The end of the plant's wait, 0 if unknown.
    pub wait_end: u64,
    /// A command for the tick was published (a record, or the plant received one).
    pub published: bool,
    /// The controller's presence (only read when nothing was published).
    pub presence: Presence,
}

/// How long the command was on its way while the plant waited for it (ns): from its
/// publication to its receipt in the tick's own wait; else the part of its own wait
/// after the publication (up to the wait's end, the deadline if unknown) plus, for a
/// late receipt, the time from the publication or the start of the receiving wait,
/// whichever is later, to the receipt. A command the plant was not waiting for (it
/// arrived between waits) is not delayed by its transport. `None` without a publication.
pub fn delivery_waiting(tl: &Timeline) -> Option<u64> {
    let p = tl.cmd_pub?;
    if tl.cmd_recv != 0 {
        return Some(tl.cmd_recv.saturating_sub(p));
    }
    let end = if tl.wait_end != 0 {
        tl.wait_end
    } else {
        tl.deadline
    };
    let own = if tl.plant_waited {
        end.saturating_sub(p)
    } else {
        0
    };
    let later = tl
        .late_recv
        .map_or(0, |(r, from)| r.saturating_sub(p.max(from)));
    Some(own + later)
}

/// Primary cause, its stage and the flags of one missed tick (module doc, rules 1–9).
pub fn attribute(tl: &Timeline, b: &Budgets) -> (Cause, Option<Stage>, StageSet) {
    let bud = b.ns(tl.offset);
    let mut over = StageSet::default();
    if tl.plant_wake.is_some_and(|w| w > bud.plant_wake) {
        over.insert(Stage::PlantWake);
    }
    // The state leg: a delay over budget is the transport's only if the controller was
    // waiting and running; its run-queue delay or a stop makes it a late wake-up.
    let mut state_transport = false;
    if let Some(s) = tl.state {
        if s.delay > bud.state_delivery {
            let running = s.wait.is_none_or(|w| {
                w.extra_switches == 0 && s.delay.saturating_sub(w.run_delay_ns) > bud.state_delivery
            });
            if s.waiting && running {
                state_transport = true;
                over.insert(Stage::StateDelivery);
            } else {
                over.insert(Stage::ControllerWake);
            }
        }
        if s.busy_overrun {
            over.insert(Stage::Core);
        }
    }
    if let Presence::Running { busy_overrun: true } = tl.presence {
        if !tl.published {
            over.insert(Stage::Core);
        }
    }
    let own_overrun = tl.core.is_some_and(|c| c.own_ns() > bud.core);
    if own_overrun {
        over.insert(Stage::Core);
    } else if tl.core.is_some_and(|c| c.wall_ns > bud.core) {
        over.insert(Stage::Preemption);
    }
    let published_in_time = tl.cmd_pub.is_some_and(|p| p <= tl.deadline);
    let delivery_over = delivery_waiting(tl).is_some_and(|d| d > bud.command_delivery);
    if delivery_over {
        over.insert(Stage::CommandDelivery);
    }
    if tl.plant_waited && tl.wait_end > tl.deadline && tl.wait_end - tl.deadline > bud.plant_wait {
        over.insert(Stage::PlantWait);
    }
    let core_stage = |c: &CoreLeg| {
        if c.preempted() {
            Cause::Preempted
        } else {
            Cause::LateWakeup
        }
    };
    let (cause, stage) = if !tl.published {
        match tl.presence {
            Presence::Absent => (Cause::ControllerAbsent, None),
            Presence::Running { .. } => (Cause::LateWakeup, Some(Stage::ControllerWake)),
        }
    } else if published_in_time && over.contains(Stage::PlantWait) {
        (Cause::LateWakeup, Some(Stage::PlantWait))
    } else if published_in_time && delivery_over {
        (Cause::Ipc, Some(Stage::CommandDelivery))
    } else if own_overrun {
        (Cause::CoreOverrun, Some(Stage::Core))
    } else if over.contains(Stage::PlantWake) {
        (Cause::LateWakeup, Some(Stage::PlantWake))
    } else if over.contains(Stage::ControllerWake) {
        (Cause::LateWakeup, Some(Stage::ControllerWake))
    } else if let Some(c) = tl.core.filter(|_| over.contains(Stage::Preemption)) {
        (core_stage(&c), Some(Stage::Preemption))
    } else if state_transport {
        (Cause::Ipc, Some(Stage::StateDelivery))
    } else {
        (Cause::LateWakeup, None)
    };
    if let Some(s) = stage {
        over.remove(s);
    }
    (cause, stage, over)
}

/// Deadline offset `D` of a tick.
fn offset_of(t: &TickSample) -> u64 {
    let from = if t.due_ns != 0 {
        t.due_ns
    } else {
        t.state_pub_ns
    };
    t.deadline_ns.saturating_sub(from)
}

/// The core leg of a timing record.
pub fn core_leg(x: &TimingSample) -> CoreLeg {
    let measured = x.evidence != 0;
    CoreLeg {
        cpu_ns: x.core_cpu_ns,
        wall_ns: x.core_ns,
        evidence: measured.then_some(CoreEvidence {
            run_delay_ns: x.core_run_delay_ns,
            invol: x.core_invol_switches,
            vol: x.core_vol_switches,
        }),
    }
}

/// The wait evidence of a timing record (`None`: not measured).
pub fn wait_evidence(x: &TimingSample) -> Option<WaitEvidence> {
    (x.evidence != 0).then_some(WaitEvidence {
        run_delay_ns: x.wait_run_delay_ns,
        extra_switches: x.wait_extra_switches,
    })
}

/// The timeline of tick `t` from the joined records.
fn timeline(t: &TickSample, j: &Join, b: &Budgets) -> Timeline {
    let offset = offset_of(t);
    let core_budget = b.ns(offset).core;
    let cmd = j.command(t);
    let timing = j.timing(t.seq);
    let prev = j.prev_command(t.seq);
    let overran = |seq: u64| j.timing(seq).is_some_and(|x| x.core_cpu_ns > core_budget);
    let state = cmd.filter(|c| c.t_state_recv_ns != 0).map(|c| {
        let wait_start = timing
            .map(|x| x.wait_start_ns)
            .filter(|&w| w != 0)
            .or_else(|| prev.map(|p| p.t_cmd_pub_ns).filter(|&w| w != 0));
        let waiting = wait_start.is_some_and(|w| w <= t.state_pub_ns);
        StateLeg {
            delay: c.t_state_recv_ns.saturating_sub(t.state_pub_ns),
            waiting,
            busy_overrun: !waiting && prev.is_some_and(|p| overran(p.seq)),
            wait: timing.and_then(wait_evidence),
        }
    });
    let late_recv = j.late_receipt(t.seq);
    let published = cmd.is_some() || t.cmd_recv_ns != 0 || late_recv.is_some();
    let presence = if published {
        Presence::Running {
            busy_overrun: false,
        }
    } else {
        presence(t, j, &overran)
    };
    Timeline {
        deadline: t.deadline_ns,
        offset,
        plant_wake: (t.due_ns != 0).then(|| t.state_pub_ns.saturating_sub(t.due_ns)),
        plant_waited: t.state_pub_ns <= t.deadline_ns,
        state,
        core: timing.map(core_leg),
        cmd_pub: cmd.map(|c| c.t_cmd_pub_ns).filter(|&p| p != 0),
        cmd_recv: t.cmd_recv_ns,
        late_recv,
        // The wait ends at the receipt: without a recorded wait end, the receipt stands in.
        wait_end: if t.wait_end_ns != 0 {
            t.wait_end_ns
        } else {
            t.cmd_recv_ns
        },
        published,
        presence,
    }
}

/// Was a controller running for tick `t`, which no command answered (module doc)?
fn presence(t: &TickSample, j: &Join, overran: &dyn Fn(u64) -> bool) -> Presence {
    let prev = j.prev_command(t.seq);
    if let Some(p) = prev.filter(|p| p.t_cmd_pub_ns > t.state_pub_ns) {
        return Presence::Running {
            busy_overrun: overran(p.seq),
        };
    }
    let next = j.next_command(t.seq);
    let running = match next
        .and_then(|n| j.timing(n.seq))
        .map(|x| x.wait_start_ns)
        .filter(|&w| w != 0)
    {
        Some(wait_start) => wait_start <= t.state_pub_ns,
        // No wait start: a controller that answers again in warm-up mode after it had
        // left warm-up is a fresh process (a restart).
        None => next.is_some_and(|n| {
            let warming = |mode| mode == Mode::WarmingUp as u32;
            !(warming(n.mode) && prev.is_some_and(|p| !warming(p.mode)))
        }),
    };
    if running {
        Presence::Running {
            busy_overrun: false,
        }
    } else {
        Presence::Absent
    }
}

/// Counts and attributes the misses of the good ticks `ticks` (any order).
///
/// `timed`: the plant ran on a schedule (`period` and `skipped_before` are read); else
/// each tick is its own period (`seq`). `dropped_after`: ticks the logger lost after the
/// last one it received.
pub fn count(
    ticks: &[&TickSample],
    j: &Join,
    b: &Budgets,
    timed: bool,
    dropped_after: u64,
) -> Misses {
    let period_of = |t: &TickSample| if timed { t.period } else { t.seq };
    let mut ticks: Vec<&TickSample> = ticks.to_vec();
    ticks.sort_by_key(|t| (period_of(t), t.seq));
    ticks.dedup_by_key(|t| period_of(t));
    let mut m = Misses::default();
    let p = &mut m.periods;
    let mut run = 0u64;
    let mut next_period = 0u64; // first period not yet accounted for
    for t in ticks {
        let period = period_of(t);
        let skipped = if timed {
            t.skipped_before.min(period - next_period)
        } else {
            0
        };
        let unknown = period - skipped - next_period;
        if unknown > 0 {
            p.unknown += unknown;
            run = 0;
        }
        if skipped > 0 {
            p.skipped += skipped;
            run += skipped;
            m.by_cause.add(Cause::LateWakeup, skipped);
            m.list.push(Miss {
                period: period - skipped,
                count: skipped,
                seq: None,
                cause: Cause::LateWakeup,
                stage: Some(Stage::PlantWake),
                flags: StageSet::default(),
            });
        }
        p.late_dropped += u64::from(t.late_dropped);
        let ok = in_time(t);
        if ok != (t.outcome == shared::sample::outcome::IN_TIME) {
            p.outcome_disagreements += 1;
        }
        if ok {
            p.in_time += 1;
            p.longest_miss_run = p.longest_miss_run.max(run);
            run = 0;
        } else {
            let tl = timeline(t, j, b);
            if !tl.published {
                m.unanswered.push(t.seq);
            }
            let (cause, stage, flags) = attribute(&tl, b);
            p.missed_ticks += 1;
            run += 1;
            m.by_cause.add(cause, 1);
            m.flags.add(flags, 1);
            m.list.push(Miss {
                period,
                count: 1,
                seq: Some(t.seq),
                cause,
                stage,
                flags,
            });
        }
        p.longest_miss_run = p.longest_miss_run.max(run);
        next_period = period + 1;
    }
    p.scheduled = next_period + dropped_after;
    p.unknown += dropped_after;
    m.unanswered.sort_unstable();
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::fixture::*;
    use crate::analysis::{analyse, Settings};
    use crate::recorder::{LogTopic, RunLog};
    use shared::sample::outcome;

    struct Row {
        name: &'static str,
        /// Why the expected causes are right.
        reason: &'static str,
        log: fn() -> RunLog,
        /// (period, periods, cause, flags) per miss, in period order.
        misses: &'static [(u64, u64, Cause, &'static [Stage])],
        skipped: u64,
        unknown: u64,
        unanswered: u64,
        disagreements: u64,
    }

    const ROWS: &[Row] = &[
        Row {
            name: "core overrun",
            reason: "CPU 790 µs > the core's 400 µs share: the code's fault",
            log: || {
                let mut l = run_with(|k| k);
                let t = timing(&mut l, 5);
                (t.core_cpu_ns, t.core_ns) = (790_000, 800_000);
                let at = cmd(&mut l, 5).t_state_recv_ns + 805_000;
                publish_at(&mut l, 5, at);
                l
            },
            misses: &[(5, 1, Cause::CoreOverrun, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "late plant wake-up",
            reason: "the plant published 795 µs after due (> its 200 µs share); the rest was normal",
            log: || {
                let mut l = run_with(|k| k);
                let t = tick(&mut l, 5);
                t.wake_ns = t.due_ns + 790_000;
                t.state_pub_ns = t.due_ns + 795_000;
                let sp = t.state_pub_ns;
                let c = cmd(&mut l, 5);
                (c.t_state_pub_ns, c.t_state_recv_ns) = (sp, sp + 5_000);
                publish_at(&mut l, 5, sp + 50_000);
                l
            },
            misses: &[(5, 1, Cause::LateWakeup, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "ipc: command delivered late",
            reason: "published 65 µs after due, received 30 µs after the deadline by a plant that woke on time",
            log: || {
                let mut l = run_with(|k| k);
                let t = tick(&mut l, 5);
                t.cmd_recv_ns = t.deadline_ns + 30_000;
                t.wait_end_ns = t.cmd_recv_ns;
                l
            },
            misses: &[(5, 1, Cause::Ipc, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "controller absent",
            reason: "the controller died after answering 5 and never came back",
            log: || {
                let mut l = run_with(|k| k);
                for k in 6..N {
                    unanswered(&mut l, k);
                }
                l
            },
            misses: &[
                (6, 1, Cause::ControllerAbsent, &[]),
                (7, 1, Cause::ControllerAbsent, &[]),
                (8, 1, Cause::ControllerAbsent, &[]),
                (9, 1, Cause::ControllerAbsent, &[]),
            ],
            skipped: 0,
            unknown: 0,
            unanswered: 4,
            disagreements: 0,
        },
        Row {
            name: "overrun with a late plant",
            reason: "core CPU over budget comes first even though the plant also woke 300 µs late (flagged)",
            log: || {
                let mut l = run_with(|k| k);
                let t = tick(&mut l, 5);
                t.wake_ns = t.due_ns + 300_000;
                t.state_pub_ns = t.due_ns + 305_000;
                let sp = t.state_pub_ns;
                let c = cmd(&mut l, 5);
                (c.t_state_pub_ns, c.t_state_recv_ns) = (sp, sp + 5_000);
                let t = timing(&mut l, 5);
                (t.core_cpu_ns, t.core_ns) = (500_000, 510_000);
                publish_at(&mut l, 5, sp + 520_000);
                l
            },
            misses: &[(5, 1, Cause::CoreOverrun, &[Stage::PlantWake])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "published 1 ns before the deadline, received after",
            reason: "published in time but delivered in 20 µs (within budget): computed late on a core whose wall time overran without evidence (an older controller): late wake-up, not ipc",
            log: || {
                let mut l = run_with(|k| k);
                let t = timing(&mut l, 5);
                (t.core_cpu_ns, t.core_ns) = (38_000, 700_000);
                let dl = tick(&mut l, 5).deadline_ns;
                cmd(&mut l, 5).t_cmd_pub_ns = dl - 1;
                let t = tick(&mut l, 5);
                t.cmd_recv_ns = dl + 20_000;
                t.wait_end_ns = dl + 20_000;
                l
            },
            misses: &[(5, 1, Cause::LateWakeup, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "received exactly at the deadline",
            reason: "cmd_recv = deadline is in time; the plant's recorded miss disagrees and is counted",
            log: || {
                let mut l = run_with(|k| k);
                let dl = tick(&mut l, 5).deadline_ns;
                cmd(&mut l, 5).t_cmd_pub_ns = dl - 5_000;
                let t = tick(&mut l, 5);
                (t.cmd_recv_ns, t.wait_end_ns) = (dl, dl);
                t.outcome = outcome::MISSED_HOLD;
                l
            },
            misses: &[],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 1,
        },
        Row {
            name: "received 1 ns after the deadline",
            reason: "strictly late though the plant recorded it in time; published 5 µs before the deadline and delivered in 5 µs: no delivery over budget, so not ipc but time lost outside the timed stages",
            log: || {
                let mut l = run_with(|k| k);
                let dl = tick(&mut l, 5).deadline_ns;
                cmd(&mut l, 5).t_cmd_pub_ns = dl - 5_000;
                let t = tick(&mut l, 5);
                (t.cmd_recv_ns, t.wait_end_ns) = (dl + 1, dl + 1);
                t.outcome = outcome::IN_TIME;
                l
            },
            misses: &[(5, 1, Cause::LateWakeup, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 1,
        },
        Row {
            name: "controller restart",
            reason: "killed after 3; the new one began waiting after state 6 and answered 7: 4–6 absent, the last one too",
            log: || {
                let mut l = run_with(|k| k);
                for k in 4..=6 {
                    unanswered(&mut l, k);
                }
                let sp6 = tick(&mut l, 6).state_pub_ns;
                timing(&mut l, 7).wait_start_ns = sp6 + 100_000;
                l
            },
            misses: &[
                (4, 1, Cause::ControllerAbsent, &[]),
                (5, 1, Cause::ControllerAbsent, &[]),
                (6, 1, Cause::ControllerAbsent, &[]),
            ],
            skipped: 0,
            unknown: 0,
            unanswered: 3,
            disagreements: 0,
        },
        Row {
            name: "restart in a log without wait starts",
            reason: "no wait_start: the controller that answers 7 is warming up after 3 was not: a fresh process, 4–6 absent",
            log: || {
                let mut l = run_with(|k| k);
                for t in &mut l.timings {
                    t.wait_start_ns = 0;
                }
                for k in 4..=6 {
                    unanswered(&mut l, k);
                }
                for k in 7..N {
                    cmd(&mut l, k).mode = Mode::WarmingUp as u32;
                }
                l
            },
            misses: &[
                (4, 1, Cause::ControllerAbsent, &[]),
                (5, 1, Cause::ControllerAbsent, &[]),
                (6, 1, Cause::ControllerAbsent, &[]),
            ],
            skipped: 0,
            unknown: 0,
            unanswered: 3,
            disagreements: 0,
        },
        Row {
            name: "two states skipped in a log without wait starts",
            reason: "no wait_start, and the controller answering 7 is not warming up: it was running and woke late",
            log: || {
                let mut l = run_with(|k| k);
                for t in &mut l.timings {
                    t.wait_start_ns = 0;
                }
                for k in 5..=6 {
                    unanswered(&mut l, k);
                }
                l
            },
            misses: &[
                (5, 1, Cause::LateWakeup, &[]),
                (6, 1, Cause::LateWakeup, &[]),
            ],
            skipped: 0,
            unknown: 0,
            unanswered: 2,
            disagreements: 0,
        },
        Row {
            name: "answered a newer state",
            reason: "waiting since its command 4, the controller skipped state 5 for 6: it woke late",
            log: || {
                let mut l = run_with(|k| k);
                unanswered(&mut l, 5);
                let p4 = cmd(&mut l, 4).t_cmd_pub_ns;
                timing(&mut l, 6).wait_start_ns = p4 + 1_000;
                l
            },
            misses: &[(5, 1, Cause::LateWakeup, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 1,
            disagreements: 0,
        },
        Row {
            name: "skipped periods after a stall",
            reason: "the plant stopped 3.2 ms in tick 5's wait (overslept: late wake-up), then skipped periods 6–8",
            log: || {
                let mut l = run_with(|k| if k <= 5 { k } else { k + 3 });
                let t = tick(&mut l, 5);
                t.cmd_recv_ns = t.deadline_ns + 3_200_000;
                t.wait_end_ns = t.cmd_recv_ns;
                tick(&mut l, 6).skipped_before = 3;
                l
            },
            misses: &[
                (5, 1, Cause::LateWakeup, &[Stage::CommandDelivery]),
                (6, 3, Cause::LateWakeup, &[]),
            ],
            skipped: 3,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "a late receipt in a log without wait ends",
            reason: "no wait_end: the receipt 3 ms after the deadline ends the wait, so the plant overslept (not ipc)",
            log: || {
                let mut l = run_with(|k| k);
                let t = tick(&mut l, 5);
                t.cmd_recv_ns = t.deadline_ns + 3_000_000;
                t.wait_end_ns = 0;
                l
            },
            misses: &[(5, 1, Cause::LateWakeup, &[Stage::CommandDelivery])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "logger gap",
            reason: "ticks 4–6 never reached the logger: unknown, neither misses nor unanswered states",
            log: || {
                let mut l = run_with(|k| k);
                l.ticks.retain(|t| !(4..=6).contains(&t.seq));
                l.states.retain(|t| !(4..=6).contains(&t.seq));
                l.commands.retain(|t| !(4..=6).contains(&t.seq));
                l.timings.retain(|t| !(4..=6).contains(&t.seq));
                for topic in LogTopic::ALL {
                    l.gaps.push((topic, 4, 6));
                }
                l
            },
            misses: &[],
            skipped: 0,
            unknown: 3,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "computed late on a preempted core, state also slow",
            reason: "wall 900 µs vs CPU 40 µs: preemption (late wake-up) comes before the slow state (ipc, flagged)",
            log: || {
                let mut l = run_with(|k| k);
                let sp = tick(&mut l, 5).state_pub_ns;
                cmd(&mut l, 5).t_state_recv_ns = sp + 150_000;
                let t = timing(&mut l, 5);
                (t.core_cpu_ns, t.core_ns) = (40_000, 900_000);
                publish_at(&mut l, 5, sp + 1_055_000);
                l
            },
            misses: &[(5, 1, Cause::LateWakeup, &[Stage::StateDelivery])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "state slow to a waiting controller",
            reason: "the controller waited since its last command; state 5 took 790 µs to reach it",
            log: || {
                let mut l = run_with(|k| k);
                let sp = tick(&mut l, 5).state_pub_ns;
                cmd(&mut l, 5).t_state_recv_ns = sp + 790_000;
                publish_at(&mut l, 5, sp + 835_000);
                l
            },
            misses: &[(5, 1, Cause::Ipc, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "busy with an overrunning step",
            reason: "step 5 overran (core_overrun); state 6 waited for the busy controller: late wake-up, core flagged",
            log: || {
                let mut l = run_with(|k| k);
                let t = timing(&mut l, 5);
                (t.core_cpu_ns, t.core_ns) = (1_750_000, 1_755_000);
                let p5 = cmd(&mut l, 5).t_state_recv_ns + 1_755_000;
                publish_at(&mut l, 5, p5);
                timing(&mut l, 6).wait_start_ns = p5 + 1_000;
                cmd(&mut l, 6).t_state_recv_ns = p5 + 2_000;
                publish_at(&mut l, 6, p5 + 47_000);
                timing(&mut l, 7).wait_start_ns = p5 + 48_000;
                l
            },
            misses: &[
                (5, 1, Cause::CoreOverrun, &[]),
                (6, 1, Cause::LateWakeup, &[Stage::Core]),
            ],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "published in time, received in the next tick's wait",
            reason: "the plant woke on its timeout 10 µs after the deadline without it and received it in tick 6's wait: the real shape of a transport miss, measured from the late receipt",
            log: || {
                let mut l = run_with(|k| k);
                not_received(&mut l, 5);
                let at = tick(&mut l, 6).state_pub_ns + 2_000;
                late_receipt(&mut l, 5, at);
                l
            },
            misses: &[(5, 1, Cause::Ipc, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "published in time, never received",
            reason: "no receipt in any wait: a delivery over any budget to a plant that woke at its deadline (running)",
            log: || {
                let mut l = run_with(|k| k);
                not_received(&mut l, 5);
                l
            },
            misses: &[(5, 1, Cause::Ipc, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "published in time, the core's own time also over",
            reason: "CPU 450 µs > 400 µs, but the command was out 60 µs before the deadline and received 90 µs after it: its delivery missed (ipc), the core is a flag",
            log: || {
                let mut l = run_with(|k| k);
                let t = timing(&mut l, 5);
                (t.core_cpu_ns, t.core_ns) = (450_000, 460_000);
                let dl = tick(&mut l, 5).deadline_ns;
                cmd(&mut l, 5).t_cmd_pub_ns = dl - 60_000;
                let t = tick(&mut l, 5);
                (t.cmd_recv_ns, t.wait_end_ns) = (dl + 90_000, dl + 90_000);
                l
            },
            misses: &[(5, 1, Cause::Ipc, &[Stage::Core])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "preempted core",
            reason: "wall 810 µs, CPU 38 µs, 760 µs on the run queue and one involuntary switch: preempted, not the code's fault",
            log: || {
                let mut l = run_with(|k| k);
                core_of(&mut l, 5, (38_000, 810_000), (760_000, 1, 3));
                let at = cmd(&mut l, 5).t_state_recv_ns + 815_000;
                publish_at(&mut l, 5, at);
                l
            },
            misses: &[(5, 1, Cause::Preempted, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "preempted core, switches only (no schedstat)",
            reason: "wall 810 µs, CPU 38 µs, one involuntary switch; the run-queue delay not readable (a kernel without CONFIG_SCHED_INFO: evidence bit 2 only, delay 0): the switch alone says preempted",
            log: || {
                let mut l = run_with(|k| k);
                core_of(&mut l, 5, (38_000, 810_000), (0, 1, 2));
                let at = cmd(&mut l, 5).t_state_recv_ns + 815_000;
                publish_at(&mut l, 5, at);
                l
            },
            misses: &[(5, 1, Cause::Preempted, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "preempted core, run-queue delay only",
            reason: "wall 810 µs, CPU 38 µs, 760 µs on the run queue but no involuntary switch counted in the core: the thread was preempted between the receipt mark's two reads (schedstat, then getrusage), so the switch fell before the core and the delay into it: preempted",
            log: || {
                let mut l = run_with(|k| k);
                core_of(&mut l, 5, (38_000, 810_000), (760_000, 0, 3));
                let at = cmd(&mut l, 5).t_state_recv_ns + 815_000;
                publish_at(&mut l, 5, at);
                l
            },
            misses: &[(5, 1, Cause::Preempted, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "not received, the plant's wait ended past the deadline",
            reason: "published 50 µs before the deadline, never received; the plant's timed wait ended 150 µs past the deadline (within its 200 µs share): the command was on its way for 200 µs of that wait, over the 100 µs share: ipc (measured to the wait's end, not to the deadline)",
            log: || {
                let mut l = run_with(|k| k);
                let dl = tick(&mut l, 5).deadline_ns;
                cmd(&mut l, 5).t_cmd_pub_ns = dl - 50_000;
                let t = tick(&mut l, 5);
                (t.cmd_recv_ns, t.wait_end_ns) = (0, dl + 150_000);
                l
            },
            misses: &[(5, 1, Cause::Ipc, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "plant wake exactly at its share, then a preempted core",
            reason: "the state published exactly 200 µs (the plant_wake share) after the due time — at the share is not over it — then a core preempted for 760 µs: preempted, not the plant's wake-up",
            log: || {
                let mut l = run_with(|k| k);
                let due = tick(&mut l, 5).due_ns;
                let (pub_ns, recv) = (due + 200_000, due + 205_000);
                let t = tick(&mut l, 5);
                (t.wake_ns, t.state_pub_ns) = (due + 195_000, pub_ns);
                l.states[5].t_pub_ns = pub_ns;
                let c = cmd(&mut l, 5);
                (c.t_state_pub_ns, c.t_state_recv_ns) = (pub_ns, recv);
                core_of(&mut l, 5, (38_000, 810_000), (760_000, 1, 3));
                publish_at(&mut l, 5, recv + 815_000);
                l
            },
            misses: &[(5, 1, Cause::Preempted, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "state delivered exactly at its share, then a preempted core",
            reason: "the state reached the waiting, running controller exactly 100 µs (the state_delivery share) after its publication — at the share is not over it, no flag — then a core preempted for 760 µs: preempted",
            log: || {
                let mut l = run_with(|k| k);
                let pub_ns = tick(&mut l, 5).state_pub_ns;
                let recv = pub_ns + 100_000;
                cmd(&mut l, 5).t_state_recv_ns = recv;
                core_of(&mut l, 5, (38_000, 810_000), (760_000, 1, 3));
                publish_at(&mut l, 5, recv + 815_000);
                l
            },
            misses: &[(5, 1, Cause::Preempted, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "busy with an overrunning step, the next state never answered",
            reason: "step 5 overran (core_overrun) and state 6 came while it ran; the controller never answered 6 (no command at all): late wake-up of a running controller, its overrunning step flagged",
            log: || {
                let mut l = run_with(|k| k);
                let t = timing(&mut l, 5);
                (t.core_cpu_ns, t.core_ns) = (1_750_000, 1_755_000);
                let p5 = cmd(&mut l, 5).t_state_recv_ns + 1_755_000;
                publish_at(&mut l, 5, p5);
                unanswered(&mut l, 6);
                timing(&mut l, 7).wait_start_ns = p5 + 1_000;
                l
            },
            misses: &[
                (5, 1, Cause::CoreOverrun, &[]),
                (6, 1, Cause::LateWakeup, &[Stage::Core]),
            ],
            skipped: 0,
            unknown: 0,
            unanswered: 1,
            disagreements: 0,
        },
        Row {
            name: "state late to a waiting controller, its run-queue delay bringing it to the share exactly",
            reason: "state 5 reached the waiting controller 750 µs after its publication, 650 µs of it on the run queue: 100 µs of delivery is at (not over) the 100 µs share, so the controller was not running: late wake-up, not transport",
            log: || {
                let mut l = run_with(|k| k);
                let pub_ns = tick(&mut l, 5).state_pub_ns;
                let recv = pub_ns + 750_000;
                cmd(&mut l, 5).t_state_recv_ns = recv;
                let t = timing(&mut l, 5);
                (t.wait_run_delay_ns, t.evidence) = (650_000, 3);
                publish_at(&mut l, 5, recv + 45_000);
                l
            },
            misses: &[(5, 1, Cause::LateWakeup, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "the code's own time exactly at its share, the rest preempted",
            reason: "CPU 400 µs of an 810 µs core, 410 µs on the run queue: its own time, min(400, 810 − 410) = 400 µs, is at (not over) the 400 µs share: preempted, not the code's overrun",
            log: || {
                let mut l = run_with(|k| k);
                core_of(&mut l, 5, (400_000, 810_000), (410_000, 1, 3));
                let at = cmd(&mut l, 5).t_state_recv_ns + 815_000;
                publish_at(&mut l, 5, at);
                l
            },
            misses: &[(5, 1, Cause::Preempted, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "state slow to a running controller, the core's wall time exactly at its share",
            reason: "state 5 reached the waiting, running controller 600 µs after its publication (transport); its core then took exactly its 400 µs share of wall time, 360 µs of it preempted — at the share is not over it: ipc (state delivery), not preempted",
            log: || {
                let mut l = run_with(|k| k);
                let pub_ns = tick(&mut l, 5).state_pub_ns;
                let recv = pub_ns + 600_000;
                cmd(&mut l, 5).t_state_recv_ns = recv;
                core_of(&mut l, 5, (38_000, 400_000), (360_000, 1, 3));
                publish_at(&mut l, 5, recv + 405_000);
                l
            },
            misses: &[(5, 1, Cause::Ipc, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "published in time, delivered in exactly its share, after the deadline",
            reason: "the command was out 50 µs before the deadline and received exactly 100 µs (the command_delivery share) later, 50 µs past the deadline: at the share is not over it, so not transport; the time was lost outside the timed stages: late wake-up",
            log: || {
                let mut l = run_with(|k| k);
                let dl = tick(&mut l, 5).deadline_ns;
                cmd(&mut l, 5).t_cmd_pub_ns = dl - 50_000;
                let t = tick(&mut l, 5);
                (t.cmd_recv_ns, t.wait_end_ns) = (dl + 50_000, dl + 50_000);
                l
            },
            misses: &[(5, 1, Cause::LateWakeup, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "not received, the plant's wait overshoot exactly at its share",
            reason: "published 50 µs before the deadline, never received; the plant's wait ended exactly 200 µs (the plant_wait share) past the deadline — at the share, not over it, so the plant was not late: the command was on its way for 250 µs of the wait, ipc",
            log: || {
                let mut l = run_with(|k| k);
                let dl = tick(&mut l, 5).deadline_ns;
                cmd(&mut l, 5).t_cmd_pub_ns = dl - 50_000;
                let t = tick(&mut l, 5);
                (t.cmd_recv_ns, t.wait_end_ns) = (0, dl + 200_000);
                l
            },
            misses: &[(5, 1, Cause::Ipc, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "preempted core whose CPU clock absorbed the wait",
            reason: "CPU 800 µs of an 810 µs wall time, but 760 µs of it on the run queue: the code's own time is 50 µs, so preempted",
            log: || {
                let mut l = run_with(|k| k);
                core_of(&mut l, 5, (800_000, 810_000), (760_000, 1, 3));
                let at = cmd(&mut l, 5).t_state_recv_ns + 815_000;
                publish_at(&mut l, 5, at);
                l
            },
            misses: &[(5, 1, Cause::Preempted, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "a CPU stall that was also preempted briefly",
            reason: "CPU 790 µs, wall 810 µs, 15 µs on the run queue: the code's own time (790 µs) is over: core overrun",
            log: || {
                let mut l = run_with(|k| k);
                core_of(&mut l, 5, (790_000, 810_000), (15_000, 1, 3));
                let at = cmd(&mut l, 5).t_state_recv_ns + 815_000;
                publish_at(&mut l, 5, at);
                l
            },
            misses: &[(5, 1, Cause::CoreOverrun, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "stopped mid-core",
            reason: "wall 900 µs, CPU 38 µs, no run-queue delay, one voluntary switch (SIGSTOP): scheduling, not preempted",
            log: || {
                let mut l = run_with(|k| k);
                let t = timing(&mut l, 5);
                (t.core_cpu_ns, t.core_ns) = (38_000, 900_000);
                (t.core_vol_switches, t.evidence) = (1, 3);
                let at = cmd(&mut l, 5).t_state_recv_ns + 905_000;
                publish_at(&mut l, 5, at);
                l
            },
            misses: &[(5, 1, Cause::LateWakeup, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "a waiting controller woken but not run",
            reason: "state 5 took 790 µs to a waiting controller, 760 µs of them on the run queue: the rest (30 µs) is within budget, so scheduling, not transport",
            log: || {
                let mut l = run_with(|k| k);
                let sp = tick(&mut l, 5).state_pub_ns;
                cmd(&mut l, 5).t_state_recv_ns = sp + 790_000;
                let t = timing(&mut l, 5);
                (t.wait_run_delay_ns, t.evidence) = (760_000, 3);
                publish_at(&mut l, 5, sp + 835_000);
                l
            },
            misses: &[(5, 1, Cause::LateWakeup, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "a waiting controller stopped in its wait",
            reason: "state 5 took 790 µs, no run-queue delay but an extra voluntary switch (stopped): scheduling",
            log: || {
                let mut l = run_with(|k| k);
                let sp = tick(&mut l, 5).state_pub_ns;
                cmd(&mut l, 5).t_state_recv_ns = sp + 790_000;
                let t = timing(&mut l, 5);
                (t.wait_extra_switches, t.evidence) = (1, 3);
                publish_at(&mut l, 5, sp + 835_000);
                l
            },
            misses: &[(5, 1, Cause::LateWakeup, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "a waiting, running controller with a slow state (measured)",
            reason: "state 5 took 790 µs to a waiting controller, 20 µs on the run queue, no stop: transport",
            log: || {
                let mut l = run_with(|k| k);
                let sp = tick(&mut l, 5).state_pub_ns;
                cmd(&mut l, 5).t_state_recv_ns = sp + 790_000;
                let t = timing(&mut l, 5);
                (t.wait_run_delay_ns, t.evidence) = (20_000, 3);
                publish_at(&mut l, 5, sp + 835_000);
                l
            },
            misses: &[(5, 1, Cause::Ipc, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
        Row {
            name: "a plant that woke after its deadline never waited",
            reason: "tick 5 woke 850 µs late, past its deadline, and looked once: late wake-up, and no plant_wait flag for a wait it never had",
            log: || {
                let mut l = run_with(|k| k);
                let t = tick(&mut l, 5);
                t.wake_ns = t.due_ns + 850_000;
                t.state_pub_ns = t.wake_ns + 5_000;
                t.wait_end_ns = t.state_pub_ns + 1_000;
                t.cmd_recv_ns = 0;
                let sp = t.state_pub_ns;
                let c = cmd(&mut l, 5);
                (c.t_state_pub_ns, c.t_state_recv_ns) = (sp, sp + 5_000);
                publish_at(&mut l, 5, sp + 50_000);
                l
            },
            misses: &[(5, 1, Cause::LateWakeup, &[])],
            skipped: 0,
            unknown: 0,
            unanswered: 0,
            disagreements: 0,
        },
    ];

    /// The synthetic-timeline table: one row per cause and the mixed and boundary cases.
    /// Catches any rule applied in the wrong order (overrun vs late plant, preemption vs
    /// ipc), a deadline check that trusts `outcome` or uses `<` for `≤`, the last absent
    /// tick of a restart blamed on a late wake-up, skipped periods not counted, and
    /// logger gaps shown as misses or unanswered states.
    #[test]
    fn the_synthetic_timeline_table() {
        for row in ROWS {
            let mut log = (row.log)();
            // The row's own outcome overrides (boundary rows); elsewhere the plant agrees.
            if row.disagreements == 0 {
                plant_outcomes(&mut log);
            }
            let a = analyse(&log, &Settings::default());
            let m = &a.misses;
            let got: Vec<(u64, u64, Cause, Vec<Stage>)> = m
                .list
                .iter()
                .map(|x| (x.period, x.count, x.cause, x.flags.iter().collect()))
                .collect();
            let want: Vec<(u64, u64, Cause, Vec<Stage>)> = row
                .misses
                .iter()
                .map(|&(p, n, c, f)| (p, n, c, f.to_vec()))
                .collect();
            assert_eq!(got, want, "{}: {}", row.name, row.reason);
            let p = &m.periods;
            let ctx = format!("{}: {} ({p:?})", row.name, row.reason);
            assert_eq!(p.skipped, row.skipped, "{ctx}");
            assert_eq!(p.unknown, row.unknown, "{ctx}");
            assert_eq!(m.unanswered.len() as u64, row.unanswered, "{ctx}");
            assert_eq!(p.outcome_disagreements, row.disagreements, "{ctx}");
            assert_eq!(
                p.in_time + p.missed_ticks + p.skipped + p.unknown,
                p.scheduled,
                "{ctx}"
            );
            assert_eq!(m.by_cause.total(), p.missed_ticks + p.skipped, "{ctx}");
            let expected_periods = N + row.skipped;
            assert_eq!(p.scheduled, expected_periods, "{ctx}");
        }
    }

    /// Catches the clean fixture itself missing (every row's edit must be what misses).
    #[test]
    fn the_clean_fixture_has_no_miss_and_every_period_in_time() {
        let mut log = run_with(|k| k);
        plant_outcomes(&mut log);
        let a = analyse(&log, &Settings::default());
        assert_eq!(a.misses.list, vec![]);
        assert_eq!(a.misses.periods.in_time, N);
        assert_eq!(a.health.bad_records, 0);
    }

    /// Catches budgets that are not applied as settings: the same overrun with a core
    /// share of 1.0 (800 µs) is no longer the core's fault but a late command.
    #[test]
    fn budgets_are_settings() {
        let mut log = (ROWS[0].log)();
        plant_outcomes(&mut log);
        let mut s = Settings::default();
        s.budgets.core = 1.0;
        let a = analyse(&log, &s);
        assert_eq!(a.misses.by_cause.core_overrun, 0);
        assert_eq!(a.misses.by_cause.late_wakeup, 1);
        assert!(Budgets {
            core: 0.0,
            ..Budgets::default()
        }
        .validate()
        .unwrap_err()
        .contains("--budget-core"));
    }
}
