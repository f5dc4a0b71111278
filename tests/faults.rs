//! Faults and bad input across processes: killed controller, plant and logger (by hand
//! and under `bench run --restart-on-crash`), stale shared memory after killing every
//! process of an instance, a CPU hog, a second plant on the same instance, bad
//! arguments. Figures measured here are printed (run with `--nocapture`), never asserted
//! tightly.

mod common;

use std::process::Stdio;
use std::time::{Duration, Instant};

use common::{
    faults_of, out_dir, pid_of, plant_summary, run, spawn, summary, text, wait, wait_for_tick,
};

/// Serialises the tests whose loop timing is compared or loaded (the CPU hog would
/// otherwise slow the logger test's runs in the same binary).
static TIMING: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn timing_lock() -> std::sync::MutexGuard<'static, ()> {
    TIMING.lock().unwrap_or_else(|e| e.into_inner())
}

/// The logger is killed with SIGKILL mid-run: the plant still runs every tick with no
/// deadline miss, and the log written so far is readable and marked truncated.
#[test]
fn killing_the_logger_does_not_disturb_the_loop() {
    let out = out_dir("kill-logger");
    let inst = common::instance("kill-logger");
    let (logger, log) = common::start_logger(&inst, &out, "1000");
    let controller = spawn(&[
        "controller",
        "run",
        "--instance",
        &inst,
        "--scenario",
        "dp-calm",
    ]);
    let plant = spawn(&[
        "plant",
        "run",
        "--instance",
        &inst,
        "--scenario",
        "dp-calm",
        "--lockstep",
        "--steps",
        "20000",
    ]);
    std::thread::sleep(Duration::from_millis(300));
    let mut logger = logger;
    let _ = logger.kill();
    let _ = logger.wait();
    let p = wait(plant, Duration::from_secs(120));
    let c = wait(controller, Duration::from_secs(20));
    assert!(p.status.success(), "{}", text(&p));
    let ps = summary(&p);
    assert_eq!(ps["ticks"].as_u64(), Some(20000), "{ps}");
    assert_eq!(ps["misses"].as_u64(), Some(0), "{ps}");
    assert!(c.status.success(), "{}", text(&c));
    let l = bench::recorder::read_log(&log).expect("a killed logger leaves a readable log");
    assert!(l.truncated, "no End trailer after SIGKILL");
    assert!(!l.states.is_empty());
}

#[test]
fn a_second_plant_on_the_same_instance_is_refused() {
    let inst = common::instance("two-plants");
    let controller = spawn(&[
        "controller",
        "run",
        "--instance",
        &inst,
        "--idle-timeout",
        "20",
    ]);
    // The first plant ticks gently (100 Hz) so that the test does not load the machine.
    let first = spawn(&[
        "plant",
        "run",
        "--instance",
        &inst,
        "--rate-hz",
        "100",
        "--steps",
        "100000",
    ]);
    std::thread::sleep(Duration::from_millis(700));
    let second = run(&[
        "plant",
        "run",
        "--instance",
        &inst,
        "--lockstep",
        "--steps",
        "10",
    ]);
    let mut first = first;
    let _ = first.kill();
    let _ = first.wait();
    let mut controller = controller;
    let _ = controller.kill();
    let _ = controller.wait();
    assert_eq!(second.status.code(), Some(2), "{}", text(&second));
    let e = String::from_utf8_lossy(&second.stderr);
    assert!(e.contains("another process already publishes"), "{e}");
}

/// Catches a bad argument that is not one line naming it with exit 2: a missing file,
/// an unknown scenario, an out-of-range flag of `bench run` (including those only a child
/// used to check, which made `bench run --horizon 0` wait out the start-up timeout and
/// exit 1), of `bench sim`'s cost overrides (NaN and negative weights once ran and ended
/// 76 L off with exit 0), and of the plant and controller.
#[test]
fn bad_arguments_are_named_with_exit_code_2() {
    let cases: [(&[&str], &str); 13] = [
        (
            &["run", "--vessel", "/nonexistent/v.toml"],
            "/nonexistent/v.toml",
        ),
        (&["run", "--scenario", "dp-nowhere"], "dp-nowhere"),
        (&["run", "--rate-hz", "0"], "--rate-hz"),
        (&["plant", "run", "--rate-hz", "0"], "--rate-hz"),
        (&["controller", "run", "--instance", "bad/name"], "bad/name"),
        (&["run", "--horizon", "0"], "--horizon"),
        (&["run", "--rt-priority", "200"], "--rt-priority"),
        (&["sim", "--c1", "nan"], "--c1"),
        (&["sim", "--x-ahead=-3"], "--x-ahead"),
        (&["sim", "--c4", "2"], "--c4"),
        (&["sim", "--c5", "2"], "--c5"),
        (&["plant", "run", "--steps", "0"], "--steps"),
        (&["ipc", "--gap-us", "200000"], "--gap-us"),
    ];
    for (args, needle) in cases {
        let o = run(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(needle), "{args:?}: {e}");
        assert!(!e.contains("panicked"), "{e}");
    }
}

