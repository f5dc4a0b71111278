//! The logger process: subscribes to an instance's four topics and writes every sample
//! to a [run log](super), with the run descriptions the processes publish
//! ([`shared::describe`]).
//!
//! It is not real-time and must never slow the control loop: the publishers use
//! iceoryx2's safe overflow (the oldest unread sample is overwritten, see
//! [`shared::ipc`]), so a slow logger loses samples instead of blocking anyone. iceoryx2
//! 0.10 does not count overwritten samples for a subscriber, so loss is inferred from the
//! samples' `seq`: a jump from `a` to `b > a + 1` on one topic is written as
//! `SeqGap { from: a + 1, to: b − 1 }`. Ticks the plant published after the last one
//! received (seen from the final state's `seq`) are written as `Dropped`.
//!
//! Subscriber buffers hold 0.2 s of samples at the run's rate
//! ([`buffer_for_rate`]); the logger drains all four every [`LoggerConfig::poll`]
//! (2 ms by default). It stops when the stop flag is set (SIGINT/SIGTERM through
//! [`install_signal_handlers`]), or [`LoggerConfig::final_grace`] after a state with
//! [`state_flags::FINAL`], or after [`LoggerConfig::max_duration`]; then it writes the
//! `End` trailer.
//!
//! Live counts: after each poll that received samples, the logger publishes what it
//! received and lost per topic on the instance's logger status blackboard
//! ([`shared::logstatus`]), for `bench monitor`.
//!
//! Run descriptions: a side thread of the logger reads the state source's and the
//! controller's description blackboards every [`DESCRIBE_POLL`] (opening a service takes
//! file-system work that must not stall the draining of the subscribers) and hands each
//! description it has not seen yet to the logging loop, which writes a
//! [`Record::Description`] (a restarted
//! process, or a changed description, is written again). The reader folds them into the
//! header, so a run started by hand has the same header as one started by `bench run`.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use shared::describe::{self, RunDescription};
use shared::ipc::{self, Sub, MAX_BUFFER};
use shared::logstatus::{LoggerStatus, StatusWriter};
use shared::sample::state_flags;
use shared::service::Topic;
use shared::{CommandSample, StateSample, TickSample, TimingSample};

use super::schema::{EndSummary, Header, LogTopic, Record, RunLogError};
use super::writer::LogWriter;

/// Seconds of samples each subscriber buffer holds.
pub const BUFFER_SECONDS: f64 = 0.2;
/// Smallest subscriber buffer.
pub const MIN_BUFFER: usize = 64;
/// How often the logger reads the processes' run descriptions.
pub const DESCRIBE_POLL: Duration = Duration::from_millis(100);
/// The description services the logger reads, in order.
const DESCRIBED: [Topic; 2] = [Topic::SourceDescription, Topic::ControllerDescription];

/// Logger failures.
#[derive(Debug, thiserror::Error)]
pub enum LoggerError {
    /// Opening a subscriber failed.
    #[error("logger: {0}")]
    Ipc(#[from] ipc::IpcError),
    /// Writing the log failed.
    #[error("logger: {0}")]
    Log(#[from] RunLogError),
    /// A bad setting.
    #[error("logger: {field}: {reason}")]
    Invalid {
        /// The setting.
        field: String,
        /// Why.
        reason: String,
    },
}

/// Subscriber buffer for a publication rate: `clamp(rate × 0.2 s, 64, MAX_BUFFER)`.
pub fn buffer_for_rate(rate_hz: f64) -> usize {
    if !rate_hz.is_finite() || rate_hz <= 0.0 {
        return MAX_BUFFER;
    }
    ((rate_hz * BUFFER_SECONDS).ceil() as usize).clamp(MIN_BUFFER, MAX_BUFFER)
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Installs SIGINT/SIGTERM handlers that set the returned flag.
pub fn install_signal_handlers() -> &'static AtomicBool {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
    &STOP
}

/// What the logger does.
#[derive(Debug, Clone)]
pub struct LoggerConfig {
    /// iceoryx2 instance.
    pub instance: String,
    /// Output file.
    pub out: PathBuf,
    /// Header to write (stamped with version and time where unset).
    pub header: Header,
    /// Publication rate, for the buffer size (Hz).
    pub rate_hz: f64,
    /// Sleep between polls.
    pub poll: Duration,
    /// Time to wait after the final state for the last command, timing and tick.
    pub final_grace: Duration,
    /// Stop after this long regardless (none: run until stopped or final).
    pub max_duration: Option<Duration>,
}

impl LoggerConfig {
    /// Defaults: rate from the header's period (1 kHz if none), 2 ms polls, 200 ms grace.
    pub fn new(instance: &str, out: PathBuf, header: Header) -> Self {
        let rate_hz = if header.period_ns > 0 {
            1e9 / header.period_ns as f64
        } else {
            1000.0
        };
        Self {
            instance: instance.to_string(),
            out,
            header,
            rate_hz,
            poll: Duration::from_millis(2),
            final_grace: Duration::from_millis(200),
            max_duration: None,
        }
    }
}

/// Why the logger stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum StopReason {
    /// The stop flag (a signal).
    Signal,
    /// The final state plus the grace period.
    Final,
    /// `max_duration` elapsed.
    Timeout,
}

/// What the logger wrote.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LoggerSummary {
    /// The trailer's counts.
    pub end: EndSummary,
    /// Samples per topic (state, command, timing, tick).
    pub samples: [u64; 4],
    /// Receive errors (each skipped).
    pub receive_errors: u64,
    /// Run descriptions written.
    pub descriptions: u64,
    /// Run descriptions that could not be read (each skipped).
    pub description_errors: u64,
    /// Why it stopped.
    pub stopped_by: StopReason,
}

