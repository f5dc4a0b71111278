//! The latency histograms of a run, in total and per one-second interval, built in one
//! pass over the records.
//!
//! HDR histograms (1 ns … 60 s, 3 significant digits, values in ns; larger values
//! saturate):
//!
//! | name | value | timestamp (its interval) |
//! |---|---|---|
//! | `train`, `predict`, `optimise`, `core` | the `TimingSample` of each controller step | the step's start: its command's `t_state_recv_ns`, else its `wait_start_ns`, else its tick's `state_pub_ns` |
//! | `state_to_command` | `t_cmd_pub_ns − t_state_pub_ns` of each command | `t_cmd_pub_ns` |
//! | `command_to_plant` | `cmd_recv_ns − t_cmd_pub_ns`, ticks that received their command (late ones too) | `cmd_recv_ns` |
//! | `wake_lateness` | `wake_ns − due_ns` (timed modes), each tick from its own due time: a stall is counted once, as the lateness of the tick it stalled and the periods skipped after it, never again as lateness of the tick after the skip | `wake_ns` |
//! | `wait_overshoot` | `wait_end_ns − deadline_ns` of missed ticks that waited (state published by the deadline): how long past its deadline the plant's wait for the command lasted; a tick that woke after its deadline never waited | `wait_end_ns` |
//!
//! Each sample lands in exactly one interval, by its own timestamp: interval `i` holds
//! `[origin + i·1 s, origin + (i+1)·1 s)`, the origin being the first tick's wake-up
//! (`i` may be negative for controller samples before it). Only intervals that hold
//! samples exist, so the cost is O(samples) whatever the timestamps. The totals and
//! the intervals hold the same samples, so the interval log's per-tag counts equal
//! the report's counts.

use std::collections::BTreeMap;

use hdrhistogram::Histogram;
use serde::Serialize;

use super::Join;
use shared::{CommandSample, TickSample, TimingSample};

/// Histogram names, in print order.
pub const LATENCY_NAMES: [&str; 8] = [
    "train",
    "predict",
    "optimise",
    "core",
    "state_to_command",
    "command_to_plant",
    "wake_lateness",
    "wait_overshoot",
];
/// Largest value a histogram holds (ns); larger values saturate.
pub const HIST_MAX_NS: u64 = 60_000_000_000;
/// Significant digits of the histograms.
pub const HIST_SIGFIG: u8 = 3;
/// Width of an interval of the interval log (ns).
pub const INTERVAL_NS: u64 = 1_000_000_000;

const VALUE_BITS: u32 = 48;
const VALUE_MASK: u64 = (1 << VALUE_BITS) - 1;

/// A new empty histogram with the report's bounds.
pub fn new_hist() -> Histogram<u64> {
    // Constant bounds within the crate's limits: this cannot fail for any input.
    Histogram::new_with_bounds(1, HIST_MAX_NS, HIST_SIGFIG).expect("valid constant bounds")
}

/// Summary figures of one histogram (ns); the quantiles and mean are `null` when empty.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LatencyStats {
    /// Median.
    pub p50: Option<u64>,
    /// 90th percentile.
    pub p90: Option<u64>,
    /// 99th percentile.
    pub p99: Option<u64>,
    /// 99.9th percentile.
    pub p999: Option<u64>,
    /// Largest value.
    pub max: Option<u64>,
    /// Mean.
    pub mean: Option<f64>,
    /// Values recorded.
    pub count: u64,
}

impl LatencyStats {
    /// The figures of `h`.
    pub fn of(h: &Histogram<u64>) -> Self {
        let some = |v| (!h.is_empty()).then_some(v);
        Self {
            p50: some(h.value_at_quantile(0.5)),
            p90: some(h.value_at_quantile(0.9)),
            p99: some(h.value_at_quantile(0.99)),
            p999: some(h.value_at_quantile(0.999)),
            max: some(h.max()),
            mean: (!h.is_empty()).then(|| h.mean()),
            count: h.len(),
        }
    }
}

/// The samples of each interval, packed as `tag << 48 | value` (values saturated at
/// [`HIST_MAX_NS`] < 2⁴⁸).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Intervals {
    /// Time of interval 0's start (ns, CLOCK_MONOTONIC).
    pub origin_ns: u64,
    /// Interval index → its samples.
    pub bins: BTreeMap<i64, Vec<u64>>,
}

