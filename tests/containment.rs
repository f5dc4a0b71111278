//! Single failures that must stay contained: a console that cannot be written, a
//! damaged run log, an output folder reused from an earlier run, an iceoryx2 instance
//! another run is using.

mod common;

use std::fs::{File, OpenOptions};
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::Duration;

use common::{exit_code, out_dir, text};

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

/// Logger, controller and plant run a whole short run with stdout and stderr on
/// `/dev/full` (a disk that is full): each ends with exit 0 and the log holds every
/// tick. Catches a control process that prints with `println!`/`eprintln!`, which
/// panics ("failed printing to stdout", exit 101) on the first failed write: the plant's
/// progress line and summary, the controller's and the logger's summaries.
#[test]
fn a_full_disk_under_stdout_and_stderr_stops_no_control_process() {
    let out = out_dir("dev-full");
    let inst = common::instance("dev-full");
    let (logger, log) = common::start_logger_with(&inst, &out, "100", spawn_on_full);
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
    eprintln!(
        "ROW | full disk under the consoles (stdout, stderr on `/dev/full`), 100 Hz | every failed write counted, none fatal | — (nothing stops) | none: {} of 200 ticks logged, log closed | plant {p:?}, controller {c:?}, logger {l:?} | `a_full_disk_under_stdout_and_stderr_stops_no_control_process` | {} |",
        run.ticks.len(),
        common::load1()
    );
}

/// `bench run` for `steps` ticks at 100 Hz into `out`; its JSON report.
fn bench_run(out: &Path, tag: &str, steps: &str) -> serde_json::Value {
    let o = common::bench_run(out, tag, "100", steps, &[]);
    assert!(o.status.success(), "{}", common::text(&o));
    common::json_of(&o)
}

/// A stale log segment (`run.1.dplog` of an earlier, longer run whose logger was
/// restarted) and a stale restart's `controller.1.err` sit in a reused `--out`: the
/// new run's report counts only its own ticks, the stale files are gone, and a file of
/// the user's in the folder is kept. Catches `bench run` joining an earlier run's
/// segment to the new log (the report counted 400 + 120 ticks, with a warning about a
/// restarted logger that never was) and a clean-up that removes files not its own.
#[test]
fn a_reused_out_folder_reports_only_the_new_run() {
    let out = out_dir("reused-out");
    let stale = out_dir("reused-out-stale");
    bench_run(&stale, "reused-out-stale", "400");
    std::fs::copy(stale.join("run.dplog"), out.join("run.1.dplog")).expect("stale segment");
    std::fs::write(out.join("controller.1.err"), "stale").expect("stale err");
    std::fs::write(out.join("notes.txt"), "mine").expect("user file");
    let j = bench_run(&out, "reused-out", "120");
    assert!(
        !out.join("run.1.dplog").exists(),
        "the stale segment was removed"
    );
    assert!(!out.join("controller.1.err").exists());
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt"))
            .ok()
            .as_deref(),
        Some("mine")
    );
    let log = bench::recorder::read_log(&out.join("run.dplog")).expect("log");
    assert_eq!(log.ticks.len(), 120, "the new run's own log");
    assert_eq!(j["log"]["records"].as_u64(), Some(log.records), "{j}");
    let warnings = j["warnings"].to_string();
    assert!(!warnings.contains("segments"), "{warnings}");
}

/// One byte of a real run log changed inside a record in the middle: `bench report`
/// counts exactly one bad record in report.json (`log.bad_records`) and in the text
/// report, and reads every other record. Catches a log without record checksums (the
/// changed value read as data, 0 bad records) and a reader that stops at the damage
/// (everything after it lost, or the report failing).
#[test]
fn one_changed_byte_in_a_recorded_log_is_one_bad_record() {
    let out = out_dir("flipped-byte");
    let clean = bench_run(&out, "flipped-byte", "150");
    assert_eq!(clean["log"]["bad_records"].as_u64(), Some(0), "{clean}");
    let path = out.join("run.dplog");
    let before = bench::recorder::read_log(&path).expect("log");
    let mut bytes = std::fs::read(&path).expect("read log");
    // The middle of the file is inside some record (the header is a few kB at most).
    let at = bytes.len() / 2;
    bytes[at] ^= 0x10;
    std::fs::write(&path, &bytes).expect("write log");
    let after = bench::recorder::read_log(&path).expect("a damaged log still reads");
    assert_eq!(after.bad_records, 1);
    assert_eq!(after.records, before.records - 1, "every other record read");
    let o = common::run(&["report", out.to_str().unwrap_or("."), "--json"]);
    assert!(o.status.success(), "{}", common::text(&o));
    let j = common::json_of(&o);
    assert_eq!(j["log"]["bad_records"].as_u64(), Some(1), "{j}");
    assert_eq!(
        j["log"]["records"].as_u64(),
        Some(before.records - 1),
        "{j}"
    );
    let o = common::run(&["report", out.to_str().unwrap_or(".")]);
    let t = String::from_utf8_lossy(&o.stdout);
    assert!(t.contains("bad records 1"), "{t}");
    eprintln!(
        "ROW | one flipped byte in the run log | at read: 1 bad record (CRC-32) of {} | the next record: {} of {} read | — (after the run) | `bench report` {:?} | `one_changed_byte_in_a_recorded_log_is_one_bad_record` | {} |",
        before.records,
        after.records,
        before.records,
        o.status.code(),
        common::load1()
    );
}

