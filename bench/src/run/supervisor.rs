//! The supervisor: starts a [`RunPlan`]'s processes in order, watches them, restarts
//! the ones whose policy says so after a crash (with back-off), and stops and reaps
//! everything when the run ends.
//!
//! Every end and restart is appended at once to the run's supervisor record,
//! `faults.jsonl` in the output folder (one [`SupervisorEvent`] per line, the format of
//! [`crate::recorder::events`]; times on
//! CLOCK_MONOTONIC like the samples'), so that the report can place it among the ticks
//! ([`crate::analysis::faults`]).
//!
//! **An end before the run's end is a crash, whatever its exit code.** The controller
//! and the logger end normally (exit 0) only after the plant's final state; one that
//! ends before it (exit 0 after a SIGTERM included) is recorded `crashed` and restarted
//! by its policy. The plant (or sensor bridge) ends the run normally only once it has
//! run every tick it was asked to; an exit 0 before that (its own SIGTERM) is
//! [`RunEnd::EndedEarly`]. The supervisor reads both facts from the plant's heartbeat
//! block ([`shared::heartbeat`] flags).
//!
//! **A process that makes no progress is hung** ([`super::liveness`]): its heartbeat
//! counter has not moved for the hang limit (`--hang-timeout-ms`). The supervisor
//! records `hung` (with the stall so far) and, when its policy restarts it and a
//! restart is left, kills it (SIGKILL) and restarts it like a crashed one; otherwise it
//! records `resumed` (with the stall's length) when the counter moves again. The plant
//! is never killed (it is the run): its stall is recorded and reported. In lock-step the
//! plant waits for each command as long as it must, and is not judged.
//!
//! **An operator's stop** (SIGINT or SIGTERM to `bench run`, e.g. Ctrl-C to the process
//! group) is recorded as one `stopped` event (role `operator`); the ends that follow it
//! are `ended`, never crashes.
//!
//! The watch loop polls every [`POLL`]; it is not on any real-time path.

use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use super::launcher::{Exit, Proc};
use super::liveness::{Heartbeat, Verdict, Watch};
use super::plan::{Restart, Role, RunPlan};
use crate::recorder::events::{EventKind, SupervisorEvent, RECORD_FILE};
use shared::heartbeat::{FINAL_PUBLISHED, STEPS_COMPLETE};

/// How often the supervisor looks at its children.
pub const POLL: Duration = Duration::from_millis(5);
/// Supervisor failures (all before the run proper has started).
#[derive(Debug, thiserror::Error)]
pub enum SupervisorError {
    /// A process could not be spawned.
    #[error("cannot start the {role}: {source}")]
    Spawn {
        /// Its role.
        role: Role,
        /// Why.
        source: std::io::Error,
    },
    /// A process did not become ready in time.
    #[error("the {role} did not start ({state}); see {err}")]
    NotReady {
        /// Its role.
        role: Role,
        /// Still running, or how it ended.
        state: String,
        /// Its stderr file.
        err: PathBuf,
    },
    /// The supervisor record could not be written.
    #[error("cannot write {path}: {source}")]
    Record {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// Why the run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunEnd {
    /// The process that ends the run ended this way, after all its ticks (or by a
    /// signal or failure: see the exit).
    Ended(Exit),
    /// The process that ends the run exited 0 before it had run all its ticks (e.g.
    /// its own SIGTERM): a failure.
    EndedEarly(Exit),
    /// The time budget ran out; the plant was stopped.
    Budget,
    /// A stop signal (SIGINT/SIGTERM) reached the launcher; the plant was stopped.
    Stopped,
}

/// The result of a supervised run.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Why the run ended.
    pub end: RunEnd,
    /// Each process's last exit, in plan order.
    pub exits: Vec<(Role, Exit)>,
    /// Everything recorded.
    pub events: Vec<SupervisorEvent>,
}

impl Outcome {
    /// The last exit of `role`.
    pub fn exit(&self, role: Role) -> Option<Exit> {
        self.exits.iter().find(|(r, _)| *r == role).map(|(_, e)| *e)
    }

    /// Restarts of `role` over the run.
    pub fn restarts(&self, role: Role) -> usize {
        self.events
            .iter()
            .filter(|e| e.role == role.name() && e.event == EventKind::Started && e.attempt > 0)
            .count()
    }
}