impl Intervals {
    fn push(&mut self, ts: u64, tag: usize, value: u64) {
        let rel = i128::from(ts) - i128::from(self.origin_ns);
        let key = rel.div_euclid(i128::from(INTERVAL_NS)) as i64;
        let packed = ((tag as u64) << VALUE_BITS) | value.min(HIST_MAX_NS);
        self.bins.entry(key).or_default().push(packed);
    }

    /// The intervals in time order as (start offset from the first interval's start,
    /// samples as (tag index into [`LATENCY_NAMES`], value)).
    pub fn iter(&self) -> impl Iterator<Item = (u64, impl Iterator<Item = (usize, u64)> + '_)> {
        let first = self.bins.keys().next().copied().unwrap_or(0);
        self.bins.iter().map(move |(&k, v)| {
            let start = (k - first) as u64 * INTERVAL_NS;
            (
                start,
                v.iter()
                    .map(|&x| ((x >> VALUE_BITS) as usize, x & VALUE_MASK)),
            )
        })
    }

    /// Samples per tag over every interval.
    pub fn counts(&self) -> [u64; LATENCY_NAMES.len()] {
        let mut c = [0u64; LATENCY_NAMES.len()];
        for (_, samples) in self.iter() {
            for (tag, _) in samples {
                c[tag] += 1;
            }
        }
        c
    }
}

/// The histograms of a run.
#[derive(Debug, Clone)]
pub struct Latencies {
    /// One histogram per name of [`LATENCY_NAMES`], in that order.
    pub totals: Vec<(&'static str, Histogram<u64>)>,
    /// The same samples per interval.
    pub intervals: Intervals,
    /// Timing records with no timestamp (no command, no wait start, no tick): left out.
    pub untimed_timings: u64,
}

struct Sink {
    totals: Vec<(&'static str, Histogram<u64>)>,
    intervals: Intervals,
}

impl Sink {
    fn record(&mut self, tag: usize, ts: u64, value: u64) {
        self.totals[tag].1.saturating_record(value);
        self.intervals.push(ts, tag, value);
    }
}

/// The histograms of the good records (one pass over each kind).
///
/// `period_ns`: the schedule's period (0 in lock-step: no wake lateness); `origin_ns`:
/// the start of interval 0.
pub(crate) fn collect(
    ticks: &[&TickSample],
    commands: &[&CommandSample],
    timings: &[&TimingSample],
    j: &Join,
    period_ns: u64,
    origin_ns: u64,
) -> Latencies {
    let mut s = Sink {
        totals: LATENCY_NAMES.iter().map(|&n| (n, new_hist())).collect(),
        intervals: Intervals {
            origin_ns,
            bins: BTreeMap::new(),
        },
    };
    let mut untimed = 0;
    for t in timings {
        let ts = j
            .command_by_seq(t.seq)
            .map(|c| c.t_state_recv_ns)
            .filter(|&x| x != 0)
            .or(Some(t.wait_start_ns).filter(|&x| x != 0))
            .or_else(|| j.tick(t.seq).map(|k| k.state_pub_ns));
        let Some(ts) = ts else {
            untimed += 1;
            continue;
        };
        s.record(0, ts, t.train_ns);
        s.record(1, ts, t.predict_ns);
        s.record(2, ts, t.optimise_ns);
        s.record(3, ts, t.core_ns);
    }
    for c in commands {
        if c.t_state_pub_ns != 0 && c.t_cmd_pub_ns >= c.t_state_pub_ns {
            s.record(4, c.t_cmd_pub_ns, c.t_cmd_pub_ns - c.t_state_pub_ns);
        }
    }
    for t in ticks {
        if t.cmd_recv_ns != 0 {
            if let Some(c) = j.command(t) {
                if c.t_cmd_pub_ns != 0 && t.cmd_recv_ns >= c.t_cmd_pub_ns {
                    s.record(5, t.cmd_recv_ns, t.cmd_recv_ns - c.t_cmd_pub_ns);
                }
            }
        }
        if t.due_ns != 0 && period_ns != 0 {
            s.record(6, t.wake_ns, t.wake_ns.saturating_sub(t.due_ns));
        }
        let waited = t.state_pub_ns <= t.deadline_ns;
        if !super::misses::in_time(t)
            && waited
            && t.wait_end_ns != 0
            && t.wait_end_ns >= t.deadline_ns
        {
            s.record(7, t.wait_end_ns, t.wait_end_ns - t.deadline_ns);
        }
    }
    Latencies {
        totals: s.totals,
        intervals: s.intervals,
        untimed_timings: untimed,
    }
}
