//! A synthetic run for the analysis and report tests: 10 ticks at 1 kHz with a clean
//! timeline, and helpers that bend one tick's timeline.

use shared::sample::outcome;

use super::misses::in_time;
use crate::recorder::RunLog;
use shared::{CommandSample, StateSample, TickSample, TimingSample};

/// Period: 1 kHz.
pub const P: u64 = 1_000_000;
/// Deadline offset: due + 0.8·P.
pub const D: u64 = 800_000;
/// Start of the schedule (ns).
pub const T0: u64 = 10_000_000_000;
/// Ticks in the run.
pub const N: u64 = 10;

/// [`run_n`] with `N` ticks.
pub fn run_with(period: impl Fn(u64) -> u64) -> RunLog {
    run_n(N, period)
}

/// A clean run of `n` ticks, tick k ≥ 1 in period `period(k)`: wake 10 µs after due,
/// publish at 15 µs, the controller (waiting since its previous command) receives at
/// +5 µs, computes 40 µs (38 µs CPU), publishes 45 µs after receipt, the plant
/// receives 5 µs later, every command in auto mode. Tick 0 is the handshake (no due
/// time, 10 s deadline).
pub fn run_n(n: u64, period: impl Fn(u64) -> u64) -> RunLog {
    let mut log = RunLog::default();
    let h = &mut log.header;
    h.mode = "rate".into();
    h.period_ns = P;
    h.deadline_ns = D;
    h.steps_planned = n;
    let mut prev_cmd_pub = T0 - 5 * P;
    for k in 0..n {
        let p = if k == 0 { 0 } else { period(k) };
        let due = if k == 0 { 0 } else { T0 + p * P };
        let wake = if k == 0 { T0 - P / 2 } else { due + 10_000 };
        let state_pub = wake + 5_000;
        let deadline = if k == 0 {
            state_pub + 10_000_000_000
        } else {
            due + D
        };
        let recv = state_pub + 5_000;
        let cmd_pub = recv + 45_000;
        log.states.push(StateSample {
            seq: k,
            t_pub_ns: state_pub,
            ..Default::default()
        });
        log.commands.push(CommandSample {
            seq: k,
            t_state_pub_ns: state_pub,
            t_state_recv_ns: recv,
            t_cmd_pub_ns: cmd_pub,
            mode: shared::sample::Mode::Auto as u32,
            ..Default::default()
        });
        log.timings.push(TimingSample {
            seq: k,
            core_ns: 40_000,
            core_cpu_ns: 38_000,
            wait_start_ns: prev_cmd_pub + 1_000,
            ..Default::default()
        });
        log.ticks.push(TickSample {
            seq: k,
            due_ns: due,
            wake_ns: wake,
            state_pub_ns: state_pub,
            deadline_ns: deadline,
            cmd_recv_ns: cmd_pub + 5_000,
            wait_end_ns: cmd_pub + 5_000,
            period: p,
            ..Default::default()
        });
        prev_cmd_pub = cmd_pub;
    }
    log
}

pub fn tick(log: &mut RunLog, k: u64) -> &mut TickSample {
    log.ticks.iter_mut().find(|t| t.seq == k).unwrap()
}
pub fn cmd(log: &mut RunLog, k: u64) -> &mut CommandSample {
    log.commands.iter_mut().find(|c| c.seq == k).unwrap()
}
pub fn timing(log: &mut RunLog, k: u64) -> &mut TimingSample {
    log.timings.iter_mut().find(|t| t.seq == k).unwrap()
}
/// Step k's core: `(cpu, wall)` ns and its preemption evidence `(run-queue delay ns,
/// involuntary switches, evidence bits)`.
pub fn core_of(
    log: &mut RunLog,
    k: u64,
    (cpu, wall): (u64, u64),
    (rq, invol, bits): (u64, u32, u32),
) {
    let t = timing(log, k);
    (t.core_cpu_ns, t.core_ns) = (cpu, wall);
    (t.core_run_delay_ns, t.core_invol_switches, t.evidence) = (rq, invol, bits);
}
/// The controller published nothing for `k`: the plant waited in vain until 10 µs
/// after the deadline.
pub fn unanswered(log: &mut RunLog, k: u64) {
    log.commands.retain(|c| c.seq != k);
    log.timings.retain(|t| t.seq != k);
    not_received(log, k);
}
/// The plant stopped waiting 10 µs after the deadline without the command.
pub fn not_received(log: &mut RunLog, k: u64) {
    let t = tick(log, k);
    t.cmd_recv_ns = 0;
    t.wait_end_ns = t.deadline_ns + 10_000;
}
/// Moves tick k's command publication and the plant's receipt 5 µs later: in its own
/// wait if by the deadline, else (as the plant records it) late, in tick k + 1's wait —
/// drained when that wait begins, or at its arrival if later.
pub fn publish_at(log: &mut RunLog, k: u64, at: u64) {
    cmd(log, k).t_cmd_pub_ns = at;
    let t = tick(log, k);
    if at + 5_000 <= t.deadline_ns {
        t.cmd_recv_ns = at + 5_000;
        t.wait_end_ns = at + 5_000;
    } else {
        not_received(log, k);
        late_receipt(log, k, at + 5_000);
    }
}
/// Tick k's command arrives at `at`, after its deadline: the plant records it in tick
/// k + 1's wait (drained when that wait begins, or at its arrival if later).
pub fn late_receipt(log: &mut RunLog, k: u64, at: u64) {
    if let Some(n) = log.ticks.iter_mut().find(|t| t.seq == k + 1) {
        let t = at.max(n.state_pub_ns + 1_000);
        if t <= n.wait_end_ns {
            (n.late_seq, n.late_recv_ns) = (k, t);
            n.late_dropped += 1;
        }
    }
}

/// Sets each tick's recorded outcome from the strict check (the plant agrees), leaving
/// outcomes a test set to a miss alone.
pub fn plant_outcomes(log: &mut RunLog) {
    for t in &mut log.ticks {
        if t.outcome == outcome::IN_TIME && !in_time(t) {
            t.outcome = outcome::MISSED_HOLD;
        }
    }
}