struct Slot {
    proc: Option<Proc>,
    attempt: u32,
    restart_at: Option<Instant>,
    last: Option<Exit>,
    heartbeat: Option<Heartbeat>,
    watch: Watch,
    /// The watchdog killed this start as hung.
    killed_hung: bool,
    /// The delay of the restart scheduled at `restart_at` (recorded with its start).
    restart_delay: Option<Duration>,
}

/// Runs a plan: [`Supervisor::start_support`], [`Supervisor::start_main`],
/// [`Supervisor::supervise`].
pub struct Supervisor<'a> {
    plan: &'a RunPlan,
    slots: Vec<Slot>,
    events: Vec<SupervisorEvent>,
    record: std::fs::File,
    record_path: PathBuf,
    /// The index of the process that ends the run.
    main: Option<usize>,
}

impl<'a> Supervisor<'a> {
    /// A supervisor for `plan`, writing its record to `plan.out/faults.jsonl` (replaced).
    pub fn new(plan: &'a RunPlan) -> Result<Self, SupervisorError> {
        let record_path = plan.out.join(RECORD_FILE);
        let record =
            std::fs::File::create(&record_path).map_err(|source| SupervisorError::Record {
                path: record_path.clone(),
                source,
            })?;
        let slots = plan
            .procs
            .iter()
            .map(|p| Slot {
                proc: None,
                attempt: 0,
                restart_at: None,
                last: None,
                heartbeat: None,
                watch: Watch::new(p.hang_limit),
                killed_hung: false,
                restart_delay: None,
            })
            .collect();
        Ok(Self {
            plan,
            slots,
            events: Vec::new(),
            record,
            record_path,
            main: plan.procs.iter().position(|p| p.ends_run),
        })
    }

    fn note(&mut self, i: usize, event: EventKind, exit: Option<Exit>, backoff: Option<Duration>) {
        self.note_with(i, event, exit.map(|x| x.to_string()), backoff, None);
    }

    fn note_with(
        &mut self,
        i: usize,
        event: EventKind,
        exit: Option<String>,
        backoff: Option<Duration>,
        stalled: Option<Duration>,
    ) {
        let slot = &self.slots[i];
        let e = SupervisorEvent {
            t_ns: shared::clock::monotonic_ns(),
            role: self.plan.procs[i].role.name().into(),
            event,
            attempt: slot.attempt,
            pid: slot.proc.as_ref().map(Proc::pid),
            exit,
            backoff_ms: backoff.map(|d| d.as_millis() as u64),
            stalled_ms: stalled.map(|d| d.as_millis() as u64),
        };
        self.write(e);
    }

    fn write(&mut self, e: SupervisorEvent) {
        // The record is evidence, not control: a failed write is reported, never fatal.
        if let Ok(line) = serde_json::to_string(&e) {
            if let Err(err) = writeln!(self.record, "{line}") {
                shared::errln!(
                    "bench run: cannot write {}: {err}",
                    self.record_path.display()
                );
            }
        }
        self.events.push(e);
    }

    fn spawn(&mut self, i: usize, backoff: Option<Duration>) -> Result<(), SupervisorError> {
        let spec = &self.plan.procs[i];
        let attempt = self.slots[i].attempt;
        // Without a block (memfd refused) the process runs unwatched, as before.
        let heartbeat = match Heartbeat::new() {
            Ok(h) => Some(h),
            Err(e) => {
                shared::errln!(
                    "bench run: no heartbeat for the {}: {e}; it is not watched for hangs",
                    spec.role
                );
                None
            }
        };
        let p = Proc::spawn_with(
            spec.role.name(),
            &spec.args_for(attempt),
            &self.plan.out,
            spec.stderr,
            attempt,
            heartbeat.as_ref().map(Heartbeat::fd),
        )
        .map_err(|source| SupervisorError::Spawn {
            role: spec.role,
            source,
        })?;
        self.slots[i].proc = Some(p);
        self.slots[i].heartbeat = heartbeat;
        self.slots[i].watch = Watch::new(self.plan.procs[i].hang_limit);
        self.slots[i].killed_hung = false;
        self.note(i, EventKind::Started, None, backoff);
        Ok(())
    }

