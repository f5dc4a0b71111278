//! The controller process: wait for each state, answer it with the per-tick body
//! ([`crate::tick::ControllerTick`]: train → predict → optimise, timed), publish the
//! command and a `TimingSample`.
//!
//! Wake-up by event (the plant notifies after each state; the listener is drained every
//! time) or by busy-polling. Only the newest pending state is answered: older ones are
//! stale and counted. `TimingSample::wait_start_ns` is the end of the previous step
//! (after its command and timing were published), or the start of the loop for the
//! first state. The per-tick path after warm-up allocates nothing of its own: the
//! station keeper is allocation-free and samples are written in place into shared
//! memory.
//!
//! Preemption evidence ([`crate::preempt`]) is read at two stage boundaries per step —
//! the state's receipt and the end of the core (which is also the start of the next
//! wait) — and filled into the step's `TimingSample`: the run-queue delay and the
//! context switches of the core, the run-queue delay of the wait, and the voluntary
//! switches of the wait beyond one per blocking wait call (a stop or a block that was
//! not the wait itself).

use std::time::Duration;

use shared::clock::monotonic_ns;
use shared::ipc::{self, IpcError};
use shared::sample::state_flags;
use shared::service::Topic;
use shared::{CommandSample, StateSample, TimingSample, Units};

use crate::preempt::Probe;
use crate::station::StationKeeper;
use crate::tick::{ControllerTick, Inject};
use crate::validate::{Counts, Limits};

/// The longest wait for a state before the loop turns again: a controller waiting for a
/// plant still beats its heartbeat this often, well inside the supervisor's shortest
/// hang limit (100 ms).
pub const IDLE_WAIT: Duration = Duration::from_millis(20);

/// Controller process settings.
#[derive(Debug, Clone)]
pub struct ControllerSettings {
    /// Instance name.
    pub instance: String,
    /// Busy-poll instead of event wake-ups.
    pub busy_poll: bool,
    /// Pre-spin (ns, 0: off): block until this long before the next state is expected
    /// (the last state's publication plus the last interval between two), then poll
    /// until it comes or as long again past the expected time, then block again.
    pub pre_spin_ns: u64,
    /// Stop after this long without any state (s); the plant is gone for good.
    pub idle_timeout: Duration,
    /// After this long without a state the plant counts as lost: the controller says so
    /// on stderr, commands nothing (it only ever answers states) and waits for a plant to
    /// publish again, until `idle_timeout`.
    pub plant_timeout: Duration,
    /// Fault injection for tests (see [`crate::tick`]); `None` in real runs.
    pub inject: Option<Inject>,
    /// Plausibility limits of received states (see [`crate::validate`]).
    pub limits: Limits,
}

/// Counters of a finished controller run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ControllerSummary {
    /// States answered.
    pub answered: u64,
    /// States skipped because a newer one was already pending.
    pub stale_skipped: u64,
    /// Steps on which the fault injection spun (0 without `--inject-*`).
    pub injected_stalls: u64,
    /// Waits whose pre-spin rehearsed the keeper's last step (0 without `--pre-spin-us`).
    pub rehearsed: u64,
    /// Times the plant was lost (no state for `plant_timeout`).
    pub plant_lost: u64,
    /// Times a plant published again after being lost.
    pub plant_returned: u64,
    /// States accepted and rejected, per cause (see [`crate::validate`]).
    pub states: Counts,
    /// Why the loop ended.
    pub ended: String,
}

/// The controller's iceoryx2 ports on one instance.
pub struct ControllerPorts {
    state: ipc::Sub<StateSample>,
    state_event: ipc::EventWait,
    command: ipc::Pub<CommandSample>,
    timing: ipc::Pub<TimingSample>,
    command_event: ipc::Notif,
}

impl ControllerPorts {
    /// Opens the controller's services on `instance` with `node`.
    pub fn open(node: &ipc::IpcNode, instance: &str) -> Result<Self, IpcError> {
        Ok(Self {
            state: ipc::subscriber::<StateSample>(node, instance, Topic::State, 16)?,
            state_event: ipc::EventWait::new(ipc::listener(node, instance, Topic::StateEvent)?),
            command: ipc::publisher::<CommandSample>(node, instance, Topic::Command)?,
            timing: ipc::publisher::<TimingSample>(node, instance, Topic::Timing)?,
            command_event: ipc::notifier(node, instance, Topic::CommandEvent)?,
        })
    }

