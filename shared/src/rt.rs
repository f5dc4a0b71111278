//! Real-time knobs of a process: CPU pinning, SCHED_FIFO priority, locked memory, and
//! absolute-time sleeping. Each knob reports whether it was applied, with the OS error if
//! it was refused: a refused knob is reported, never fatal.

use serde::{Deserialize, Serialize};

/// What was asked and what the OS granted.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RtReport {
    /// Process role (`plant`, `controller`).
    pub role: String,
    /// `None` = not asked; `Some(Ok(cpu))` pinned; `Some(Err(msg))` refused.
    pub pinned: Option<Result<usize, String>>,
    /// SCHED_FIFO priority applied, or the error.
    pub fifo: Option<Result<i32, String>>,
    /// mlockall applied, or the error.
    pub mlock: Option<Result<(), String>>,
    /// Busy-poll instead of event wake-ups (controller).
    pub busy_poll: bool,
    /// The pre-spin asked for (µs), if any (`--pre-spin-us`; nothing to refuse).
    #[serde(default)]
    pub pre_spin_us: Option<u32>,
}

fn errno() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Pins the calling thread to `cpu`.
pub fn pin_cpu(cpu: usize) -> Result<usize, String> {
    // SAFETY: cpu_set_t is plain data; CPU_ZERO/CPU_SET only write into it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        if cpu >= libc::CPU_SETSIZE as usize {
            return Err(format!("cpu {cpu} out of range"));
        }
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(errno());
        }
    }
    Ok(cpu)
}

/// Sets SCHED_FIFO with `priority` (1–99) for the calling thread.
pub fn set_fifo(priority: i32) -> Result<i32, String> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: param is a valid sched_param for the duration of the call.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc != 0 {
        return Err(errno());
    }
    Ok(priority)
}

/// Locks current and future memory (no page faults on the hot path).
pub fn mlock_all() -> Result<(), String> {
    // SAFETY: mlockall takes flags only.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc != 0 {
        return Err(errno());
    }
    Ok(())
}

/// Sets the calling thread's timer slack (ns). Linux's default of 50 µs lets
/// `clock_nanosleep` wake up to 50 µs late for normal (non-FIFO) threads.
pub fn set_timer_slack_ns(ns: u64) -> Result<u64, String> {
    // SAFETY: PR_SET_TIMERSLACK takes an integer argument.
    let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) };
    if rc != 0 {
        return Err(errno());
    }
    Ok(ns)
}

/// Applies the requested knobs and reports each outcome.
pub fn apply(
    role: &str,
    cpu: Option<usize>,
    priority: Option<i32>,
    mlock: bool,
    busy_poll: bool,
) -> RtReport {
    RtReport {
        role: role.to_string(),
        pinned: cpu.map(pin_cpu),
        fifo: priority.map(set_fifo),
        mlock: mlock.then(mlock_all),
        busy_poll,
        pre_spin_us: None,
    }
}

/// `--rt-priority`, the one definition of the SCHED_FIFO flag: flattened into
/// [`RtKnobs`] (plant, sensor bridge, controller, `bench run`) and into the measuring
/// commands that run their own threads real-time (`bench core`, `bench ipc`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::Args)]
pub struct RtPriority {
    /// SCHED_FIFO priority (1-99).
    #[arg(long, allow_negative_numbers = true)]
    pub rt_priority: Option<i32>,
}

impl RtPriority {
    /// Checks the range: `--rt-priority` in [1, 99].
    pub fn check(&self) -> Result<(), crate::ConfigError> {
        if let Some(p) = self.rt_priority {
            crate::config::check_range("--rt-priority", p as f64, 1.0, 99.0, false)?;
        }
        Ok(())
    }

    /// The flag that gives a child process this priority (none if unset).
    pub fn to_args(&self) -> Vec<String> {
        match self.rt_priority {
            Some(p) => vec!["--rt-priority".to_string(), p.to_string()],
            None => Vec::new(),
        }
    }
}

