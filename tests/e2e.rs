//! End-to-end runs of the real processes: `bench run` starts logger, controller and
//! plant as separate OS processes over iceoryx2 on a unique instance.

mod common;

use bench::recorder::read_log;

use common::{out_dir, run, text};
use shared::StateSample;

fn states_by_seq(states: &[StateSample]) -> Vec<StateSample> {
    // Tick 0 is republished until the controller answers it: keep one state per seq.
    let mut v: Vec<StateSample> = Vec::new();
    for s in states {
        if v.last().is_none_or(|l| s.seq > l.seq) {
            v.push(*s);
        }
    }
    v
}

#[test]
fn a_short_run_prints_a_report_with_every_documented_key() {
    let out = out_dir("short");
    let inst = common::instance("short");
    let o = run(&[
        "run",
        "--steps",
        "150",
        "--rate-hz",
        "200",
        "--out",
        out.to_str().unwrap_or("."),
        "--instance",
        &inst,
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let j = common::json_of(&o);
    assert_eq!(j["steps"].as_u64(), Some(150), "{j}");
    assert_eq!(j["schema_version"].as_u64(), Some(3), "{j}");
    for k in [
        "core_overrun",
        "preempted",
        "late_wakeup",
        "ipc",
        "controller_absent",
    ] {
        assert!(j["misses_by_cause"][k].is_u64(), "{k}: {j}");
    }
    // Every scheduled period is in time, missed or unknown, and every miss has a cause.
    let n = |k: &str| j[k].as_u64().unwrap_or(u64::MAX);
    assert_eq!(
        n("periods_in_time") + n("deadline_misses") + n("unknown_periods"),
        n("periods_scheduled"),
        "{j}"
    );
    assert_eq!(
        n("deadline_misses"),
        n("missed_ticks") + n("skipped_periods"),
        "{j}"
    );
    let causes: u64 = [
        "core_overrun",
        "preempted",
        "late_wakeup",
        "ipc",
        "controller_absent",
    ]
    .iter()
    .map(|k| j["misses_by_cause"][k].as_u64().unwrap_or(0))
    .sum();
    assert_eq!(causes, n("deadline_misses"), "{j}");
    assert!(j["run"]["deadline"].is_string(), "{j}");
    for name in [
        "train",
        "predict",
        "optimise",
        "core",
        "state_to_command",
        "command_to_plant",
        "wake_lateness",
        "wait_overshoot",
    ] {
        // No wait overshoot without misses (or from a plant that does not record its
        // wait end): its quantiles are null then.
        let empty = j["latency_ns"][name]["count"] == 0 && name == "wait_overshoot";
        for q in ["p50", "p90", "p99", "p999", "max", "mean", "count"] {
            let v = &j["latency_ns"][name][q];
            assert!(v.is_number() || (empty && v.is_null()), "{name}.{q}: {j}");
        }
        assert!(out.join(format!("{name}.hgrm")).exists(), "{name}.hgrm");
    }
    assert!(
        j["latency_ns"]["core"]["count"].as_u64().unwrap_or(0) >= 100,
        "{j}"
    );
    for k in ["final_pos_err_L", "hold_rms_pos_err_L", "mean_pose_error_E"] {
        assert!(j["control"][k].is_number(), "control.{k}: {j}");
    }
    for k in [
        "records",
        "dropped",
        "seq_gaps",
        "unanswered",
        "bad_records",
    ] {
        assert!(j["log"][k].is_u64(), "log.{k}: {j}");
    }
    for k in ["state", "command", "timing", "tick"] {
        assert!(
            j["log"]["logger_lost"][k].is_u64(),
            "log.logger_lost.{k}: {j}"
        );
    }
    for k in ["pinned", "fifo", "mlock", "busy_poll"] {
        assert!(!j["realtime"][k].is_null(), "realtime.{k}: {j}");
    }
    assert!(out.join("latency.hlog").exists() && out.join("report.json").exists());
}

/// Lock-step over three processes gives the same trajectory as the in-process run (and
/// the text report lists its files once).
#[test]
fn lockstep_run_reproduces_the_in_process_trajectory() {
    let steps = 300u64;
    let out = out_dir("lockstep");
    let inst = common::instance("lockstep");
    let o = run(&[
        "run",
        "--lockstep",
        "--steps",
        &steps.to_string(),
        "--scenario",
        "dp-disturbed",
        "--out",
        out.to_str().unwrap_or("."),
        "--instance",
        &inst,
    ]);
    assert!(o.status.success(), "{}", text(&o));
    // The text report lists its files once (bench run used to print the list again).
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(stdout.matches("files in").count(), 1, "{stdout}");
    let log = read_log(&out.join("run.dplog")).expect("run log");
    let states = states_by_seq(&log.states);
    assert_eq!(
        states.len() as u64,
        steps + 1,
        "one state per tick plus the final one"
    );

    // The same scenario, vessel and controller configuration in-process.
    let mut sc = shared::Scenario::builtin("dp-disturbed").unwrap();
    sc.scenario.duration = steps as f64 * sc.scenario.dt;
    let vessel = shared::VesselConfig::mariner();
    let mut keeper =
        controller::cli::build_arma(controller::arma::ArmaConfig::default(), &sc, &vessel).unwrap();
    let r = bench::sim::run(&sc, &vessel, &mut keeper).unwrap();
    assert_eq!(r.steps.len(), states.len());
    let l = vessel.vessel.length_m;
    let mut worst = 0.0f64;
    for (a, b) in states.iter().zip(&r.steps) {
        worst = worst.max((a.x / l - b.x).abs()).max((a.y / l - b.y).abs());
        assert_eq!(a.rudder, b.rudder, "seq {}", a.seq);
    }
    assert!(worst <= 1e-12, "trajectories differ by {worst} L");
}

#[test]
fn parallel_runs_do_not_interfere() {
    let spawn = |tag: &str| {
        let out = out_dir(tag);
        let inst = common::instance(tag);
        let child = common::bench()
            .args([
                "run",
                "--lockstep",
                "--steps",
                "200",
                "--out",
                out.to_str().unwrap_or("."),
                "--instance",
                &inst,
            ])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("spawn");
        (out, child)
    };
    let (out_a, a) = spawn("par-a");
    let (out_b, b) = spawn("par-b");
    let (oa, ob) = (
        a.wait_with_output().expect("a"),
        b.wait_with_output().expect("b"),
    );
    assert!(oa.status.success(), "{}", text(&oa));
    assert!(ob.status.success(), "{}", text(&ob));
    let la = read_log(&out_a.join("run.dplog")).expect("log a");
    let lb = read_log(&out_b.join("run.dplog")).expect("log b");
    let (sa, sb) = (states_by_seq(&la.states), states_by_seq(&lb.states));
    assert_eq!(sa.len(), 201);
    assert_eq!(sb.len(), 201);
    // Deterministic and isolated: both runs see exactly the same trajectory.
    for (x, y) in sa.iter().zip(&sb) {
        assert_eq!((x.seq, x.x, x.y, x.psi), (y.seq, y.x, y.y, y.psi));
    }
}

/// A run with the shipped vessel file behaves as one with the built-in vessel.
#[test]
fn a_run_with_a_vessel_file_matches_the_builtin_vessel() {
    let vessel = concat!(env!("CARGO_MANIFEST_DIR"), "/../vessels/mariner.toml");
    let mut logs = Vec::new();
    for (tag, extra) in [("vessel-file", Some(vessel)), ("vessel-builtin", None)] {
        let out = out_dir(tag);
        let inst = common::instance(tag);
        let mut args = vec![
            "run",
            "--lockstep",
            "--steps",
            "80",
            "--out",
            out.to_str().unwrap_or("."),
            "--instance",
            &inst,
        ];
        if let Some(v) = extra {
            args.extend(["--vessel", v]);
        }
        let o = run(&args);
        assert!(o.status.success(), "{}", text(&o));
        logs.push(read_log(&out.join("run.dplog")).expect("log"));
    }
    let (a, b) = (
        states_by_seq(&logs[0].states),
        states_by_seq(&logs[1].states),
    );
    assert_eq!(a.len(), 81);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!((x.seq, x.x, x.y, x.psi), (y.seq, y.x, y.y, y.psi));
    }
}

/// Catches `bench`'s role subcommands treating help and version as errors (they printed
/// the help on stderr after "error:" with exit 2) and a usage error reported as
/// "error: error: …": help and version go to stdout with exit 0, and an unknown flag is
/// one `error:` with exit 2.
#[test]
fn role_subcommands_print_help_and_version_like_their_binaries() {
    for args in [
        &["plant", "run", "--help"][..],
        &["controller", "run", "--help"][..],
        &["sensor-bridge", "decode", "--help"][..],
        &["sensor-bridge", "--version"][..],
    ] {
        let o = run(args);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", text(&o));
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(!out.is_empty() && !out.contains("error"), "{args:?}: {out}");
    }
    let o = run(&["plant", "run", "--bogus"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("--bogus") && !e.contains("error: error"), "{e}");
}

/// Catches the panic (exit 101 and a backtrace) of a `bench` command whose output is
/// piped into a reader that has gone (`bench sim --json | head -c 0`): the binary must end
/// quietly, as a Unix filter does on SIGPIPE.
#[test]
fn output_into_a_closed_pipe_ends_quietly() {
    use std::os::unix::process::ExitStatusExt;
    use std::process::Stdio;
    let mut child = common::bench()
        .args([
            "sim",
            "--scenario",
            "dp-calm",
            "--controller",
            "pid",
            "--json",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn bench");
    // Close the read end before the command writes anything.
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("wait");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_ne!(out.status.code(), Some(101), "{stderr}");
    assert_eq!(
        out.status.signal(),
        Some(libc::SIGPIPE),
        "{:?} {stderr}",
        out.status
    );
}

/// Catches a run started by hand (`bench logger`, `bench controller run`, `bench plant
/// run` on one instance, as the README offers) reporting less than `bench run` with the
/// same settings: "scenario ?, controller ?, mode ?, period 0", no station-keeping
/// figures. The processes' own run descriptions must fill the log's header.
#[test]
fn a_run_started_by_hand_reports_what_bench_run_reports() {
    use std::process::Stdio;
    let steps = "300";
    let common_args = ["--scenario", "dp-calm"];
    // bench run.
    let out_run = out_dir("byrun");
    let inst = common::instance("byrun");
    let o = run(&[
        "run",
        "--scenario",
        "dp-calm",
        "--controller",
        "pid",
        "--rate-hz",
        "200",
        "--steps",
        steps,
        "--out",
        out_run.to_str().unwrap_or("."),
        "--instance",
        &inst,
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let by_run = common::json_of(&o);

    // By hand: logger first (no header), then controller, then plant.
    let out_hand = out_dir("byhand");
    let inst = common::instance("byhand");
    let log = out_hand.join("run.dplog");
    let spawn = |args: &[&str]| {
        common::bench()
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn")
    };
    let logger = spawn(&[
        "logger",
        "--instance",
        &inst,
        "--out",
        log.to_str().unwrap_or("run.dplog"),
        "--max-seconds",
        "60",
    ]);
    let t0 = std::time::Instant::now();
    while !log.exists() && t0.elapsed().as_secs() < 10 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let mut ctl_args = vec![
        "controller",
        "run",
        "--instance",
        &inst,
        "--controller",
        "pid",
    ];
    ctl_args.extend(common_args);
    let controller = spawn(&ctl_args);
    let mut plant_args = vec![
        "plant",
        "run",
        "--instance",
        &inst,
        "--rate-hz",
        "200",
        "--steps",
        steps,
    ];
    plant_args.extend(common_args);
    let plant = spawn(&plant_args);
    for (name, child) in [
        ("plant", plant),
        ("controller", controller),
        ("logger", logger),
    ] {
        let o = child.wait_with_output().expect("wait");
        assert!(o.status.success(), "{name}: {}", text(&o));
    }
    let o = run(&["report", out_hand.to_str().unwrap_or("."), "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let by_hand = common::json_of(&o);

    for k in [
        "scenario",
        "controller",
        "mode",
        "period_ns",
        "deadline_ns",
        "deadline_fraction",
        "steps_planned",
    ] {
        assert_eq!(by_hand["run"][k], by_run["run"][k], "run.{k}: {by_hand}");
    }
    assert_eq!(by_hand["run"]["scenario"], "dp-calm", "{by_hand}");
    assert_eq!(by_hand["run"]["controller"], "pid", "{by_hand}");
    assert_eq!(by_hand["run"]["period_ns"], 5_000_000, "{by_hand}");
    for k in ["final_pos_err_L", "hold_rms_pos_err_L", "mean_pose_error_E"] {
        assert!(by_hand["control"][k].is_number(), "control.{k}: {by_hand}");
        assert!(by_run["control"][k].is_number(), "control.{k}: {by_run}");
    }
    for k in ["pinned", "fifo", "mlock", "busy_poll"] {
        assert_eq!(
            by_hand["realtime"][k], by_run["realtime"][k],
            "realtime.{k}"
        );
    }
}

/// `bench run` on a scenario with `[sensors]` (GNSS and gyro only, noisy, dropouts):
/// the plant publishes what the instruments report and writes its truth file, and the
/// report judges the station keeping on the truth — the same hold figure, to 1e-9, as
/// the in-process `bench sim` of the scenario (lock-step: the controller answers every
/// state, so both runs are the same closed loop). Catches a plant that publishes the
/// exact state whatever the scenario's instruments (the earlier "direct" GNSS + gyro
/// figures were exact-instrument runs), a report judged on the measured states, and a
/// truth file that is not the plant's.
#[test]
fn a_run_with_instruments_publishes_measured_states_and_is_judged_on_the_truth() {
    let out = common::out_dir("run-sensors");
    let inst = common::instance("run-sensors");
    let sc = "scenarios/dp-disturbed-gnss-gyro.toml";
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let scenario = root.join(sc);
    let scenario = scenario.to_str().unwrap_or(sc);
    let o = common::run(&[
        "run",
        "--lockstep",
        "--scenario",
        scenario,
        "--out",
        out.to_str().unwrap_or("."),
        "--instance",
        &inst,
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let j = common::json_of(&o);
    assert_eq!(j["control_source"], "vessel truth (truth.csv)", "{j}");
    let truth = std::fs::read_to_string(out.join("truth.csv")).expect("truth.csv");
    // A row per tick, and the final state's.
    let rows = truth.lines().count() as u64 - 1;
    assert_eq!(rows, j["steps"].as_u64().unwrap_or(0) + 1, "truth rows");
    let measured = j["control_measured"]["hold_rms_pos_err_L"]
        .as_f64()
        .unwrap_or(f64::NAN);
    let on_truth = j["control"]["hold_rms_pos_err_L"]
        .as_f64()
        .unwrap_or(f64::NAN);
    assert!(
        (measured - on_truth).abs() > 1e-6,
        "the measured states are the truth: {measured} {on_truth}"
    );
    let s = common::run(&["sim", "--scenario", scenario, "--json"]);
    assert!(s.status.success(), "{}", text(&s));
    let sim = common::json_of(&s);
    let in_process = sim["hold_rms_pos_err_L"].as_f64().unwrap_or(f64::NAN);
    assert!(
        (on_truth - in_process).abs() < 1e-9,
        "bench run {on_truth} against bench sim {in_process}"
    );
}

/// Catches `bench ipc` failing over any transport (an event wake-up that loses a
/// notification times out: "the echo peer did not answer"), a pause that is not
/// recorded, or a transport missing from the report: a short run with a 200 µs pause
/// before each request, every transport's quantiles numbers.
#[test]
fn bench_ipc_runs_every_transport_with_a_pause() {
    let o = run(&["ipc", "--samples", "300", "--gap-us", "200", "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let j = common::json_of(&o);
    assert_eq!(j["gap_us"].as_u64(), Some(200), "{j}");
    for t in ["iceoryx2_busy", "udp_busy", "iceoryx2_event", "udp", "uds"] {
        for q in ["p50", "p99", "max"] {
            assert!(j[t][q].as_u64().is_some_and(|v| v > 0), "{t}.{q}: {j}");
        }
    }
}
