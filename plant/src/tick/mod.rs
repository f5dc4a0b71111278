//! The plant's tick loop (DESIGN §4), generic over where states come from
//! ([`StateSource`]), with the clock ([`Clock`]) and the IPC ([`CommandPort`]) injected
//! so that the loop is tested without sleeping or shared memory.
//!
//! # Schedule
//!
//! Tick 0 is a handshake: the state of tick 0 is republished every 100 ms until the
//! controller answers it (or the startup timeout passes: the run fails), so a run never
//! starts with the controller absent. Its `due_ns` and `period` are 0. When tick 0 has
//! been applied, the clock reads `t0` and **period p is due at `t0 + p·P`** (absolute,
//! `clock_nanosleep` with `TIMER_ABSTIME`). Before sleeping for the next tick the loop
//! takes the next period p + 1; if its deadline is already in the past (an overrun or a
//! stall of the plant), it takes instead the first period whose deadline is not in the
//! past and records the periods in between as skipped (`TickSample::skipped_before`):
//! those periods ran no tick and are deadline misses. A period whose due time has
//! passed but whose deadline has not is run at once, late: it may still be met. There is never a burst of catch-up
//! ticks (ros2_control semantics). A tick that was stalled while it slept wakes late and
//! its lateness (`StateSample::wake_late_ns = wake − due`) is measured from its own,
//! original due time. `seq` numbers the ticks that ran (contiguous); `period` numbers
//! the scheduled periods.
//!
//! # Deadline
//!
//! **The deadline of a tick is `due + ⌊deadline_fraction · P⌋`**, measured from the
//! tick's scheduled due time (not from the state's publication; `deadline_fraction`
//! defaults to 0.8). In lock-step mode and for tick 0 there is no clock: the deadline is
//! the state's publication plus the startup timeout. The command of tick k is in time
//! iff the plant received it at or before the deadline: `0 < cmd_recv_ns ≤ deadline_ns`,
//! the receive time being read right after the command was taken from the queue (see
//! [`wait`]). A command received later is a miss even if it was already queued.
//!
//! # Each tick
//!
//! 1. Plan the slot and sleep until its due time; read the wake time.
//! 2. Ask the source for the state; publish it (and notify the controller).
//! 3. Wait for the command of this tick until the deadline ([`wait`]): on the port's
//!    event (`ppoll` on the listener's descriptor, a high-resolution timeout) or by
//!    busy-polling. Late commands for earlier ticks are counted and dropped.
//! 4. In time: apply it. Missed: hold the command in force; after `safe_after`
//!    consecutive missed ticks apply the safe command instead (and flag `SAFE_MODE` in
//!    the next states). A command in time ends the run of misses.
//! 5. Hand the command to the source (the simulator integrates one step), publish the
//!    `TickSample`.
//!
//! Consecutive misses count missed ticks, not skipped periods: a plant stall is not
//! evidence that the controller is gone. The loop does not allocate, log or lock; the
//! only syscalls are the clock, the sleep and the IPC. A progress line (optional) is
//! printed to stderr at most once a second.
//!
//! # TickSample fields as filled here
//!
//! `seq` tick number; `due_ns` due time (0 for tick 0 and lock-step); `wake_ns` clock
//! after the sleep; `state_pub_ns` just before the state was sent; `deadline_ns` as
//! above; `cmd_recv_ns` receive time of the matching command during this tick's wait,
//! in time or late, else 0; `late_seq`, `late_recv_ns` the newest command for an earlier
//! tick received during this wait and its receive time (0: none); `wait_end_ns` when the wait ended (the receipt, or the first clock reading past
//! the deadline, so `wait_end_ns − deadline_ns` of a miss is the wait's overshoot);
//! `period`, `skipped_before` as above; `rudder`, `thrust` the command the source applied
//! after this tick (after its limits); `outcome`; `late_dropped` late commands dropped
//! during this tick's wait.

pub mod clock;
pub mod port;
pub mod schedule;
pub mod wait;

#[cfg(test)]
mod tests;

use shared::ipc::IpcError;
use shared::sample::{outcome, state_flags};
use shared::TickSample;

pub use clock::{Clock, MonotonicClock};
pub use port::{CommandPort, IpcPorts};
pub use schedule::{Schedule, Slot};
pub use wait::{wait_for_command, Strategy, Wait};

use crate::source::{SourceError, StateSource};

/// How the plant paces its ticks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pacing {
    /// Fixed period (ns, positive).
    Period(u64),
    /// No clock: each tick waits for its command.
    LockStep,
}