/// The real-time knobs every loop process takes (plant, sensor bridge, controller) and
/// `bench run` hands to them: written once here, flattened into each command line
/// (`#[command(flatten)]`).
#[derive(Debug, Clone, Default, PartialEq, Eq, clap::Args)]
pub struct RtKnobs {
    /// SCHED_FIFO priority.
    #[command(flatten)]
    pub priority: RtPriority,
    /// mlockall.
    #[arg(long)]
    pub mlock: bool,
    /// Busy-poll instead of waiting on the event (the plant and the bridge for the
    /// command, the controller for the state).
    #[arg(long)]
    pub busy_poll: bool,
    /// Wake this many µs early and spin until the moment itself (1-10000): the plant
    /// before each due time, the controller before each state it expects, rehearsing
    /// its last step once as the spin begins (code and data back in the caches; nothing
    /// it holds changes). Keeps the CPU out of idle for the hand-over, at a CPU cost of
    /// about pre-spin / period plus one step per period. With `--busy-poll` at 200 Hz,
    /// 30 µs halved the core's p50 (docs/hil-results.md).
    #[arg(long, value_name = "US")]
    pub pre_spin_us: Option<u32>,
}

impl RtKnobs {
    /// Checks the ranges: `--rt-priority` in [1, 99], `--pre-spin-us` in [1, 10000].
    pub fn check(&self) -> Result<(), crate::ConfigError> {
        self.priority.check()?;
        if let Some(us) = self.pre_spin_us {
            crate::config::check_range("--pre-spin-us", us as f64, 1.0, 10_000.0, false)?;
        }
        Ok(())
    }

    /// The pre-spin in ns (0: off).
    pub fn pre_spin_ns(&self) -> u64 {
        self.pre_spin_us.map_or(0, |us| u64::from(us) * 1_000)
    }

    /// The flags that give a child process these knobs.
    pub fn to_args(&self) -> Vec<String> {
        let mut v = self.priority.to_args();
        if self.mlock {
            v.push("--mlock".into());
        }
        if self.busy_poll {
            v.push("--busy-poll".into());
        }
        if let Some(us) = self.pre_spin_us {
            v.extend(["--pre-spin-us".to_string(), us.to_string()]);
        }
        v
    }
}

/// A loop process's real-time arguments: its CPU, the [`RtKnobs`] and where to write
/// what the OS granted.
#[derive(Debug, Clone, Default, PartialEq, Eq, clap::Args)]
pub struct RtArgs {
    /// Pin to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Priority, memory locking, busy-polling.
    #[command(flatten)]
    pub knobs: RtKnobs,
    /// Write the real-time settings report (JSON) here.
    #[arg(long, value_name = "FILE")]
    pub rt_report: Option<std::path::PathBuf>,
}

impl RtArgs {
    /// Checks the ranges ([`RtKnobs::check`]).
    pub fn check(&self) -> Result<(), crate::ConfigError> {
        self.knobs.check()
    }

    /// Applies the knobs to the calling thread ([`apply`]) as `role`.
    pub fn apply(&self, role: &str) -> RtReport {
        let k = &self.knobs;
        RtReport {
            pre_spin_us: k.pre_spin_us,
            ..apply(role, self.cpu, k.priority.rt_priority, k.mlock, k.busy_poll)
        }
    }

    /// Writes `report` as JSON to `--rt-report`, if given.
    pub fn write_report(&self, report: &RtReport) -> Result<(), std::io::Error> {
        match &self.rt_report {
            Some(p) => std::fs::write(p, serde_json::to_string_pretty(report).unwrap_or_default())
                .map_err(|e| {
                    std::io::Error::new(e.kind(), format!("cannot write {}: {e}", p.display()))
                }),
            None => Ok(()),
        }
    }

    /// The flags that give a child process these arguments.
    pub fn to_args(&self) -> Vec<String> {
        let mut v = Vec::new();
        if let Some(c) = self.cpu {
            v.extend(["--cpu".to_string(), c.to_string()]);
        }
        if let Some(p) = &self.rt_report {
            v.extend(["--rt-report".to_string(), p.display().to_string()]);
        }
        v.extend(self.knobs.to_args());
        v
    }
}