/// The controller is killed with SIGKILL mid-run: the plant detects the misses, holds,
/// then applies the safe command; a restarted controller (stale shared memory from the
/// crash does not block it) takes over again and the run completes.
#[test]
fn a_killed_controller_is_survived_and_a_restarted_one_takes_over() {
    let inst = common::instance("kill-ctl");
    let first = spawn(&[
        "controller",
        "run",
        "--instance",
        &inst,
        "--scenario",
        "dp-calm",
    ]);
    // 100 Hz for 1200 ticks: about 12 s.
    let plant = spawn(&[
        "plant",
        "run",
        "--instance",
        &inst,
        "--scenario",
        "dp-calm",
        "--rate-hz",
        "100",
        "--steps",
        "1200",
        "--safe-after",
        "5",
    ]);
    std::thread::sleep(Duration::from_secs(2));
    let mut first = first;
    let _ = first.kill();
    let _ = first.wait();
    std::thread::sleep(Duration::from_secs(2));
    let second = spawn(&[
        "controller",
        "run",
        "--instance",
        &inst,
        "--scenario",
        "dp-calm",
    ]);
    let p = wait(plant, Duration::from_secs(120));
    let c = wait(second, Duration::from_secs(20));
    assert!(p.status.success(), "{}", text(&p));
    let ps = summary(&p);
    assert_eq!(ps["ticks"].as_u64(), Some(1200), "{ps}");
    let misses = ps["misses"].as_u64().unwrap_or(0);
    let safe = ps["safe_ticks"].as_u64().unwrap_or(0);
    // About 2 s without a controller at 100 Hz: ~200 misses, nearly all on the safe command.
    assert!((100..=700).contains(&misses), "{ps}");
    assert!(safe > 50 && safe < misses, "{ps}");
    assert!(c.status.success(), "{}", text(&c));
    let cs = summary(&c);
    assert!(
        cs["answered"].as_u64().unwrap_or(0) > 400,
        "restarted controller: {cs}"
    );
}

// ---------------------------------------------------------------------------------------
// Supervised runs (`bench run --restart-on-crash`) and kills of real processes.

fn sigkill(pid: i32) {
    common::signal(pid, libc::SIGKILL);
}

