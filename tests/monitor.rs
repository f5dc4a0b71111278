//! `bench monitor --once` against a live `bench run`: attaching by instance, the
//! snapshot's ship, target, misses and percentiles, discovery, and the errors.

mod common;

use common::*;
use std::time::Duration;

/// Catches a monitor that cannot attach to a live run, or whose snapshot lacks the ship,
/// the target, the current, the misses by cause, the stage percentiles, the logger's
/// live counts, the faults and alarms or the real-time settings; one that is not listed by
/// discovery; and one that counts misses the run did not have (each cause's count over
/// its collection must stay within the report's count for the whole run).
#[test]
fn once_json_shows_a_live_run() {
    let inst = instance("monitor");
    let out = out_dir("monitor");
    let run = spawn(&[
        "run",
        "--instance",
        &inst,
        "--rate-hz",
        "200",
        "--duration",
        "8",
        "--controller",
        "pid",
        "--out",
        out.to_str().unwrap_or(""),
    ]);
    let snap = run_ok(&[
        "monitor",
        "--once",
        "--json",
        "--instance",
        &inst,
        "--collect-ms",
        "1500",
        "--wait-s",
        "30",
    ]);
    let listed = run_ok(&["monitor", "--once", "--json"]);
    let report = wait(run, Duration::from_secs(120));
    assert_eq!(report.status.code(), Some(0), "{}", text(&report));

    let s = json_of(&snap);
    assert_eq!(s["instance"], inst.as_str());
    assert!(s["tick"].as_u64().is_some(), "{s}");
    let pos = s["position"].as_array().expect("position");
    assert_eq!(pos.len(), 2);
    assert!(s["target"]["x_m"].as_f64().is_some(), "{s}");
    assert!(s["mode"].as_str().is_some(), "{s}");
    for stage in [
        "core",
        "state_to_command",
        "command_to_plant",
        "wake_lateness",
    ] {
        let l = &s["latency_ns"][stage];
        assert!(l["count"].as_u64().unwrap_or(0) > 0, "{stage}: {l}");
        for q in ["p50", "p99", "max"] {
            assert!(l[q].as_u64().is_some(), "{stage}.{q}: {l}");
        }
    }
    assert!(s["monitor"]["received"][0].as_u64().unwrap_or(0) > 0, "{s}");
    // dp-disturbed's current, from the plant's run description.
    assert!(
        s["current"]["speed_u0"].as_f64().unwrap_or(0.0) > 0.0,
        "{s}"
    );
    assert!(s["current"]["toward_deg"].as_f64().is_some(), "{s}");
    // The logger's live counts: it has received states, and lost none it should have.
    assert!(s["logger"]["received"][0].as_u64().unwrap_or(0) > 0, "{s}");
    assert_eq!(s["logger"]["lost"].as_array().map(Vec::len), Some(4), "{s}");
    // Faults and alarms, and the real-time settings as the processes reported them.
    assert!(s["faults"].is_object(), "{s}");
    assert!(s["alarms"].is_array(), "{s}");
    for k in ["pinned", "fifo", "mlock", "busy_poll"] {
        assert!(s["realtime"][k].is_object(), "realtime.{k}: {s}");
    }
    let causes = [
        "core_overrun",
        "preempted",
        "late_wakeup",
        "ipc",
        "controller_absent",
    ];
    let sum: u64 = causes
        .iter()
        .map(|c| s["misses_by_cause"][c].as_u64().expect("cause count"))
        .sum();
    assert_eq!(s["deadline_misses"].as_u64(), Some(sum));

    let r: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("report.json")).expect("report.json"),
    )
    .expect("report json");
    for c in causes {
        let seen = s["misses_by_cause"][c].as_u64().unwrap_or(0);
        let run_total = r["misses_by_cause"][c].as_u64().unwrap_or(0);
        assert!(seen <= run_total, "{c}: monitor {seen} > run {run_total}");
    }

    let l = json_of(&listed);
    let names: Vec<&str> = l
        .as_array()
        .expect("instance list")
        .iter()
        .filter_map(|i| i["instance"].as_str())
        .collect();
    assert!(names.contains(&inst.as_str()), "{names:?}");
}

