//! The tick loop against a fake clock, a fake controller behind a fake port and a fake
//! source: every timing case is exact and nothing sleeps.

use std::cell::{Cell, RefCell};
use std::collections::BTreeMap;
use std::rc::Rc;

use shared::ipc::IpcError;
use shared::sample::{outcome, state_flags};
use shared::{CommandSample, StateSample, TickSample};

use super::*;
use crate::source::{SourceError, StateSource};

const P: u64 = 1_000_000;
const DEADLINE: u64 = 800_000;

/// Shared fake time.
#[derive(Default)]
struct World {
    now: Cell<u64>,
    /// Extra time a sleep takes when it is the sleep for this due time (a SIGSTOP).
    sleep_stall: RefCell<BTreeMap<u64, u64>>,
}

impl World {
    fn advance_to(&self, t: u64) {
        if t > self.now.get() {
            self.now.set(t);
        }
    }
}

struct FakeClock(Rc<World>);

impl Clock for FakeClock {
    fn now_ns(&self) -> u64 {
        self.0.now.get()
    }
    /// The fake clock only moves when slept on: a spin is a sleep to its end.
    fn sleep_then_spin_until(&self, t: u64, _spin_ns: u64) {
        self.sleep_until(t);
    }
    fn sleep_until(&self, t: u64) {
        self.0.advance_to(t);
        let stall = self.0.sleep_stall.borrow().get(&t).copied().unwrap_or(0);
        self.0.now.set(self.0.now.get() + stall);
    }
}

/// When the fake controller's answer to state `seq` arrives, counted from the state's
/// publication; `None`: it never answers. The rudder of the answer is `rudder_of(seq)`.
type Answer = Box<dyn Fn(u64) -> Option<u64>>;

fn rudder_of(seq: u64) -> f64 {
    seq as f64 * 1e-3
}

struct FakePort {
    world: Rc<World>,
    answer: Answer,
    /// Queue of (arrival time, command).
    queue: Vec<(u64, CommandSample)>,
    states: Vec<StateSample>,
    ticks: Vec<TickSample>,
    /// A coarse wait: ignores arrivals and oversleeps every timeout by this much.
    coarse_overshoot: Option<u64>,
}

impl FakePort {
    fn new(world: &Rc<World>, answer: Answer) -> Self {
        Self {
            world: world.clone(),
            answer,
            queue: Vec::new(),
            states: Vec::new(),
            ticks: Vec::new(),
            coarse_overshoot: None,
        }
    }
}

impl CommandPort for FakePort {
    fn publish_state(&mut self, s: &StateSample) -> Result<(), IpcError> {
        self.states.push(*s);
        if let Some(delay) = (self.answer)(s.seq) {
            let c = CommandSample {
                seq: s.seq,
                t_state_pub_ns: s.t_pub_ns,
                rudder: rudder_of(s.seq),
                thrust: 0.0,
                ..CommandSample::default()
            };
            self.queue.push((s.t_pub_ns + delay, c));
            self.queue.sort_by_key(|(t, _)| *t);
        }
        Ok(())
    }
    fn publish_tick(&mut self, t: &TickSample) {
        self.ticks.push(*t);
    }
    fn try_recv(&mut self) -> Option<CommandSample> {
        let now = self.world.now.get();
        match self.queue.first() {
            Some((t, _)) if *t <= now => Some(self.queue.remove(0).1),
            _ => None,
        }
    }
    fn wait(&mut self, timeout: u64) {
        let now = self.world.now.get();
        if let Some(o) = self.coarse_overshoot {
            self.world.advance_to(now + timeout + o);
            return;
        }
        let next = self.queue.first().map_or(u64::MAX, |(t, _)| *t);
        self.world.advance_to(next.min(now + timeout));
    }
}

/// A source whose state carries the command in force; `apply` costs 10 µs, or more
/// at the ticks listed in `apply_stall`.
struct FakeSource {
    world: Rc<World>,
    seq: u64,
    in_force: [f64; 2],
    applied: Vec<[f64; 2]>,
    apply_stall: BTreeMap<u64, u64>,
}

