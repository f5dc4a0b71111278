//! Single failures that must stay contained: a console that cannot be written.

mod common;

use std::fs::{File, OpenOptions};
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use common::out_dir;

/// `/dev/full`: every write to it fails with ENOSPC, as a file on a full disk does.
fn dev_full() -> File {
    OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("open /dev/full")
}

/// Spawns `bench ARGS…` with stdout and stderr on `/dev/full`.
fn spawn_on_full(args: &[&str]) -> Child {
    common::bench()
        .args(args)
        .stdin(Stdio::null())
        .stdout(dev_full())
        .stderr(dev_full())
        .spawn()
        .expect("spawn")
}

/// Waits up to `limit` for `child` (killing it then) and returns its exit code.
fn exit_code(mut child: Child, limit: Duration) -> Option<i32> {
    let start = Instant::now();
    loop {
        if let Ok(Some(s)) = child.try_wait() {
            return s.code();
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            return child.wait().ok().and_then(|s| s.code());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Waits up to 10 s for `p` to exist.
fn wait_for_file(p: &Path) {
    let t = Instant::now();
    while !p.exists() && t.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Logger, controller and plant run a whole short run with stdout and stderr on
/// `/dev/full` (a disk that is full): each ends with exit 0 and the log holds every
/// tick. Catches a control process that prints with `println!`/`eprintln!`, which
/// panics ("failed printing to stdout", exit 101) on the first failed write: the plant's
/// progress line and summary, the controller's and the logger's summaries.
#[test]
fn a_full_disk_under_stdout_and_stderr_stops_no_control_process() {
    let out = out_dir("dev-full");
    let inst = common::instance("dev-full");
    let log = out.join("run.dplog");
    let header = out.join("header.json");
    std::fs::write(&header, "{}").expect("header");
    let logger = spawn_on_full(&[
        "logger",
        "--instance",
        &inst,
        "--out",
        log.to_str().unwrap_or(""),
        "--header",
        header.to_str().unwrap_or(""),
        "--rate-hz",
        "100",
    ]);
    wait_for_file(&log);
    let controller = spawn_on_full(&[
        "controller",
        "run",
        "--instance",
        &inst,
        "--scenario",
        "dp-calm",
    ]);
    let plant = spawn_on_full(&[
        "plant",
        "run",
        "--instance",
        &inst,
        "--scenario",
        "dp-calm",
        "--rate-hz",
        "100",
        "--steps",
        "200",
        "--progress",
    ]);
    let p = exit_code(plant, Duration::from_secs(60));
    let c = exit_code(controller, Duration::from_secs(20));
    let l = exit_code(logger, Duration::from_secs(20));
    assert_eq!(
        (p, c, l),
        (Some(0), Some(0), Some(0)),
        "plant, controller, logger"
    );
    let run = bench::recorder::read_log(&log).expect("log");
    assert_eq!(run.ticks.len(), 200, "every tick logged");
    assert!(!run.truncated, "the log was closed cleanly");
}
