//! Bad samples across processes: the real plant publishes corrupted states
//! (`plant run --inject-bad`), the real controller must reject each one with its cause,
//! hold its last valid command, and recover; the logger's record shows it.

mod common;

use std::time::Duration;

use common::{out_dir, run, spawn, summary, text, wait};
use shared::sample::{rejection, Mode};

/// The injected ticks: (kind, tick, the `seq` the state carries, the expected cause).
const PLAN: [(&str, u64, u64, u32); 7] = [
    ("nan", 100, 100, rejection::NON_FINITE),
    ("inf", 130, 130, rejection::NON_FINITE),
    ("range", 160, 160, rejection::OUT_OF_RANGE),
    ("heading", 190, 190, rejection::OUT_OF_RANGE),
    ("jump", 220, 220, rejection::IMPLAUSIBLE_JUMP),
    ("repeat-seq", 250, 249, rejection::OUT_OF_SEQUENCE),
    ("old-seq", 280, 270, rejection::OUT_OF_SEQUENCE),
];
const STEPS: u64 = 400;

/// Every kind of bad sample is injected once by the real plant: the controller's log
/// shows each rejected with its own cause (and nothing else rejected), the command in
/// answer held in Hold mode at the previous command's value, and Auto control back on
/// the next good state and to the end of the run. Catches a controller that trains on
/// (or answers in Auto) a bad state, a cause lost or miscounted between the validator
/// and the TimingSample, `OUT_OF_SEQUENCE` never produced, and a controller that stays
/// in Hold after the faults.
#[test]
fn the_controller_rejects_each_bad_sample_holds_and_recovers() {
    let out = out_dir("bad-samples");
    let inst = common::instance("bad-samples");
    let (logger, log) = common::start_logger(&inst, &out, "50");
    let controller = spawn(&[
        "controller",
        "run",
        "--instance",
        &inst,
        "--scenario",
        "dp-calm",
    ]);
    let spec: Vec<String> = PLAN.iter().map(|p| format!("{}@{}", p.0, p.1)).collect();
    let spec = spec.join(",");
    let steps = STEPS.to_string();
    // 50 Hz: a 20 ms period leaves the controller ample slack on a loaded machine, so no
    // injected state is skipped as stale behind a newer one.
    let plant = spawn(&[
        "plant",
        "run",
        "--instance",
        &inst,
        "--scenario",
        "dp-calm",
        "--rate-hz",
        "50",
        "--steps",
        &steps,
        "--inject-bad",
        &spec,
    ]);
    let p = wait(plant, Duration::from_secs(60));
    let c = wait(controller, Duration::from_secs(20));
    let l = wait(logger, Duration::from_secs(20));
    assert!(p.status.success(), "{}", text(&p));
    assert!(c.status.success(), "{}", text(&c));
    assert!(l.status.success(), "{}", text(&l));
    assert_eq!(summary(&p)["ticks"].as_u64(), Some(STEPS), "{}", text(&p));

    // The controller's own counters, per cause.
    let cs = summary(&c);
    let st = &cs["states"];
    assert_eq!(st["non_finite"].as_u64(), Some(2), "{cs}");
    assert_eq!(st["out_of_range"].as_u64(), Some(2), "{cs}");
    assert_eq!(st["implausible_jump"].as_u64(), Some(1), "{cs}");
    assert_eq!(st["out_of_sequence"].as_u64(), Some(2), "{cs}");
    assert_eq!(cs["stale_skipped"].as_u64(), Some(0), "{cs}");

    let log = bench::recorder::read_log(&log).expect("log");
    // Each injected state: a TimingSample with its seq and cause.
    for (kind, tick, seq, cause) in PLAN {
        let n = log
            .timings
            .iter()
            .filter(|t| t.seq == seq && t.rejection == cause)
            .count();
        assert_eq!(
            n, 1,
            "{kind}@{tick}: no timing of seq {seq} with cause {cause}"
        );
    }
    // Nothing else was rejected.
    let rejected: Vec<(u64, u32)> = log
        .timings
        .iter()
        .filter(|t| t.rejection != rejection::NONE)
        .map(|t| (t.seq, t.rejection))
        .collect();
    assert_eq!(rejected.len(), PLAN.len(), "{rejected:?}");

    // Each command in Hold holds the command before it (file order is publication
    // order); Hold appears only for the injected states.
    let hold = Mode::Hold as u32;
    let holds: Vec<usize> = (1..log.commands.len())
        .filter(|&i| log.commands[i].mode == hold)
        .collect();
    assert_eq!(holds.len(), PLAN.len(), "{holds:?}");
    for &i in &holds {
        let (a, b) = (&log.commands[i - 1], &log.commands[i]);
        assert_eq!(
            (b.rudder, b.thrust),
            (a.rudder, a.thrust),
            "held command {b:?}"
        );
        let next = &log.commands[i + 1];
        assert_eq!(
            next.mode,
            Mode::Auto as u32,
            "recovered after {b:?}: {next:?}"
        );
    }
    // After the last injection, Auto to the end.
    let last = PLAN[PLAN.len() - 1].1;
    let after: Vec<_> = log.commands.iter().filter(|c| c.seq > last).collect();
    assert!(after.len() as u64 >= STEPS - last - 2, "{}", after.len());
    assert!(after.iter().all(|c| c.mode == Mode::Auto as u32));
}