fn run_ok(args: &[&str]) -> std::process::Output {
    let o = run(args);
    assert_eq!(o.status.code(), Some(0), "{args:?}: {}", text(&o));
    o
}

/// Catches a monitor that waits forever, or fails with the wrong exit code, when no run
/// appears on the instance: exit 2 and a message naming the instance.
#[test]
fn no_run_on_the_instance_is_exit_2() {
    let inst = instance("monitor-none");
    let o = run(&["monitor", "--once", "--instance", &inst, "--wait-s", "0.5"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains(&inst),
        "{}",
        text(&o)
    );
}

/// Catches bad arguments that are not refused with exit 2 and the flag's name.
#[test]
fn bad_arguments_are_exit_2() {
    for (args, flag) in [
        (
            &["monitor", "--once", "--instance", "a/b"][..],
            "--instance",
        ),
        (
            &["monitor", "--once", "--instance", "x", "--wait-s=-1"],
            "--wait-s",
        ),
        (
            &["monitor", "--once", "--instance", "x", "--collect-ms", "0"],
            "--collect-ms",
        ),
    ] {
        let o = run(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(flag),
            "{}",
            text(&o)
        );
    }
}

/// `tmux -L SOCKET ARGS…` (a private server per test).
fn tmux(sock: &str, args: &[&str]) -> std::process::Output {
    std::process::Command::new("tmux")
        .arg("-L")
        .arg(sock)
        .args(args)
        .output()
        .expect("tmux (Debian package tmux; .ci/run installs it)")
}

/// The arguments of the runs the terminal test compares: 2000 periods at 200 Hz.
fn tui_run_args<'a>(inst: &'a str, out: &'a std::path::Path) -> Vec<&'a str> {
    vec![
        "run",
        "--instance",
        inst,
        "--rate-hz",
        "200",
        "--duration",
        "10",
        "--controller",
        "pid",
        "--out",
        out.to_str().unwrap_or(""),
    ]
}

/// Periods of a [`tui_run_args`] run.
const TUI_PERIODS: u64 = 2000;

/// Misses of a run (report.json, summed over the causes) and the samples its logger
/// lost (summed over the topics).
fn misses_and_losses_of(out: &std::path::Path) -> (u64, u64) {
    let r: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("report.json")).expect("report.json"),
    )
    .expect("report json");
    let misses = ["core_overrun", "late_wakeup", "ipc", "controller_absent"]
        .iter()
        .map(|c| r["misses_by_cause"][c].as_u64().expect("cause count"))
        .sum();
    let lost = ["state", "command", "timing", "tick"]
        .iter()
        .map(|t| r["log"]["logger_lost"][t].as_u64().expect("logger_lost"))
        .sum();
    (misses, lost)
}

/// Catches a terminal UI that does not come up against a live run, does not show the
/// ship, the target, the current, the misses by cause, the stage percentiles, the
/// logger's losses and the real-time settings, or does not quit on `q` (the monitor
/// runs in a detached tmux session, the screen is read with `capture-pane`, `q` is sent
/// with `send-keys`, after the run has ended: the monitor watches the whole run); and a
/// monitor that slows the loop or takes its samples: the run watched must not miss
/// more than `max(2 × m, m + 2 % of its periods)`, `m` the misses of the same run
/// without a monitor just before, and its logger must not lose more than the
/// unwatched run's logger plus 1 % of the periods. A monitor in the loop's way (a
/// blocking publisher, a lock the plant waits on, a subscriber that starves the
/// logger's) misses most periods; the slack is for the shared machine, whose unwatched
/// runs differ from one to the next by up to ~1 %. No timing is asserted.
#[test]
fn the_terminal_ui_shows_a_live_run_and_quits_on_q() {
    // A burst of load from elsewhere on the shared machine (seen in a suite run beside a
    // build: 281 watched against 7 unwatched misses) can hit one run of a pair: up to
    // three pairs are compared, the first within the limits passes. A monitor in the
    // loop's way misses most periods in every pair.
    let mut verdicts = Vec::new();
    for attempt in 0..3 {
        match watched_against_unwatched(attempt) {
            Ok(summary) => {
                eprintln!("monitor comparison (pair {}): {summary}", attempt + 1);
                return;
            }
            Err(why) => verdicts.push(why),
        }
    }
    panic!("every pair failed:\n{}", verdicts.join("\n"));
}