impl FakeSource {
    fn new(world: &Rc<World>) -> Self {
        Self {
            world: world.clone(),
            seq: 0,
            in_force: [0.0, 0.0],
            applied: Vec::new(),
            apply_stall: BTreeMap::new(),
        }
    }
}

impl StateSource for FakeSource {
    fn state(&mut self, seq: u64, _now: u64) -> Result<StateSample, SourceError> {
        self.seq = seq;
        Ok(StateSample {
            rudder: self.in_force[0],
            thrust: self.in_force[1],
            flags: state_flags::SOURCE_SIM | state_flags::VALID,
            ..StateSample::default()
        })
    }
    fn apply(&mut self, c: [f64; 2]) -> Result<[f64; 2], SourceError> {
        let cost = 10_000 + self.apply_stall.get(&self.seq).copied().unwrap_or(0);
        self.world.advance_to(self.world.now.get() + cost);
        self.in_force = c;
        self.applied.push(c);
        Ok(c)
    }
}

fn never_stop() -> bool {
    false
}

fn settings(steps: u64) -> TickSettings {
    TickSettings {
        pacing: Pacing::Period(P),
        deadline_fraction: 0.8,
        steps,
        safe_after: 3,
        safe_command: [0.25, -0.5],
        startup_timeout_ns: 1_000_000_000,
        busy_poll: false,
        pre_spin_ns: 0,
        progress: false,
        stop: never_stop,
    }
}

struct Run {
    sum: TickSummary,
    port: FakePort,
    source: FakeSource,
}

fn run_with(
    steps: u64,
    answer: Answer,
    setup: impl FnOnce(&Rc<World>, &mut FakePort, &mut FakeSource),
) -> Run {
    let world = Rc::new(World {
        now: Cell::new(5_000_000_000),
        ..World::default()
    });
    let mut port = FakePort::new(&world, answer);
    let mut source = FakeSource::new(&world);
    setup(&world, &mut port, &mut source);
    let clock = FakeClock(world.clone());
    let sum = run(&mut source, &clock, &mut port, &settings(steps)).expect("run");
    Run { sum, port, source }
}

/// The due time of tick 1 (t0 + P): the clock after tick 0's apply, plus one period.
fn t0(r: &Run) -> u64 {
    r.port.ticks[1].due_ns - P
}

/// Catches ticks that drift off the absolute grid, a deadline measured from anything
/// but the due time, and in-time commands not applied.
#[test]
fn on_time_ticks_follow_the_grid_and_apply_their_commands() {
    let r = run_with(20, Box::new(|_| Some(100_000)), |_, _, _| {});
    let t0 = t0(&r);
    assert_eq!(r.port.ticks.len(), 20);
    for (k, t) in r.port.ticks.iter().enumerate().skip(1) {
        let k = k as u64;
        assert_eq!((t.seq, t.period, t.skipped_before), (k, k, 0));
        assert_eq!(t.due_ns, t0 + k * P);
        assert_eq!(t.deadline_ns, t.due_ns + DEADLINE);
        assert_eq!(t.outcome, outcome::IN_TIME);
        assert_eq!(t.cmd_recv_ns, t.state_pub_ns + 100_000);
        assert_eq!(t.wait_end_ns, t.cmd_recv_ns);
        assert_eq!(t.rudder, rudder_of(k));
    }
    assert_eq!(r.sum.misses, 0);
    assert_eq!(r.sum.ticks, 20);
    // The final state: seq = steps, flagged.
    let last = r.port.states.last().unwrap();
    assert_eq!(last.seq, 20);
    assert!(last.flags & state_flags::FINAL != 0);
}