/// Settings of the tick loop.
#[derive(Debug, Clone)]
pub struct TickSettings {
    /// Pacing.
    pub pacing: Pacing,
    /// Deadline offset from the due time, as a fraction of the period.
    pub deadline_fraction: f64,
    /// Ticks to run (tick 0 included); then a final state is published.
    pub steps: u64,
    /// Consecutive missed ticks after which the safe command is applied (≥ 1).
    pub safe_after: u32,
    /// The safe command (rudder rad, thrust).
    pub safe_command: [f64; 2],
    /// How long tick 0 waits for the controller (and a lock-step tick for its command), ns.
    pub startup_timeout_ns: u64,
    /// Busy-poll for the command instead of waiting on the event.
    pub busy_poll: bool,
    /// Wake this long (ns) before each due time and spin until it (0: off).
    pub pre_spin_ns: u64,
    /// Print a progress line to stderr.
    pub progress: bool,
    /// Polled once per tick: true ends the run (with a final state).
    pub stop: fn() -> bool,
}

/// Counters of a finished run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct TickSummary {
    /// Ticks run (including tick 0).
    pub ticks: u64,
    /// Ticks whose command was not received by the deadline.
    pub misses: u64,
    /// Late commands dropped.
    pub late_dropped: u64,
    /// Scheduled periods skipped after overruns or stalls (misses too: they ran no tick).
    pub skipped_periods: u64,
    /// Ticks on the safe command.
    pub safe_ticks: u64,
}

/// Tick loop failures.
#[derive(Debug, thiserror::Error)]
pub enum TickError {
    /// A state could not be published.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The source failed.
    #[error("source failed at tick {tick}: {source}")]
    Source {
        /// Tick.
        tick: u64,
        /// Why.
        source: SourceError,
    },
    /// The controller never answered tick 0.
    #[error("no controller answered tick 0 within the startup timeout")]
    NoController,
    /// A stop signal came while tick 0 still waited for a controller.
    #[error("stopped while waiting for a controller to answer tick 0")]
    StoppedBeforeStart,
}

/// How long the tick-0 handshake waits before republishing its state.
const HANDSHAKE_SLICE_NS: u64 = 100_000_000;

/// Runs the loop until `settings.steps` ticks have run or `settings.stop` says so, then
/// publishes a final state (flag `FINAL`).
pub fn run<S, C, P>(
    source: &mut S,
    clock: &C,
    port: &mut P,
    settings: &TickSettings,
) -> Result<TickSummary, TickError>
where
    S: StateSource + ?Sized,
    C: Clock + ?Sized,
    P: CommandPort + ?Sized,
{
    let (period_ns, lockstep) = match settings.pacing {
        Pacing::Period(p) => (p.max(1), false),
        Pacing::LockStep => (0, true),
    };
    let deadline_off = (period_ns as f64 * settings.deadline_fraction) as u64;
    let strategy = if settings.busy_poll {
        Strategy::BusyPoll
    } else {
        Strategy::Event
    };
    let safe_after = settings.safe_after.max(1);
    let timeout_ns = settings.startup_timeout_ns;
    let total = settings.steps;
    let mut sum = TickSummary::default();
    let mut consecutive: u32 = 0;
    let mut last_ok = true;
    let mut held: Option<[f64; 2]> = None;
    let mut schedule: Option<Schedule> = None;
    let mut k: u64 = 0;
    let mut last_progress = clock.now_ns();
    shared::heartbeat::install();
    loop {
        let fin = k >= total || (settings.stop)();
        // 1. Plan and sleep.
        let slot = match &mut schedule {
            Some(s) if !lockstep => s.plan(clock.now_ns()),
            _ => Slot::default(),
        };
        if slot.due_ns != 0 {
            clock.sleep_then_spin_until(slot.due_ns, settings.pre_spin_ns);
        }
        let wake = clock.now_ns();
        // 2. State.
        let mut sample = source
            .state(k, wake)
            .map_err(|source| TickError::Source { tick: k, source })?;
        let in_force = *held.get_or_insert([sample.rudder, sample.thrust]);
        sample.flags &=
            !(state_flags::LAST_COMMAND_IN_TIME | state_flags::SAFE_MODE | state_flags::FINAL);
        if last_ok {
            sample.flags |= state_flags::LAST_COMMAND_IN_TIME;
        }
        if consecutive >= safe_after {
            sample.flags |= state_flags::SAFE_MODE;
        }
        if fin {
            sample.flags |= state_flags::FINAL;
        }
        sample.seq = k;
        sample.wake_late_ns = if slot.due_ns == 0 {
            0
        } else {
            wake.saturating_sub(slot.due_ns)
        };
        sample.consecutive_misses = consecutive;
        if fin {
            // The supervisor reads these: a support process ending after the final state
            // ends normally; a plant that ends without STEPS_COMPLETE ended early.
            publish_final(
                clock,
                port,
                &mut sample,
                k >= total,
                &mut shared::heartbeat::set_flag,
            )?;
            break;
        }
        // 3. Publish and wait.
        let (w, deadline_ns) = if k == 0 {
            handshake(clock, port, &mut sample, timeout_ns, settings.stop)?
        } else {
            sample.t_pub_ns = clock.now_ns();
            port.publish_state(&sample)?;
            let deadline = if lockstep {
                sample.t_pub_ns.saturating_add(timeout_ns)
            } else {
                slot.due_ns.saturating_add(deadline_off)
            };
            let w = wait_for_command(clock, port, k, deadline, deadline, strategy);
            (w, deadline)
        };
        sum.late_dropped += u64::from(w.late);
        // 4. Decide.
        let (command, oc) = match w.command {
            Some(c) => {
                consecutive = 0;
                last_ok = true;
                ([c.rudder, c.thrust], outcome::IN_TIME)
            }
            None => {
                sum.misses += 1;
                consecutive = consecutive.saturating_add(1);
                last_ok = false;
                if consecutive >= safe_after {
                    sum.safe_ticks += 1;
                    (settings.safe_command, outcome::MISSED_SAFE)
                } else {
                    (in_force, outcome::MISSED_HOLD)
                }
            }
        };
        // 5. Apply and record.
        let applied = source
            .apply(command)
            .map_err(|source| TickError::Source { tick: k, source })?;
        held = Some(applied);
        port.publish_tick(&TickSample {
            seq: k,
            due_ns: slot.due_ns,
            wake_ns: wake,
            state_pub_ns: sample.t_pub_ns,
            deadline_ns,
            cmd_recv_ns: w.recv_ns,
            wait_end_ns: w.end_ns,
            period: slot.period,
            skipped_before: slot.skipped_before,
            rudder: applied[0],
            thrust: applied[1],
            outcome: oc,
            late_dropped: w.late,
            late_seq: w.late_seq,
            late_recv_ns: w.late_recv_ns,
        });
        sum.ticks += 1;
        sum.skipped_periods += slot.skipped_before;
        shared::heartbeat::beat();
        if k == 0 && !lockstep {
            schedule = Some(Schedule::new(clock.now_ns(), period_ns, deadline_off));
        }
        k += 1;
        if settings.progress && clock.now_ns().saturating_sub(last_progress) > 1_000_000_000 {
            last_progress = clock.now_ns();
            progress(k, total, &sum);
        }
    }
    if settings.progress {
        progress(sum.ticks, total, &sum);
        shared::errln!();
    }
    Ok(sum)
}