/// The plant is SIGKILLed under a controller with `--plant-timeout-ms 300`: catches a
/// controller that does not notice (or says nothing), exits instead of waiting, or does
/// not take up a new plant on the same instance (whose start the dead plant's stale
/// resources must not block).
#[test]
fn a_killed_plant_is_noticed_and_a_new_plant_is_taken_up() {
    let out = out_dir("kill-plant");
    let inst = common::instance("kill-plant");
    let err = out.join("controller.err");
    let controller = common::bench()
        .args([
            "controller",
            "run",
            "--instance",
            &inst,
            "--scenario",
            "dp-calm",
            "--plant-timeout-ms",
            "300",
        ])
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(&err).expect("err file"))
        .spawn()
        .expect("spawn");
    let first = spawn(&[
        "plant",
        "run",
        "--instance",
        &inst,
        "--scenario",
        "dp-calm",
        "--rate-hz",
        "200",
        "--steps",
        "100000",
    ]);
    std::thread::sleep(Duration::from_secs(2));
    let mut first = first;
    let _ = first.kill();
    let _ = first.wait();
    let killed = Instant::now();
    let mut noticed = None;
    while killed.elapsed() < Duration::from_secs(5) {
        if std::fs::read_to_string(&err)
            .unwrap_or_default()
            .contains("plant lost")
        {
            noticed = Some(killed.elapsed());
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let noticed = noticed.unwrap_or_else(|| {
        panic!(
            "the controller did not report the lost plant: {}",
            std::fs::read_to_string(&err).unwrap_or_default()
        )
    });
    eprintln!(
        "plant lost noticed after {:.0} ms",
        noticed.as_secs_f64() * 1e3
    );
    let second = run(&[
        "plant",
        "run",
        "--instance",
        &inst,
        "--scenario",
        "dp-calm",
        "--rate-hz",
        "200",
        "--steps",
        "600",
    ]);
    let c = wait(controller, Duration::from_secs(30));
    assert!(second.status.success(), "{}", text(&second));
    let ps = summary(&second);
    assert_eq!(ps["ticks"].as_u64(), Some(600), "{ps}");
    // The controller answers the new plant (its first ticks hold while it warms up).
    assert!(ps["misses"].as_u64().unwrap_or(600) < 300, "{ps}");
    assert!(c.status.success(), "{}", text(&c));
    let cs = summary(&c);
    assert_eq!(cs["plant_lost"].as_u64(), Some(1), "{cs}");
    assert_eq!(cs["plant_returned"].as_u64(), Some(1), "{cs}");
    assert_eq!(cs["ended"], "final state", "{cs}");
    let e = std::fs::read_to_string(&err).unwrap_or_default();
    assert!(e.contains("publishes again"), "{e}");
}

/// The logger is SIGKILLed during a 500 Hz supervised run (not lock-step): catches a
/// loop slowed by the logger's death (its misses compared with an identical run without
/// the kill, in this test), a logger that is not restarted, a restart that overwrites
/// the first segment instead of writing a new one, or a report that does not join the
/// segments with the gap counted.
#[test]
fn a_killed_logger_at_a_fixed_rate_does_not_slow_the_loop_and_is_restarted() {
    let _serial = timing_lock();
    let go = |tag: &str, kill: bool| {
        let out = out_dir(tag);
        let inst = common::instance(tag);
        let run = spawn(&[
            "run",
            "--scenario",
            "dp-calm",
            "--rate-hz",
            "500",
            "--duration",
            "6",
            "--restart-on-crash",
            // What is judged here is the loop's timing and the log, not the hold: on a
            // loaded machine (the whole suite in parallel) 500 Hz overloads and the ship
            // has drifted 1.25 L off, a `position_lost` and exit 1 unrelated to the kill.
            "--position-alarm-l",
            "10",
            "--out",
            out.to_str().unwrap_or("."),
            "--instance",
            &inst,
            "--json",
        ]);
        let logger = pid_of(&out, "logger");
        pid_of(&out, "plant");
        std::thread::sleep(Duration::from_secs(2));
        if kill {
            sigkill(logger);
        }
        let o = wait(run, Duration::from_secs(120));
        (out, o)
    };
    let (out_base, base) = go("logger-base", false);
    let (out, killed) = go("logger-kill", true);
    assert!(base.status.success(), "{}", text(&base));
    // The record misses the ticks between the segments: exit 3, control unaffected.
    assert_eq!(
        killed.status.code(),
        Some(shared::cli::EXIT_RECORD_INCOMPLETE),
        "{}",
        text(&killed)
    );
    assert!(
        String::from_utf8_lossy(&killed.stderr).contains("the record is incomplete: logger_lost"),
        "{}",
        text(&killed)
    );
    let (pb, pk) = (plant_summary(&out_base), plant_summary(&out));
    let misses = |p: &serde_json::Value| {
        p["misses"].as_u64().unwrap_or(u64::MAX / 4)
            + p["skipped_periods"].as_u64().unwrap_or(u64::MAX / 4)
    };
    eprintln!("plant without the kill {pb}; with it {pk}");
    assert_eq!(pk["ticks"].as_u64(), Some(3000), "{pk}");
    // Within noise: 3000 ticks on a shared machine; a loop slowed by the kill would miss
    // on every tick from it on.
    assert!(
        misses(&pk) <= 3 * misses(&pb) + 60,
        "with the kill {pk}, without {pb}"
    );
    let j = common::json_of(&killed);
    assert_eq!(faults_of(&j, "logger_lost").len(), 1, "{}", j["faults"]);
    assert_eq!(
        faults_of(&j, "logger_restarted").len(),
        1,
        "{}",
        j["faults"]
    );
    let first = bench::recorder::read_log(&out.join("run.dplog")).expect("first segment");
    assert!(
        first.truncated,
        "the killed logger's segment has no trailer"
    );
    let second = bench::recorder::read_log(&out.join("run.1.dplog")).expect("second segment");
    assert!(!second.truncated, "the restarted logger closes its segment");
    let last_first = first.ticks.iter().map(|t| t.seq).max().unwrap_or(0);
    let first_second = second.ticks.iter().map(|t| t.seq).min().unwrap_or(0);
    assert!(first_second > last_first, "{last_first} {first_second}");
    assert!(
        second.ticks.iter().any(|t| t.seq == 2999),
        "the end is logged"
    );
    // The report joins the two segments: every tick is logged or counted lost in the gap.
    let gap = first_second - last_first - 1;
    assert_eq!(j["steps"].as_u64(), Some(3000 - gap), "{}", j["log"]);
    assert_eq!(
        j["log"]["logger_lost"]["tick"].as_u64(),
        Some(gap),
        "{}",
        j["log"]
    );
    assert!(j["unknown_periods"].as_u64() >= Some(gap), "{j}");
    assert!(
        j["warnings"].to_string().contains("joined from 2 segments"),
        "{}",
        j["warnings"]
    );
    eprintln!("logger restart: {gap} ticks between the segments (counted lost)");
}

/// Every process of an instance SIGKILLed (no cleanup at all), then a new run on the
/// same instance: catches stale shared memory or a dead publisher's registration
/// blocking the restart (iceoryx2 must clean up the dead nodes).
#[test]
fn a_new_run_starts_at_once_on_an_instance_whose_processes_were_all_killed() {
    let out = out_dir("stale");
    let inst = common::instance("stale");
    let first = spawn(&[
        "run",
        "--scenario",
        "dp-calm",
        "--rate-hz",
        "200",
        "--duration",
        "30",
        "--out",
        out.to_str().unwrap_or("."),
        "--instance",
        &inst,
    ]);
    let pids: Vec<i32> = ["logger", "controller", "plant"]
        .iter()
        .map(|r| pid_of(&out, r))
        .collect();
    std::thread::sleep(Duration::from_secs(1));
    // The launcher first (so that it cannot stop its children cleanly), then each child.
    let mut first = first;
    let _ = first.kill();
    let _ = first.wait();
    for p in pids {
        sigkill(p);
    }
    std::thread::sleep(Duration::from_millis(200));
    let out2 = out_dir("stale-2");
    let t = Instant::now();
    let o = run(&[
        "run",
        "--scenario",
        "dp-calm",
        "--rate-hz",
        "200",
        "--steps",
        "200",
        "--out",
        out2.to_str().unwrap_or("."),
        "--instance",
        &inst,
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let j = common::json_of(&o);
    assert_eq!(j["steps"].as_u64(), Some(200), "{j}");
    eprintln!(
        "restart on the stale instance took {:.2} s for 1 s of ticks",
        t.elapsed().as_secs_f64()
    );
}

/// A CPU hog on every core during a 200 Hz run: catches a crash under load, samples
/// lost without being counted, or extra misses blamed on the controller's compute when
/// the OS scheduling (late wake-ups, preempted core) caused them, and an `overload` fault
/// missing where its rule must find one.
#[test]
fn an_overloaded_machine_misses_on_late_wake_ups_and_loses_nothing_uncounted() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let _serial = timing_lock();
    let out = out_dir("overload");
    let inst = common::instance("overload");
    let stop = Arc::new(AtomicBool::new(false));
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    let hogs: Vec<_> = (0..2 * cores)
        .map(|_| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let mut x = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
            })
        })
        .collect();
    let o = run(&[
        "run",
        "--scenario",
        "dp-calm",
        "--rate-hz",
        "200",
        "--duration",
        "6",
        "--out",
        out.to_str().unwrap_or("."),
        "--instance",
        &inst,
        "--json",
    ]);
    stop.store(true, Ordering::Relaxed);
    for h in hogs {
        let _ = h.join();
    }
    assert!(o.status.success(), "{}", text(&o));
    let j = common::json_of(&o);
    let n = |k: &str| j[k].as_u64().unwrap_or(u64::MAX);
    // Nothing lost uncounted: every scheduled period is in time, missed or unknown, and
    // every planned tick ran (the plant's own count) and is logged or counted lost.
    assert_eq!(
        n("periods_in_time") + n("deadline_misses") + n("unknown_periods"),
        n("periods_scheduled"),
        "{j}"
    );
    let ps = plant_summary(&out);
    assert_eq!(ps["ticks"].as_u64(), Some(1200), "{ps}");
    assert_eq!(
        n("steps") + j["log"]["logger_lost"]["tick"].as_u64().unwrap_or(0),
        1200,
        "{}",
        j["log"]
    );
    let c = &j["misses_by_cause"];
    let cause = |k: &str| c[k].as_u64().unwrap_or(0);
    eprintln!(
        "overload: {} misses, by cause {c}, faults {}",
        n("deadline_misses"),
        j["faults"]
    );
    if n("deadline_misses") >= 10 {
        assert!(
            cause("late_wakeup") > cause("core_overrun"),
            "misses under a CPU hog blamed on the core: {c}"
        );
    }
    // The overload fault is owed where its rule must find a cluster: with more than
    // `min − 1` misses in every one of the run's windows of `window` periods, some window
    // holds `min`, all within `window` of each other (pigeonhole). Fewer, spread out, need
    // not cluster (CI: 10 misses over 1 200 periods, none within 200 of four others).
    let rules = bench::analysis::faults::FaultRules::default();
    let windows = n("periods_scheduled").div_ceil(rules.overload_window_ticks);
    let machine_misses = n("deadline_misses") - cause("controller_absent");
    if machine_misses > (rules.overload_min_misses - 1) * windows {
        assert!(!faults_of(&j, "overload").is_empty(), "{}", j["faults"]);
    }
}