/// A `bench run` on an instance another run is using (its logger, controller and plant
/// are running) is refused at once with exit 2 and a message naming the instance,
/// before any child starts (no `logger.err`, no `header.json` in its folder), and the
/// other run goes on to finish cleanly. Catches the second run starting its children
/// anyway (it waited 5 s for its logger, exited 1, and its report.json held the other
/// run's data) and a check that disturbs the run it finds.
#[test]
fn a_run_on_a_busy_instance_is_refused_before_any_child_starts() {
    let first_out = out_dir("busy-first");
    let second_out = out_dir("busy-second");
    let inst = common::instance("busy");
    let first = common::spawn(&[
        "run",
        "--scenario",
        "dp-calm",
        "--steps",
        "300",
        "--rate-hz",
        "50",
        "--out",
        first_out.to_str().unwrap_or("."),
        "--instance",
        &inst,
    ]);
    // The first run's logger is subscribed once the log exists; then its controller
    // and plant start.
    common::wait_for_file(&first_out.join("run.dplog"), Duration::from_secs(10));
    let asked = std::time::Instant::now();
    let second = common::run(&[
        "run",
        "--steps",
        "10",
        "--out",
        second_out.to_str().unwrap_or("."),
        "--instance",
        &inst,
    ]);
    let refused_after = asked.elapsed();
    let first = common::wait(first, Duration::from_secs(60));
    assert_eq!(second.status.code(), Some(2), "{}", text(&second));
    let e = String::from_utf8_lossy(&second.stderr);
    assert!(e.contains(&format!("instance {inst} is in use")), "{e}");
    assert!(
        !second_out.join("logger.err").exists(),
        "a child was started"
    );
    assert!(!second_out.join("header.json").exists());
    assert!(first.status.success(), "{}", text(&first));
    eprintln!(
        "ROW | a second run on a busy instance | before any child starts ({:.0} ms from the command, start-up included) | — (refused; the running run ends normally, exit {:?}) | — | {:?} | `a_run_on_a_busy_instance_is_refused_before_any_child_starts` | {} |",
        refused_after.as_secs_f64() * 1e3,
        first.status.code(),
        second.status.code(),
        common::load1()
    );
}

/// A folder `bench run` cannot write: for a user, one without write permission; for
/// root (whom permissions do not stop), a read-only tmpfs mounted on it (unmounted when
/// dropped). `None` where neither can be made (root without the right to mount).
struct ReadOnlyDir {
    dir: std::path::PathBuf,
    mounted: bool,
}

impl ReadOnlyDir {
    fn new(tag: &str) -> Option<Self> {
        use std::os::unix::fs::PermissionsExt;
        let dir = out_dir(tag);
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o555)).ok()?;
            return Some(Self {
                dir,
                mounted: false,
            });
        }
        let d = dir.to_str()?;
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", d])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then_some(Self { dir, mounted: true })
    }
}

impl ReadOnlyDir {
    /// `dir` (with what it holds) made read-only: for a user, its permission bits; for
    /// root, a read-only bind mount of the folder on itself.
    fn over(dir: std::path::PathBuf) -> Option<Self> {
        use std::os::unix::fs::PermissionsExt;
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o555)).ok()?;
            return Some(Self {
                dir,
                mounted: false,
            });
        }
        let d = dir.to_str()?.to_string();
        let d = d.as_str();
        let mount = |args: &[&str]| {
            std::process::Command::new("mount")
                .args(args)
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success())
        };
        if !mount(&["--bind", d, d]) {
            return None;
        }
        let me = Self { dir, mounted: true };
        mount(&["-o", "remount,ro,bind", d]).then_some(me)
    }
}

