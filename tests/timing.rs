//! The timing model across real processes: logger, controller and plant started one by
//! one (so that the test can inject faults into the controller and signal the plant),
//! then `bench report` on the log. Timing itself is never asserted: only counts that
//! hold with a wide margin on a loaded machine.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use bench::analysis::{analyse, Cause, Settings};
use bench::recorder::{read_log, Header, RunLog};
use common::{out_dir, text};
use shared::clock::monotonic_ns;
use shared::sample::outcome;

/// One role (`bench logger|controller|plant …`) with stdout and stderr in `out`.
fn spawn(out: &Path, role: &str, args: &[&str]) -> Child {
    let file = |ext: &str| std::fs::File::create(out.join(format!("{role}.{ext}"))).expect("file");
    common::bench()
        .arg(role)
        .args(args)
        .stdin(Stdio::null())
        .stdout(file("out"))
        .stderr(file("err"))
        .spawn()
        .expect("spawn")
}

/// Waits for `child` up to `limit` (then kills it); returns whether it exited with 0.
fn wait(child: &mut Child, limit: Duration) -> bool {
    let start = Instant::now();
    loop {
        if let Ok(Some(s)) = child.try_wait() {
            return s.success();
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: kill with our own child's pid and a valid signal.
    unsafe {
        libc::kill(child.id() as libc::pid_t, sig);
    }
}

fn read(out: &Path, name: &str) -> String {
    std::fs::read_to_string(out.join(name)).unwrap_or_default()
}

/// A timed run of `steps` ticks at `rate_hz` on dp-calm; `controller_extra` is added to
/// the controller's arguments and `during(plant)` runs while the plant runs. Returns the
/// out dir, the log and report.json.
fn timed_run(
    tag: &str,
    rate_hz: u64,
    steps: u64,
    controller_extra: &[&str],
    during: impl FnOnce(&Path, &Child, &Child),
) -> (PathBuf, RunLog, serde_json::Value) {
    let out = out_dir(tag);
    let inst = common::instance(tag);
    let period_ns = 1_000_000_000 / rate_hz;
    let mut h = Header::new(&inst);
    h.scenario_toml = shared::Scenario::builtin("dp-calm")
        .expect("dp-calm")
        .to_toml_string();
    h.controller = "arma".into();
    h.mode = "rate".into();
    h.period_ns = period_ns;
    h.deadline_ns = period_ns * 8 / 10;
    h.steps_planned = steps;
    let header = out.join("header.json");
    std::fs::write(&header, serde_json::to_string(&h).expect("header")).expect("header");
    let log = out.join("run.dplog");
    let (o, hz, n) = (
        out.to_str().unwrap_or("."),
        rate_hz.to_string(),
        steps.to_string(),
    );
    let mut logger = spawn(
        &out,
        "logger",
        &[
            "--instance",
            &inst,
            "--out",
            log.to_str().unwrap_or(""),
            "--header",
            header.to_str().unwrap_or(""),
            "--rate-hz",
            &hz,
        ],
    );
    let t = Instant::now();
    while !log.exists() && t.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut ctl_args = vec!["run", "--instance", &inst, "--scenario", "dp-calm"];
    ctl_args.extend_from_slice(controller_extra);
    let mut controller = spawn(&out, "controller", &ctl_args);
    let mut plant = spawn(
        &out,
        "plant",
        &[
            "run",
            "--instance",
            &inst,
            "--scenario",
            "dp-calm",
            "--rate-hz",
            &hz,
            "--steps",
            &n,
            "--deadline-fraction",
            "0.8",
            "--startup-timeout",
            "60",
            "--progress",
        ],
    );
    during(&out, &plant, &controller);
    let plant_ok = wait(&mut plant, Duration::from_secs(180));
    let ctl_ok = wait(&mut controller, Duration::from_secs(30));
    let log_ok = wait(&mut logger, Duration::from_secs(30));
    assert!(
        plant_ok && ctl_ok && log_ok,
        "plant {plant_ok} controller {ctl_ok} logger {log_ok}\nplant: {}{}\ncontroller: {}{}\nlogger: {}",
        read(&out, "plant.out"),
        read(&out, "plant.err"),
        read(&out, "controller.out"),
        read(&out, "controller.err"),
        read(&out, "logger.err"),
    );
    let r = common::run(&["report", o, "--json"]);
    assert!(r.status.success(), "{}", text(&r));
    let report: serde_json::Value =
        serde_json::from_slice(&r.stdout).unwrap_or_else(|e| panic!("{e}: {}", text(&r)));
    let log = read_log(&log).expect("run log");
    (out, log, report)
}

/// The controller's pre-spin engages and rehearses the keeper's last step once per
/// wait: with `--pre-spin-us 500` at 200 Hz at least a tenth of the answered states
/// were preceded by a rehearsal (about half on a quiet machine: a state that comes
/// before the spin begins has none), and never more than one per state. Catches a
/// pre-spin that never begins (the listener's imprecise timeout once ran past the
/// spin's start every time: 2 warm-ups in 19 988 states), a rehearsal never called, or
/// one called on every spin turn (hundreds per wait) instead of once.
#[test]
fn the_pre_spin_rehearses_the_last_step_once_per_wait() {
    let (out, log, _) = timed_run(
        "rehearse",
        200,
        200,
        &["--pre-spin-us", "500"],
        |_, _, _| {},
    );
    assert_eq!(log.ticks.len(), 200);
    let ctl: serde_json::Value =
        serde_json::from_str(read(&out, "controller.out").trim()).expect("controller summary");
    let rehearsed = ctl["rehearsed"].as_u64().unwrap_or(0);
    let answered = ctl["answered"].as_u64().unwrap_or(0);
    assert!(
        rehearsed >= answered / 10 && rehearsed <= answered,
        "{rehearsed} rehearsals for {answered} states: {ctl}"
    );
}

/// 200 Hz (P = 5 ms, deadline due + 4 ms) with the controller's core made to burn
/// 4.5 ms of CPU on every 50th answered state: each of those steps overruns the whole
/// deadline offset, so its tick must be a miss attributed to the core, and nothing else
/// may be. The injected steps are counted independently of the report's rules: the
/// controller counts the steps it spun on (its summary), and the log must hold exactly
/// that many timing records with ≥ 4.5 ms of CPU (no other step comes near it); those
/// whose state was a tick of the run (not the final state) are the injected ticks.
/// Catches overruns attributed to another cause (e.g. to a late wake-up that
/// coincided), overruns not counted as misses, and other misses blamed on the core.
#[test]
fn injected_core_overruns_are_each_one_core_overrun_miss() {
    let (out, log, report) = timed_run(
        "inject",
        200,
        600,
        &["--inject-stall-us", "4500", "--inject-every", "50"],
        |_, _, _| {},
    );
    let ticks = log.ticks.len() as u64;
    assert_eq!(ticks, 600);
    let ctl: serde_json::Value =
        serde_json::from_str(read(&out, "controller.out").trim()).expect("controller summary");
    let spun = ctl["injected_stalls"].as_u64().unwrap_or(0);
    let answered = ctl["answered"].as_u64().unwrap_or(0);
    assert_eq!(
        ctl["rehearsed"].as_u64(),
        Some(0),
        "no pre-spin, no rehearsal: {ctl}"
    );
    assert_eq!(spun, answered / 50, "{ctl}");
    let heavy: Vec<u64> = log
        .timings
        .iter()
        .filter(|t| t.core_cpu_ns >= 4_500_000)
        .map(|t| t.seq)
        .collect();
    assert_eq!(heavy.len() as u64, spun, "{heavy:?} {ctl}");
    let injected: Vec<u64> = heavy.into_iter().filter(|s| *s < ticks).collect();
    assert!(injected.len() >= 10, "{injected:?}");
    for seq in &injected {
        let tick = log.ticks.iter().find(|t| t.seq == *seq).expect("tick");
        assert_ne!(
            tick.outcome,
            outcome::IN_TIME,
            "injected seq {seq}: {tick:?}"
        );
    }
    assert_eq!(
        report["misses_by_cause"]["core_overrun"].as_u64(),
        Some(injected.len() as u64),
        "injected {injected:?}\n{report}"
    );
    // Which ticks, not only how many: the core overruns are exactly the injected ones.
    let a = analyse(&log, &Settings::default());
    let overruns: Vec<u64> = a
        .misses
        .list
        .iter()
        .filter(|m| m.cause == Cause::CoreOverrun)
        .filter_map(|m| m.seq)
        .collect();
    assert_eq!(overruns, injected, "{:?}", a.misses.by_cause);
}

/// The plant stopped with SIGSTOP for 50 ms at 1 kHz, then continued: about 50
/// scheduled periods passed without a tick. They must show as skipped periods in the
/// tick records (one record skipping ≥ 40) and as ≥ 45 misses in total, in the log and
/// in report.json (`deadline_misses` counts skipped periods, `skipped_periods` shows
/// them apart). Catches the old behaviour (contiguous periods: a stall counted as 1–2
/// misses), a catch-up burst (no skip record), and a report that ignores skips.
#[test]
fn a_stopped_plant_counts_every_lost_period_as_a_miss() {
    let (out, log, report) = timed_run("sigstop", 1000, 4000, &[], |out, plant, _| {
        // Wait until the plant ticks (its progress line appears after the handshake).
        let t = Instant::now();
        while !read(out, "plant.err").contains("plant: tick")
            && t.elapsed() < Duration::from_secs(120)
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        signal(plant, libc::SIGSTOP);
        std::thread::sleep(Duration::from_millis(50));
        signal(plant, libc::SIGCONT);
    });
    let skipped: u64 = log.ticks.iter().map(|t| t.skipped_before).sum();
    let missed = log
        .ticks
        .iter()
        .filter(|t| t.outcome != outcome::IN_TIME)
        .count() as u64;
    let biggest = log
        .ticks
        .iter()
        .map(|t| t.skipped_before)
        .max()
        .unwrap_or(0);
    assert!(
        biggest >= 40,
        "largest skip {biggest}: {}",
        read(&out, "plant.out")
    );
    assert!(
        skipped + missed >= 45,
        "skipped {skipped} + missed {missed}"
    );
    // Periods are numbered on the schedule: every skip moves them ahead of the ticks.
    let last = log.ticks.last().expect("ticks");
    assert_eq!(last.period, last.seq + skipped, "{last:?}");
    let plant: serde_json::Value =
        serde_json::from_str(read(&out, "plant.out").trim()).expect("plant summary");
    assert_eq!(plant["skipped_periods"].as_u64(), Some(skipped), "{plant}");
    // The report counts them too.
    let misses = report["deadline_misses"].as_u64().unwrap_or(0);
    assert!(misses >= 45, "deadline_misses {misses}\n{report}");
    let rs = report["skipped_periods"].as_u64().unwrap_or(0);
    assert!(rs > 0, "skipped_periods {rs}\n{report}");
}

/// Waits until the plant ticks (its progress line appears after the handshake).
fn wait_for_ticks(out: &Path) {
    let t = Instant::now();
    while !read(out, "plant.err").contains("plant: tick") && t.elapsed() < Duration::from_secs(120)
    {
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The controller stopped with SIGSTOP for 50 ms at 1 kHz mid-run, then continued.
/// The ticks whose state was published while it was stopped (and the 5 ms after, while
/// it catches up) must all be misses of a stopped process — `late_wakeup` (scheduling)
/// or `controller_absent` — and at least 40 of them; none may be transport (`ipc`),
/// `core_overrun` or `preempted`: a stopped thread neither delivers slowly nor runs
/// long. Catches the old attribution (a waiting controller that got its state late was
/// ipc) and a stop's wait counted as the core's time.
#[test]
fn a_stopped_controller_is_scheduling_never_transport() {
    let window = std::cell::Cell::new((0u64, 0u64));
    let (_out, log, _report) = timed_run("ctlstop", 1000, 3000, &[], |out, _, controller| {
        wait_for_ticks(out);
        std::thread::sleep(Duration::from_millis(500));
        let t0 = monotonic_ns();
        signal(controller, libc::SIGSTOP);
        std::thread::sleep(Duration::from_millis(50));
        signal(controller, libc::SIGCONT);
        window.set((t0, monotonic_ns() + 5_000_000));
    });
    let (from, to) = window.get();
    let a = analyse(&log, &Settings::default());
    let in_window: Vec<(u64, Cause)> = a
        .misses
        .list
        .iter()
        .filter_map(|m| {
            let t = log.ticks.iter().find(|t| Some(t.seq) == m.seq)?;
            (from..=to)
                .contains(&t.state_pub_ns)
                .then_some((t.seq, m.cause))
        })
        .collect();
    assert!(
        in_window.len() >= 40,
        "{} misses in the stop window: {in_window:?} {:?}",
        in_window.len(),
        a.misses.by_cause
    );
    for (seq, c) in &in_window {
        assert!(
            matches!(c, Cause::LateWakeup | Cause::ControllerAbsent),
            "seq {seq}: {c:?} ({in_window:?})"
        );
    }
}

/// Makes the calling thread SCHED_FIFO at `prio` pinned to `cpu`; the error says why not.
fn fifo_on(cpu: usize, prio: i32) -> Result<(), String> {
    // SAFETY: plain syscalls on the calling thread with structs we own.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(format!(
                "sched_setaffinity: {}",
                std::io::Error::last_os_error()
            ));
        }
        let p = libc::sched_param {
            sched_priority: prio,
        };
        if libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) != 0 {
            return Err(format!("SCHED_FIFO: {}", std::io::Error::last_os_error()));
        }
    }
    Ok(())
}