/// A stall of 50 periods while the plant sleeps (SIGSTOP): the stalled tick keeps its
/// period and its original due time (lateness 50 P), misses, and the next tick runs in
/// the first period whose deadline is not in the past (period 60: due 10 µs ago,
/// deadline ahead), with the 49 periods in between recorded as skipped; the stalled
/// tick's command, received during tick 11's wait, is recorded there as a late receipt
/// for seq 10. Catches contiguous periods, lateness measured from a re-based due time,
/// a burst of catch-up ticks, a skip of a period that could still be met, a late
/// receipt not recorded, and the stale command being applied.
#[test]
fn a_stall_while_sleeping_skips_the_lost_periods_and_keeps_the_original_due() {
    // The fake is deterministic: find t0 from an unstalled run, then rerun with the
    // sleep for tick 10's due time stalled by 50 periods.
    let r = run_with(30, Box::new(|_| Some(100_000)), |_, _, _| {});
    let due10 = t0(&r) + 10 * P;
    let r = run_with(30, Box::new(|_| Some(100_000)), |w, _, _| {
        w.sleep_stall.borrow_mut().insert(due10, 50 * P);
    });
    let t10 = r.port.ticks[10];
    assert_eq!((t10.seq, t10.period, t10.skipped_before), (10, 10, 0));
    assert_eq!(t10.due_ns, due10);
    assert_eq!(
        t10.wake_ns - t10.due_ns,
        50 * P,
        "lateness from the original due"
    );
    assert_eq!(
        r.port
            .states
            .iter()
            .find(|s| s.seq == 10)
            .unwrap()
            .wake_late_ns,
        50 * P
    );
    assert_ne!(t10.outcome, outcome::IN_TIME);
    assert_eq!(t10.cmd_recv_ns, 0);
    let t11 = r.port.ticks[11];
    assert_eq!(t11.seq, 11);
    assert_eq!(t11.period, 60, "first deadline in the future");
    assert_eq!(t11.skipped_before, 49);
    assert_eq!(t11.due_ns, t0(&r) + 60 * P);
    assert!(t11.wake_ns > t11.due_ns, "run at once, late");
    assert!(t11.wake_ns - t11.due_ns < P, "no catch-up burst");
    assert_eq!(t11.outcome, outcome::IN_TIME);
    assert_eq!(t11.late_dropped, 1, "tick 10's command arrived late");
    let s10 = r.port.states.iter().find(|s| s.seq == 10).unwrap();
    assert_eq!(
        (t11.late_seq, t11.late_recv_ns),
        (10, s10.t_pub_ns + 100_000),
        "the late receipt, matched to its tick"
    );
    assert_eq!(t11.rudder, rudder_of(11));
    assert!(r
        .port
        .ticks
        .iter()
        .all(|t| t.seq == 10 || t.rudder != rudder_of(10)));
    assert_eq!(r.sum.skipped_periods, 49);
    assert_eq!(r.sum.misses, 1);
    // After the stall the schedule is back on the grid.
    assert_eq!(r.port.ticks[12].period, 61);
}

/// A stall between ticks (the source's step takes 30 periods): the next tick is not run
/// late but skipped forward, and the skipped periods are recorded. Catches skipping
/// computed from the wrong time and a run that "catches up".
#[test]
fn an_overrun_between_ticks_skips_forward_without_a_burst() {
    let r = run_with(30, Box::new(|_| Some(100_000)), |_, _, s| {
        s.apply_stall.insert(20, 30 * P);
    });
    let t21 = r.port.ticks[21];
    // Tick 20 started at t0 + 20 P and its apply ended 30 P + 110 µs later: period 50
    // (due 110 µs ago, deadline 690 µs ahead) is the first that can still be met.
    assert_eq!((t21.seq, t21.period, t21.skipped_before), (21, 50, 29));
    assert_eq!(t21.wake_ns - t21.due_ns, 110_000);
    assert_eq!(t21.outcome, outcome::IN_TIME);
    assert_eq!(r.sum.skipped_periods, 29);
    assert_eq!(r.sum.misses, 0);
}