/// How the tick loop is paced (the plant and `bench run`): a fixed rate, real time, or
/// lock-step; written once here, flattened into both command lines.
#[derive(Debug, Clone, Default, PartialEq, clap::Args)]
pub struct PacingArgs {
    /// Fixed tick rate (Hz), in (0, 100000]; the default mode (plant 100 Hz, bench run
    /// 200 Hz).
    #[arg(long, conflicts_with_all = ["realtime", "lockstep"], allow_negative_numbers = true)]
    pub rate_hz: Option<f64>,
    /// Real time: one tick per dt of simulated time (dt·L/U0 seconds).
    #[arg(long, conflicts_with = "lockstep")]
    pub realtime: bool,
    /// Lock-step: no clock, every tick waits for its command.
    #[arg(long)]
    pub lockstep: bool,
}

/// The pacing resolved: mode name (`rate`, `realtime`, `lockstep`) and tick period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Paced {
    /// `rate`, `realtime` or `lockstep`.
    pub mode: &'static str,
    /// Tick period (ns); 0 in lock-step.
    pub period_ns: u64,
    /// The rate (Hz) of a `rate` run, as given or the default.
    pub rate_hz: Option<f64>,
}

impl PacingArgs {
    /// The mode and period: `default_hz` when no mode is given, one tick per `dt_s`
    /// seconds in real time. Fails with the field named when the rate is out of
    /// (0, 100000].
    pub fn resolve(&self, default_hz: f64, dt_s: f64) -> Result<Paced, crate::ConfigError> {
        Ok(if self.lockstep {
            Paced {
                mode: "lockstep",
                period_ns: 0,
                rate_hz: None,
            }
        } else if self.realtime {
            Paced {
                mode: "realtime",
                period_ns: (dt_s * 1e9) as u64,
                rate_hz: None,
            }
        } else {
            let hz = self.rate_hz.unwrap_or(default_hz);
            crate::config::check_range("--rate-hz", hz, 0.0, 100_000.0, true)?;
            Paced {
                mode: "rate",
                period_ns: (1e9 / hz) as u64,
                rate_hz: Some(hz),
            }
        })
    }
}

impl Paced {
    /// The flags that give a child process this pacing.
    pub fn to_args(&self) -> Vec<String> {
        match self.mode {
            "lockstep" => vec!["--lockstep".into()],
            "realtime" => vec!["--realtime".into()],
            _ => vec![
                "--rate-hz".into(),
                self.rate_hz
                    .unwrap_or(1e9 / self.period_ns.max(1) as f64)
                    .to_string(),
            ],
        }
    }
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (absolute; no drift).
pub fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: ts is valid; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// A process-wide "stop requested" flag set by SIGINT/SIGTERM.
pub mod stop {
    use std::sync::atomic::{AtomicBool, Ordering};

    static STOP: AtomicBool = AtomicBool::new(false);

    extern "C" fn on_signal(_: libc::c_int) {
        STOP.store(true, Ordering::SeqCst);
    }

    /// Installs the handler for SIGINT and SIGTERM.
    pub fn install() {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe {
            libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
            libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
        }
    }

    /// Whether a stop was requested.
    pub fn requested() -> bool {
        STOP.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sleep_until_reaches_an_absolute_deadline() {
        let start = crate::clock::monotonic_ns();
        let due = start + 20_000_000;
        sleep_until(due);
        let now = crate::clock::monotonic_ns();
        assert!(now >= due, "woke {} ns early", due - now);
    }

    #[test]
    fn timer_slack_can_be_set() {
        assert_eq!(set_timer_slack_ns(1), Ok(1));
        // SAFETY: PR_GET_TIMERSLACK takes no argument and returns the slack.
        let now = unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) };
        assert_eq!(now, 1);
        let _ = set_timer_slack_ns(50_000);
    }