/// The side thread: reads the description services every [`DESCRIBE_POLL`] until `stop`
/// (then once more) and sends each description that differs from the last one sent for
/// its role; returns the read errors (the first is printed).
fn read_descriptions(
    instance: &str,
    stop: &AtomicBool,
    tx: &std::sync::mpsc::Sender<RunDescription>,
) -> u64 {
    let mut errors = 0u64;
    let mut note = |topic: Topic, e: &dyn std::fmt::Display| {
        if errors == 0 {
            shared::errln!(
                "logger: run description ({topic:?}): {e} (further errors counted only)"
            );
        }
        errors += 1;
    };
    let node = match ipc::node("dp-logger-describe") {
        Ok(n) => n,
        Err(e) => {
            note(Topic::SourceDescription, &e);
            return errors;
        }
    };
    let mut last: [Option<RunDescription>; 2] = [None, None];
    loop {
        let stopping = stop.load(Ordering::Relaxed);
        for (i, topic) in DESCRIBED.into_iter().enumerate() {
            match describe::read(&node, instance, topic) {
                Ok(Some(d)) if last[i].as_ref() != Some(&d) => {
                    if tx.send(d.clone()).is_err() {
                        return errors;
                    }
                    last[i] = Some(d);
                }
                Ok(_) => {}
                Err(e) => note(topic, &e),
            }
        }
        if stopping {
            return errors;
        }
        let t = Instant::now();
        while t.elapsed() < DESCRIBE_POLL && !stop.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// Per-topic `seq` gap detection.
#[derive(Debug, Clone, Copy, Default)]
pub struct SeqTracker {
    last: Option<u64>,
}

impl SeqTracker {
    /// Observes `seq`; returns the missing range `from..=to` if it skipped some.
    /// A `seq` at or below the last one (a restarted publisher) resets the tracker.
    pub fn observe(&mut self, seq: u64) -> Option<(u64, u64)> {
        let gap = match self.last {
            Some(last) if seq > last.saturating_add(1) => Some((last + 1, seq - 1)),
            _ => None,
        };
        self.last = Some(seq);
        gap
    }

    /// The last `seq` seen.
    pub fn last(&self) -> Option<u64> {
        self.last
    }
}

/// An open logger: subscribers created, log file written up to its header.
pub struct Logger {
    cfg: LoggerConfig,
    state: Sub<StateSample>,
    command: Sub<CommandSample>,
    timing: Sub<TimingSample>,
    tick: Sub<TickSample>,
    writer: LogWriter<std::fs::File>,
    seq: [SeqTracker; 4],
    samples: [u64; 4],
    lost: [u64; 4],
    receive_errors: u64,
    status: Option<StatusWriter>,
    final_state: Option<(u64, Instant)>,
    described: std::sync::mpsc::Receiver<RunDescription>,
    describe_stop: std::sync::Arc<AtomicBool>,
    describe_thread: Option<std::thread::JoinHandle<u64>>,
    descriptions: u64,
    // Keep the node alive as long as its ports.
    _node: ipc::IpcNode,
}

impl Logger {
    /// Creates the subscribers (before the publishers send: there is no history) and the
    /// log file with its header.
    pub fn open(mut cfg: LoggerConfig) -> Result<Self, LoggerError> {
        if !(cfg.rate_hz.is_finite() && cfg.rate_hz > 0.0) {
            return Err(LoggerError::Invalid {
                field: "--rate-hz".into(),
                reason: format!("{} is not a positive rate", cfg.rate_hz),
            });
        }
        cfg.header.stamp();
        if cfg.header.instance.is_empty() {
            cfg.header.instance = cfg.instance.clone();
        }
        let buffer = buffer_for_rate(cfg.rate_hz);
        let node = ipc::node("dp-logger")?;
        let inst = cfg.instance.as_str();
        let state = ipc::subscriber::<StateSample>(&node, inst, Topic::State, buffer)?;
        let command = ipc::subscriber::<CommandSample>(&node, inst, Topic::Command, buffer)?;
        let timing = ipc::subscriber::<TimingSample>(&node, inst, Topic::Timing, buffer)?;
        let tick = ipc::subscriber::<TickSample>(&node, inst, Topic::Tick, buffer)?;
        // A run by hand names a log in a folder that may not exist yet.
        if let Some(dir) = cfg.out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| RunLogError::Io {
                path: dir.display().to_string(),
                source: e,
            })?;
        }
        let writer = LogWriter::create(&cfg.out, &cfg.header)?;
        let initial = LoggerStatus {
            pid: std::process::id(),
            ..LoggerStatus::default()
        };
        // The live counts are for watchers only: without them the log is still whole.
        let status = match StatusWriter::create(&node, inst, initial) {
            Ok(w) => Some(w),
            Err(e) => {
                shared::errln!("warning: logger: live counts not published: {e}");
                None
            }
        };
        let (tx, described) = std::sync::mpsc::channel();
        let describe_stop = std::sync::Arc::new(AtomicBool::new(false));
        let describe_thread = {
            let (instance, stop) = (cfg.instance.clone(), describe_stop.clone());
            std::thread::Builder::new()
                .name("describe".into())
                .spawn(move || read_descriptions(&instance, &stop, &tx))
                .map_err(|e| LoggerError::Invalid {
                    field: "describe thread".into(),
                    reason: e.to_string(),
                })?
        };
        Ok(Self {
            cfg,
            state,
            command,
            timing,
            tick,
            writer,
            seq: [SeqTracker::default(); 4],
            samples: [0; 4],
            lost: [0; 4],
            receive_errors: 0,
            status,
            final_state: None,
            described,
            describe_stop,
            describe_thread: Some(describe_thread),
            descriptions: 0,
            _node: node,
        })
    }

    fn note_receive_error(&mut self, topic: LogTopic, e: impl std::fmt::Debug) {
        if self.receive_errors == 0 {
            shared::errln!(
                "logger: receiving {}: {e:?} (further errors counted only)",
                topic.name()
            );
        }
        self.receive_errors += 1;
    }

    /// Writes the descriptions the side thread has read since the last call.
    pub fn poll_descriptions(&mut self) -> Result<(), LoggerError> {
        while let Ok(d) = self.described.try_recv() {
            if let Ok(json) = serde_json::to_string(&d) {
                self.writer.write(&Record::Description { json })?;
                self.descriptions += 1;
            }
        }
        Ok(())
    }

    fn logged(&mut self, topic: LogTopic, seq: u64, rec: Record) -> Result<(), LoggerError> {
        let i = topic as usize;
        if let Some((from, to)) = self.seq[i].observe(seq) {
            self.writer.write(&Record::SeqGap { topic, from, to })?;
            self.lost[i] += to - from + 1;
        }
        self.samples[i] += 1;
        self.writer.write(&rec)?;
        Ok(())
    }

    /// Drains every subscriber once; returns the samples written.
    pub fn poll_once(&mut self) -> Result<u64, LoggerError> {
        let mut n = 0;
        loop {
            match self.state.receive() {
                Ok(Some(s)) => {
                    let v = *s.payload();
                    drop(s);
                    if v.flags & state_flags::FINAL != 0 && self.final_state.is_none() {
                        self.final_state = Some((v.seq, Instant::now()));
                    }
                    self.logged(LogTopic::State, v.seq, Record::State(v))?;
                    n += 1;
                }
                Ok(None) => break,
                Err(e) => {
                    self.note_receive_error(LogTopic::State, e);
                    break;
                }
            }
        }
        loop {
            match self.command.receive() {
                Ok(Some(s)) => {
                    let v = *s.payload();
                    drop(s);
                    self.logged(LogTopic::Command, v.seq, Record::Command(v))?;
                    n += 1;
                }
                Ok(None) => break,
                Err(e) => {
                    self.note_receive_error(LogTopic::Command, e);
                    break;
                }
            }
        }
        loop {
            match self.timing.receive() {
                Ok(Some(s)) => {
                    let v = *s.payload();
                    drop(s);
                    self.logged(LogTopic::Timing, v.seq, Record::Timing(v))?;
                    n += 1;
                }
                Ok(None) => break,
                Err(e) => {
                    self.note_receive_error(LogTopic::Timing, e);
                    break;
                }
            }
        }
        loop {
            match self.tick.receive() {
                Ok(Some(s)) => {
                    let v = *s.payload();
                    drop(s);
                    self.logged(LogTopic::Tick, v.seq, Record::Tick(v))?;
                    n += 1;
                }
                Ok(None) => break,
                Err(e) => {
                    self.note_receive_error(LogTopic::Tick, e);
                    break;
                }
            }
        }
        self.poll_descriptions()?;
        self.writer.flush_if_due()?;
        if n > 0 {
            self.publish_status();
        }
        Ok(n)
    }

    /// The counts so far, as published for watchers ([`shared::logstatus`]).
    pub fn status(&self) -> LoggerStatus {
        LoggerStatus {
            pid: std::process::id(),
            reserved: 0,
            received: self.samples,
            lost: self.lost,
            receive_errors: self.receive_errors,
        }
    }

    fn publish_status(&self) {
        if let Some(w) = &self.status {
            w.update(&self.status());
        }
    }

    /// Polls until stopped (see the module doc), then closes the log.
    pub fn run(mut self, stop: &AtomicBool) -> Result<LoggerSummary, LoggerError> {
        let started = Instant::now();
        shared::heartbeat::install();
        let reason = loop {
            self.poll_once()?;
            shared::heartbeat::beat();
            if stop.load(Ordering::Relaxed) {
                break StopReason::Signal;
            }
            if let Some((_, at)) = self.final_state {
                if at.elapsed() >= self.cfg.final_grace {
                    break StopReason::Final;
                }
            }
            if let Some(max) = self.cfg.max_duration {
                if started.elapsed() >= max {
                    break StopReason::Timeout;
                }
            }
            std::thread::sleep(self.cfg.poll);
        };
        self.poll_once()?;
        self.describe_stop.store(true, Ordering::Relaxed);
        let description_errors = self
            .describe_thread
            .take()
            .map(|t| t.join().unwrap_or(1))
            .unwrap_or(0);
        self.poll_descriptions()?;
        // The plant publishes a tick for every state but the final one (it ends the run
        // without a step): ticks before the final state's seq that never arrived were
        // lost after the last one received.
        if let Some((final_seq, _)) = self.final_state {
            let last_tick = self.seq[LogTopic::Tick as usize].last();
            let missing = match last_tick {
                Some(t) => final_seq.saturating_sub(1).saturating_sub(t),
                None => 0, // no tick at all: a plant that publishes none
            };
            if missing > 0 {
                self.writer.write(&Record::Dropped {
                    topic: LogTopic::Tick,
                    count: missing,
                })?;
                self.lost[LogTopic::Tick as usize] += missing;
                self.publish_status();
            }
        }
        let (end, _) = self.writer.finish()?;
        Ok(LoggerSummary {
            end,
            samples: self.samples,
            receive_errors: self.receive_errors,
            descriptions: self.descriptions,
            description_errors,
            stopped_by: reason,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recorder::reader::read_log;
    use std::sync::mpsc;

    /// Catches a buffer size that cannot hold 0.2 s at the run's rate, or a NaN rate.
    #[test]
    fn buffers_hold_a_fifth_of_a_second() {
        assert_eq!(buffer_for_rate(1000.0), 200);
        assert_eq!(buffer_for_rate(10.0), MIN_BUFFER);
        assert_eq!(buffer_for_rate(1e9), MAX_BUFFER);
        assert_eq!(buffer_for_rate(f64::NAN), MAX_BUFFER);
    }

    /// Catches a missed gap, or a publisher restart (seq back to 0) taken for a gap.
    #[test]
    fn seq_tracker_reports_gaps() {
        let mut t = SeqTracker::default();
        assert_eq!(t.observe(0), None);
        assert_eq!(t.observe(1), None);
        assert_eq!(t.observe(4), Some((2, 3)));
        assert_eq!(t.observe(2), None); // restart
        assert_eq!(t.observe(3), None);
    }

    /// Catches lost samples going unrecorded (a seq gap must become a `SeqGap`, and show
    /// in the live counts a monitor reads), a topic not logged, the final state not stopping the logger, and a published run
    /// description not reaching the log's header (or being written more than once).
    #[test]
    fn logs_every_topic_and_records_a_skipped_seq_as_a_gap() {
        let inst = format!("t-logger-{}", std::process::id());
        let dir = std::env::temp_dir().join(&inst);
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("run.dplog");
        let mut header = Header::new(&inst);
        header.mode = "rate".into();
        let mut cfg = LoggerConfig::new(&inst, out.clone(), header);
        cfg.max_duration = Some(Duration::from_secs(20));
        let (ready_tx, ready_rx) = mpsc::channel();
        let logger = std::thread::spawn(move || {
            let stop = AtomicBool::new(false);
            let l = Logger::open(cfg);
            let ok = l.is_ok();
            ready_tx.send(ok).unwrap();
            l.unwrap().run(&stop)
        });
        assert!(ready_rx.recv().unwrap(), "logger did not open");

        let node = ipc::node("t-logger-pub").unwrap();
        let ps = ipc::publisher::<StateSample>(&node, &inst, Topic::State).unwrap();
        let pc = ipc::publisher::<CommandSample>(&node, &inst, Topic::Command).unwrap();
        let pt = ipc::publisher::<TimingSample>(&node, &inst, Topic::Timing).unwrap();
        let pk = ipc::publisher::<TickSample>(&node, &inst, Topic::Tick).unwrap();
        let mut plant = RunDescription::new(describe::Role::Plant, &inst);
        plant.scenario_toml = "[scenario]\nname = \"described\"\n".into();
        plant.pacing = Some(describe::PacingDescription {
            mode: "rate".into(),
            period_ns: 3_000_000,
            ..Default::default()
        });
        let _describer = describe::publish(&node, &plant).unwrap();
        // Seq 2 of the state topic is skipped; seq 4 is final.
        for k in 0..5u64 {
            if k == 4 {
                // Before the final state: the live counts show the gap. A poll can be
                // preempted between topics (the tick topic drained later than the state
                // topic, CI saw [1, 1, 1, 4]), so wait for every topic's count, not one.
                let t = Instant::now();
                let status = loop {
                    let s = shared::logstatus::read(&node, &inst).unwrap();
                    if s.is_some_and(|s| s.received == [3, 4, 4, 4]) || t.elapsed().as_secs() > 10 {
                        break s;
                    }
                    std::thread::sleep(Duration::from_millis(5));
                };
                let status = status.expect("the logger publishes its counts");
                assert_eq!(status.received, [3, 4, 4, 4]);
                assert_eq!(status.lost, [1, 0, 0, 0]);
            }
            let flags = if k == 4 { state_flags::FINAL } else { 0 };
            if k != 2 {
                let s = StateSample {
                    seq: k,
                    x: k as f64,
                    flags,
                    ..Default::default()
                };
                ipc::send(&ps, s).unwrap();
            }
            ipc::send(
                &pc,
                CommandSample {
                    seq: k,
                    ..Default::default()
                },
            )
            .unwrap();
            ipc::send(
                &pt,
                TimingSample {
                    seq: k,
                    core_ns: 10 + k,
                    ..Default::default()
                },
            )
            .unwrap();
            ipc::send(
                &pk,
                TickSample {
                    seq: k,
                    ..Default::default()
                },
            )
            .unwrap();
            std::thread::sleep(Duration::from_millis(3));
        }
        let summary = logger.join().unwrap().unwrap();
        assert_eq!(summary.stopped_by, StopReason::Final);
        assert_eq!(summary.samples, [4, 5, 5, 5]);
        assert_eq!(summary.end.seq_gaps, 1);
        assert_eq!(summary.end.dropped, 1);
        assert_eq!(summary.descriptions, 1, "one description, written once");

        let log = read_log(&out).unwrap();
        assert!(!log.truncated);
        assert_eq!(log.header.instance, inst);
        assert_eq!(
            log.header.format_version,
            crate::recorder::schema::FORMAT_VERSION
        );
        let seqs: Vec<u64> = log.states.iter().map(|s| s.seq).collect();
        assert_eq!(seqs, [0, 1, 3, 4]);
        assert_eq!(log.states[3].flags & state_flags::FINAL, state_flags::FINAL);
        assert_eq!(log.commands.len(), 5);
        assert_eq!(log.timings[4].core_ns, 14);
        assert_eq!(log.ticks.len(), 5);
        assert_eq!(log.gaps, vec![(LogTopic::State, 2, 2)]);
        assert_eq!(log.records, 4 + 5 + 5 + 5 + 1 + 1);
        assert_eq!(log.descriptions, vec![plant]);
        assert!(log.header.scenario_toml.contains("described"));
        assert_eq!(log.header.period_ns, 3_000_000);
        std::fs::remove_dir_all(&dir).ok();
    }
}