// ---------------------------------------------------------------------------------------
// The probe set: SIGKILL, SIGTERM and a 3 s SIGSTOP of each role (plant, controller,
// logger) at 200 Hz and 1 kHz under `bench run --restart-on-crash` — the rows of the
// single-failure table in docs/faults.md. One helper runs a probe and checks what every
// probe must show; the table below says what each role and act must show besides.

/// What a probe does to its process.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Act {
    /// SIGKILL: the process dies at once.
    Kill,
    /// SIGTERM: the process ends cleanly, exit 0, long before the run's end.
    Term,
    /// SIGSTOP, 3 s, SIGCONT: a hang.
    Stop3s,
}

/// One probe: `act` done to `role` during a supervised dp-calm run at `hz`; `name` is
/// its test's.
#[derive(Debug, Clone, Copy)]
struct Probe {
    name: &'static str,
    role: &'static str,
    act: Act,
    hz: u32,
}

/// What a probe of a role and act must show.
struct Expect {
    /// The one fault the act causes.
    kind: &'static str,
    /// Words its detail must contain.
    detail: &'static str,
    /// The restart fault that must follow it once (`None`: the role is not restarted).
    restarted: Option<&'static str>,
    /// The alarm it raises.
    alarm: &'static str,
    /// The exit code of `bench run`.
    exit: i32,
}

