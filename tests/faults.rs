//! Faults and bad input across processes: a killed logger, a second plant on the same
//! instance, bad arguments.

mod common;

use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use common::{out_dir, run, text};

fn spawn(args: &[&str]) -> Child {
    common::bench()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn")
}

fn wait(child: Child, limit: Duration) -> std::process::Output {
    let start = Instant::now();
    let mut child = child;
    loop {
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().expect("output")
}

fn summary(o: &std::process::Output) -> serde_json::Value {
    let s = String::from_utf8_lossy(&o.stdout);
    let line = s.lines().last().unwrap_or("");
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {}", text(o)))
}

/// The logger is killed with SIGKILL mid-run: the plant still runs every tick with no
/// deadline miss, and the log written so far is readable and marked truncated.
#[test]
fn killing_the_logger_does_not_disturb_the_loop() {
    let out = out_dir("kill-logger");
    let inst = common::instance("kill-logger");
    let log = out.join("run.dplog");
    let header = out.join("header.json");
    std::fs::write(&header, "{}").expect("header");
    let logger = spawn(&[
        "logger",
        "--instance",
        &inst,
        "--out",
        log.to_str().unwrap_or(""),
        "--header",
        header.to_str().unwrap_or(""),
        "--rate-hz",
        "1000",
    ]);
    let t = Instant::now();
    while !log.exists() && t.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(10));
    }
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

#[test]
fn bad_arguments_are_named_with_exit_code_2() {
    let cases: [(&[&str], &str); 5] = [
        (
            &["run", "--vessel", "/nonexistent/v.toml"],
            "/nonexistent/v.toml",
        ),
        (&["run", "--scenario", "dp-nowhere"], "dp-nowhere"),
        (&["run", "--rate-hz", "0"], "--rate-hz"),
        (&["plant", "run", "--rate-hz", "0"], "--rate-hz"),
        (&["controller", "run", "--instance", "bad/name"], "bad/name"),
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