impl Drop for ReadOnlyDir {
    fn drop(&mut self) {
        if self.mounted {
            let _ = std::process::Command::new("umount").arg(&self.dir).status();
        }
    }
}

/// `bench run --out` on a read-only folder is refused with exit 2 before any child
/// starts, the message naming the file it could not write, and nothing of the run is
/// left running (the instance has no user). Catches the error that named no path
/// ("Read-only file system (os error 30)", exit 1) and a run that starts its children
/// with nowhere to record.
#[test]
fn a_read_only_out_folder_is_refused_before_any_child_starts() {
    let Some(ro) = ReadOnlyDir::new("read-only-out") else {
        eprintln!("SKIPPED: no read-only folder can be made here (root without mount)");
        return;
    };
    let inst = common::instance("read-only-out");
    let dir = ro.dir.to_str().unwrap_or(".");
    let asked = std::time::Instant::now();
    let o = common::run(&["run", "--steps", "10", "--out", dir, "--instance", &inst]);
    let refused_after = asked.elapsed();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let e = String::from_utf8_lossy(&o.stderr);
    let header = ro.dir.join("header.json");
    assert!(e.contains(&header.display().to_string()), "{e}");
    assert!(e.contains("--out"), "{e}");
    assert!(!e.contains("panicked"), "{e}");
    assert_eq!(
        std::fs::read_dir(&ro.dir).map(|d| d.count()).ok(),
        Some(0),
        "nothing written"
    );
    assert!(
        shared::ipc::instance_users(&inst)
            .unwrap_or_default()
            .is_empty(),
        "a child of the refused run is running"
    );
    eprintln!(
        "ROW | a read-only output folder | before any child starts ({:.0} ms from the command) | — (refused, the file named) | — | {:?} | `a_read_only_out_folder_is_refused_before_any_child_starts` | {} |",
        refused_after.as_secs_f64() * 1e3,
        o.status.code(),
        common::load1()
    );
}

