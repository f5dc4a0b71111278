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
    let cases: [(&[&str], &str); 11] = [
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
        (&["plant", "run", "--steps", "0"], "--steps"),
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

/// `bench run --restart-on-crash` at `hz` with its controller SIGKILLed once the log
/// shows tick `kill_tick`.
fn supervised_controller_kill(tag: &str, hz: &str, duration: &str, kill_tick: u64, extra: &[&str]) {
    // A loaded machine stalls a 1 kHz loop for milliseconds: not beside another loop test.
    let _serial = timing_lock();
    let out = out_dir(tag);
    let inst = common::instance(tag);
    let mut args = vec![
        "run",
        "--scenario",
        "dp-calm",
        "--rate-hz",
        hz,
        "--duration",
        duration,
        "--restart-on-crash",
        "--out",
        out.to_str().unwrap_or("."),
        "--instance",
        &inst,
        "--json",
    ];
    args.extend_from_slice(extra);
    let run = spawn(&args);
    let pid = pid_of(&out, "plant");
    let ctl = pid_of(&out, "controller");
    assert!(pid > 0);
    wait_for_tick(&out, kill_tick);
    sigkill(ctl);
    let o = wait(run, Duration::from_secs(180));
    assert!(o.status.success(), "{}", text(&o));
    let j = common::json_of(&o);
    // The kill is one `controller_lost` from the supervisor's record. A shared 2-core
    // machine can also stall the controller for a few periods (seen in CI at 1 kHz:
    // "no controller answered periods 5580–5584 (5 misses; no supervisor record)"):
    // such faults are derived from the misses and tolerated here, never the kill twice.
    let all_lost = faults_of(&j, "controller_lost");
    let (lost, stalls): (Vec<_>, Vec<_>) = all_lost.into_iter().partition(|f| {
        !f["detail"]
            .as_str()
            .unwrap_or("")
            .contains("no supervisor record")
    });
    if !stalls.is_empty() {
        eprintln!(
            "{tag}: {} controller stalls without a kill: {stalls:?}",
            stalls.len()
        );
    }
    let restarted = faults_of(&j, "controller_restarted");
    assert_eq!(lost.len(), 1, "{}", j["faults"]);
    assert_eq!(restarted.len(), 1, "{}", j["faults"]);
    let f = lost[0];
    assert!(
        f["detail"].as_str().unwrap_or("").contains("SIGKILL"),
        "{f}"
    );
    // The plant notices at the first deadline the dead controller leaves unanswered.
    assert!(
        f["detected_after_ticks"].as_u64().is_some_and(|d| d <= 2),
        "{f}"
    );
    // The new controller warms up and is back in automatic control within 10 s.
    let rec = f["recovered_after_ticks"].as_u64().unwrap_or(u64::MAX);
    let rate: f64 = hz.parse().unwrap_or(200.0);
    assert!((rec as f64) < 10.0 * rate, "{f}");
    // Killed once on station (dp-calm settles in about 2000 ticks)…
    let start = f["start_error_l"].as_f64().unwrap_or(f64::MAX);
    assert!(start < 0.2, "not on station when killed: {f}");
    assert!(f["max_excursion_l"].as_f64().is_some(), "{f}");
    // The plant went to its safe command while no controller answered.
    assert!(
        f["detail"].as_str().unwrap_or("").contains("safe command"),
        "{f}"
    );
    // …and the ship is back on station at the end.
    let end = j["control"]["final_pos_err_L"].as_f64().unwrap_or(f64::MAX);
    assert!(end < 0.1, "final error {end} L: {}", j["control"]);
    let ps = plant_summary(&out);
    assert!(ps["safe_ticks"].as_u64().unwrap_or(0) > 0, "{ps}");
    eprintln!(
        "{tag}: detected after {} ticks, automatic again after {rec} ticks ({:.3} s), distance from station {:.4} L at the kill, largest {:.4} L, end {:.4} L; plant {ps}",
        f["detected_after_ticks"],
        rec as f64 / rate,
        f["start_error_l"].as_f64().unwrap_or(f64::NAN),
        f["max_excursion_l"].as_f64().unwrap_or(f64::NAN),
        end
    );
}

/// A SIGKILLed controller at 200 Hz: catches a supervisor that does not restart it, a
/// restart blocked by the dead node's stale resources, a plant that does not go safe,
/// or a report without the fault's detection, recovery and excursion.
#[test]
fn a_killed_controller_at_200_hz_is_restarted_and_the_ship_returns_to_station() {
    // dp-calm settles on station in about 2000 ticks: kill after that.
    supervised_controller_kill("sup-200", "200", "18", 2200, &[]);
}

/// The same at 1 kHz, where the restart and warm-up span many more ticks: catches a
/// recovery that only works when the loop is slow.
#[test]
fn a_killed_controller_at_1_khz_is_restarted_and_the_ship_returns_to_station() {
    // At 1 kHz the restart spans about 200 ticks of ship time on the safe command and the
    // ship drifts past the default 0.5 L position alarm (a `position_lost`, exit 1; see
    // docs/faults.md): the limit is raised here, the recovery is what is tested.
    supervised_controller_kill("sup-1k", "1000", "8", 2500, &["--position-alarm-l", "5"]);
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

/// `bench run` whose plant is SIGKILLed: catches a run that exits 0, does not name the
/// signal, leaves no report of what was logged, or whose logger is not stopped cleanly
/// (its log must end with the End trailer).
#[test]
fn bench_run_with_a_killed_plant_fails_naming_the_signal_and_reports_the_log() {
    let out = out_dir("run-kill-plant");
    let inst = common::instance("run-kill-plant");
    let run = spawn(&[
        "run",
        "--scenario",
        "dp-calm",
        "--rate-hz",
        "200",
        "--duration",
        "20",
        "--out",
        out.to_str().unwrap_or("."),
        "--instance",
        &inst,
        "--json",
    ]);
    let plant = pid_of(&out, "plant");
    std::thread::sleep(Duration::from_secs(2));
    sigkill(plant);
    let o = wait(run, Duration::from_secs(60));
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("SIGKILL"), "{e}");
    let j = common::json_of(&o);
    let lost = faults_of(&j, "plant_lost");
    assert_eq!(lost.len(), 1, "{}", j["faults"]);
    assert!(j["steps"].as_u64().unwrap_or(0) > 100, "{j}");
    assert!(
        j["log"]["truncated"] == false,
        "the logger was not stopped cleanly: {}",
        j["log"]
    );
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
    assert!(killed.status.success(), "{}", text(&killed));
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
/// the OS scheduling (late wake-ups, preempted core) caused them.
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
        assert!(!faults_of(&j, "overload").is_empty(), "{}", j["faults"]);
    }
}