impl Probe {
    /// The run's wall-clock length (s): long enough for the act, the recovery and (for
    /// the controller) the return to station; short, to keep the suite's time modest.
    fn duration(&self) -> &'static str {
        match (self.role, self.act, self.hz) {
            ("controller", _, 200) => "14",
            ("controller", _, _) => "7",
            (_, Act::Stop3s, _) => "6",
            _ => "4",
        }
    }

    /// The tick the act is done at: the controller on station (dp-calm settles in about
    /// 2000 ticks), the others early (still approaching; their faults cost no position).
    fn at_tick(&self) -> u64 {
        match (self.role, self.hz) {
            ("controller", 200) => 2200,
            ("controller", _) => 2500,
            _ => 400,
        }
    }

    /// This probe's position alarm limit (L), from the excursion it is expected to cost:
    /// at 200 Hz a controller outage costs about 0.1–0.2 L and the default 0.5 L holds; at
    /// 1 kHz the same wall-clock outage spans five times the ship time on the safe command
    /// and the ship drifts 2–4 L (docs/faults.md) — beyond the default, a `position_lost`
    /// and exit 1 by design, so the probe, which tests the recovery, allows 10 L. The
    /// logger and plant probes act during the approach, before the alarm is armed.
    fn position_alarm_l(&self) -> &'static str {
        match (self.role, self.hz) {
            ("controller", 1000) => "10",
            _ => "0.5",
        }
    }

    fn expect(&self) -> Expect {
        let e = |kind, detail, restarted, alarm, exit| Expect {
            kind,
            detail,
            restarted,
            alarm,
            exit,
        };
        match (self.role, self.act) {
            ("controller", Act::Kill) => e(
                "controller_lost",
                "SIGKILL",
                Some("controller_restarted"),
                "controller_fault",
                0,
            ),
            ("controller", Act::Term) => e(
                "controller_lost",
                "exit code 0 before the plant's final state",
                Some("controller_restarted"),
                "controller_fault",
                0,
            ),
            ("controller", Act::Stop3s) => e(
                "controller_hung",
                "killed and restarted",
                Some("controller_restarted"),
                "controller_fault",
                0,
            ),
            ("logger", Act::Kill) => e(
                "logger_lost",
                "SIGKILL",
                Some("logger_restarted"),
                "logging_fault",
                3,
            ),
            ("logger", Act::Term) => e(
                "logger_lost",
                "exit code 0 before",
                Some("logger_restarted"),
                "logging_fault",
                3,
            ),
            ("logger", Act::Stop3s) => e(
                "logger_hung",
                "killed and restarted",
                Some("logger_restarted"),
                "logging_fault",
                3,
            ),
            ("plant", Act::Kill) => e("plant_lost", "SIGKILL", None, "plant_fault", 1),
            ("plant", Act::Term) => e(
                "plant_lost",
                "before its planned ticks",
                None,
                "plant_fault",
                1,
            ),
            (_, Act::Stop3s) => e("plant_stalled", "", None, "plant_fault", 0),
            (r, a) => panic!("no probe of {r} {a:?}"),
        }
    }
}

