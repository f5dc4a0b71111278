//! The controller's per-tick body, callable on its own: one received state in, the
//! command and the timing record out. [`crate::process::run`] calls it for every state
//! it answers, and the allocation test calls the same function.
//!
//! The body converts the state to an observation, runs the station keeper (train →
//! predict → optimise) and times it: the core's wall time (`core_ns`, two
//! `CLOCK_MONOTONIC` reads, vDSO, no syscall) and the thread's CPU time over the core
//! (`core_cpu_ns`, `CLOCK_THREAD_CPUTIME_ID`). The CPU clock is a real syscall (1.3 µs
//! each on the development VM, `bench core` prints it), so it is read just **outside**
//! the timed window, before its start and after its end: the measurement is not counted
//! as the core (it is in the state→command latency, which covers the whole step). It
//! allocates nothing and does no I/O; its only syscalls are the two CPU clock reads.
//!
//! Every state is first checked by the [`Validator`] (NaN/inf, physical ranges, jumps,
//! `seq` order, the source's VALID/DEGRADED/STALE flags; see [`crate::validate`]). A
//! rejected state never reaches the station keeper, so it is never trained on: the body
//! answers it with the last valid command in [`Mode::Hold`] and puts the cause in
//! `TimingSample::rejection`. The next accepted state goes to the keeper again.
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
use shared::sample::Mode;
use shared::{CommandSample, StateSample, TimingSample, Units};

use crate::station::{observation_from_state, Decision, StationKeeper};
use crate::validate::{Counts, Limits, Validator};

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
    validator: Validator,
    /// The last command decided on an accepted state: what a rejected state holds.
    last_valid: Option<[f64; 2]>,
    /// Sequence restarts the keeper has been reset for.
    restarts_seen: u64,
}

impl<'k> ControllerTick<'k> {
    /// The body for `keeper`, converting states with the vessel's `units`, validating
    /// them with the default [`Limits`] (see [`Self::with_limits`]).
    pub fn new(keeper: &'k mut dyn StationKeeper, units: Units, inject: Option<Inject>) -> Self {
        Self {
            keeper,
            units,
            inject: inject.filter(|i| i.every > 0),
            answered: 0,
            injected: 0,
            validator: Validator::new(Limits::default()),
            last_valid: None,
            restarts_seen: 0,
        }
    }

    /// Validates states with `limits` instead of the defaults.
    pub fn with_limits(mut self, limits: Limits) -> Self {
        self.validator = Validator::new(limits);
        self
    }

    /// States accepted and rejected so far, per cause.
    pub fn rejections(&self) -> &Counts {
        self.validator.counts()
    }

    /// What a rejected state holds: the last command decided on an accepted state, or
    /// before any, the command the state says is in force if it is plausible, else zero.
    fn hold_command(&self, s: &StateSample) -> [f64; 2] {
        if let Some(u) = self.last_valid {
            return u;
        }
        let l = self.validator.limits();
        let plausible = s.rudder.is_finite()
            && s.thrust.is_finite()
            && s.rudder.abs() <= l.max_rudder_rad
            && s.thrust.abs() <= l.max_thrust;
        if plausible {
            [s.rudder, s.thrust]
        } else {
            [0.0, 0.0]
        }
    }