    /// The newest pending state, and how many older pending ones it replaced.
    pub fn newest_state(&self) -> (Option<StateSample>, u64) {
        let mut newest: Option<StateSample> = None;
        let mut stale = 0;
        while let Ok(Some(s)) = self.state.receive() {
            if newest.is_some() {
                stale += 1;
            }
            newest = Some(*s.payload());
        }
        (newest, stale)
    }

    /// Waits for the plant's state event (at most `timeout`, a high-resolution timeout):
    /// drains the earlier notifications, returns at once if a state is pending, else
    /// blocks ([`ipc::EventWait`]).
    pub fn wait_state_event(&self, timeout: Duration) {
        let state = &self.state;
        self.state_event.wait(
            u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX),
            || state.has_samples().unwrap_or(true),
        );
    }

    /// Publishes the command (and wakes the plant), then the timing record.
    pub fn publish(&self, cmd: CommandSample, timing: TimingSample) -> Result<(), IpcError> {
        ipc::send(&self.command, cmd)?;
        let _ = self.command_event.notify();
        // A lost timing record costs the logger a record, never the loop.
        let _ = ipc::send(&self.timing, timing);
        Ok(())
    }
}

/// Runs the controller loop until the plant's final state, a stop signal, or the idle
/// timeout. A plant silent for `plant_timeout` is reported lost (stderr, summary) and
/// waited for; its return is reported too.
pub fn run(
    keeper: &mut dyn StationKeeper,
    units: Units,
    settings: &ControllerSettings,
) -> Result<ControllerSummary, IpcError> {
    let node = ipc::node("controller")?;
    let ports = ControllerPorts::open(&node, &settings.instance)?;
    let mut body = ControllerTick::new(keeper, units, settings.inject).with_limits(settings.limits);
    let mut sum = ControllerSummary::default();
    let mut last_state_ns = monotonic_ns();
    let mut wait_start = last_state_ns;
    let idle_ns = u64::try_from(settings.idle_timeout.as_nanos()).unwrap_or(u64::MAX);
    let plant_ns = u64::try_from(settings.plant_timeout.as_nanos()).unwrap_or(u64::MAX);
    let (mut plant_lost, mut answered_any, mut last_seq) = (false, false, 0u64);
    let probe = Probe::new();
    let evidence = probe.evidence();
    let mut wait_mark = probe.mark();
    // Blocking wait calls since the wait began (each may cost one voluntary switch).
    let mut blocking_waits: u64 = 0;
    // Pre-spin: when the next state is expected (its publication time, 0: unknown).
    let (mut expect_ns, mut prev_pub_ns) = (0u64, 0u64);
    let spin_ns = settings.pre_spin_ns;
    let mut rehearsed = false;
    shared::heartbeat::install();
    loop {
        // Progress for the supervisor's watchdog: every turn, idle ones included.
        shared::heartbeat::beat();
        if shared::rt::stop::requested() {
            sum.ended = "signal".into();
            break;
        }
        let (newest, stale) = ports.newest_state();
        sum.stale_skipped += stale;
        let Some(s) = newest else {
            let now = monotonic_ns();
            let quiet = now.saturating_sub(last_state_ns);
            if quiet > idle_ns {
                sum.ended = "idle timeout: no state".into();
                break;
            }
            // Off the per-tick path: no state has come for a while.
            if !plant_lost && answered_any && quiet > plant_ns {
                plant_lost = true;
                sum.plant_lost += 1;
                shared::errln!(
                    "controller: plant lost: no state for {} ms after seq {last_seq}; commanding nothing, waiting for a plant",
                    quiet / 1_000_000
                );
            }
            let spinning = spin_ns > 0
                && expect_ns != 0
                && now.saturating_add(spin_ns) >= expect_ns
                && now <= expect_ns.saturating_add(spin_ns);
            if spinning && !rehearsed {
                // Once per wait, as the pre-spin begins: the keeper's last step run
                // again (nothing changes), its code and data back in the caches before
                // the state comes.
                rehearsed = true;
                sum.rehearsed += 1;
                body.rehearse();
            }
            if settings.busy_poll || spinning {
                std::hint::spin_loop();
            } else {
                blocking_waits += 1;
                // With the pre-spin, wake up in time to spin before the next state (or
                // at the state, if it comes early). The wait's timeout is a
                // high-resolution timer (`ipc::EventWait`): the listener's own timeout
                // rounded to the scheduler tick — a 4.4 ms timeout returned only with
                // the state 0.5 ms later, so the spin never began (2 warm-ups in 19 988
                // states).
                let until_spin = expect_ns.saturating_sub(spin_ns).saturating_sub(now);
                let timeout = if spin_ns > 0 && until_spin > 0 {
                    IDLE_WAIT.min(Duration::from_nanos(until_spin))
                } else {
                    IDLE_WAIT
                };
                ports.wait_state_event(timeout);
            }
            continue;
        };
        let recv = monotonic_ns();
        let recv_mark = probe.mark();
        rehearsed = false;
        if spin_ns > 0 {
            expect_ns = next_expected(prev_pub_ns, s.t_pub_ns);
            prev_pub_ns = s.t_pub_ns;
        }
        if plant_lost {
            plant_lost = false;
            sum.plant_returned += 1;
            shared::errln!(
                "controller: a plant publishes again (seq {}) after {} ms",
                s.seq,
                recv.saturating_sub(last_state_ns) / 1_000_000
            );
        }
        last_state_ns = recv;
        last_seq = s.seq;
        answered_any = true;
        let (cmd, mut timing) = body.on_state(&s, recv, wait_start);
        let end_mark = probe.mark();
        let core = end_mark.since(&recv_mark);
        let wait = recv_mark.since(&wait_mark);
        timing.core_run_delay_ns = core.run_delay_ns;
        timing.core_invol_switches = sat32(core.invol);
        timing.core_vol_switches = sat32(core.vol);
        timing.wait_run_delay_ns = wait.run_delay_ns;
        timing.wait_extra_switches = sat32(wait.vol.saturating_sub(blocking_waits));
        timing.evidence = evidence;
        ports.publish(cmd, timing)?;
        wait_start = monotonic_ns();
        wait_mark = end_mark;
        blocking_waits = 0;
        if s.flags & state_flags::FINAL != 0 {
            sum.ended = "final state".into();
            break;
        }
    }
    sum.answered = body.answered();
    sum.injected_stalls = body.injected();
    sum.states = *body.rejections();
    Ok(sum)
}

