//! The plant process: the timing model of DESIGN.md §4 around the Mariner simulator.
//!
//! The plant owns the clock. Tick k is due at `t0 + k·P` (absolute `clock_nanosleep`).
//! Each tick: wake and record the lateness; publish `StateSample{seq = k}` and notify;
//! wait for `CommandSample{seq = k}` until `due + D`; apply it, or on a deadline miss
//! hold the last command (after `safe_after` consecutive misses apply the safe command);
//! drop and count late commands for earlier ticks; publish the `TickSample`; integrate
//! one step with the inputs ramping; sleep. An overrun never causes a burst of catch-up
//! ticks: missed periods are skipped (the schedule moves to the next due time in the
//! future), as ros2_control does.
//!
//! Tick 0 is a handshake: the plant republishes state 0 until the controller answers it
//! (or the startup timeout passes), so a run never starts with the controller absent.
//! In lock-step mode there is no clock: every tick waits for its command (up to the
//! lock-step timeout).

use std::time::Duration;

use shared::clock::monotonic_ns;
use shared::ipc::{self, IpcError};
use shared::sample::{outcome, state_flags};
use shared::service::Topic;
use shared::{CommandSample, Scenario, StateSample, TickSample, VesselConfig};

use crate::simulator::{clamp_to_vessel, Simulator};

/// How the plant paces its ticks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pacing {
    /// Fixed period (ns).
    Period(u64),
    /// No clock: each tick waits for its command.
    LockStep,
}

/// Plant process settings.
#[derive(Debug, Clone)]
pub struct PlantSettings {
    /// Instance name.
    pub instance: String,
    /// Pacing.
    pub pacing: Pacing,
    /// Deadline offset from the due time, as a fraction of the period.
    pub deadline_fraction: f64,
    /// Ticks to run (after tick 0).
    pub steps: u64,
    /// Consecutive misses after which the safe command is applied.
    pub safe_after: u32,
    /// The safe command (rudder rad, thrust).
    pub safe_command: [f64; 2],
    /// How long tick 0 waits for the controller (and lock-step ticks for a command).
    pub startup_timeout: Duration,
    /// Busy-poll for the command instead of waiting on the event.
    pub busy_poll: bool,
    /// Print a progress line to stderr.
    pub progress: bool,
}

/// Counters of a finished plant run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct PlantSummary {
    /// Ticks run (including tick 0).
    pub ticks: u64,
    /// Deadline misses.
    pub misses: u64,
    /// Late commands dropped.
    pub late_dropped: u64,
    /// Periods skipped after overruns.
    pub skipped_periods: u64,
    /// Ticks on the safe command.
    pub safe_ticks: u64,
}

/// Plant process failures.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// IPC could not be set up.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// Bad configuration.
    #[error(transparent)]
    Config(#[from] shared::ConfigError),
    /// The simulation failed.
    #[error("simulation failed at tick {tick}: {message}")]
    Sim {
        /// Tick.
        tick: u64,
        /// Why.
        message: String,
    },
    /// The controller never answered tick 0.
    #[error("no controller answered on instance {0:?} within the startup timeout")]
    NoController(String),
}

struct Ports {
    state: ipc::Pub<StateSample>,
    tick: ipc::Pub<TickSample>,
    state_event: ipc::Notif,
    command: ipc::Sub<CommandSample>,
    command_event: ipc::Listen,
}

/// What waiting for command k produced.
struct Wait {
    command: Option<CommandSample>,
    recv_ns: u64,
    late: u32,
}

impl Ports {
    fn open(instance: &str) -> Result<(ipc::IpcNode, Self), IpcError> {
        let node = ipc::node("plant")?;
        // Subscribe and listen before publishing, so nothing the controller sends is missed.
        let command = ipc::subscriber::<CommandSample>(&node, instance, Topic::Command, 64)?;
        let command_event = ipc::listener(&node, instance, Topic::CommandEvent)?;
        let state = ipc::publisher::<StateSample>(&node, instance, Topic::State)?;
        let tick = ipc::publisher::<TickSample>(&node, instance, Topic::Tick)?;
        let state_event = ipc::notifier(&node, instance, Topic::StateEvent)?;
        Ok((
            node,
            Self {
                state,
                tick,
                state_event,
                command,
                command_event,
            },
        ))
    }

    fn publish_state(&self, s: StateSample) -> Result<(), IpcError> {
        ipc::send(&self.state, s)?;
        // A notification failure only costs the controller an event wake-up.
        let _ = self.state_event.notify();
        Ok(())
    }

    /// Drains commands until `seq` arrives or `deadline_ns` passes.
    fn wait_for(&self, seq: u64, deadline_ns: u64, busy: bool) -> Wait {
        let mut w = Wait {
            command: None,
            recv_ns: 0,
            late: 0,
        };
        loop {
            while let Ok(Some(c)) = self.command.receive() {
                let c = *c.payload();
                if c.seq == seq {
                    w.command = Some(c);
                    w.recv_ns = monotonic_ns();
                } else if c.seq < seq {
                    w.late += 1;
                }
            }
            if w.command.is_some() {
                return w;
            }
            let now = monotonic_ns();
            if now >= deadline_ns {
                return w;
            }
            if busy {
                std::hint::spin_loop();
            } else {
                let left = Duration::from_nanos((deadline_ns - now).min(50_000_000));
                let _ = self.command_event.timed_wait(|_| {}, left);
            }
        }
    }
}

