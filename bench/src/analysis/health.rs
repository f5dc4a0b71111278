//! The log's own health: what the logger lost, what is bad, what the controller left
//! unanswered — kept apart, so a stalled logger never reads as a skipping controller.
//!
//! * Plant topics (`state`, `tick`): every seq is published, so a seq gap or a `Dropped`
//!   record is exactly a logger loss.
//! * Controller topics (`command`, `timing`): a gap is either a state the controller did
//!   not answer or a sample the logger lost. A seq in a gap whose tick is in the log and
//!   shows no command was published is *unanswered*; every other seq in a gap (its tick
//!   was lost too, or its tick received the command) is a logger loss.
//!
//! * A controller that ended abnormally (killed, crashed, killed hung) between
//!   publishing a command and its timing record never published that record: the
//!   timing of the last command before each such end, when absent, is *cut*, counted
//!   apart (`timings_cut`), not as a logger loss.
//!
//! * The head: seqs below a topic's first logged one (every topic starts at the plant's
//!   tick 0) count as above, so a logger started after the plant reports what it missed.
//!
//! Ranges are counted by arithmetic (binary search over the unanswered seqs), never
//! walked, so a corrupted seq cannot make this slow.

use serde::Serialize;

use shared::sample::CommandSample;

use crate::recorder::{LogTopic, RunLog};

/// Samples lost by the logger, per topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[allow(missing_docs)]
pub struct LoggerLost {
    pub state: u64,
    pub command: u64,
    pub timing: u64,
    pub tick: u64,
}

/// The log's health. JSON `log.*`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct LogHealth {
    /// Records read (trailer excluded).
    pub records: u64,
    /// Plant samples (state and tick) the logger lost: seq gaps plus known drops.
    pub dropped: u64,
    /// Seq gap records (all topics).
    pub seq_gaps: u64,
    /// Logged ticks no command answered (the controller skipped the state or was
    /// absent). Never includes ticks the logger lost.
    pub unanswered: u64,
    /// Samples the logger lost, per topic (module doc).
    pub logger_lost: LoggerLost,
    /// Records left out: damaged in the file (failed their CRC-32 check, see
    /// `recorder::reader`), or a timestamp lies outside the run's span or a required
    /// field is unset (see `analysis::span`).
    pub bad_records: u64,
    /// Timing records left out of the histograms for want of any timestamp.
    pub untimed_timings: u64,
    /// Timing records a controller never published: it ended abnormally between its
    /// last command and that command's timing record (module doc).
    pub timings_cut: u64,
    /// The log was cut short or not closed (a killed logger).
    pub truncated: bool,
}

/// Seqs in `from..=to` not in the sorted `skip`.
fn gap_minus(from: u64, to: u64, skip: &[u64]) -> u64 {
    let len = to.saturating_sub(from).saturating_add(1);
    let lo = skip.partition_point(|&s| s < from);
    let hi = skip.partition_point(|&s| s <= to);
    len.saturating_sub((hi - lo) as u64)
}

/// The seqs (sorted) of the timing records cut by a controller's abnormal end at each of
/// `ends` (CLOCK_MONOTONIC ns): per end, the last command published at or before it,
/// when `has_timing` says its timing record is absent.
pub fn cut_timings(
    commands: &[&CommandSample],
    ends: &[u64],
    has_timing: impl Fn(u64) -> bool,
) -> Vec<u64> {
    // Sorted once, then one binary search per end: a corrupted record of many ends
    // cannot make this slow.
    let mut by_time: Vec<(u64, u64)> = commands
        .iter()
        .filter(|c| c.t_cmd_pub_ns != 0)
        .map(|c| (c.t_cmd_pub_ns, c.seq))
        .collect();
    by_time.sort_unstable();
    let mut cut: Vec<u64> = ends
        .iter()
        .filter_map(|&end| {
            let i = by_time.partition_point(|&(t, _)| t <= end);
            i.checked_sub(1).map(|i| by_time[i].1)
        })
        .filter(|&seq| !has_timing(seq))
        .collect();
    cut.sort_unstable();
    cut.dedup();
    cut
}

/// The health of `log`; `unanswered` are the sorted seqs of logged ticks no command
/// answered, `cut` the sorted seqs of timing records a dying controller never published
/// ([`cut_timings`]).
pub fn of(
    log: &RunLog,
    unanswered: &[u64],
    cut: &[u64],
    bad_records: u64,
    untimed_timings: u64,
) -> LogHealth {
    let mut lost = LoggerLost::default();
    // A timing record is not the logger's loss if its state went unanswered or the
    // controller died before publishing it.
    let mut timing_skip: Vec<u64> = unanswered.iter().chain(cut).copied().collect();
    timing_skip.sort_unstable();
    timing_skip.dedup();
    for &(topic, from, to) in &log.gaps {
        let n = match topic {
            LogTopic::State | LogTopic::Tick => to.saturating_sub(from).saturating_add(1),
            LogTopic::Command => gap_minus(from, to, unanswered),
            LogTopic::Timing => gap_minus(from, to, &timing_skip),
        };
        add(&mut lost, topic, n);
    }
    for &(topic, count) in &log.dropped {
        add(&mut lost, topic, count);
    }
    // The head: every topic starts at seq 0 (the plant's tick 0), so seqs below the first
    // logged one were lost too (a logger that subscribed after the plant had started).
    let heads = [
        (LogTopic::State, log.states.iter().map(|s| s.seq).min()),
        (LogTopic::Tick, log.ticks.iter().map(|s| s.seq).min()),
        (LogTopic::Command, log.commands.iter().map(|s| s.seq).min()),
        (LogTopic::Timing, log.timings.iter().map(|s| s.seq).min()),
    ];
    for (topic, first) in heads {
        if let Some(first) = first.filter(|&f| f > 0) {
            let n = match topic {
                LogTopic::State | LogTopic::Tick => first,
                LogTopic::Command => gap_minus(0, first - 1, unanswered),
                LogTopic::Timing => gap_minus(0, first - 1, &timing_skip),
            };
            add(&mut lost, topic, n);
        }
    }
    LogHealth {
        records: log.records,
        dropped: lost.state.saturating_add(lost.tick),
        seq_gaps: log.end.map_or(log.gaps.len() as u64, |e| e.seq_gaps),
        unanswered: unanswered.len() as u64,
        logger_lost: lost,
        bad_records,
        untimed_timings,
        timings_cut: cut.len() as u64,
        truncated: log.truncated,
    }
}