// The probe set: SIGKILL, SIGTERM and a 3 s SIGSTOP of each role under
// `bench run --restart-on-crash` (docs/faults.md, the single-failure table).

/// What a probe does to its process.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Act {
    /// SIGTERM: the process ends cleanly, exit 0, long before the run's end.
    Term,
    /// SIGSTOP, 3 s, SIGCONT: a hang.
    Stop3s,
}

/// `bench run --restart-on-crash` on dp-calm at `hz` for `duration` s, with `act` done to
/// `role` once the live log shows tick `at`; the run's output, its JSON report (`Null`
/// if it printed none) and its folder.
fn probe(
    tag: &str,
    hz: &str,
    duration: &str,
    role: &str,
    act: Act,
    at: u64,
) -> (std::process::Output, serde_json::Value, std::path::PathBuf) {
    let _serial = timing_lock();
    let out = out_dir(tag);
    let inst = common::instance(tag);
    let run = spawn(&[
        "run",
        "--scenario",
        "dp-calm",
        "--rate-hz",
        hz,
        "--duration",
        duration,
        "--restart-on-crash",
        "--out",
        out.to_str().unwrap_or("."),
        "--instance",
        &inst,
        "--json",
    ]);
    let pid = pid_of(&out, role);
    wait_for_tick(&out, at);
    match act {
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
    let j = serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null);
    (o, j, out)
}

/// The one fault of `kind` (panics with every fault otherwise).
fn one<'a>(j: &'a serde_json::Value, kind: &str) -> &'a serde_json::Value {
    let f = faults_of(j, kind);
    assert_eq!(f.len(), 1, "{kind}: {}", j["faults"]);
    f[0]
}

