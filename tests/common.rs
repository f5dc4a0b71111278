//! Helpers shared by the multi-process tests: the `bench` binary, unique instances and
//! output folders.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The `bench` executable built for these tests (it re-enters itself as plant,
/// controller and logger).
pub fn bench() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bench"))
}

/// Runs `bench ARGS` and returns its output.
pub fn run(args: &[&str]) -> Output {
    bench().args(args).output().expect("spawn bench")
}

/// A unique instance name per test and process, so parallel tests never share memory.
pub fn instance(tag: &str) -> String {
    let n = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    format!("t-{tag}-{}-{n}", std::process::id())
}

/// A fresh output folder under the target directory's tmp.
pub fn out_dir(tag: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(instance(tag));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("out dir");
    d
}

/// Stdout and stderr as text, for assertion messages.
pub fn text(o: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The JSON a command printed on stdout (a report, a summary); panics with the whole
/// output if it is not JSON.
pub fn json_of(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(o)))
}

/// Spawns `bench ARGS…` with stdout and stderr piped.
pub fn spawn(args: &[&str]) -> Child {
    bench()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn")
}

/// Waits up to `limit` for `child` (then kills it) and collects its output.
pub fn wait(child: Child, limit: Duration) -> Output {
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

/// The JSON summary a process prints as its last stdout line.
pub fn summary(o: &Output) -> serde_json::Value {
    let s = String::from_utf8_lossy(&o.stdout);
    let line = s.lines().last().unwrap_or("");
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {}", text(o)))
}

/// Starts `bench logger` on `inst` writing `out/run.dplog` (with an empty header) and
/// waits up to 10 s until it has created the log, i.e. until it is subscribed.
pub fn start_logger(inst: &str, out: &Path, rate_hz: &str) -> (Child, PathBuf) {
    let log = out.join("run.dplog");
    let header = out.join("header.json");
    std::fs::write(&header, "{}").expect("header");
    let logger = spawn(&[
        "logger",
        "--instance",
        inst,
        "--out",
        log.to_str().unwrap_or(""),
        "--header",
        header.to_str().unwrap_or(""),
        "--rate-hz",
        rate_hz,
    ]);
    let t = Instant::now();
    while !log.exists() && t.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(10));
    }
    (logger, log)
}
