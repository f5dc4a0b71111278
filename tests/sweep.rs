//! `bench sweep` as a process: bad grid values are refused with exit code 2 and a message
//! naming the flag and its allowed range; a small grid prints its tables; shards merge
//! into the serial table and a killed sweep resumes without duplicates.

mod common;

use common::{bench, out_dir, text};
use std::path::{Path, PathBuf};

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

/// A small grid with more than one seed, start and controller (short runs).
const GRID: &[&str] = &[
    "--currents",
    "0.9,1.0",
    "--directions",
    "0,15,-30",
    "--starts",
    "2",
    "--seeds",
    "2",
    "--controllers",
    "arma,pid",
    "--duration",
    "4",
    "--disturbance",
    "--quiet",
];

fn sweep(extra: &[&str]) -> std::process::Output {
    let o = bench()
        .arg("sweep")
        .args(GRID)
        .args(extra)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{extra:?}: {}", text(&o));
    o
}

fn p(x: &Path) -> &str {
    x.to_str().unwrap()
}

/// Item numbers of a rows file's data lines.
fn items_of(rows: &Path) -> Vec<usize> {
    std::fs::read_to_string(rows)
        .unwrap()
        .lines()
        .skip(2)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect()
}

/// Catches a shard partition that drops or repeats a case, and a merge that differs from
/// the unsharded run: for N = 1, 2, 3 and 5 shards (5 does not divide the 48 items) every
/// item is in exactly one shard's rows file and `bench sweep merge` writes the serial
/// run's CSV byte for byte.
#[test]
fn merged_shards_equal_the_serial_run() {
    let dir = out_dir("sweep-shards");
    let serial = dir.join("serial.csv");
    sweep(&["--threads", "1", "--csv", p(&serial)]);
    let want = std::fs::read_to_string(&serial).unwrap();
    assert_eq!(want.lines().count(), 1 + 48, "{want}");
    for n in [1usize, 2, 3, 5] {
        let mut files: Vec<PathBuf> = Vec::new();
        let mut all: Vec<usize> = Vec::new();
        for i in 1..=n {
            let f = dir.join(format!("n{n}-{i}.rows"));
            sweep(&["--shard", &format!("{i}/{n}"), "--rows", p(&f)]);
            all.extend(items_of(&f));
            files.push(f);
        }
        all.sort_unstable();
        assert_eq!(all, (0..48).collect::<Vec<_>>(), "{n} shards");
        // Any order of the files gives the same table.
        files.reverse();
        let merged = dir.join(format!("merged-{n}.csv"));
        let o = bench()
            .args(["sweep", "merge"])
            .args(&files)
            .args(["--csv", p(&merged)])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
        assert_eq!(
            std::fs::read_to_string(&merged).unwrap(),
            want,
            "{n} shards"
        );
    }
    // A missing shard is refused, naming what is missing.
    let o = bench()
        .args(["sweep", "merge", p(&dir.join("n2-1.rows"))])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("24 of 48 items are in no file"),
        "{}",
        text(&o)
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Catches a rows file that loses finished rows on a kill, a `--resume` that reruns or
/// duplicates them, or one that trips over a line cut mid-write: a serial sweep is killed
/// after its first rows, a torn line is appended, and `--resume` completes the file with
/// every item exactly once and the serial run's table.
#[test]
fn resume_after_a_kill_completes_without_duplicates() {
    let dir = out_dir("sweep-resume");
    let serial = dir.join("serial.csv");
    sweep(&["--threads", "1", "--csv", p(&serial)]);
    let rows = dir.join("r.rows");
    let mut child = bench()
        .arg("sweep")
        .args(GRID)
        .args(["--threads", "1", "--rows", p(&rows)])
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    loop {
        let n = std::fs::read_to_string(&rows).map_or(0, |t| t.lines().count());
        if n >= 2 + 3 {
            break;
        }
        assert!(child.try_wait().unwrap().is_none(), "sweep ended early");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = items_of(&rows);
    assert!(before.len() >= 3 && before.len() < 48, "{before:?}");
    // A line cut by the kill (no newline): must be dropped, not parsed or kept.
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(&rows)
        .unwrap();
    f.write_all(b"47,1,-30,0,-4,2,pid,0.12").unwrap();
    drop(f);
    let o = bench()
        .arg("sweep")
        .args(GRID)
        .args([
            "--rows",
            p(&rows),
            "--resume",
            "--csv",
            p(&dir.join("resumed.csv")),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let mut after = items_of(&rows);
    // The rows written before the kill are kept as they were, first in the file.
    assert_eq!(after[..before.len()], before[..]);
    after.sort_unstable();
    assert_eq!(after, (0..48).collect::<Vec<_>>());
    let want = std::fs::read_to_string(&serial).unwrap();
    assert_eq!(
        std::fs::read_to_string(dir.join("resumed.csv")).unwrap(),
        want
    );
    let merged = dir.join("merged.csv");
    let o = bench()
        .args(["sweep", "merge", p(&rows), "--csv", p(&merged)])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(&merged).unwrap(), want);
    // A resume with another grid is refused (exit 2), the file untouched.
    let o = bench()
        .args([
            "sweep",
            "--currents",
            "0.8",
            "--rows",
            p(&rows),
            "--resume",
            "--quiet",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("written by another run"), "{}", text(&o));
    assert_eq!(items_of(&rows).len(), 48);
    std::fs::remove_dir_all(&dir).ok();
}

/// Catches rows files that mix runs of different settings: the rows header records the
/// rudder-move cost, the `exact` integration and the PID gains beside the grid, so a
/// `--resume` with another `--c4` is refused (exit 2, the file untouched) and shards run
/// with different `--exact-step` do not merge (exit 2, naming both files).
#[test]
fn resume_and_merge_refuse_other_settings() {
    let dir = out_dir("sweep-settings");
    let (a, b) = (dir.join("a.rows"), dir.join("b.rows"));
    sweep(&["--shard", "1/8", "--rows", p(&a), "--c4", "0.1"]);
    let before = std::fs::read_to_string(&a).unwrap();
    assert!(
        before.lines().next().unwrap().contains(r#""c4":0.1"#),
        "{before}"
    );
    let o = bench()
        .arg("sweep")
        .args(GRID)
        .args(["--shard", "1/8", "--rows", p(&a), "--resume", "--c4", "0.2"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("written by another run"), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(&a).unwrap(), before);
    sweep(&[
        "--shard",
        "2/8",
        "--rows",
        p(&b),
        "--c4",
        "0.1",
        "--exact-step",
        "rk4",
    ]);
    let o = bench()
        .args([
            "sweep",
            "merge",
            p(&a),
            p(&b),
            "--csv",
            p(&dir.join("m.csv")),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("rows of different runs"), "{}", text(&o));
    std::fs::remove_dir_all(&dir).ok();
}

/// Catches seeds not reported as a dimension: with two seeds the output has the
/// over-seeds table with median / p90 / worst for every cell (3 directions × 2 starts ×
/// 2 currents × 2 controllers = 24 lines).
#[test]
fn seeds_give_median_percentile_and_worst_per_cell() {
    let o = sweep(&[]);
    let md = String::from_utf8_lossy(&o.stdout);
    let table: Vec<&str> = md
        .lines()
        .skip_while(|l| !l.starts_with("Over seeds:"))
        .filter(|l| l.starts_with("| 0.9 |") || l.starts_with("| 1 |"))
        .collect();
    assert_eq!(table.len(), 24, "{md}");
    assert!(md.contains("hold RMS median / p90 / worst (L)"), "{md}");
    assert!(table.iter().all(|l| l.contains("| 2 |")), "{md}");
}

/// A small capability analysis (short runs, coarse bisection): 3 directions × 2
/// controllers = 6 bisections over 2 seeds.
const CAPABILITY: &[&str] = &[
    "capability",
    "--directions",
    "0,90,180",
    "--controllers",
    "pid,arma",
    "--seeds",
    "2",
    "--duration",
    "6",
    "--range",
    "0.5,1.5",
    "--tolerance",
    "0.1",
    "--disturbance",
    "--quiet",
];

fn capability(extra: &[&str]) -> std::process::Output {
    let o = bench().args(CAPABILITY).args(extra).output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{extra:?}: {}", text(&o));
    o
}

/// Catches a capability shard partition that drops or repeats a bisection, a merge
/// that differs from the unsharded analysis, or a resume that reruns what a shard's
/// file holds: for N = 2 and 4 shards (4 does not divide the 6 bisections) every item
/// is in exactly one rows file and `bench capability merge` writes the unsharded run's
/// CSV and JSON byte for byte; a merge missing a shard and one mixing another
/// analysis's file are refused with exit 2.
#[test]
fn merged_capability_shards_equal_the_unsharded_analysis() {
    let dir = out_dir("capability-shards");
    let whole_csv = dir.join("whole.csv");
    let whole = capability(&["--threads", "1", "--json", "--csv", p(&whole_csv)]);
    let want_csv = std::fs::read_to_string(&whole_csv).unwrap();
    assert_eq!(want_csv.lines().count(), 1 + 6, "{want_csv}");
    for n in [2usize, 4] {
        let mut files: Vec<PathBuf> = Vec::new();
        let mut all: Vec<usize> = Vec::new();
        for i in 1..=n {
            let f = dir.join(format!("n{n}-{i}.rows"));
            capability(&["--shard", &format!("{i}/{n}"), "--rows", p(&f)]);
            all.extend(items_of(&f));
            files.push(f);
        }
        all.sort_unstable();
        assert_eq!(all, (0..6).collect::<Vec<_>>(), "{n} shards");
        files.reverse();
        let merged = dir.join(format!("merged-{n}.csv"));
        let o = bench()
            .args(["capability", "merge"])
            .args(&files)
            .args(["--json", "--csv", p(&merged)])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
        assert_eq!(std::fs::read_to_string(&merged).unwrap(), want_csv, "{n}");
        assert_eq!(o.stdout, whole.stdout, "{n} shards: JSON");
    }
    // A shard's file resumed runs nothing more and gives the same rows.
    let f = dir.join("n2-1.rows");
    let before = std::fs::read_to_string(&f).unwrap();
    let o = capability(&["--shard", "1/2", "--rows", p(&f), "--resume"]);
    assert!(text(&o).contains("0 bisections, 0 probes"), "{}", text(&o));
    assert_eq!(std::fs::read_to_string(&f).unwrap(), before);
    // A missing shard is refused.
    let o = bench()
        .args(["capability", "merge", p(&f)])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("3 of 6 items are in no file"),
        "{}",
        text(&o)
    );
    // A shard of another analysis (another footprint) is refused.
    let other = dir.join("other.rows");
    capability(&["--max-rms", "0.2", "--shard", "2/2", "--rows", p(&other)]);
    let o = bench()
        .args(["capability", "merge", p(&f), p(&other)])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("different runs"), "{}", text(&o));
    std::fs::remove_dir_all(&dir).ok();
}