/// The strict check: a command received exactly at the deadline is in time, one
/// received 1 ns after it is a miss, counted late and not applied. Catches `<` for `≤`,
/// and a check that ignores the receive time.
#[test]
fn the_deadline_is_inclusive_and_strict() {
    let r = run_with(
        10,
        Box::new(|seq| match seq {
            3 => Some(DEADLINE),
            4 => Some(DEADLINE + 1),
            _ => Some(100_000),
        }),
        |_, _, _| {},
    );
    // The state is published at the due time in the fake, so delay = deadline offset.
    let t3 = r.port.ticks[3];
    assert_eq!(t3.outcome, outcome::IN_TIME);
    assert_eq!(t3.cmd_recv_ns, t3.deadline_ns);
    let t4 = r.port.ticks[4];
    assert_eq!(t4.outcome, outcome::MISSED_HOLD);
    assert_eq!(
        t4.cmd_recv_ns,
        t4.deadline_ns + 1,
        "a late receipt is recorded"
    );
    assert_eq!(t4.late_dropped, 1);
    assert_eq!(t4.rudder, rudder_of(3), "held");
    assert_eq!(t4.wait_end_ns, t4.deadline_ns + 1);
}

/// A coarse event wait (it oversleeps by 2 ms, as the socket timeout did): the command
/// arrives well in time but the plant only takes it from the queue after the deadline,
/// so it is a miss — never "in time" because it was already queued. Catches a check that
/// drains the queue before looking at the clock.
#[test]
fn a_command_taken_after_the_deadline_is_a_miss_even_if_it_was_queued() {
    let r = run_with(8, Box::new(|_| Some(100_000)), |_, p, _| {
        p.coarse_overshoot = Some(2 * P);
    });
    for t in &r.port.ticks[1..] {
        assert_ne!(t.outcome, outcome::IN_TIME, "seq {}", t.seq);
        assert!(
            t.cmd_recv_ns > t.deadline_ns,
            "the late receipt is recorded"
        );
        assert!(t.wait_end_ns > t.deadline_ns);
        assert!(t.late_dropped >= 1);
    }
    assert_eq!(r.sum.misses, 7);
}

/// A command computed late (after the deadline, before the next tick) is counted as
/// late by the next tick and never applied. Catches a late command applied to a later
/// tick (the classic off-by-one of a queue without sequence checks).
#[test]
fn late_commands_are_counted_and_dropped_never_applied_later() {
    let r = run_with(
        12,
        Box::new(|seq| {
            if seq == 5 {
                Some(900_000)
            } else {
                Some(100_000)
            }
        }),
        |_, _, _| {},
    );
    let t5 = r.port.ticks[5];
    assert_eq!(t5.outcome, outcome::MISSED_HOLD);
    assert_eq!(t5.rudder, rudder_of(4));
    assert_eq!(t5.cmd_recv_ns, 0, "not received during its own wait");
    let t6 = r.port.ticks[6];
    assert_eq!(t6.outcome, outcome::IN_TIME);
    assert_eq!(t6.late_dropped, 1);
    // It arrived 900 µs after state 5, between the waits: it is drained, and stamped,
    // during tick 6's wait.
    assert_eq!(t6.late_seq, 5, "tick 5's command, matched to tick 5");
    assert!(
        t6.late_recv_ns >= t5.state_pub_ns + 900_000
            && t6.late_recv_ns >= t6.state_pub_ns
            && t6.late_recv_ns <= t6.wait_end_ns,
        "received in tick 6's wait: {t5:?} {t6:?}"
    );
    assert_eq!(t6.rudder, rudder_of(6));
    assert!(!r.source.applied.contains(&[rudder_of(5), 0.0]));
    assert_eq!(r.sum.late_dropped, 1);
}