fn add(lost: &mut LoggerLost, topic: LogTopic, n: u64) {
    let slot = match topic {
        LogTopic::State => &mut lost.state,
        LogTopic::Command => &mut lost.command,
        LogTopic::Timing => &mut lost.timing,
        LogTopic::Tick => &mut lost.tick,
    };
    *slot = slot.saturating_add(n);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a logger that started after the plant reporting its log "complete": the
    /// first 3 samples of every topic are missing from an otherwise clean 20-tick log, and
    /// each topic counts 3 lost by the logger (none unanswered).
    #[test]
    fn samples_before_the_first_logged_are_lost_by_the_logger() {
        use crate::analysis::fixture::run_n;
        let mut log = run_n(20, |k| k);
        log.states.retain(|s| s.seq >= 3);
        log.ticks.retain(|s| s.seq >= 3);
        log.commands.retain(|s| s.seq >= 3);
        log.timings.retain(|s| s.seq >= 3);
        let a = crate::analysis::analyse_run(&log, &[], &crate::analysis::Settings::default());
        let l = a.health.logger_lost;
        assert_eq!(
            (l.state, l.tick, l.command, l.timing),
            (3, 3, 3, 3),
            "{:?}",
            a.health
        );
        assert_eq!(a.health.unanswered, 0);
        // A clean log loses nothing.
        let clean = run_n(20, |k| k);
        let a = crate::analysis::analyse_run(&clean, &[], &crate::analysis::Settings::default());
        assert_eq!(a.health.logger_lost, LoggerLost::default());
    }

    /// Catches a controller killed between its command and its timing record (seen in a
    /// suite run: SIGSTOP landed there, the watchdog then killed it) counted as a timing
    /// record the logger lost: the recorded shape — command 5 logged, its timing absent,
    /// ticks 6–9 unanswered, the crash after command 5 — counts the record cut, not
    /// lost; the same log without the crash counts it lost, and a crash after a
    /// complete command and timing cuts nothing.
    #[test]
    fn a_timing_record_a_killed_controller_never_published_is_cut_not_lost() {
        use crate::analysis::fixture::{cmd, run_n, unanswered};
        use crate::recorder::events::{EventKind, SupervisorEvent};
        let mut log = run_n(20, |k| k);
        for k in 6..=9 {
            unanswered(&mut log, k);
        }
        log.timings.retain(|t| t.seq != 5);
        log.gaps = vec![(LogTopic::Command, 6, 9), (LogTopic::Timing, 5, 9)];
        let crash = |t_ns| SupervisorEvent {
            t_ns,
            role: "controller".into(),
            event: EventKind::Crashed,
            attempt: 0,
            pid: None,
            exit: Some("signal 9 (SIGKILL)".into()),
            backoff_ms: None,
            stalled_ms: None,
        };
        let settings = crate::analysis::Settings::default();
        let after_5 = cmd(&mut log, 5).t_cmd_pub_ns + 1_000;
        let a = crate::analysis::analyse_run(&log, &[crash(after_5)], &settings);
        assert_eq!(
            a.health.logger_lost,
            LoggerLost::default(),
            "{:?}",
            a.health
        );
        assert_eq!((a.health.timings_cut, a.health.unanswered), (1, 4));
        // No crash on record: the missing record is the logger's loss.
        let a = crate::analysis::analyse_run(&log, &[], &settings);
        assert_eq!((a.health.logger_lost.timing, a.health.timings_cut), (1, 0));
        // A crash after command 4 (whose timing is logged) cuts nothing; record 5 is lost.
        let after_4 = cmd(&mut log, 4).t_cmd_pub_ns + 1_000;
        let a = crate::analysis::analyse_run(&log, &[crash(after_4)], &settings);
        assert_eq!((a.health.logger_lost.timing, a.health.timings_cut), (1, 0));
    }

    /// Catches a range count that walks the range or miscounts its ends.
    #[test]
    fn gap_counts_exclude_unanswered_seqs_by_arithmetic() {
        assert_eq!(gap_minus(4, 6, &[]), 3);
        assert_eq!(gap_minus(4, 6, &[1, 4, 6, 9]), 1);
        assert_eq!(gap_minus(0, u64::MAX - 1, &[5]), u64::MAX - 1);
    }
}
