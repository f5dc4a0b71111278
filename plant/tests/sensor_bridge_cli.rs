//! The `sensor-bridge` binary: decode output, bad input and exit codes.

use std::io::Write;
use std::process::{Command, Stdio};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sensor-bridge"))
}

fn data(name: &str) -> String {
    format!("{}/../bridge/tests/data/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn temp(name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = std::env::temp_dir().join(format!("bridge-cli-{}-{name}", std::process::id()));
    std::fs::File::create(&p).unwrap().write_all(bytes).unwrap();
    p
}

fn summary(stdout: &str) -> serde_json::Value {
    let last = stdout.lines().last().expect("no output");
    let v: serde_json::Value = serde_json::from_str(last).unwrap();
    assert_eq!(v["summary"], true, "{last}");
    v
}

/// Catches the decoder stopping or failing on garbage: a stream of random-looking bytes
/// with one good sentence in the middle exits 0, prints that sentence's record, and
/// counts the rest.
#[test]
fn garbage_stream_is_counted_and_the_good_line_decoded() {
    let mut bytes: Vec<u8> = (0..20_000u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    bytes.extend_from_slice(b"\n$HEHDT,41.87,T*25\r\n");
    bytes.extend((0..5000u32).map(|i| (i.wrapping_mul(40503) >> 3) as u8));
    let p = temp("garbage", &bytes);
    let out = bin().args(["decode", "--json"]).arg(&p).output().unwrap();
    std::fs::remove_file(&p).unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    let s = summary(&stdout);
    assert_eq!(s["accepted"], 1, "{s}");
    let lines = s["lines"].as_u64().unwrap();
    assert!(lines > 10, "{s}");
    let first: serde_json::Value = serde_json::from_str(stdout.lines().next().unwrap()).unwrap();
    assert_eq!(first["sentence"], "HEHDT");
    assert_eq!(first["heading_deg"], 41.87);
    assert_eq!(first["valid"], false, "no position yet");
}

/// Catches the JSON records losing fields or the assembled state (x, y about the first
/// fix as datum; valid once position and heading are known).
#[test]
fn json_records_of_a_real_file() {
    let out = bin()
        .args(["decode", "--json", &data("real_sentences.nmea")])
        .output()
        .unwrap();
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    let recs: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(recs.len(), 21, "20 records + summary");
    for k in [
        "t",
        "lat",
        "lon",
        "x",
        "y",
        "heading_deg",
        "rot_deg_min",
        "sog_kn",
        "cog_deg",
        "valid",
        "sentence",
    ] {
        assert!(recs[0].get(k).is_some(), "missing {k}");
    }
    assert_eq!(
        (recs[0]["x"].as_f64(), recs[0]["y"].as_f64()),
        (Some(0.0), Some(0.0))
    );
    // Second GGA, 1 s later: 0.0010' N = 1.85 m north, 0.0007' E = 0.73 m east at 55.7°.
    let r3 = &recs[3];
    assert_eq!(r3["t"], 1.0);
    assert!((r3["x"].as_f64().unwrap() - 1.855).abs() < 0.01, "{r3}");
    assert!((r3["y"].as_f64().unwrap() - 0.7336).abs() < 0.01, "{r3}");
    assert!(
        recs.iter().any(|r| r["valid"] == true),
        "position + heading → valid"
    );
    let s = summary(&stdout);
    assert_eq!(
        (s["accepted"].as_u64(), s["invalid_status"].as_u64()),
        (Some(20), Some(1))
    );
}

/// Catches a missing file reported as a crash or exit 1 instead of a clear exit 2.
#[test]
fn missing_file_exits_2_with_a_message() {
    let out = bin()
        .args(["decode", "/nonexistent/x.nmea"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cannot read /nonexistent/x.nmea"), "{err}");
}

/// Catches a bad --datum accepted, or rejected without naming the field and range.
#[test]
fn bad_datum_exits_2_naming_field_and_range() {
    for (arg, want) in [
        ("95,10", "latitude: 95 is outside [-89, 89]"),
        ("10,-200", "longitude: -200 is outside [-180, 180]"),
        ("ten,10", "expected LAT,LON"),
    ] {
        let out = bin()
            .args(["decode", &data("real_sentences.nmea"), "--datum", arg])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{arg}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "{arg}: {err}");
    }
}

/// Catches a datum 100 km from the fixes producing garbage or failing: x ≈ 100 km north
/// and the records flagged with the reason named.
#[test]
fn far_datum_is_mapped_and_flagged() {
    // The MediaTek fixes are at 55.725° N 12.354° E; the datum is 0.9° (≈ 100 km) south.
    let out = bin()
        .args([
            "decode",
            "--json",
            &data("real_sentences.nmea"),
            "--datum",
            "54.825,12.3535",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    let first: serde_json::Value = serde_json::from_str(stdout.lines().next().unwrap()).unwrap();
    let x = first["x"].as_f64().unwrap();
    assert!((x - 100_200.0).abs() < 300.0, "{first}");
    assert!(
        first["reasons"]
            .as_array()
            .unwrap()
            .iter()
            .any(|r| r == "position_far_from_datum"),
        "{first}"
    );
    assert_eq!(first["degraded"], true);
}

/// Catches a panic (exit 101) when the reader of the output goes away, as with `| head`.
#[test]
fn closed_stdout_exits_quietly() {
    let big: String = (0..20_000).map(|_| "$HEHDT,41.87,T*25\n").collect();
    let p = temp("big", big.as_bytes());
    let mut child = bin()
        .args(["decode", "--json"])
        .arg(&p)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = child.stdout.take().unwrap();
    let mut first = [0u8; 64];
    std::io::Read::read_exact(&mut stdout, &mut first).unwrap();
    drop(stdout);
    let out = child.wait_with_output().unwrap();
    std::fs::remove_file(&p).unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Catches the live half (reader thread → handoff → state) not running end to end: a
/// file replayed fast through `monitor` must end on its own, produce valid samples once
/// position and heading have arrived, and print the counters.
#[test]
fn monitor_replays_a_file_to_its_end() {
    let out = bin()
        .args([
            "monitor",
            "--rate-hz",
            "200",
            "--replay-speed",
            "100000",
            "--duration-s",
            "20",
        ])
        .arg(format!("--nmea-in=file:{}", data("real_sentences.nmea")))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    let last: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(last["counters"]["accepted"], 20, "{last}");
    let ticks: Vec<serde_json::Value> = stdout
        .lines()
        .filter(|l| l.contains("\"seq\""))
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(ticks.iter().any(|t| t["valid"] == true), "{stdout}");
}

/// Catches bad monitor arguments accepted or reported as a failure instead of exit 2.
#[test]
fn monitor_bad_arguments_exit_2() {
    for args in [
        // Serial input exists: a device that does not is the bad argument.
        vec!["monitor", "--nmea-in", "serial:/dev/no-such-tty"],
        vec!["monitor", "--nmea-in", "serial:/dev/ttyS0?baud=12345"],
        vec!["monitor", "--nmea-in", "udp://0.0.0.0:70000"],
        vec!["monitor", "--nmea-in", "file:/nonexistent.nmea"],
        vec!["monitor", "--nmea-in", "file:x", "--replay-speed", "0"],
        vec!["monitor", "--nmea-in", "file:x", "--rate-hz", "-1"],
    ] {
        let out = bin().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(!out.stderr.is_empty());
    }
}

/// Catches the no-variation warning missing or repeated: two HDG sentences without
/// variation (CONSTRUCTED from the real `$HCHDG,98.3,0.0,E,12.6,W*57` with its variation
/// removed) give exactly one notice, and the heading is flagged degraded.
#[test]
fn hdg_without_variation_warns_once() {
    let p = temp("hdg", b"$HCHDG,98.3,0.0,E,,*1B\n$HCHDG,98.4,0.0,E,,*1C\n");
    let out = bin().args(["decode", "--json"]).arg(&p).output().unwrap();
    std::fs::remove_file(&p).unwrap();
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.matches("no magnetic variation").count(), 1, "{err}");
    let stdout = String::from_utf8(out.stdout).unwrap();
    let first: serde_json::Value = serde_json::from_str(stdout.lines().next().unwrap()).unwrap();
    assert!(
        first["reasons"]
            .as_array()
            .unwrap()
            .iter()
            .any(|r| r == "heading_degraded"),
        "{first}"
    );
}

/// Catches a bad redundancy limit accepted (the run would start and reject every
/// receiver, or none), refused as a runtime failure, or refused without naming the
/// field and its range: exit 2 before any input or IPC is opened.
#[test]
fn run_refuses_bad_redundancy_limits_naming_the_field() {
    for (flag, value, needle) in [
        (
            "--position-reject-m",
            "-1",
            "bridge.position.reject_m: -1 is outside [0.1, 10000]",
        ),
        (
            "--heading-disagree-deg",
            "0",
            "bridge.heading.disagree_deg: 0 is outside [0.1, 90]",
        ),
    ] {
        let out = bin()
            .args([
                "run",
                // Never bound: the limits are refused before any input is opened.
                "--nmea-in",
                "udp://127.0.0.1:47901",
                "--nmea-in",
                "udp://127.0.0.1:47902",
                "--commands-out",
                "udp://127.0.0.1:9",
                flag,
                value,
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: {err}");
        assert!(err.contains(needle), "{err}");
    }
}
