//! The tick loop's side of the IPC, injected so that the loop can be tested without
//! shared memory: publish the state and the tick record, take commands, wait for one.
//!
//! [`IpcPorts`] is the real one over iceoryx2. Its wait does not use the listener's
//! `timed_wait`: that blocks in a Unix-socket receive whose timeout (`SO_RCVTIMEO`) the
//! kernel rounds up to scheduler ticks, so a 2.2 ms wait measured 7–12 ms and the plant
//! overslept its deadlines. Instead it polls the listener's file descriptor with
//! `ppoll`, whose timeout is a high-resolution timer (precise to the timer slack, which
//! `plant run` sets to 1 ns), having drained the earlier notifications without blocking
//! and checked the command queue ([`shared::ipc::EventWait`]). See `docs/tick-loop.md`
//! for the measurements.

use shared::ipc::{self, IpcError};
use shared::service::Topic;
use shared::{CommandSample, StateSample, TickSample};

/// The plant's ports.
pub trait CommandPort {
    /// Publishes the state and wakes the controller.
    fn publish_state(&mut self, state: &StateSample) -> Result<(), IpcError>;
    /// Publishes the tick record (best effort: a lost record costs the logger a record).
    fn publish_tick(&mut self, tick: &TickSample);
    /// The next pending command, if any; never blocks.
    fn try_recv(&mut self) -> Option<CommandSample>;
    /// Blocks until a command may be pending or `timeout_ns` has passed, whichever comes
    /// first. May return early (the caller re-checks the queue and the clock); must not
    /// oversleep the timeout by more than the machine's wake-up latency.
    fn wait(&mut self, timeout_ns: u64);
}

/// The plant's iceoryx2 ports on one instance.
pub struct IpcPorts {
    state: ipc::Pub<StateSample>,
    tick: ipc::Pub<TickSample>,
    state_event: ipc::Notif,
    command: ipc::Sub<CommandSample>,
    command_event: ipc::EventWait,
    _node: ipc::IpcNode,
}

impl IpcPorts {
    /// Opens the plant's services on `instance`. Subscribes and listens before it
    /// publishes, so nothing the controller sends is missed.
    pub fn open(instance: &str) -> Result<Self, IpcError> {
        let node = ipc::node("plant")?;
        let command = ipc::subscriber::<CommandSample>(&node, instance, Topic::Command, 64)?;
        let command_event = ipc::listener(&node, instance, Topic::CommandEvent)?;
        let state = ipc::publisher::<StateSample>(&node, instance, Topic::State)?;
        let tick = ipc::publisher::<TickSample>(&node, instance, Topic::Tick)?;
        let state_event = ipc::notifier(&node, instance, Topic::StateEvent)?;
        Ok(Self {
            state,
            tick,
            state_event,
            command,
            command_event: ipc::EventWait::new(command_event),
            _node: node,
        })
    }
}

impl CommandPort for IpcPorts {
    fn publish_state(&mut self, state: &StateSample) -> Result<(), IpcError> {
        ipc::send(&self.state, *state)?;
        // A notification failure only costs the controller an event wake-up.
        let _ = self.state_event.notify();
        Ok(())
    }

    fn publish_tick(&mut self, tick: &TickSample) {
        let _ = ipc::send(&self.tick, *tick);
    }

    fn try_recv(&mut self) -> Option<CommandSample> {
        match self.command.receive() {
            Ok(Some(c)) => Some(*c.payload()),
            _ => None,
        }
    }

    fn wait(&mut self, timeout_ns: u64) {
        let command = &self.command;
        self.command_event
            .wait(timeout_ns, || command.has_samples().unwrap_or(true));
    }
}