/// A competing SCHED_FIFO thread pinned on the controller's CPU spins 3.5 ms in every
/// ~10.5 ms while the controller (pinned there too, ordinary priority) runs a 200 Hz run
/// whose core is made to take 0.5 ms of CPU per step (the injection knob, every state;
/// the core's share is 2 ms), so that a spin often starts during a core. Such a spin
/// takes the CPU from the core for 3.5 ms: its wall time overruns (the command is
/// published past the 4 ms deadline), its own time does not, and the kernel's run-queue
/// delay says why. Every missed tick whose core waited ≥ 1 ms on the run queue must be
/// `preempted` (at least 5 of them), or the plant's own late wake-up, or — published in
/// time — the hand-over's; never `core_overrun`. Skipped, with the reason printed, only
/// if SCHED_FIFO is refused here. Catches preemption read as the code's overrun (the
/// thread-CPU rule alone, or the wall time taken as the code's), evidence not measured
/// or not logged, and a preempted core attributed to another cause.
///
/// The injected CPU time is 0.5 ms, a quarter of the core's share: an earlier form
/// injected 1.5 ms, and the remaining 0.5 ms of margin was within this VM's ordinary
/// core noise (p99.9 of an unloaded 200 Hz core is 0.3–0.9 ms wall, and the thread CPU
/// clock absorbs the hypervisor's steal), so unpreempted cores over the share were
/// judged `core_overrun` — correctly by the rule, but not the preemption this test is
/// about. The whole-run count of `core_overrun` is therefore not asserted here.
#[test]
fn a_fifo_spinner_on_the_controllers_cpu_is_preempted_not_core_overrun() {
    let cpu = 1usize.min(std::thread::available_parallelism().map_or(1, |n| n.get()) - 1);
    // Probe once in a scratch thread: is SCHED_FIFO permitted?
    if let Ok(Err(e)) = std::thread::spawn(move || fifo_on(cpu, 10)).join() {
        println!("SKIPPED: SCHED_FIFO is not permitted here ({e})");
        return;
    }
    let cpu_s = cpu.to_string();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let bursts = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let (log, _report) = {
        let (stop2, bursts2) = (stop.clone(), bursts.clone());
        let (_out, log, report) = timed_run(
            "fifo",
            200,
            800,
            &[
                "--cpu",
                &cpu_s,
                "--inject-stall-us",
                "500",
                "--inject-every",
                "1",
            ],
            move |out, _, _| {
                wait_for_ticks(out);
                std::thread::spawn(move || {
                    if fifo_on(cpu, 10).is_err() {
                        return;
                    }
                    while !stop2.load(std::sync::atomic::Ordering::Relaxed) {
                        let t = monotonic_ns();
                        while monotonic_ns() - t < 3_500_000 {
                            std::hint::spin_loop();
                        }
                        bursts2.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        std::thread::sleep(Duration::from_millis(7));
                    }
                });
            },
        );
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        (log, report)
    };
    let a = analyse(&log, &Settings::default());
    let preempted_cores: Vec<u64> = log
        .timings
        .iter()
        .filter(|t| t.core_run_delay_ns >= 1_000_000)
        .map(|t| t.seq)
        .collect();
    let missed: Vec<(u64, Cause)> = a
        .misses
        .list
        .iter()
        .filter_map(|m| m.seq.map(|s| (s, m.cause)))
        .filter(|(s, _)| preempted_cores.contains(s))
        .collect();
    let n = bursts.load(std::sync::atomic::Ordering::Relaxed);
    assert!(
        missed.len() >= 5,
        "{} bursts, {} cores with ≥ 1 ms run-queue delay, misses among them {missed:?}; {:?}",
        n,
        preempted_cores.len(),
        a.misses.by_cause
    );
    // A preempted core is never the code's overrun. Where the plant itself woke late
    // (its wake is judged first) the miss is the plant's scheduling; where the core,
    // preempted, still published its command by the deadline, the miss is not the
    // core's at all and the hand-over's rule judges it (`ipc`: the plant does not yet
    // measure its own run-queue delay, so a plant descheduled while waiting on the
    // loaded machine still counts as transport — docs/timing.md, open).
    let deadline_of = |seq: u64| {
        log.ticks
            .iter()
            .find(|t| t.seq == seq)
            .map(|t| t.deadline_ns)
    };
    let published_of = |seq: u64| {
        log.commands
            .iter()
            .find(|c| c.seq == seq)
            .map(|c| c.t_cmd_pub_ns)
    };
    for (seq, c) in &missed {
        let in_time = matches!(
            (published_of(*seq), deadline_of(*seq)),
            (Some(p), Some(d)) if p != 0 && p <= d
        );
        assert!(
            matches!(c, Cause::Preempted | Cause::LateWakeup) || (*c == Cause::Ipc && in_time),
            "seq {seq}: {c:?} (command published in time: {in_time}): {missed:?}"
        );
    }
    let preempted = missed
        .iter()
        .filter(|(_, c)| *c == Cause::Preempted)
        .count();
    assert!(preempted >= 5, "{preempted} preempted: {missed:?}");
    println!(
        "{n} bursts, {} cores with ≥ 1 ms run-queue delay, {} of them missed, {preempted} preempted; whole run: {:?}",
        preempted_cores.len(),
        missed.len(),
        a.misses.by_cause
    );
}