/// Prints a probe's row of the single-failure table.
fn row(name: &str, o: &std::process::Output, f: &serde_json::Value, hz: f64) {
    let ticks = |k: &str| {
        f[k].as_u64()
            .map_or("-".into(), |v| format!("{v} ({:.3} s)", v as f64 / hz))
    };
    eprintln!(
        "ROW {name}: detected after {}, recovered after {}, max excursion {} L (from {} L), exit {:?}; {}",
        ticks("detected_after_ticks"),
        ticks("recovered_after_ticks"),
        f["max_excursion_l"],
        f["start_error_l"],
        o.status.code(),
        f["detail"]
    );
}

/// Checks a controller probe: the fault `kind`, one restart, automatic control again,
/// its excursion, and the controller-fault alarm.
fn controller_restarted<'a>(
    o: &std::process::Output,
    j: &'a serde_json::Value,
    kind: &str,
) -> &'a serde_json::Value {
    assert!(o.status.success(), "{}", text(o));
    let f = one(j, kind);
    assert_eq!(
        faults_of(j, "controller_restarted").len(),
        1,
        "{}",
        j["faults"]
    );
    assert!(f["recovered_after_ticks"].as_u64().is_some(), "{f}");
    assert!(f["detected_after_ticks"].as_u64().is_some(), "{f}");
    assert!(f["max_excursion_l"].as_f64().is_some(), "{f}");
    let alarms = j["alarms"].to_string();
    assert!(alarms.contains("controller_fault"), "{alarms}");
    f
}

/// SIGTERM to the controller at 200 Hz: it exits 0 long before the plant's final state.
/// Catches a supervisor that records that as a normal end and never restarts it (the
/// ship ended 93 L off with exit 0).
#[test]
fn a_terminated_controller_at_200_hz_is_restarted() {
    let (o, j, _) = probe("term-ctl", "200", "14", "controller", Act::Term, 2200);
    let f = controller_restarted(&o, &j, "controller_lost");
    assert!(
        f["detail"]
            .as_str()
            .unwrap_or("")
            .contains("exit code 0 before the plant's final state"),
        "{f}"
    );
    row("controller SIGTERM 200 Hz", &o, f, 200.0);
}

/// A controller SIGSTOPped for 3 s at 200 Hz: it still exists but answers nothing.
/// Catches a supervisor without a watchdog (601 misses reported as overload, no
/// controller fault, the ship 14 L off) and a hang not killed and restarted.
#[test]
fn a_hung_controller_at_200_hz_is_declared_hung_killed_and_restarted() {
    let (o, j, out) = probe("stop-ctl", "200", "14", "controller", Act::Stop3s, 2200);
    let f = controller_restarted(&o, &j, "controller_hung");
    assert!(
        f["detail"]
            .as_str()
            .unwrap_or("")
            .contains("killed and restarted"),
        "{f}"
    );
    assert!(
        faults_of(&j, "controller_lost").is_empty(),
        "{}",
        j["faults"]
    );
    let (events, _) = bench::recorder::events::read_record(&out.join("faults.jsonl"));
    assert!(events
        .iter()
        .any(|e| e.role == "controller" && e.event == bench::recorder::events::EventKind::Hung));
    row("controller SIGSTOP 3 s 200 Hz", &o, f, 200.0);
}

/// The same hang at 1 kHz (the hang limit, 100 ms, is then 100 ticks): catches a
/// watchdog that only works when the loop is slow.
#[test]
fn a_hung_controller_at_1_khz_is_declared_hung_killed_and_restarted() {
    let (o, j, _) = probe("stop-ctl-1k", "1000", "8", "controller", Act::Stop3s, 2500);
    // At 1 kHz the outage spans hundreds of ticks of ship time on the safe command: the
    // ship may pass the 0.5 L position alarm (docs/faults.md), a failure of the run.
    let f = one(&j, "controller_hung");
    assert!(
        f["detail"]
            .as_str()
            .unwrap_or("")
            .contains("killed and restarted"),
        "{f}"
    );
    assert!(f["recovered_after_ticks"].as_u64().is_some(), "{f}");
    let lost = faults_of(&j, "position_lost");
    assert_eq!(
        o.status.code(),
        Some(if lost.is_empty() { 0 } else { 1 }),
        "{}",
        text(&o)
    );
    row("controller SIGSTOP 3 s 1 kHz", &o, f, 1000.0);
}