/// An overrun of 1.2 periods between ticks: the next period's due time has passed but
/// its deadline has not, so it runs at once, late, and is met — nothing is skipped.
/// Catches a skip decided from the due time (the old policy skipped it).
#[test]
fn a_late_period_whose_deadline_can_be_met_is_run_not_skipped() {
    let r = run_with(30, Box::new(|_| Some(100_000)), |_, _, s| {
        s.apply_stall.insert(20, 6 * P / 5);
    });
    let t21 = r.port.ticks[21];
    assert_eq!((t21.seq, t21.period, t21.skipped_before), (21, 21, 0));
    // Tick 20's state at due, receipt +100 µs, apply 10 µs + 1200 µs: period 21 is due
    // 310 µs before the decision, its deadline 490 µs after.
    assert_eq!(t21.wake_ns - t21.due_ns, 310_000);
    assert_eq!(t21.outcome, outcome::IN_TIME);
    assert_eq!(r.sum.skipped_periods, 0);
    assert_eq!(r.sum.misses, 0);
}

/// The controller falls silent for ticks 10–17 with `safe_after = 3`: ticks 10 and 11
/// hold the last command, 12–17 apply the safe command, and tick 18's command (in time)
/// ends it. Catches an off-by-one in the safe threshold, a safe command that sticks
/// after recovery, and wrong state flags.
#[test]
fn misses_hold_then_go_safe_and_a_good_command_recovers() {
    let r = run_with(
        22,
        Box::new(|seq| {
            if (10..=17).contains(&seq) {
                None
            } else {
                Some(100_000)
            }
        }),
        |_, _, _| {},
    );
    let oc = |k: usize| r.port.ticks[k].outcome;
    assert_eq!(oc(9), outcome::IN_TIME);
    assert_eq!(
        (oc(10), oc(11)),
        (outcome::MISSED_HOLD, outcome::MISSED_HOLD)
    );
    assert_eq!(r.port.ticks[10].rudder, rudder_of(9));
    assert_eq!(r.port.ticks[11].rudder, rudder_of(9));
    for k in 12..=17 {
        assert_eq!(oc(k), outcome::MISSED_SAFE, "tick {k}");
        assert_eq!(
            [r.port.ticks[k].rudder, r.port.ticks[k].thrust],
            [0.25, -0.5]
        );
    }
    assert_eq!(oc(18), outcome::IN_TIME);
    assert_eq!(r.port.ticks[18].rudder, rudder_of(18));
    let state = |k: u64| *r.port.states.iter().rev().find(|s| s.seq == k).unwrap();
    assert_eq!(state(12).consecutive_misses, 2);
    assert_eq!(state(12).flags & state_flags::SAFE_MODE, 0);
    assert_eq!(state(13).consecutive_misses, 3);
    assert!(state(13).flags & state_flags::SAFE_MODE != 0);
    assert_eq!(state(13).flags & state_flags::LAST_COMMAND_IN_TIME, 0);
    let s19 = state(19);
    assert_eq!(s19.consecutive_misses, 0);
    assert_eq!(s19.flags & state_flags::SAFE_MODE, 0);
    assert!(s19.flags & state_flags::LAST_COMMAND_IN_TIME != 0);
    assert_eq!((r.sum.misses, r.sum.safe_ticks), (8, 6));
}

/// Tick 0 republishes its state every 100 ms until answered, and the schedule starts
/// only after it. Catches a run that starts without a controller.
#[test]
fn tick_zero_is_a_handshake_and_the_schedule_starts_after_it() {
    let r = run_with(
        300,
        Box::new(|seq| {
            if seq == 0 {
                Some(250_000_000)
            } else {
                Some(100_000)
            }
        }),
        |_, _, _| {},
    );
    let zeros = r.port.states.iter().filter(|s| s.seq == 0).count();
    assert!(zeros >= 3, "state 0 published {zeros} times");
    let t0 = r.port.ticks[0];
    assert_eq!((t0.due_ns, t0.period, t0.outcome), (0, 0, outcome::IN_TIME));
    assert!(r.port.ticks[1].due_ns > t0.cmd_recv_ns);
    assert_eq!(r.port.ticks[1].period, 1);
    // The answers to the two republished copies arrive 100 and 200 ms later, during
    // later ticks, and are dropped as late.
    assert_eq!(r.sum.late_dropped, 2);
}

