//! The controller process: wait for each state, run train → predict → optimise, publish
//! the command and a `TimingSample`.
//!
//! Wake-up by event (the plant notifies after each state; the listener is drained every
//! time) or by busy-polling. Only the newest pending state is answered: older ones are
//! stale and counted. The per-tick path after warm-up allocates nothing: the station
//! keeper is allocation-free and samples are written in place into shared memory.

use std::time::Duration;

use shared::clock::{monotonic_ns, thread_cpu_ns};
use shared::ipc::{self, IpcError};
use shared::sample::state_flags;
use shared::service::Topic;
use shared::{CommandSample, StateSample, TimingSample, Units};

use crate::station::{observation_from_state, StationKeeper};

/// Controller process settings.
#[derive(Debug, Clone)]
pub struct ControllerSettings {
    /// Instance name.
    pub instance: String,
    /// Busy-poll instead of event wake-ups.
    pub busy_poll: bool,
    /// Stop after this long without any state (s); the plant is gone.
    pub idle_timeout: Duration,
}

/// Counters of a finished controller run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ControllerSummary {
    /// States answered.
    pub answered: u64,
    /// States skipped because a newer one was already pending.
    pub stale_skipped: u64,
    /// Why the loop ended.
    pub ended: String,
}

/// Runs the controller loop until the plant's final state, a stop signal, or the idle
/// timeout.
pub fn run(
    keeper: &mut dyn StationKeeper,
    units: Units,
    settings: &ControllerSettings,
) -> Result<ControllerSummary, IpcError> {
    let node = ipc::node("controller")?;
    let inst = settings.instance.as_str();
    let state = ipc::subscriber::<StateSample>(&node, inst, Topic::State, 16)?;
    let state_event = ipc::listener(&node, inst, Topic::StateEvent)?;
    let command = ipc::publisher::<CommandSample>(&node, inst, Topic::Command)?;
    let timing = ipc::publisher::<TimingSample>(&node, inst, Topic::Timing)?;
    let command_event = ipc::notifier(&node, inst, Topic::CommandEvent)?;
    let mut sum = ControllerSummary::default();
    let mut last_state_ns = monotonic_ns();
    loop {
        if shared::rt::stop::requested() {
            sum.ended = "signal".into();
            return Ok(sum);
        }
        // Take the newest pending state.
        let mut newest: Option<StateSample> = None;
        while let Ok(Some(s)) = state.receive() {
            if newest.is_some() {
                sum.stale_skipped += 1;
            }
            newest = Some(*s.payload());
        }
        let Some(s) = newest else {
            if monotonic_ns() - last_state_ns > settings.idle_timeout.as_nanos() as u64 {
                sum.ended = "idle timeout: no state".into();
                return Ok(sum);
            }
            if settings.busy_poll {
                std::hint::spin_loop();
            } else {
                // Drain the listener inside the wait so the next wait blocks again.
                let _ = state_event.timed_wait(|_| {}, Duration::from_millis(50));
            }
            continue;
        };
        let recv = monotonic_ns();
        last_state_ns = recv;
        let cpu0 = thread_cpu_ns();
        let obs = observation_from_state(&s, units);
        let d = keeper.step(&obs);
        let core_ns = monotonic_ns() - recv;
        let core_cpu_ns = thread_cpu_ns() - cpu0;
        let cmd = CommandSample {
            seq: s.seq,
            t_state_pub_ns: s.t_pub_ns,
            t_state_recv_ns: recv,
            t_cmd_pub_ns: monotonic_ns(),
            rudder: d.u[0],
            thrust: d.u[1],
            mode: d.mode as u32,
            reserved: 0,
        };
        ipc::send(&command, cmd)?;
        let _ = command_event.notify();
        let _ = ipc::send(
            &timing,
            TimingSample {
                seq: s.seq,
                train_ns: d.train_ns,
                predict_ns: d.predict_ns,
                optimise_ns: d.optimise_ns,
                core_ns,
                core_cpu_ns,
                wait_start_ns: 0,
                optimiser_iterations: d.evaluations,
                rejection: d.rejection,
            },
        );
        sum.answered += 1;
        if s.flags & state_flags::FINAL != 0 {
            sum.ended = "final state".into();
            return Ok(sum);
        }
    }
}