/// `bench report` on a run folder that cannot be written: without `--out` the report is
/// still printed (text and `--json`, exit 0) with a warning naming the folder and
/// `--out`, and nothing is written; with `--out DIR` every report file goes there, the
/// same report as in a writable folder. Catches the report that failed on a read-only
/// folder (it wrote report.json beside the log, and had no `--out`).
#[test]
fn a_read_only_run_folder_can_be_reported() {
    let dir = out_dir("report-read-only");
    let inst = common::instance("report-read-only");
    let d = dir.to_str().unwrap_or(".").to_string();
    let d = d.as_str();
    let o = common::run(&[
        "run",
        "--lockstep",
        "--steps",
        "200",
        "--out",
        d,
        "--instance",
        &inst,
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let want: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let before: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    let Some(ro) = ReadOnlyDir::over(dir.clone()) else {
        eprintln!("SKIPPED: no read-only folder can be made here (root without mount)");
        return;
    };
    let o = common::run(&["report", d]);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains(&format!("the run folder {d} cannot be written")),
        "{out}"
    );
    assert!(
        out.contains("--out DIR") && out.contains("files: none written"),
        "{out}"
    );
    let o = common::run(&["report", d, "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let j = common::json_of(&o);
    assert_eq!(j["periods_scheduled"], want["periods_scheduled"], "{j}");
    assert!(
        j["warnings"].to_string().contains("cannot be written"),
        "{j}"
    );
    let elsewhere = out_dir("report-read-only-out").join("report");
    let e = elsewhere.to_str().unwrap_or(".");
    let o = common::run(&["report", d, "--out", e]);
    assert!(o.status.success(), "{}", text(&o));
    let got: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(elsewhere.join("report.json")).unwrap())
            .unwrap();
    for k in [
        "periods_scheduled",
        "deadline_misses",
        "control",
        "faults",
        "log",
    ] {
        assert_eq!(got[k], want[k], "{k}");
    }
    for f in ["core.hgrm", "latency.hlog", "path.svg"] {
        assert!(elsewhere.join(f).exists(), "{f} not in --out");
    }
    // An --out that is a file is bad input naming it, before anything is read.
    let file = elsewhere.join("report.json");
    let o = common::run(&["report", d, "--out", file.to_str().unwrap_or(".")]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("exists and is not a folder"),
        "{}",
        text(&o)
    );
    let after: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert_eq!(before, after, "the read-only run folder changed");
    drop(ro);
}

/// A small file system of its own (a 200 KiB tmpfs, unmounted when dropped), for a
/// full disk under the run folder; `None` where it cannot be mounted (not root).
struct SmallDisk {
    dir: std::path::PathBuf,
}

impl SmallDisk {
    fn new(tag: &str) -> Option<Self> {
        let dir = out_dir(tag);
        let d = dir.to_str()?.to_string();
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", "size=200k", "tmpfs", &d])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then_some(Self { dir })
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.dir).status();
    }
}

/// `bench run --out` on a disk that fills during the run (a 200 KiB file system; it
/// holds the log of ~600 of the 3000 ticks), with `--restart-on-crash`: the loop runs
/// every planned tick with no miss and no controller or plant fault; the logger's failed write is a `log_lost`
/// fault naming the ticks not in the record (a restarted logger that cannot write its
/// header either is left out, counted); the report is still printed (its files could not
/// be written, said as a warning); the exit code is 3, "the record is incomplete".
/// Catches the logger's write error as an anonymous crash (`logger_lost`, exit 1), the
/// run that died on writing `realtime.json` with no report, an empty restarted segment
/// that made the report refuse the whole log, and a full disk reported as success.
#[test]
fn a_full_disk_under_the_run_log_costs_the_record_never_the_control() {
    let Some(disk) = SmallDisk::new("full-run-log") else {
        eprintln!("SKIPPED: no small file system can be mounted here (not root)");
        return;
    };
    let inst = common::instance("full-run-log");
    let d = disk.dir.to_str().unwrap_or(".").to_string();
    let o = common::run(&[
        "run",
        "--lockstep",
        "--steps",
        "3000",
        "--restart-on-crash",
        "--out",
        &d,
        "--instance",
        &inst,
        "--json",
    ]);
    assert_eq!(
        o.status.code(),
        Some(shared::cli::EXIT_RECORD_INCOMPLETE),
        "{}",
        text(&o)
    );
    let err = String::from_utf8_lossy(&o.stderr).replace('\r', "\n");
    assert!(err.contains("the record is incomplete: log_lost"), "{err}");
    assert!(
        err.contains("tick 3000/3000, misses 0"),
        "the loop did not run to its end: {err}"
    );
    let j = common::json_of(&o);
    let faults = j["faults"].as_array().cloned().unwrap_or_default();
    let kinds: Vec<&str> = faults.iter().filter_map(|f| f["kind"].as_str()).collect();
    assert!(kinds.contains(&"log_lost"), "{kinds:?}");
    for k in [
        "controller_lost",
        "controller_hung",
        "plant_lost",
        "plant_stalled",
        "logger_lost",
    ] {
        assert!(!kinds.contains(&k), "{k} in {kinds:?}");
    }
    let last = faults
        .iter()
        .rev()
        .find(|f| f["kind"] == "log_lost")
        .and_then(|f| f["detail"].as_str())
        .unwrap_or_default();
    assert!(
        last.contains("to the end of the run are not in the record"),
        "{last}"
    );
    let logged = j["steps"].as_u64().unwrap_or(u64::MAX);
    assert!(logged > 0 && logged < 3000, "ticks logged {logged}");
    let warnings = j["warnings"].to_string();
    assert!(warnings.contains("no report files written"), "{warnings}");
    // A restarted logger that could not write even its header leaves a segment that
    // cannot be read; whether one is left depends on how much room the first logger left
    // and on whether the restart came before the run's end (a suite run had none): the
    // warning must say exactly what the folder holds.
    let base = disk.dir.join("run.dplog");
    let unreadable = bench::recorder::segments::segment_paths(&base)
        .iter()
        .skip(1)
        .filter(|p| bench::recorder::read_log(p).is_err())
        .count();
    assert_eq!(
        warnings.contains("could not be read"),
        unreadable > 0,
        "{unreadable} unreadable segments: {warnings}"
    );
    eprintln!(
        "ROW | full disk under the run log (`--out` on a 200 KiB tmpfs), lock-step, `--restart-on-crash` | at the logger's failed write (`log_lost`, 0 ticks) | — (the loop never stopped: 3000 of 3000 ticks, 0 misses) | the record: {logged} of 3000 ticks; the report printed, its files not written | {:?} | `a_full_disk_under_the_run_log_costs_the_record_never_the_control` | {} |",
        o.status.code(),
        common::load1()
    );
    drop(disk);
}