    fn start(&mut self, main: bool) -> Result<(), SupervisorError> {
        for i in 0..self.plan.procs.len() {
            let spec = &self.plan.procs[i];
            if spec.ends_run != main {
                continue;
            }
            self.spawn(i, None)?;
            let Some(ready) = spec.ready_file_for(0) else {
                continue;
            };
            let end = Instant::now() + Duration::from_secs(10);
            while !ready.exists() && Instant::now() < end {
                if let Some(e) = self.slots[i].proc.as_mut().and_then(Proc::try_exit) {
                    return Err(self.not_ready(i, e.to_string()));
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            if !ready.exists() {
                return Err(self.not_ready(i, "still running after 10 s".into()));
            }
        }
        Ok(())
    }

    fn not_ready(&mut self, i: usize, state: String) -> SupervisorError {
        let spec = &self.plan.procs[i];
        if let Some(p) = self.slots[i].proc.as_mut() {
            p.stop(Duration::ZERO);
        }
        SupervisorError::NotReady {
            role: spec.role,
            state,
            err: self
                .plan
                .out
                .join(super::launcher::output_name(spec.role.name(), 0, "err")),
        }
    }

    /// Starts the processes that do not end the run, in plan order, each after the
    /// previous one is ready.
    pub fn start_support(&mut self) -> Result<(), SupervisorError> {
        self.start(false)
    }

    /// Starts the process(es) that end the run.
    pub fn start_main(&mut self) -> Result<(), SupervisorError> {
        self.start(true)
    }

    /// The pid of `role`'s current process.
    pub fn pid(&self, role: Role) -> Option<u32> {
        let i = self.plan.procs.iter().position(|p| p.role == role)?;
        self.slots[i].proc.as_ref().map(Proc::pid)
    }

    /// Watches until the run ends (its main process ends, the budget runs out, or a stop
    /// signal arrives), restarting crashed processes by policy; then stops every
    /// process (the main one first, the rest in reverse start order) and reaps it.
    pub fn supervise(mut self) -> Outcome {
        shared::rt::stop::install();
        let deadline = Instant::now() + self.plan.budget;
        let end = loop {
            if shared::rt::stop::requested() {
                self.write(SupervisorEvent {
                    t_ns: shared::clock::monotonic_ns(),
                    role: "operator".into(),
                    event: EventKind::Stopped,
                    attempt: 0,
                    pid: None,
                    exit: None,
                    backoff_ms: None,
                    stalled_ms: None,
                });
                break RunEnd::Stopped;
            }
            if Instant::now() >= deadline {
                break RunEnd::Budget;
            }
            if let Some(end) = self.watch() {
                break end;
            }
            std::thread::sleep(POLL);
        };
        let n = self.slots.len();
        let order: Vec<usize> = (0..n)
            .filter(|&i| self.plan.procs[i].ends_run)
            .chain((0..n).rev().filter(|&i| !self.plan.procs[i].ends_run))
            .collect();
        for i in order {
            let grace = if self.plan.procs[i].ends_run && end != RunEnd::Budget {
                Duration::from_secs(5)
            } else if self.plan.procs[i].ends_run {
                Duration::ZERO
            } else {
                Duration::from_secs(5)
            };
            let Some(p) = self.slots[i].proc.as_mut() else {
                continue;
            };
            if p.try_exit().is_none() && end == RunEnd::Stopped && self.plan.procs[i].ends_run {
                p.signal(libc::SIGINT);
            }
            let e = p.stop_exit(grace);
            let was_running = self.slots[i].last.is_none();
            self.slots[i].last = Some(e);
            if was_running {
                // After an operator's stop every end is part of the stop.
                let kind = if e.success() || end == RunEnd::Stopped {
                    EventKind::Ended
                } else {
                    EventKind::Crashed
                };
                self.note(i, kind, Some(e), None);
            }
        }
        let exits = self
            .plan
            .procs
            .iter()
            .zip(&self.slots)
            .filter_map(|(s, slot)| slot.last.map(|e| (s.role, e)))
            .collect();
        Outcome {
            end,
            exits,
            events: self.events,
        }
    }

    /// Whether the process that ends the run has published its final state (no
    /// heartbeat block: assumed, as before the watchdog).
    fn main_final(&self) -> bool {
        self.main
            .and_then(|m| self.slots[m].heartbeat.as_ref())
            .is_none_or(|h| h.has(FINAL_PUBLISHED))
    }

    /// The watchdog's look at start `i`: records a hang and its end; kills a hung
    /// process whose policy will restart it.
    fn look(&mut self, i: usize, now: Instant) {
        let Some(beats) = self.slots[i].heartbeat.as_ref().map(Heartbeat::beats) else {
            return;
        };
        let spec = &self.plan.procs[i];
        // A lock-step plant waits for each command as long as it takes; after the final
        // state every process is winding down (summaries, files), no longer looping.
        if (spec.ends_run && self.plan.period_ns == 0) || self.main_final() {
            return;
        }
        match self.slots[i].watch.look(beats, now) {
            Verdict::Alive => {}
            Verdict::Hung(quiet) => {
                self.note_with(i, EventKind::Hung, None, None, Some(quiet));
                let pid = self.slots[i].proc.as_ref().map_or(0, Proc::pid);
                let restartable = matches!(spec.restart,
                    Restart::OnCrash(b) if self.slots[i].attempt < b.max_restarts);
                if restartable && !spec.ends_run {
                    shared::errln!(
                        "bench run: the {} (pid {pid}) made no progress for {} ms: hung; killed, to be restarted",
                        spec.role,
                        quiet.as_millis()
                    );
                    self.slots[i].killed_hung = true;
                    if let Some(p) = self.slots[i].proc.as_mut() {
                        p.signal(libc::SIGKILL);
                    }
                } else {
                    shared::errln!(
                        "bench run: the {} (pid {pid}) made no progress for {} ms: hung",
                        spec.role,
                        quiet.as_millis()
                    );
                }
            }
            Verdict::Resumed(stall) => {
                self.note_with(i, EventKind::Resumed, None, None, Some(stall));
                shared::errln!(
                    "bench run: the {} progresses again after {} ms",
                    spec.role,
                    stall.as_millis()
                );
            }
        }
    }

    /// One look at every process; `Some(end)` when the main process has ended.
    fn watch(&mut self) -> Option<RunEnd> {
        let now = Instant::now();
        for i in 0..self.slots.len() {
            let spec = &self.plan.procs[i];
            if let Some(at) = self.slots[i].restart_at {
                if now >= at {
                    self.slots[i].restart_at = None;
                    self.slots[i].attempt += 1;
                    let backoff = match spec.restart {
                        Restart::OnCrash(_) => self.slots[i].restart_delay,
                        Restart::Never => None,
                    };
                    if let Err(e) = self.spawn(i, backoff) {
                        shared::errln!("bench run: {e}");
                    }
                }
                continue;
            }
            if self.slots[i].last.is_some() {
                continue;
            }
            let Some(e) = self.slots[i].proc.as_mut().and_then(Proc::try_exit) else {
                self.look(i, now);
                continue;
            };
            if spec.ends_run {
                self.slots[i].last = Some(e);
                let complete = self.slots[i]
                    .heartbeat
                    .as_ref()
                    .is_none_or(|h| h.has(STEPS_COMPLETE));
                if e.success() && !complete {
                    self.note_with(
                        i,
                        EventKind::Crashed,
                        Some(format!("{e} before its planned ticks")),
                        None,
                        None,
                    );
                    return Some(RunEnd::EndedEarly(e));
                }
                let kind = if e.success() {
                    EventKind::Ended
                } else {
                    EventKind::Crashed
                };
                self.note(i, kind, Some(e), None);
                return Some(RunEnd::Ended(e));
            }
            // An operator's stop reaches every process of the group at once: the ends
            // it causes are the stop's, seen at the supervisor's next turn.
            if shared::rt::stop::requested() {
                return None;
            }
            if e.success() && self.main_final() {
                self.slots[i].last = Some(e);
                self.note(i, EventKind::Ended, Some(e), None);
                continue;
            }
            let why = if self.slots[i].killed_hung {
                format!("{e}: killed by the supervisor, hung")
            } else if e.success() {
                format!("{e} before the plant's final state")
            } else {
                e.to_string()
            };
            self.note_with(i, EventKind::Crashed, Some(why.clone()), None, None);
            shared::errln!(
                "bench run: the {} ended by {why} (pid {})",
                spec.role,
                self.slots[i].proc.as_ref().map(Proc::pid).unwrap_or(0)
            );
            match spec.restart {
                Restart::OnCrash(b) if self.slots[i].attempt < b.max_restarts => {
                    // The back-off spaces the restarts of a process that dies as it
                    // starts; one killed as hung ran for the hang limit first, which
                    // spaces them already, and the ship is without control meanwhile:
                    // it is restarted at once.
                    let delay = if self.slots[i].killed_hung {
                        Duration::ZERO
                    } else {
                        b.delay(self.slots[i].attempt + 1)
                    };
                    self.slots[i].restart_at = Some(now + delay);
                    self.slots[i].restart_delay = Some(delay);
                    self.slots[i].proc = None;
                    self.slots[i].heartbeat = None;
                }
                _ => {
                    self.slots[i].last = Some(e);
                    self.note_with(i, EventKind::GaveUp, Some(why), None, None);
                }
            }
        }
        None
    }
}