/// Runs the plant for `sc` until `settings.steps` ticks have run (or a stop signal).
pub fn run(
    sc: &Scenario,
    vessel: &VesselConfig,
    settings: &PlantSettings,
) -> Result<PlantSummary, PlantError> {
    let (_node, ports) = Ports::open(&settings.instance)?;
    let mut sim = Simulator::for_scenario(sc, vessel)?;
    let dt_s = vessel.units().time_to_si(sc.scenario.dt);
    let mut sum = PlantSummary::default();
    let mut consecutive: u32 = 0;
    let mut last_ok = true;
    let (period, lockstep) = match settings.pacing {
        Pacing::Period(p) => (p, false),
        Pacing::LockStep => (0, true),
    };
    let deadline_off = (period as f64 * settings.deadline_fraction) as u64;
    let mut t0 = 0u64;
    let mut k: u64 = 0;
    let total = settings.steps;
    let mut last_progress = monotonic_ns();
    loop {
        let stopping = shared::rt::stop::requested();
        let fin = k >= total || stopping;
        // Wake.
        let (due, wake) = if k == 0 || lockstep {
            (0, monotonic_ns())
        } else {
            let mut due = t0 + k * period;
            let now = monotonic_ns();
            if now > due + period {
                // Overrun: skip the missed periods rather than burst.
                let skip = (now - due) / period;
                t0 += skip * period;
                sum.skipped_periods += skip;
                due = t0 + k * period;
            }
            shared::rt::sleep_until(due);
            (due, monotonic_ns())
        };
        let mut flags = state_flags::SOURCE_SIM | state_flags::VALID;
        if last_ok {
            flags |= state_flags::LAST_COMMAND_IN_TIME;
        }
        if consecutive >= settings.safe_after {
            flags |= state_flags::SAFE_MODE;
        }
        if fin {
            flags |= state_flags::FINAL;
        }
        let st = sim.state;
        let mut sample = StateSample {
            seq: k,
            t_sim: sim.t_s,
            t_pub_ns: 0,
            x: st.x,
            y: st.y,
            psi: st.psi,
            u: vessel.units().speed_mps + st.du,
            v: st.v,
            r: st.r,
            rudder: sim.inputs.rudder,
            thrust: sim.inputs.thrust,
            wake_late_ns: if due == 0 {
                0
            } else {
                wake.saturating_sub(due)
            },
            consecutive_misses: consecutive,
            flags,
        };
        if fin {
            sample.t_pub_ns = monotonic_ns();
            ports.publish_state(sample)?;
            break;
        }
        // Publish, then wait for the matching command until the deadline (lock-step and
        // the tick-0 handshake wait up to the startup timeout instead).
        let patient = lockstep || k == 0;
        let timeout_ns = settings.startup_timeout.as_nanos() as u64;
        let (w, deadline_ns) = if k == 0 {
            // Handshake: republish state 0 until answered.
            let give_up = monotonic_ns() + timeout_ns;
            loop {
                sample.t_pub_ns = monotonic_ns();
                ports.publish_state(sample)?;
                let w = ports.wait_for(0, (sample.t_pub_ns + 100_000_000).min(give_up), false);
                if w.command.is_some() {
                    break (w, sample.t_pub_ns + timeout_ns);
                }
                if monotonic_ns() >= give_up || shared::rt::stop::requested() {
                    return Err(PlantError::NoController(settings.instance.clone()));
                }
            }
        } else {
            sample.t_pub_ns = monotonic_ns();
            ports.publish_state(sample)?;
            let deadline = if patient {
                sample.t_pub_ns + timeout_ns
            } else {
                due + deadline_off
            };
            (ports.wait_for(k, deadline, settings.busy_poll), deadline)
        };
        sum.late_dropped += w.late as u64;
        let (next, oc) = match w.command {
            Some(c) => {
                consecutive = 0;
                last_ok = true;
                (
                    clamp_to_vessel(vessel, [c.rudder, c.thrust]),
                    outcome::IN_TIME,
                )
            }
            None => {
                sum.misses += 1;
                consecutive += 1;
                last_ok = false;
                if consecutive >= settings.safe_after {
                    sum.safe_ticks += 1;
                    (
                        clamp_to_vessel(vessel, settings.safe_command),
                        outcome::MISSED_SAFE,
                    )
                } else {
                    (sim.inputs, outcome::MISSED_HOLD)
                }
            }
        };
        let _ = ipc::send(
            &ports.tick,
            TickSample {
                seq: k,
                due_ns: due,
                wake_ns: wake,
                state_pub_ns: sample.t_pub_ns,
                deadline_ns,
                cmd_recv_ns: w.recv_ns,
                wait_end_ns: 0,
                period: k,
                skipped_before: 0,
                rudder: next.rudder,
                thrust: next.thrust,
                outcome: oc,
                late_dropped: w.late,
            },
        );
        sim.step(next, dt_s).map_err(|e| PlantError::Sim {
            tick: k,
            message: e.to_string(),
        })?;
        sum.ticks += 1;
        if k == 0 && !lockstep {
            t0 = monotonic_ns();
        }
        k += 1;
        if settings.progress && monotonic_ns() - last_progress > 1_000_000_000 {
            last_progress = monotonic_ns();
            eprint!(
                "\rplant: tick {k}/{total}, misses {}, late dropped {}   ",
                sum.misses, sum.late_dropped
            );
        }
    }
    if settings.progress {
        eprintln!(
            "\rplant: tick {}/{total}, misses {}, late dropped {}   ",
            sum.ticks, sum.misses, sum.late_dropped
        );
    }
    Ok(sum)
}