    /// Rehearses the keeper's last step ([`StationKeeper::rehearse`]): nothing it holds
    /// changes, its code and data come back into the caches.
    pub fn rehearse(&mut self) {
        self.keeper.rehearse()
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
        // The CPU clock (a syscall) before the window, the window on the vDSO clock.
        let cpu0 = thread_cpu_ns();
        let start = monotonic_ns();
        let d = match self.validator.check(s) {
            Ok(()) => {
                // A new source (the validator accepted a restarted sequence): what the
                // keeper learnt of the old one is void.
                let restarts = self.validator.counts().seq_restarts;
                if restarts != self.restarts_seen {
                    self.restarts_seen = restarts;
                    self.keeper.reset();
                    self.last_valid = None;
                }
                let obs = observation_from_state(s, self.units);
                let d = self.keeper.step(&obs);
                self.last_valid = Some(d.u);
                d
            }
            Err(cause) => Decision::hold(self.hold_command(s), Mode::Hold, cause),
        };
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
            core_ns: end.saturating_sub(start),
            core_cpu_ns,
            wait_start_ns,
            optimiser_iterations: d.evaluations,
            rejection: d.rejection,
            ..TimingSample::default()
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
    use crate::station::Observation;
    use shared::sample::{rejection, state_flags};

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
            flags: state_flags::VALID,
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

    /// Catches a core window that starts at the state's receipt instead of the core's own
    /// start (the receipt mark's reads and the CPU clock read would count as the core):
    /// a state received a second ago still has a core of microseconds.
    #[test]
    fn the_core_is_timed_from_its_own_start_not_from_the_receipt() {
        let mut k = Echo;
        let mut t = ControllerTick::new(&mut k, Units::new(160.93, 7.7175), None);
        let s = StateSample {
            seq: 1,
            flags: state_flags::VALID,
            ..StateSample::default()
        };
        let recv = monotonic_ns().saturating_sub(1_000_000_000);
        let (c, tm) = t.on_state(&s, recv, recv);
        assert_eq!(c.t_state_recv_ns, recv, "the receipt is still the state's");
        assert!(tm.core_ns < 500_000_000, "core {} ns", tm.core_ns);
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
                flags: state_flags::VALID,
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

    /// A keeper that counts the observations it was given and answers with a command
    /// derived from the step number, so that a held command is recognisable.
    struct Counter {
        steps: u64,
        last_x: f64,
        resets: u64,
    }
    impl StationKeeper for Counter {
        fn name(&self) -> &'static str {
            "counter"
        }
        fn step(&mut self, obs: &Observation) -> Decision {
            self.steps += 1;
            self.last_x = obs.y[0];
            Decision::hold([0.01 * self.steps as f64, 0.002], Mode::Auto, 0)
        }
        fn reset(&mut self) {
            self.resets += 1;
        }
    }

    fn state(seq: u64) -> StateSample {
        StateSample {
            seq,
            t_sim: seq as f64,
            x: 10.0 + 0.1 * seq as f64,
            u: 7.7,
            flags: state_flags::SOURCE_SIM | state_flags::VALID,
            ..StateSample::default()
        }
    }

    /// Catches a controller that keeps what it learnt of a plant after a new one took
    /// its place (its window, network and current estimate would describe another run):
    /// when the validator accepts a restarted sequence the keeper is reset, once, and
    /// steps on from the new source; good states in sequence never reset it.
    #[test]
    fn a_restarted_source_resets_the_keeper_once() {
        let mut k = Counter {
            steps: 0,
            last_x: 0.0,
            resets: 0,
        };
        {
            let mut t = ControllerTick::new(&mut k, Units::new(160.93, 7.7175), None);
            for seq in 0..30 {
                t.on_state(&state(seq), monotonic_ns(), 0);
            }
            // A new plant: seq 0, 1, 2, … again at its own start position.
            for seq in 0..10 {
                let mut s = state(seq);
                s.x = 500.0 + 0.1 * seq as f64;
                t.on_state(&s, monotonic_ns(), 0);
            }
            assert_eq!(t.rejections().seq_restarts, 1);
        }
        assert_eq!(k.resets, 1);
        assert!((k.last_x - (500.9 / 160.93)).abs() < 1e-9, "{}", k.last_x);
    }

    /// Every cause of rejection, one after another, between good states: catches a body
    /// that trains on a rejected state (the keeper would see it), that answers it with
    /// anything but the last valid command in Hold, that loses the cause on the way to
    /// the TimingSample, or that does not return to the keeper when good states return.
    #[test]
    fn rejected_states_hold_the_last_valid_command_and_good_ones_recover() {
        let mut k = Counter {
            steps: 0,
            last_x: 0.0,
            resets: 0,
        };
        let mut t = ControllerTick::new(&mut k, Units::new(160.93, 7.7175), None);
        let mut seq = 0;
        fn good(t: &mut ControllerTick<'_>, seq: &mut u64) -> CommandSample {
            let (c, tm) = t.on_state(&state(*seq), monotonic_ns(), 0);
            *seq += 1;
            assert_eq!((c.mode, tm.rejection), (Mode::Auto as u32, rejection::NONE));
            c
        }
        good(&mut t, &mut seq);
        let before = good(&mut t, &mut seq);
        let bad: [(u32, StateSample); 7] = [
            (
                rejection::NON_FINITE,
                StateSample {
                    x: f64::NAN,
                    ..state(seq)
                },
            ),
            (
                rejection::NON_FINITE,
                StateSample {
                    r: f64::INFINITY,
                    ..state(seq + 1)
                },
            ),
            (
                rejection::OUT_OF_RANGE,
                StateSample {
                    u: 100.0,
                    ..state(seq + 2)
                },
            ),
            (
                rejection::IMPLAUSIBLE_JUMP,
                StateSample {
                    y: 5_000.0,
                    ..state(seq + 3)
                },
            ),
            (rejection::OUT_OF_SEQUENCE, state(seq + 3)),
            (rejection::OUT_OF_SEQUENCE, state(1)),
            (
                rejection::STALE,
                StateSample {
                    flags: state_flags::VALID | state_flags::STALE,
                    ..state(seq + 4)
                },
            ),
        ];
        for (want, s) in bad {
            let (c, tm) = t.on_state(&s, monotonic_ns(), 0);
            assert_eq!(tm.rejection, want, "{s:?}");
            assert_eq!(c.mode, Mode::Hold as u32);
            assert_eq!((c.rudder, c.thrust), (before.rudder, before.thrust));
            assert_eq!(c.seq, s.seq, "the command answers the state it was given");
        }
        seq += 5;
        let after = good(&mut t, &mut seq);
        assert_ne!(after.rudder, before.rudder, "the keeper decides again");
        let r = *t.rejections();
        assert_eq!(
            (
                r.non_finite,
                r.out_of_range,
                r.implausible_jump,
                r.out_of_sequence,
                r.stale
            ),
            (2, 1, 1, 2, 1)
        );
        assert_eq!((r.accepted, r.rejected()), (3, 7));
        assert_eq!(k.steps, 3, "the keeper saw only the accepted states");
        assert!(k.last_x.is_finite());
    }

    /// Catches a body that holds a garbage command when the very first state is bad:
    /// with no valid command yet it holds the state's own in-force command if plausible,
    /// else zero, never NaN.
    #[test]
    fn a_bad_first_state_holds_a_plausible_command() {
        let mut k = Counter {
            steps: 0,
            last_x: 0.0,
            resets: 0,
        };
        let mut t = ControllerTick::new(&mut k, Units::new(160.93, 7.7175), None);
        let s = StateSample {
            rudder: f64::NAN,
            ..state(0)
        };
        let (c, tm) = t.on_state(&s, monotonic_ns(), 0);
        assert_eq!(
            (c.rudder, c.thrust, tm.rejection),
            (0.0, 0.0, rejection::NON_FINITE)
        );
        let s = StateSample {
            rudder: 0.2,
            thrust: 0.01,
            flags: state_flags::VALID | state_flags::DEGRADED,
            ..state(1)
        };
        let (c, tm) = t.on_state(&s, monotonic_ns(), 0);
        assert_eq!(
            (c.rudder, c.thrust, tm.rejection),
            (0.2, 0.01, rejection::DEGRADED)
        );
        assert_eq!(c.mode, Mode::Hold as u32);
    }
}