/// Runs `p` and checks what every probe must show: the one fault of its kind with its
/// detail, detection and (for a restarted role) recovery; the restart once; the alarm;
/// the exit code; no controller fault when the controller was not hit; and `bench
/// report` on the run's folder: no NaN station figure, no loss counted for the logger
/// unless the logger was hit (a rejected state is no logger loss), the same faults as
/// the run's own report. Prints the table row. Returns the run's report and folder for
/// the role's own checks.
fn probe(p: Probe) -> (serde_json::Value, std::path::PathBuf) {
    let _serial = timing_lock();
    let act = match p.act {
        Act::Kill => "kill",
        Act::Term => "term",
        Act::Stop3s => "stop",
    };
    let tag = format!("probe-{}-{act}-{}", p.role, p.hz);
    let out = out_dir(&tag);
    let hz = p.hz.to_string();
    let run = common::spawn_bench_run(
        &out,
        &tag,
        &hz,
        &[
            "--duration",
            p.duration(),
            "--restart-on-crash",
            "--position-alarm-l",
            p.position_alarm_l(),
        ],
    );
    let pid = pid_of(&out, p.role);
    wait_for_tick(&out, p.at_tick());
    match p.act {
        Act::Kill => common::signal(pid, libc::SIGKILL),
        Act::Term => common::signal(pid, libc::SIGTERM),
        Act::Stop3s => {
            common::signal(pid, libc::SIGSTOP);
            std::thread::sleep(Duration::from_secs(3));
            // The supervisor may have killed it already (it is reaped only by the
            // supervisor, which waits for the run to end before any pid is reused).
            common::signal(pid, libc::SIGCONT);
        }
    }
    let o = wait(run, Duration::from_secs(180));
    let ex = p.expect();
    assert_eq!(o.status.code(), Some(ex.exit), "{p:?}: {}", text(&o));
    let j = common::json_of(&o);
    // The act is one fault of its kind. A shared 2-core machine can also stall the
    // controller for a few periods (seen in CI at 1 kHz: "no controller answered periods
    // 5580–5584 (5 misses; no supervisor record)"): such faults are derived from the
    // misses and tolerated here, never the act counted twice.
    let not_stall = |f: &&serde_json::Value| {
        !f["detail"]
            .as_str()
            .unwrap_or("")
            .contains("no supervisor record")
    };
    let of = |kind: &str| -> Vec<&serde_json::Value> {
        faults_of(&j, kind).into_iter().filter(not_stall).collect()
    };
    let faults = of(ex.kind);
    assert_eq!(faults.len(), 1, "{p:?} {}: {}", ex.kind, j["faults"]);
    let f = faults[0];
    let detail = f["detail"].as_str().unwrap_or("");
    assert!(detail.contains(ex.detail), "{p:?}: {f}");
    assert!(f["detected_after_ticks"].as_u64().is_some(), "{p:?}: {f}");
    if p.act == Act::Kill && p.role == "controller" {
        // The plant notices at the first deadline the dead controller leaves unanswered.
        assert!(
            f["detected_after_ticks"].as_u64().is_some_and(|d| d <= 2),
            "{f}"
        );
    }
    if let Some(r) = ex.restarted {
        assert_eq!(of(r).len(), 1, "{p:?} {r}: {}", j["faults"]);
        assert!(f["recovered_after_ticks"].as_u64().is_some(), "{p:?}: {f}");
    }
    assert!(
        j["alarms"].to_string().contains(ex.alarm),
        "{p:?}: {}",
        j["alarms"]
    );
    if p.role != "controller" {
        // Hitting another role costs the controller nothing: no outage of its own.
        for k in ["controller_lost", "controller_hung"] {
            assert!(of(k).is_empty(), "{p:?}: {}", j["faults"]);
        }
    }
    if ex.exit != 1 {
        assert!(faults_of(&j, "position_lost").is_empty(), "{}", j["faults"]);
    }
    check_report_of_probe(p, &out, &j);
    check_restart_delay(p, &out);
    print_row(p, &o, f);
    (j, out)
}

/// The restart's recorded back-off (`faults.jsonl`, the role's second start): a role
/// killed as hung is restarted at once (0 ms: it ran for the hang limit already), a
/// killed or terminated one after the first back-off (100 ms). Catches the hang's
/// restart waiting out the back-off on top of the hang limit (an excursion 2.2–3× a
/// SIGKILL's), and a back-off recorded that was not the one applied.
fn check_restart_delay(p: Probe, out: &std::path::Path) {
    if p.role == "plant" {
        return;
    }
    let text = std::fs::read_to_string(out.join("faults.jsonl")).unwrap_or_default();
    let second = text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|e| e["role"] == p.role && e["event"] == "started")
        .nth(1)
        .unwrap_or_else(|| panic!("{p:?}: no restart in {text}"));
    let want = if p.act == Act::Stop3s { 0 } else { 100 };
    assert_eq!(second["backoff_ms"].as_u64(), Some(want), "{p:?}: {second}");
}

