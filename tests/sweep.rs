//! `bench sweep` as a process: bad grid values are refused with exit code 2 and a message
//! naming the flag and its allowed range; a small grid prints its tables.

use std::process::Command;

fn bench() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bench"))
}

/// Catches a bad grid value that is accepted, exits with another code than 2, or whose
/// message does not name the flag and the allowed range.
#[test]
fn bad_grid_values_exit_2_naming_the_flag() {
    for (args, needle) in [
        (
            vec!["--currents", "0.9,2.5"],
            "--currents = 2.5 is out of range: allowed [0, 2]",
        ),
        (
            vec!["--directions", "-15,200"],
            "--directions = 200 is out of range: allowed [-180, 180]",
        ),
        (
            vec!["--starts", "0"],
            "--starts = 0 is out of range: allowed [1, 6]",
        ),
        (vec!["--seeds", "-1"], "--seeds = -1 is out of range"),
        (vec!["--duration", "0"], "--duration = 0 is out of range"),
        (
            vec!["--duration", "0.01"],
            "--duration = 0.01 is out of range: allowed [0.04, 10000]",
        ),
    ] {
        let out = bench()
            .arg("sweep")
            .args(&args)
            .arg("--quiet")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

/// Catches a sweep whose tables lose rows or the throughput line: two cases × PID (short
/// runs) give two table rows, the CSV has a header and two lines, and no progress bar is
/// drawn when stderr is not a terminal.
#[test]
fn a_small_grid_writes_both_tables() {
    let dir = std::env::temp_dir().join(format!("sweep-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("s.csv");
    let out = bench()
        .args([
            "sweep",
            "--currents",
            "0.9,1.0",
            "--controllers",
            "pid",
            "--duration",
            "5",
        ])
        .arg("--csv")
        .arg(&csv)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let md = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        md.lines()
            .filter(|l| l.starts_with("| 0.9 |") || l.starts_with("| 1 |"))
            .count(),
        2,
        "{md}"
    );
    assert!(md.contains("scenarios/s/core"), "{md}");
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 3, "{text}");
    assert!(
        text.lines().nth(1).unwrap().starts_with("0.9,0,0,4,1,pid,"),
        "{text}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