/// One unwatched run, then the same run watched by the terminal UI in tmux. Screen and
/// quit failures panic at once (they are no load effect); miss and loss counts over
/// their limits are returned as the error.
fn watched_against_unwatched(attempt: u32) -> Result<String, String> {
    let bare_inst = instance(&format!("monitor-bare{attempt}"));
    let bare_out = out_dir(&format!("monitor-bare{attempt}"));
    let bare = wait(
        spawn(&tui_run_args(&bare_inst, &bare_out)),
        Duration::from_secs(120),
    );
    assert_eq!(bare.status.code(), Some(0), "{}", text(&bare));
    let (without, without_lost) = misses_and_losses_of(&bare_out);
    let inst = instance(&format!("monitor-tui{attempt}"));
    let out = out_dir(&format!("monitor-tui{attempt}"));
    let sock = format!("{inst}-tmux");
    let monitor = format!("{} monitor --instance {inst}", env!("CARGO_BIN_EXE_bench"));
    let o = tmux(
        &sock,
        &[
            "new-session",
            "-d",
            "-s",
            "m",
            "-x",
            "160",
            "-y",
            "45",
            &monitor,
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let run = spawn(&tui_run_args(&inst, &out));
    let want = [
        "[live]",
        "ship",
        "target",
        "U0) toward",
        "late_wakeup",
        "core_overrun",
        "core ",
        "p99",
        "logger lost: state ",
        "real time: pinned",
    ];
    let start = std::time::Instant::now();
    let mut screen = String::new();
    while start.elapsed() < Duration::from_secs(60) {
        screen = String::from_utf8_lossy(&tmux(&sock, &["capture-pane", "-p", "-t", "m"]).stdout)
            .into_owned();
        if want.iter().all(|w| screen.contains(w)) && screen.contains("tick ") {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let shown = want.iter().all(|w| screen.contains(w));
    // The monitor stays attached until the run is over, then `q`.
    let report = wait(run, Duration::from_secs(120));
    let _ = tmux(&sock, &["send-keys", "-t", "m", "q"]);
    let start = std::time::Instant::now();
    let mut quit = false;
    while start.elapsed() < Duration::from_secs(10) {
        if !tmux(&sock, &["has-session", "-t", "m"]).status.success() {
            quit = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    if !quit {
        let _ = tmux(&sock, &["kill-server"]);
    }
    assert!(shown, "the screen lacks one of {want:?}:\n{screen}");
    assert!(quit, "q did not end the monitor:\n{screen}");
    assert_eq!(report.status.code(), Some(0), "{}", text(&report));
    let (with, with_lost) = misses_and_losses_of(&out);
    let limit = (2 * without).max(without + TUI_PERIODS / 50);
    let lost_limit = without_lost + TUI_PERIODS / 100;
    let summary = format!(
        "misses {with} watched, {without} unwatched (limit {limit}); logger lost \
         {with_lost} watched, {without_lost} unwatched (limit {lost_limit}), of \
         {TUI_PERIODS} periods"
    );
    if with <= limit && with_lost <= lost_limit {
        Ok(summary)
    } else {
        Err(summary)
    }
}