    #[derive(Debug, clap::Parser)]
    struct Cmd {
        #[command(flatten)]
        rt: RtArgs,
        #[command(flatten)]
        pacing: PacingArgs,
    }

    fn parse(args: &[&str]) -> Result<Cmd, clap::Error> {
        use clap::Parser;
        Cmd::try_parse_from(std::iter::once("x").chain(args.iter().copied()))
    }

    /// Catches a flattened flag renamed or dropped (every process takes the same
    /// spelling), a child that would not get the flags it was given back from
    /// `to_args` (the launcher's hand-over), and an out-of-range priority or pre-spin
    /// passing.
    #[test]
    fn the_real_time_flags_parse_and_round_trip() {
        let c = parse(&[
            "--cpu",
            "1",
            "--rt-priority",
            "50",
            "--mlock",
            "--busy-poll",
            "--pre-spin-us",
            "150",
            "--rt-report",
            "r.json",
        ])
        .unwrap();
        let want = RtArgs {
            cpu: Some(1),
            knobs: RtKnobs {
                priority: RtPriority {
                    rt_priority: Some(50),
                },
                mlock: true,
                busy_poll: true,
                pre_spin_us: Some(150),
            },
            rt_report: Some("r.json".into()),
        };
        assert_eq!(c.rt, want);
        assert!(c.rt.check().is_ok());
        let back = c.rt.to_args();
        let again = parse(&back.iter().map(String::as_str).collect::<Vec<_>>()).unwrap();
        assert_eq!(again.rt, want);
        let bad = parse(&["--rt-priority", "0"])
            .unwrap()
            .rt
            .check()
            .unwrap_err();
        assert!(bad.to_string().contains("--rt-priority"), "{bad}");
        assert!(parse(&["--rt-priority", "120"])
            .unwrap()
            .rt
            .check()
            .is_err());
        assert_eq!(c.rt.knobs.pre_spin_ns(), 150_000);
        for bad in ["0", "10001"] {
            let e = parse(&["--pre-spin-us", bad])
                .unwrap()
                .rt
                .check()
                .unwrap_err();
            assert!(e.to_string().contains("--pre-spin-us"), "{e}");
        }
        assert_eq!(parse(&[]).unwrap().rt, RtArgs::default());
    }

    /// Catches a pacing resolved to the wrong mode or period, a default rate not used,
    /// a bad rate passing, two modes accepted together, and a child not given the same
    /// pacing back.
    #[test]
    fn the_pacing_resolves_and_round_trips() {
        let p = |a: &[&str]| parse(a).unwrap().pacing.resolve(100.0, 0.25).unwrap();
        assert_eq!((p(&[]).mode, p(&[]).period_ns), ("rate", 10_000_000));
        assert_eq!(p(&["--rate-hz", "200"]).period_ns, 5_000_000);
        assert_eq!(p(&["--realtime"]).period_ns, 250_000_000);
        assert_eq!(
            (p(&["--lockstep"]).mode, p(&["--lockstep"]).period_ns),
            ("lockstep", 0)
        );
        for a in [&["--rate-hz", "200"][..], &["--realtime"], &["--lockstep"]] {
            let back = p(a).to_args();
            assert_eq!(
                p(&back.iter().map(String::as_str).collect::<Vec<_>>()),
                p(a),
                "{a:?}"
            );
        }
        let bad = parse(&["--rate-hz", "-1"])
            .unwrap()
            .pacing
            .resolve(100.0, 0.25);
        assert!(bad.unwrap_err().to_string().contains("--rate-hz"));
        assert!(parse(&["--rate-hz", "10", "--lockstep"]).is_err());
        assert!(parse(&["--realtime", "--lockstep"]).is_err());
    }

    #[test]
    fn knobs_report_success_or_the_os_error() {
        let r = apply("test", Some(0), None, false, false);
        match r.pinned {
            Some(Ok(0)) | Some(Err(_)) => {}
            other => panic!("{other:?}"),
        }
        assert!(pin_cpu(100_000).is_err());
        assert!(set_fifo(1000).is_err(), "priority 1000 must be refused");
    }
}
