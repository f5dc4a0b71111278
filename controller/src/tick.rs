//! The controller's per-tick body, callable on its own: one received state in, the
//! command and the timing record out. [`crate::process::run`] calls it for every state
//! it answers, and the allocation test calls the same function.
//!
//! The body converts the state to an observation, runs the station keeper (train →
//! predict → optimise) and times it: wall time from the state's receipt to the end of
//! the core (`core_ns`) and the thread's CPU time over the core (`core_cpu_ns`,
//! `CLOCK_THREAD_CPUTIME_ID`). It allocates nothing and does no I/O; its only syscalls
//! are the clock reads.
//!
//! # Fault injection (for tests only)
//!
//! With [`Inject`] set (`controller run --inject-stall-us X --inject-every N`) the body
//! busy-spins inside the core, after the station keeper, until the thread has consumed
//! X µs more CPU time, on every N-th state it answers (the N-th, 2N-th, … call of
//! [`ControllerTick::on_state`], counting from 1). The spin is real CPU work, so
//! `core_cpu_ns ≥ X` on exactly those steps even if the thread is preempted: a test can
//! make known ticks overrun their budget and check that the report blames the core.
//! Never use it in a real run.

use shared::clock::{monotonic_ns, thread_cpu_ns};
use shared::{CommandSample, StateSample, TimingSample, Units};

use crate::station::{observation_from_state, StationKeeper};

/// A fault injected into the core: a CPU-time busy spin on every `every`-th state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Inject {
    /// CPU time to burn (ns).
    pub stall_ns: u64,
    /// Every how many answered states (≥ 1).
    pub every: u64,
}

/// The per-tick body around a station keeper.
pub struct ControllerTick<'k> {
    keeper: &'k mut dyn StationKeeper,
    units: Units,
    inject: Option<Inject>,
    answered: u64,
    injected: u64,
}

impl<'k> ControllerTick<'k> {
    /// The body for `keeper`, converting states with the vessel's `units`.
    pub fn new(keeper: &'k mut dyn StationKeeper, units: Units, inject: Option<Inject>) -> Self {
        Self {
            keeper,
            units,
            inject: inject.filter(|i| i.every > 0),
            answered: 0,
            injected: 0,
        }
    }

    /// States answered so far.
    pub fn answered(&self) -> u64 {
        self.answered
    }

    /// Steps on which the fault injection spun.
    pub fn injected(&self) -> u64 {
        self.injected
    }

    /// Answers state `s`, received at `recv_ns`; `wait_start_ns` is when the controller
    /// began waiting for it (the end of its previous step). Returns the command to
    /// publish (its `t_cmd_pub_ns` is read last, just before returning) and the step's
    /// timing record.
    pub fn on_state(
        &mut self,
        s: &StateSample,
        recv_ns: u64,
        wait_start_ns: u64,
    ) -> (CommandSample, TimingSample) {
        self.answered += 1;
        let cpu0 = thread_cpu_ns();
        let obs = observation_from_state(s, self.units);
        let d = self.keeper.step(&obs);
        if let Some(i) = self.inject {
            if self.answered.is_multiple_of(i.every) {
                self.injected += 1;
                spin_cpu(i.stall_ns);
            }
        }
        let end = monotonic_ns();
        let core_cpu_ns = thread_cpu_ns().saturating_sub(cpu0);
        let timing = TimingSample {
            seq: s.seq,
            train_ns: d.train_ns,
            predict_ns: d.predict_ns,
            optimise_ns: d.optimise_ns,
            core_ns: end.saturating_sub(recv_ns),
            core_cpu_ns,
            wait_start_ns,
            optimiser_iterations: d.evaluations,
            rejection: d.rejection,
        };
        let cmd = CommandSample {
            seq: s.seq,
            t_state_pub_ns: s.t_pub_ns,
            t_state_recv_ns: recv_ns,
            t_cmd_pub_ns: monotonic_ns(),
            rudder: d.u[0],
            thrust: d.u[1],
            mode: d.mode as u32,
            reserved: 0,
        };
        (cmd, timing)
    }
}

/// Burns CPU until this thread's CPU clock has advanced `ns` past the spin's start.
fn spin_cpu(ns: u64) {
    let start = thread_cpu_ns();
    while thread_cpu_ns().saturating_sub(start) < ns {
        std::hint::spin_loop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::station::{Decision, Observation};
    use shared::sample::Mode;

    struct Echo;
    impl StationKeeper for Echo {
        fn name(&self) -> &'static str {
            "echo"
        }
        fn step(&mut self, obs: &Observation) -> Decision {
            let mut d = Decision::hold([obs.y[0], 0.5], Mode::Auto, 0);
            d.train_ns = 7;
            d
        }
    }

    /// Catches a body that loses the state's identity or timestamps, or fills the
    /// controller's wait start with anything but what it was given.
    #[test]
    fn the_body_answers_the_state_it_was_given() {
        let mut k = Echo;
        let units = Units::new(160.93, 7.7175);
        let mut t = ControllerTick::new(&mut k, units, None);
        let s = StateSample {
            seq: 42,
            t_pub_ns: 1_000,
            x: 160.93,
            ..StateSample::default()
        };
        let recv = monotonic_ns();
        let (c, tm) = t.on_state(&s, recv, recv - 5);
        assert_eq!(
            (c.seq, c.t_state_pub_ns, c.t_state_recv_ns),
            (42, 1_000, recv)
        );
        assert!(c.t_cmd_pub_ns >= recv);
        assert!((c.rudder - 1.0).abs() < 1e-12, "x = 1 L");
        assert_eq!(c.mode, Mode::Auto as u32);
        assert_eq!((tm.seq, tm.train_ns, tm.wait_start_ns), (42, 7, recv - 5));
        assert!(tm.core_ns < 1_000_000_000);
    }

    /// The injection spins on exactly every N-th answered state and burns at least X of
    /// CPU there, and nowhere else. Catches a spin on wall time (preemption would fake
    /// CPU), an off-by-one in "every N-th", and a spin outside the timed core.
    #[test]
    fn the_injected_stall_burns_cpu_on_every_nth_state_only() {
        let mut k = Echo;
        let inject = Inject {
            stall_ns: 2_000_000,
            every: 3,
        };
        let mut t = ControllerTick::new(&mut k, Units::new(160.93, 7.7175), Some(inject));
        let mut cpu = Vec::new();
        for seq in 0..9 {
            let s = StateSample {
                seq,
                ..StateSample::default()
            };
            let (_, tm) = t.on_state(&s, monotonic_ns(), 0);
            cpu.push(tm.core_cpu_ns);
        }
        for (i, c) in cpu.iter().enumerate() {
            if (i + 1) % 3 == 0 {
                assert!(*c >= 2_000_000, "step {i}: {c} ns");
            } else {
                assert!(*c < 1_000_000, "step {i}: {c} ns");
            }
        }
        assert_eq!((t.answered(), t.injected()), (9, 3));
    }
}
