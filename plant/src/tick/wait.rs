//! Waiting for the command of one tick, with the strict in-time check.
//!
//! Every command taken from the queue is stamped with the clock right after it is taken;
//! the matching command is in time iff that stamp is at or before the deadline. So a
//! command the plant only finds after the deadline — even one already queued when the
//! plant looked, because the plant itself woke late — is a miss, and is dropped as late.
//! Commands for earlier ticks are counted and dropped; they are never applied.
//!
//! Every receipt is recorded, in time or not: the matching command's stamp in
//! [`Wait::recv_ns`] (also when it is past the deadline), and the newest command for an
//! earlier tick in [`Wait::late_seq`] / [`Wait::late_recv_ns`], so that the report matches
//! a late command to its own tick and measures its delivery instead of inferring it.

use shared::CommandSample;

use super::clock::Clock;
use super::port::CommandPort;

/// What waiting for one tick's command produced.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Wait {
    /// The matching command, if it was received in time.
    pub command: Option<CommandSample>,
    /// When the matching command was received (ns), in time or after the deadline; 0 if
    /// it was not received during the wait.
    pub recv_ns: u64,
    /// When the wait ended: the receipt, or the first clock reading past `stop_ns`.
    pub end_ns: u64,
    /// Late commands received and dropped: for earlier ticks, or for this tick but
    /// received after the deadline.
    pub late: u32,
    /// The seq of the newest command received for an earlier tick (valid iff
    /// `late_recv_ns != 0`).
    pub late_seq: u64,
    /// When that command was received (ns); 0 if none was.
    pub late_recv_ns: u64,
}

/// How to wait between looks at the queue.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    /// Block on the port's wake-up event.
    Event,
    /// Spin on the queue (lowest latency, one core busy).
    BusyPoll,
}

/// Takes commands until the one for `seq` arrives or the clock passes `stop_ns`.
/// A command for `seq` counts only if received at or before `deadline_ns`
/// (`stop_ns ≤ deadline_ns`; they differ only during the tick-0 handshake, which
/// republishes its state in slices of the startup timeout).
pub fn wait_for_command<C: Clock + ?Sized, P: CommandPort + ?Sized>(
    clock: &C,
    port: &mut P,
    seq: u64,
    stop_ns: u64,
    deadline_ns: u64,
    strategy: Strategy,
) -> Wait {
    let mut w = Wait::default();
    loop {
        while let Some(c) = port.try_recv() {
            let t = clock.now_ns();
            if c.seq == seq && w.recv_ns == 0 {
                w.recv_ns = t;
                if t <= deadline_ns {
                    w.command = Some(c);
                } else {
                    w.late = w.late.saturating_add(1);
                }
            } else if c.seq < seq {
                w.late = w.late.saturating_add(1);
                if w.late_recv_ns == 0 || c.seq >= w.late_seq {
                    (w.late_seq, w.late_recv_ns) = (c.seq, t);
                }
            } else if c.seq == seq {
                // A second copy (the handshake republishes state 0).
                w.late = w.late.saturating_add(1);
            }
        }
        if w.command.is_some() {
            w.end_ns = w.recv_ns;
            return w;
        }
        let now = clock.now_ns();
        if now > stop_ns {
            w.end_ns = now;
            return w;
        }
        match strategy {
            Strategy::BusyPoll => std::hint::spin_loop(),
            // Wake just past the stop time: the check above is `now > stop_ns`.
            Strategy::Event => port.wait(stop_ns - now + 1),
        }
    }
}
