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
    start_logger_with(inst, out, rate_hz, spawn)
}

/// [`start_logger`], spawned by `spawn_fn` (e.g. with its output on `/dev/full`).
pub fn start_logger_with(
    inst: &str,
    out: &Path,
    rate_hz: &str,
    spawn_fn: fn(&[&str]) -> Child,
) -> (Child, PathBuf) {
    let log = out.join("run.dplog");
    let header = out.join("header.json");
    std::fs::write(&header, "{}").expect("header");
    let logger = spawn_fn(&[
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
    wait_for_file(&log, Duration::from_secs(10));
    (logger, log)
}

/// Waits up to `limit` for `p` to exist; whether it does.
pub fn wait_for_file(p: &Path, limit: Duration) -> bool {
    let t = Instant::now();
    while !p.exists() && t.elapsed() < limit {
        std::thread::sleep(Duration::from_millis(10));
    }
    p.exists()
}

/// Waits up to `limit` for `child` (killing it then) and returns its exit code (`None`
/// for a signal).
pub fn exit_code(mut child: Child, limit: Duration) -> Option<i32> {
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

/// `bench run` on dp-calm for `steps` ticks at `hz` into `out` on a fresh instance, with
/// the JSON report and `extra` arguments; its output.
pub fn bench_run(out: &Path, tag: &str, hz: &str, steps: &str, extra: &[&str]) -> Output {
    let args = bench_run_args(out, tag, hz, &[&["--steps", steps], extra].concat());
    run(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// Spawns `bench run` on dp-calm at `hz` into `out` on a fresh instance, with the JSON
/// report and `extra` arguments (the number of ticks or `--duration` among them).
pub fn spawn_bench_run(out: &Path, tag: &str, hz: &str, extra: &[&str]) -> Child {
    let args = bench_run_args(out, tag, hz, extra);
    spawn(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// `bench run` on dp-calm at `hz` into `out` on a fresh instance named after `tag`,
/// with the JSON report and `extra` arguments.
fn bench_run_args(out: &Path, tag: &str, hz: &str, extra: &[&str]) -> Vec<String> {
    let out = out.to_str().unwrap_or(".");
    let inst = instance(tag);
    let fixed = [
        "run",
        "--scenario",
        "dp-calm",
        "--rate-hz",
        hz,
        "--out",
        out,
        "--instance",
        &inst,
        "--json",
    ];
    fixed.iter().chain(extra).map(|s| s.to_string()).collect()
}

/// The pid of the running `role` from the supervisor's record in `out` (its newest
/// start), waiting up to 20 s for it to appear.
pub fn pid_of(out: &Path, role: &str) -> i32 {
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(20) {
        let (events, _) = bench::recorder::events::read_record(&out.join("faults.jsonl"));
        if let Some(e) = events
            .iter()
            .rev()
            .find(|e| e.role == role && e.event == bench::recorder::events::EventKind::Started)
        {
            return e.pid.unwrap_or(0) as i32;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("no {role} start in {}", out.display());
}

/// Sends `sig` to `pid` (read from the supervisor's record).
pub fn signal(pid: i32, sig: i32) {
    assert!(pid > 0);
    // SAFETY: kill with a pid the test read from the supervisor's record.
    unsafe {
        libc::kill(pid, sig);
    }
}

/// The report's faults of `kind`.
pub fn faults_of<'a>(j: &'a serde_json::Value, kind: &str) -> Vec<&'a serde_json::Value> {
    j["faults"]
        .as_array()
        .map(|a| a.iter().filter(|f| f["kind"] == kind).collect())
        .unwrap_or_default()
}

/// The plant's summary (the last line of `plant.out`).
pub fn plant_summary(out: &Path) -> serde_json::Value {
    let s = std::fs::read_to_string(out.join("plant.out")).unwrap_or_default();
    serde_json::from_str(s.lines().last().unwrap_or("")).unwrap_or_default()
}

/// Waits until the run's live log holds a state of tick `tick` or later (the process
/// start can take seconds on a loaded machine, so a wall-clock sleep does not say where
/// the loop is).
pub fn wait_for_tick(out: &Path, tick: u64) {
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(60) {
        if let Ok(l) = bench::recorder::read_log(&out.join("run.dplog")) {
            if l.states.last().is_some_and(|s| s.seq >= tick) {
                return;
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("the run in {} never reached tick {tick}", out.display());
}

/// The machine's 1-minute load average (for the figures the tests print).
pub fn load1() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|l| l.split(' ').next().map(str::to_string))
        .unwrap_or_else(|| "?".into())
}