/// SIGTERM to the logger: catches a logger end before the plant's final state taken for
/// a normal end (not restarted, the report blaming `plant_lost`).
#[test]
fn a_terminated_logger_is_restarted_into_a_new_segment() {
    let (o, j, out) = probe("term-log", "200", "6", "logger", Act::Term, 400);
    assert!(o.status.success(), "{}", text(&o));
    let f = one(&j, "logger_lost");
    assert!(
        f["detail"]
            .as_str()
            .unwrap_or("")
            .contains("exit code 0 before"),
        "{f}"
    );
    assert_eq!(
        faults_of(&j, "logger_restarted").len(),
        1,
        "{}",
        j["faults"]
    );
    assert!(faults_of(&j, "plant_lost").is_empty(), "{}", j["faults"]);
    assert!(out.join("run.1.dplog").exists());
    row("logger SIGTERM 200 Hz", &o, f, 200.0);
}

/// A logger SIGSTOPped for 3 s: catches a hung logger that is never noticed (the loop
/// does not wait for it, so nothing else would show it) or not replaced.
#[test]
fn a_hung_logger_is_declared_hung_and_restarted() {
    let (o, j, out) = probe("stop-log", "200", "8", "logger", Act::Stop3s, 400);
    assert!(o.status.success(), "{}", text(&o));
    let f = one(&j, "logger_hung");
    assert!(
        f["detail"]
            .as_str()
            .unwrap_or("")
            .contains("killed and restarted"),
        "{f}"
    );
    assert_eq!(
        faults_of(&j, "logger_restarted").len(),
        1,
        "{}",
        j["faults"]
    );
    assert!(
        faults_of(&j, "controller_lost").is_empty(),
        "{}",
        j["faults"]
    );
    assert!(out.join("run.1.dplog").exists());
    assert!(
        j["alarms"].to_string().contains("logging_fault"),
        "{}",
        j["alarms"]
    );
    row("logger SIGSTOP 3 s 200 Hz", &o, f, 200.0);
}

/// SIGTERM to the plant: it publishes a final state and exits 0 after a fraction of its
/// ticks. Catches a run that then reports "faults: none", "log complete" and exit 0.
#[test]
fn a_terminated_plant_fails_the_run() {
    let (o, j, _) = probe("term-plant", "200", "6", "plant", Act::Term, 400);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("before its planned ticks"), "{e}");
    let f = one(&j, "plant_lost");
    assert!(
        f["detail"]
            .as_str()
            .unwrap_or("")
            .contains("before its planned ticks"),
        "{f}"
    );
    assert!(j["steps"].as_u64().unwrap_or(u64::MAX) < 1200, "{j}");
    row("plant SIGTERM 200 Hz", &o, f, 200.0);
}

/// A plant SIGSTOPped for 3 s: catches a stall that is not its own fault (it read as
/// overload) or has no length. The plant is never killed: the run goes on after it.
#[test]
fn a_stalled_plant_is_its_own_fault_with_its_length() {
    let (o, j, _) = probe("stop-plant", "200", "6", "plant", Act::Stop3s, 400);
    assert!(o.status.success(), "{}", text(&o));
    let f = one(&j, "plant_stalled");
    // SIGSTOP to SIGCONT is 3 s: the stall cannot be shorter than that less the
    // last tick's period.
    let d = f["duration_s"].as_f64().unwrap_or(0.0);
    assert!(d >= 2.9, "{f}");
    assert!(f["recovered_after_ticks"].as_u64().is_some(), "{f}");
    assert!(
        faults_of(&j, "controller_lost").is_empty(),
        "{}",
        j["faults"]
    );
    assert!(
        faults_of(&j, "controller_hung").is_empty(),
        "{}",
        j["faults"]
    );
    row("plant SIGSTOP 3 s 200 Hz", &o, f, 200.0);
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