/// `bench report` on a probe's folder: every station figure a number (a NaN is `null`
/// in JSON), nothing counted lost by the logger unless the logger was hit, the same
/// fault kinds as the run's own report.
fn check_report_of_probe(p: Probe, out: &std::path::Path, run_report: &serde_json::Value) {
    // The run's own position alarm limit: the report re-derives the faults from it.
    let o = run(&[
        "report",
        out.to_str().unwrap_or("."),
        "--json",
        "--position-alarm-l",
        p.position_alarm_l(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let r = common::json_of(&o);
    let control = r["control"].as_object().cloned().unwrap_or_default();
    assert!(!control.is_empty(), "no station figures: {r}");
    for (k, v) in &control {
        assert!(
            v.is_number() || k == "settling_time",
            "{p:?}: station figure {k} = {v} (NaN?)"
        );
    }
    // At 1 kHz on a loaded machine (the suite in parallel) a healthy logger may really
    // lose samples (seen once in a suite run, counted as it should be): there, only at
    // 200 Hz, where it keeps up, is any loss a miscount.
    if p.role != "logger" && p.hz == 200 {
        let lost = &r["log"]["logger_lost"];
        for k in ["state", "command", "timing", "tick"] {
            assert_eq!(
                lost[k].as_u64(),
                Some(0),
                "{p:?}: counted lost with the logger running throughout ({} states rejected): {}",
                r["control_states_rejected"],
                r["log"]
            );
        }
    }
    let kinds = |j: &serde_json::Value| -> Vec<String> {
        j["faults"]
            .as_array()
            .map(|a| a.iter().map(|f| f["kind"].to_string()).collect())
            .unwrap_or_default()
    };
    assert_eq!(
        kinds(&r),
        kinds(run_report),
        "bench report against bench run"
    );
}

/// Prints a probe's row of the single-failure table (docs/faults.md) as a Markdown
/// table row after `ROW ` (`scripts/fault-table.sh` collects them): failure, detected
/// after, recovered after, max excursion (and the distance at the fault), exit code,
/// test, and the machine's 1-minute load.
fn print_row(p: Probe, o: &std::process::Output, f: &serde_json::Value) {
    let hz = f64::from(p.hz);
    let ticks = |k: &str| {
        f[k].as_u64().map_or("—".into(), |v| {
            format!("{v} ticks ({:.3} s)", v as f64 / hz)
        })
    };
    let act = match p.act {
        Act::Kill => "SIGKILL",
        Act::Term => "SIGTERM",
        Act::Stop3s => "SIGSTOP 3 s",
    };
    let rate = if p.hz == 1000 {
        "1 kHz".to_string()
    } else {
        format!("{} Hz", p.hz)
    };
    let excursion = match (f["max_excursion_l"].as_f64(), f["start_error_l"].as_f64()) {
        (Some(m), Some(s)) => format!("{m:.3} L ({s:.3} L)"),
        (Some(m), None) => format!("{m:.3} L"),
        _ => "—".into(),
    };
    eprintln!(
        "ROW | {} {act}, {rate} | {} | {} | {excursion} | {} | `{}` | {} |",
        p.role,
        ticks("detected_after_ticks"),
        ticks("recovered_after_ticks"),
        o.status.code().map_or("signal".into(), |c| c.to_string()),
        p.name,
        common::load1(),
    );
    eprintln!("probe {}: {f}", p.name);
}

/// One test per probe, each with its doc comment (what breakage it catches).
macro_rules! probes {
    ($($(#[$doc:meta])* $name:ident: $role:literal $act:ident $hz:literal;)*) => {$(
        $(#[$doc])*
        #[test]
        fn $name() {
            probe_checks(Probe { name: stringify!($name), role: $role, act: Act::$act, hz: $hz });
        }
    )*};
}

/// A probe and the checks of its role and act beyond [`probe`]'s.
fn probe_checks(p: Probe) {
    let (j, out) = probe(p);
    let records = || bench::recorder::events::read_record(&out.join("faults.jsonl")).0;
    match (p.role, p.act) {
        ("controller", Act::Stop3s) => {
            assert!(faults_of(&j, "controller_lost")
                .iter()
                .all(|f| f["detail"].to_string().contains("no supervisor record")));
            assert!(records()
                .iter()
                .any(|e| e.role == "controller"
                    && e.event == bench::recorder::events::EventKind::Hung));
        }
        ("controller", _) => {
            // Back on station at the end; the plant went to its safe command meanwhile.
            let end = j["control"]["final_pos_err_L"].as_f64().unwrap_or(f64::MAX);
            assert!(end < 0.1, "final error {end} L: {}", j["control"]);
            assert!(plant_summary(&out)["safe_ticks"].as_u64().unwrap_or(0) > 0);
        }
        ("logger", _) => {
            // The restarted logger writes a new segment; the first is never overwritten.
            assert!(out.join("run.1.dplog").exists());
            assert!(faults_of(&j, "plant_lost").is_empty(), "{}", j["faults"]);
        }
        ("plant", Act::Stop3s) => {
            // SIGSTOP to SIGCONT is 3 s: the stall cannot be shorter than that less the
            // last tick's period.
            let f = faults_of(&j, "plant_stalled");
            assert!(
                f[0]["duration_s"].as_f64().unwrap_or(0.0) >= 2.9,
                "{}",
                f[0]
            );
            assert!(f[0]["recovered_after_ticks"].as_u64().is_some(), "{}", f[0]);
        }
        ("plant", _) => {
            // The run ends early; the logger is still stopped cleanly (End trailer).
            let planned = 4 * u64::from(p.hz);
            assert!(j["steps"].as_u64().unwrap_or(u64::MAX) < planned, "{j}");
            assert_eq!(j["log"]["truncated"], false, "{}", j["log"]);
        }
        _ => {}
    }
}

probes! {
    /// A SIGKILLed controller at 200 Hz: catches a supervisor that does not restart it, a
    /// restart blocked by the dead node's stale resources, a plant that does not go safe,
    /// or a report without the fault's detection, recovery and excursion.
    killed_controller_200_hz: "controller" Kill 200;
    /// The same at 1 kHz, where the restart and warm-up span many more ticks: catches a
    /// recovery that only works when the loop is slow.
    killed_controller_1_khz: "controller" Kill 1000;
    /// SIGTERM to the controller (it exits 0 long before the plant's final state):
    /// catches a supervisor that records that as a normal end and never restarts it (the
    /// ship ended 93 L off with exit 0).
    terminated_controller_200_hz: "controller" Term 200;
    /// The same at 1 kHz.
    terminated_controller_1_khz: "controller" Term 1000;
    /// A controller SIGSTOPped for 3 s (it exists but answers nothing): catches a
    /// supervisor without a watchdog (601 misses reported as overload, no controller
    /// fault, the ship 14 L off) and a hang not killed and restarted.
    hung_controller_200_hz: "controller" Stop3s 200;
    /// The same at 1 kHz (the 100 ms hang limit is then 100 ticks): catches a watchdog
    /// that only works when the loop is slow.
    hung_controller_1_khz: "controller" Stop3s 1000;
    /// A SIGKILLed logger at 200 Hz: catches a logger not restarted, a restart that
    /// overwrites the first segment, or a loop that waits for the logger.
    killed_logger_200_hz: "logger" Kill 200;
    /// The same at 1 kHz.
    killed_logger_1_khz: "logger" Kill 1000;
    /// SIGTERM to the logger: catches a logger end before the plant's final state taken
    /// for a normal end (not restarted, the report blaming `plant_lost`).
    terminated_logger_200_hz: "logger" Term 200;
    /// The same at 1 kHz.
    terminated_logger_1_khz: "logger" Term 1000;
    /// A logger SIGSTOPped for 3 s: catches a hung logger that is never noticed (the loop
    /// does not wait for it, so nothing else would show it) or not replaced.
    hung_logger_200_hz: "logger" Stop3s 200;
    /// The same at 1 kHz.
    hung_logger_1_khz: "logger" Stop3s 1000;
    /// A SIGKILLed plant: catches a run that exits 0, does not name the signal, leaves no
    /// report of what was logged, or whose logger is not stopped cleanly.
    killed_plant_200_hz: "plant" Kill 200;
    /// The same at 1 kHz.
    killed_plant_1_khz: "plant" Kill 1000;
    /// SIGTERM to the plant (it publishes a final state and exits 0 after a fraction of
    /// its ticks): catches a run that then reports "faults: none", "log complete" and
    /// exit 0.
    terminated_plant_200_hz: "plant" Term 200;
    /// The same at 1 kHz.
    terminated_plant_1_khz: "plant" Term 1000;
    /// A plant SIGSTOPped for 3 s: catches a stall that is not its own fault (it read as
    /// overload) or has no length. The plant is never killed: the run goes on after it.
    stalled_plant_200_hz: "plant" Stop3s 200;
    /// The same at 1 kHz.
    stalled_plant_1_khz: "plant" Stop3s 1000;
}

/// SIGINT to the whole process group of `bench run` (an operator's Ctrl-C): catches a
/// stop reported as a fault (`plant_lost`) or as a failed run.
#[test]
fn an_operator_stop_is_a_stop_not_a_fault() {
    use std::os::unix::process::CommandExt;
    let out = out_dir("op-stop");
    let inst = common::instance("op-stop");
    let run = common::bench()
        .args([
            "run",
            "--scenario",
            "dp-calm",
            "--rate-hz",
            "200",
            "--duration",
            "30",
            "--out",
            out.to_str().unwrap_or("."),
            "--instance",
            &inst,
            "--json",
        ])
        .process_group(0)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let group = run.id() as i32;
    wait_for_tick(&out, 300);
    // SAFETY: a signal to the process group the test created.
    unsafe {
        libc::kill(-group, libc::SIGINT);
    }
    let o = wait(run, Duration::from_secs(60));
    assert!(o.status.success(), "{}", text(&o));
    let j = common::json_of(&o);
    assert!(j["stopped"]["tick"].as_u64().is_some(), "{}", j["stopped"]);
    // No fault from the stop itself. A loaded machine's deadline misses are `overload`
    // faults of their own (seen in CI: 67 misses over periods 41–308), not the stop's.
    let not_load: Vec<_> = j["faults"]
        .as_array()
        .map(|a| a.iter().filter(|f| f["kind"] != "overload").collect())
        .unwrap_or_default();
    assert!(not_load.is_empty(), "{}", j["faults"]);
}