/// A stop signal while tick 0 waits for a controller: the run ends at once with its own
/// error. Catches a SIGTERM during the start-up wait reported as "no controller answered
/// within the startup timeout" (the timeout had not passed).
#[test]
fn a_stop_during_the_handshake_is_not_a_missing_controller() {
    use std::sync::atomic::{AtomicBool, Ordering};
    // Set once the plant has published tick 0 and waits for an answer.
    static STOP: AtomicBool = AtomicBool::new(false);
    fn always_stop() -> bool {
        STOP.load(Ordering::SeqCst)
    }
    let world = Rc::new(World::default());
    world.now.set(1);
    let mut port = FakePort::new(
        &world,
        Box::new(|_| {
            STOP.store(true, Ordering::SeqCst);
            None
        }),
    );
    let mut source = FakeSource::new(&world);
    let e = run(
        &mut source,
        &FakeClock(world.clone()),
        &mut port,
        &TickSettings {
            stop: always_stop,
            ..settings(5)
        },
    );
    assert!(matches!(e, Err(TickError::StoppedBeforeStart)), "{e:?}");
    assert!(
        world.now.get() < 1_000_000_000,
        "waited out the start-up timeout"
    );
    assert!(port.ticks.is_empty());
}

/// No controller at all: the run fails after the startup timeout. Catches a plant that
/// runs open-loop without a controller.
#[test]
fn no_controller_fails_the_handshake() {
    let world = Rc::new(World::default());
    world.now.set(1);
    let mut port = FakePort::new(&world, Box::new(|_| None));
    let mut source = FakeSource::new(&world);
    let e = run(
        &mut source,
        &FakeClock(world.clone()),
        &mut port,
        &settings(5),
    );
    assert!(matches!(e, Err(TickError::NoController)), "{e:?}");
    assert!(port.ticks.is_empty());
}

/// The final state and the supervisor's flags, in order: `STEPS_COMPLETE` before the
/// publish, `FINAL_PUBLISHED` only after it (the order bug set it before). Catches the
/// flag set before the state is out (a support process told the run ended normally
/// while the final state could still fail to publish) and `STEPS_COMPLETE` set for a
/// run cut short.
#[test]
fn final_published_is_set_only_after_the_final_state_is_out() {
    let world = Rc::new(World::default());
    let events: Rc<RefCell<Vec<String>>> = Rc::default();
    struct OrderPort(Rc<RefCell<Vec<String>>>);
    impl CommandPort for OrderPort {
        fn publish_state(&mut self, s: &StateSample) -> Result<(), IpcError> {
            self.0.borrow_mut().push(format!("publish {}", s.seq));
            Ok(())
        }
        fn publish_tick(&mut self, _: &TickSample) {}
        fn try_recv(&mut self) -> Option<CommandSample> {
            None
        }
        fn wait(&mut self, _: u64) {}
    }
    let clock = FakeClock(world.clone());
    for complete in [true, false] {
        events.borrow_mut().clear();
        let mut port = OrderPort(events.clone());
        let mut sample = StateSample {
            seq: 7,
            ..StateSample::default()
        };
        let ev = events.clone();
        let mut flag = move |f: u64| ev.borrow_mut().push(format!("flag {f}"));
        publish_final(&clock, &mut port, &mut sample, complete, &mut flag).expect("publish");
        let want: Vec<String> = if complete {
            vec![
                format!("flag {}", shared::heartbeat::STEPS_COMPLETE),
                "publish 7".into(),
                format!("flag {}", shared::heartbeat::FINAL_PUBLISHED),
            ]
        } else {
            vec![
                "publish 7".into(),
                format!("flag {}", shared::heartbeat::FINAL_PUBLISHED),
            ]
        };
        assert_eq!(*events.borrow(), want);
    }
}