/// Publishes the final state and sets the supervisor's flags: `STEPS_COMPLETE` first
/// (when every tick ran), `FINAL_PUBLISHED` only once the state is out (a failed
/// publish leaves it unset, so a support process is not told the run ended normally).
fn publish_final<C: Clock + ?Sized, P: CommandPort + ?Sized>(
    clock: &C,
    port: &mut P,
    sample: &mut shared::StateSample,
    complete: bool,
    set_flag: &mut dyn FnMut(u64),
) -> Result<(), IpcError> {
    if complete {
        set_flag(shared::heartbeat::STEPS_COMPLETE);
    }
    sample.t_pub_ns = clock.now_ns();
    port.publish_state(sample)?;
    set_flag(shared::heartbeat::FINAL_PUBLISHED);
    Ok(())
}

/// Tick 0: republish state 0 until the controller answers it or the startup timeout
/// passes. The deadline recorded for tick 0 is its last publication + the timeout.
fn handshake<C, P>(
    clock: &C,
    port: &mut P,
    sample: &mut shared::StateSample,
    timeout_ns: u64,
    stop: fn() -> bool,
) -> Result<(Wait, u64), TickError>
where
    C: Clock + ?Sized,
    P: CommandPort + ?Sized,
{
    let give_up = clock.now_ns().saturating_add(timeout_ns);
    loop {
        sample.t_pub_ns = clock.now_ns();
        port.publish_state(sample)?;
        let slice_end = sample
            .t_pub_ns
            .saturating_add(HANDSHAKE_SLICE_NS)
            .min(give_up);
        let w = wait_for_command(clock, port, 0, slice_end, give_up, Strategy::Event);
        if w.command.is_some() {
            return Ok((w, sample.t_pub_ns.saturating_add(timeout_ns)));
        }
        if stop() {
            return Err(TickError::StoppedBeforeStart);
        }
        if clock.now_ns() >= give_up {
            return Err(TickError::NoController);
        }
    }
}

fn progress(k: u64, total: u64, sum: &TickSummary) {
    shared::err!(
        "\rplant: tick {k}/{total}, misses {}, skipped periods {}, late dropped {}   ",
        sum.misses,
        sum.skipped_periods,
        sum.late_dropped
    );
}