/// A malformed `--inject-bad` is refused before the run starts, exit 2, naming the
/// option and the allowed kinds or ticks. Catches an injection spec that is silently
/// ignored or that panics.
#[test]
fn a_bad_injection_spec_exits_2_naming_the_option() {
    for (spec, want) in [
        ("nan@0", "[1, 99]"),
        ("nan@100", "[1, 99]"),
        ("zero@5", "repeat-seq"),
        ("nan", "KIND@TICK"),
        ("nan@5,inf@5", "tick 5"),
    ] {
        let o = run(&[
            "plant",
            "run",
            "--instance",
            &common::instance("bad-spec"),
            "--steps",
            "100",
            "--inject-bad",
            spec,
        ]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{spec}: {}", text(&o));
        assert!(
            e.contains("--inject-bad") && e.contains(want),
            "{spec}: {e}"
        );
    }
}

/// `bench core --gap-us` outside [0, 100000] is refused, exit 2, naming the option and
/// its range, before any step runs; `--rehearse` without a gap is accepted, said on the
/// report, and rehearses before every counted step. Catches a gap that is not
/// range-checked (a 10⁹ µs wait would hang the benchmark), a pacing that the report
/// does not state, or a `--rehearse` that rehearses nothing.
#[test]
fn bench_core_refuses_a_gap_out_of_range_and_states_its_pacing() {
    let o = common::run(&["core", "--gap-us", "200000", "--steps", "10"]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(e.contains("--gap-us") && e.contains("[0, 100000]"), "{e}");
    let o = common::run(&["core", "--rehearse", "--steps", "50", "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(j["rehearsed"], serde_json::json!(true), "{j}");
    assert_eq!(j["gap_us"], serde_json::json!(0), "{j}");
    // Every counted step was rehearsed (and the 100 timed per episode ran the step).
    let (steps, episodes) = (j["steps"].as_u64(), j["episodes"].as_u64());
    let ran = j["rehearsals"].as_u64().unwrap_or(0);
    assert!(
        ran >= steps.unwrap_or(u64::MAX) + 100 * episodes.unwrap_or(1),
        "{j}"
    );
}

/// A controller limits file with an unknown key or a bad value is refused at start,
/// exit 2, naming the key. Catches limits that are silently ignored.
#[test]
fn a_bad_input_limits_file_exits_2_naming_the_key() {
    let out = out_dir("bad-limits");
    for (body, want) in [
        ("max_jump = 3.0\n", "max_jump"),
        ("max_speed_mps = -1.0\n", "max_speed_mps"),
        ("jump_accept_after = 0\n", "jump_accept_after"),
    ] {
        let f = out.join("limits.toml");
        std::fs::write(&f, body).expect("write");
        let o = run(&[
            "controller",
            "run",
            "--instance",
            &common::instance("bad-limits"),
            "--input-limits",
            f.to_str().unwrap_or(""),
        ]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{body}: {}", text(&o));
        assert!(e.contains(want), "{body}: {e}");
    }
}

/// The built-in vessel file's text with `from` replaced by `to` (each must be there).
fn mariner_with(from: &str, to: &str) -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../vessels/mariner.toml");
    let text = std::fs::read_to_string(path).expect("vessels/mariner.toml");
    assert!(text.contains(from), "{from} not in {path}");
    text.replace(from, to)
}

/// Inconsistent or degenerate vessel settings are refused by `bench run` with exit 2
/// naming the field, before any child starts (no header.json, no logger.err in the
/// output folder): sensitivities measured over another dt than the scenario steps, a
/// mass of 0 or absurdly small, an all-zero sensitivity matrix, a singular one (thrust
/// parallel to rudder). Catches settings that only a child refused (the controller
/// exited 2 while the plant waited out its start-up timeout, and `bench run` ended
/// with exit 1 "no controller answered") or that nobody refused (a mass of 1e-9, a zero
/// or singular matrix ran).
#[test]
fn inconsistent_or_degenerate_vessel_settings_are_refused_before_any_child_starts() {
    let zero = "[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]";
    let rudder = "rudder = [0.0001816387713335697, -0.0067922605692279855, 0.0004264521935151366, 0.0006567013554317754, -0.027108912383190752, 0.0015251263039662026]";
    let thrust = "thrust = [0.042820757693906586, 0.0000007953290222587062, 0.00000002090838896605949, 0.15389985123855526, 0.0000036664465213887, 0.0000000996598280769861]";
    let cases = [
        ("dt", mariner_with("dt_nd = 0.04", "dt_nd = 0.05"), "sensitivity.dt_nd"),
        ("m0", mariner_with("m = 798.0", "m = 0.0"), "hydrodynamics.m"),
        ("mneg", mariner_with("m = 798.0", "m = -5.0"), "hydrodynamics.m"),
        ("mtiny", mariner_with("m = 798.0", "m = 1e-9"), "hydrodynamics.m"),
        (
            "zero",
            mariner_with(rudder, &format!("rudder = {zero}")).replace(thrust, &format!("thrust = {zero}")),
            "sensitivity.rudder",
        ),
        (
            "singular",
            mariner_with(
                thrust,
                "thrust = [0.0003632775426671394, -0.013584521138455971, 0.0008529043870302732, 0.0013134027108635508, -0.054217824766381504, 0.003050252607932405]",
            ),
            "sensitivity: the rudder and thrust columns are parallel",
        ),
    ];
    for (tag, body, want) in cases {
        let dir = out_dir(&format!("bad-vessel-{tag}"));
        let vessel = dir.join("vessel.toml");
        std::fs::write(&vessel, body).expect("write");
        let out = dir.join("out");
        let o = run(&[
            "run",
            "--vessel",
            vessel.to_str().unwrap_or(""),
            "--steps",
            "20",
            "--out",
            out.to_str().unwrap_or(""),
            "--instance",
            &common::instance(&format!("bad-vessel-{tag}")),
        ]);
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{tag}: {}", text(&o));
        assert!(e.contains(want), "{tag}: {e}");
        assert!(
            !out.join("header.json").exists(),
            "{tag}: the run was started"
        );
        assert!(
            !out.join("logger.err").exists(),
            "{tag}: a child was started"
        );
    }
}