/// When the state after one published at `pub_ns` is expected, from the interval since
/// the one before (`prev_ns`); 0 (unknown) without a plausible interval (none yet, not
/// increasing, or a second or more: a plant that paused).
fn next_expected(prev_ns: u64, pub_ns: u64) -> u64 {
    let gap = pub_ns.saturating_sub(prev_ns);
    if prev_ns == 0 || gap == 0 || gap >= 1_000_000_000 {
        0
    } else {
        pub_ns + gap
    }
}

fn sat32(v: u64) -> u32 {
    u32::try_from(v).unwrap_or(u32::MAX)
}

#[cfg(test)]
mod tests {
    use super::next_expected;

    /// Catches a pre-spin that would spin at the wrong time: the next state is expected
    /// one interval after the last, and never from a first state, a repeated or
    /// backwards timestamp, or a pause of a second or more (then the controller blocks
    /// instead of burning the CPU).
    #[test]
    fn the_next_state_is_expected_one_interval_after_the_last() {
        assert_eq!(next_expected(1_000_000, 6_000_000), 11_000_000);
        assert_eq!(next_expected(0, 6_000_000), 0);
        assert_eq!(next_expected(6_000_000, 6_000_000), 0);
        assert_eq!(next_expected(7_000_000, 6_000_000), 0);
        assert_eq!(next_expected(1_000_000, 1_001_000_000), 0);
    }
}
