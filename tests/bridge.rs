//! The NMEA loop end to end, and the sensor bridge's bad input: `bench run --bridge`
//! (logger, controller, simulated NMEA vessel and sensor bridge as separate processes,
//! NMEA over UDP loopback), and `bench sensor-bridge run` (the `sensor-bridge` binary's
//! command line) against a controller, fed by the test.

mod common;

use std::net::UdpSocket;
use std::process::{Child, Stdio};
use std::time::Duration;

use common::{bench, instance, out_dir, run, text};

/// A scenario that starts on the dp-disturbed target, with its disturbances: a held
/// ship stays near it; one whose orders do not reach the vessel turns away on the
/// single-screw bias and drifts in the current.
const HELD: &str = r#"
[scenario]
name = "held"
duration = 12.0

[initial]
x = 5.0
y = 0.0

[target]
x = 5.0
y = 0.0

[current]
speed = 1.0
direction_deg = 180.0

[[disturbance]]
fx = 0.0001
fy = 0.0002
mz = 0.00005
omega = 1.0
"#;

/// `HELD` through the reference instruments (GNSS σ 1 m 1 Hz with dropouts, heading
/// σ 0.1° 10 Hz, rate of turn, log; seeded), starting 0.3° west of north so that the
/// first heading sentence reads ~359.7°.
fn held_noisy() -> String {
    HELD.replace("[target]", "psi_deg = -0.3\n\n[target]")
        + r#"
[sensors]
seed = 7

[sensors.gnss]
sigma_m = 1.0
rate_hz = 1.0
dropout = 0.05

[sensors.heading]
sigma_deg = 0.1
rate_hz = 10.0

[sensors.rot]
sigma_deg_s = 0.02
rate_hz = 10.0

[sensors.log]
sigma_mps = 0.05
rate_hz = 1.0
"#
}

/// Runs `bench run --bridge` at 100 Hz on scenario text `sc`; returns the report and
/// the worst TRUE position error (L) over the vessel's truth file.
fn bridge_loop(name: &str, sc: &str) -> (serde_json::Value, f64, std::path::PathBuf) {
    let out = out_dir(name);
    let file = out.join("scenario.toml");
    std::fs::write(&file, sc).unwrap();
    let inst = instance(name);
    let o = run(&[
        "run",
        "--bridge",
        "--scenario",
        file.to_str().unwrap(),
        "--rate-hz",
        "100",
        "--out",
        out.to_str().unwrap(),
        "--instance",
        &inst,
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let j = common::json_of(&o);
    let truth = std::fs::read_to_string(out.join("truth.csv")).unwrap();
    let l = 160.93;
    let mut rows = 0;
    let mut worst: f64 = 0.0;
    for line in truth.lines().skip(1) {
        let v: Vec<f64> = line.split(',').map(|f| f.parse().unwrap()).collect();
        worst = worst.max((v[2] - 5.0 * l).hypot(v[3]) / l);
        rows += 1;
    }
    assert!(rows >= 290, "{rows} truth rows");
    (j, worst, out)
}

/// Catches an NMEA loop that does not close (orders not obeyed, states not reaching the
/// controller), a report that judges the hold on the bridge's states instead of the
/// vessel's truth, and a ship that is not held: over the whole run the TRUE position
/// (the vessel's truth file) stays within 0.15 L of the target (measured 0.06 L), the
/// vessel obeyed an order nearly every tick, and the link latency is in the report.
#[test]
fn the_nmea_loop_holds_the_ship_on_its_true_position() {
    let (j, worst, out) = bridge_loop("bridge-loop", HELD);
    assert_eq!(j["control_source"], "vessel truth (truth.csv)", "{j}");
    assert!(
        j["control_measured"]["hold_rms_pos_err_L"].is_number(),
        "{j}"
    );
    assert!(
        j["nmea_link_ns"]["count"].as_u64().unwrap_or(0) > 200,
        "{j}"
    );
    assert!(j["nmea_link_ns"]["p50"].as_u64().unwrap_or(0) > 0, "{j}");
    assert!(worst < 0.15, "true position error up to {worst} L");
    assert!(
        j["control"]["hold_max_pos_err_L"].as_f64().unwrap() < 0.15,
        "{j}"
    );
    // The vessel obeyed the bridge's orders (ROR and TRC) nearly every tick.
    let v: serde_json::Value = serde_json::from_str(
        std::fs::read_to_string(out.join("vessel.out"))
            .unwrap()
            .trim(),
    )
    .unwrap();
    assert!(v["rudder_orders"].as_u64().unwrap() >= 280, "{v}");
    assert!(v["thrust_orders"].as_u64().unwrap() >= 280, "{v}");
    assert_eq!(v["bad_orders"], 0, "{v}");
}

/// Catches a bridge whose states the controller refuses on real (noisy) instruments:
/// a first heading of ~359.7° once became ψ ≈ 2π, noise carried it past the
/// controller's |ψ| ≤ 2π range check and every later state was rejected (the ship
/// drifted 60 L off). Here the vessel's instruments add the reference noise and the
/// ship starts 0.3° west of north: the controller accepts all but the first states
/// (no fix yet) and holds the true position within 0.15 L.
#[test]
fn the_nmea_loop_holds_on_noisy_instruments_starting_west_of_north() {
    let (j, worst, _) = bridge_loop("bridge-noisy", &held_noisy());
    let rejected: u64 = j["faults"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["kind"] == "bad_sample")
        .flat_map(|f| f["counts"].as_object().unwrap().values())
        .map(|c| c.as_u64().unwrap_or(0))
        .sum();
    assert!(rejected <= 5, "{rejected} states rejected: {}", j["faults"]);
    assert!(worst < 0.15, "true position error up to {worst} L");
}

/// Catches a sensor bridge that does not describe itself to the logger: a run started
/// by hand (logger with no header or rate, controller, NMEA vessel, bridge) was reported
/// as lock-step, period 0, "0 planned", so no deadline miss could be counted. Now the
/// report has the bridge's clock (mode `rate`, 10 ms, the planned ticks), the
/// controller's scenario, and the source named `bridge`.
#[test]
fn a_bridge_run_started_by_hand_reports_the_bridges_clock() {
    let out = out_dir("bridge-hand");
    let inst = instance("bridge-hand");
    let log = out.join("run.dplog");
    let sc = out.join("held.toml");
    std::fs::write(&sc, HELD).unwrap();
    let sc = sc.to_str().unwrap();
    let logger = common::spawn(&[
        "logger",
        "--instance",
        &inst,
        "--out",
        log.to_str().unwrap(),
        "--max-seconds",
        "60",
    ]);
    let t0 = std::time::Instant::now();
    while !log.exists() && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let ctl = common::spawn(&["controller", "run", "--instance", &inst, "--scenario", sc]);
    let (nmea, cmd) = (free_port(), free_port());
    let nmea_url = format!("udp://127.0.0.1:{nmea}");
    let vessel = spawn_vessel(sc, "100", "300", &nmea_url, cmd);
    let bridge = spawn_bridge(
        &inst,
        &nmea_url,
        cmd,
        "100",
        "300",
        &["--datum", "55.7,12.6"],
    );
    for (name, child) in [
        ("bridge", bridge),
        ("vessel", vessel),
        ("controller", ctl),
        ("logger", logger),
    ] {
        let o = common::wait(child, Duration::from_secs(60));
        assert!(o.status.success(), "{name}: {}", text(&o));
    }
    let o = run(&["report", out.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let j = common::json_of(&o);
    assert_eq!(j["run"]["mode"], "rate", "{}", j["run"]);
    assert_eq!(j["run"]["period_ns"], 10_000_000, "{}", j["run"]);
    assert_eq!(j["run"]["steps_planned"], 300, "{}", j["run"]);
    assert_eq!(j["run"]["scenario"], "held", "{}", j["run"]);
    assert!(j["periods_scheduled"].as_u64().unwrap_or(0) >= 300, "{j}");
}

/// A controller on `inst` for `bench sensor-bridge run` to hand-shake with.
fn controller(inst: &str, out: &std::path::Path) -> Child {
    bench()
        .args([
            "controller",
            "run",
            "--instance",
            inst,
            "--scenario",
            "dp-disturbed",
        ])
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(out.join("controller.err")).unwrap())
        .spawn()
        .unwrap()
}

/// A UDP port for a child process to bind: one the kernel just gave (bound to port 0,
/// then released), never one handed out before in this test process — the tests run in
/// parallel threads, and a port released by one was handed again to another. Ports the
/// test itself receives on are bound and kept instead (the orders in the silent test).
fn free_port() -> u16 {
    use std::sync::Mutex;
    static GIVEN: Mutex<Vec<u16>> = Mutex::new(Vec::new());
    let mut given = GIVEN.lock().unwrap_or_else(|e| e.into_inner());
    loop {
        let p = UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        if !given.contains(&p) {
            given.push(p);
            return p;
        }
    }
}

/// Spawns `bench sensor-bridge run` on instance `inst`: NMEA from `nmea_in`, orders to
/// UDP port `cmd` on the loopback, `steps` ticks at `hz`, then the `extra` arguments.
fn spawn_bridge(
    inst: &str,
    nmea_in: &str,
    cmd: u16,
    hz: &str,
    steps: &str,
    extra: &[&str],
) -> Child {
    let cmd_out = format!("udp://127.0.0.1:{cmd}");
    let mut args = vec![
        "sensor-bridge",
        "run",
        "--nmea-in",
        nmea_in,
        "--commands-out",
        &cmd_out,
        "--rate-hz",
        hz,
        "--steps",
        steps,
        "--instance",
        inst,
    ];
    args.extend_from_slice(extra);
    common::spawn(&args)
}

/// Spawns the simulated NMEA vessel (`bench plant run`) on scenario file `sc`: `steps`
/// ticks at `hz`, sentences to `nmea_out`, orders received on UDP port `cmd`, datum
/// 55.7° N 12.6° E.
fn spawn_vessel(sc: &str, hz: &str, steps: &str, nmea_out: &str, cmd: u16) -> Child {
    common::spawn(&[
        "plant",
        "run",
        "--scenario",
        sc,
        "--rate-hz",
        hz,
        "--steps",
        steps,
        "--nmea-out",
        nmea_out,
        "--nmea-cmd-in",
        &format!("udp://127.0.0.1:{cmd}"),
        "--nmea-datum",
        "55.7,12.6",
        "--startup-timeout",
        "60",
    ])
}

/// Runs `bench sensor-bridge run` for 150 ticks at 50 Hz with `extra` arguments while
/// the test sends `feed` to its UDP NMEA input every 20 ms; returns the exit status,
/// stderr and the stats summary.
fn bridge_with_feed(
    tag: &str,
    extra: &[&str],
    feed: &[u8],
) -> (Option<i32>, String, serde_json::Value) {
    let nmea = free_port();
    bridge_fed_by(
        tag,
        &format!("udp://127.0.0.1:{nmea}"),
        extra,
        move |feed| {
            let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
            move || {
                let _ = tx.send_to(&feed, ("127.0.0.1", nmea));
            }
        },
        feed,
    )
}

/// Runs `bench sensor-bridge run --nmea-in NMEA_IN` for 150 ticks at 50 Hz against a
/// controller, with `extra` arguments; `sender(feed)` (called in the feeding thread)
/// makes the function that writes `feed` once to that input, called every 20 ms while
/// the bridge runs. Returns the exit status, stderr and the stats summary.
fn bridge_fed_by<F, S>(
    tag: &str,
    nmea_in: &str,
    extra: &[&str],
    sender: F,
    feed: &[u8],
) -> (Option<i32>, String, serde_json::Value)
where
    F: FnOnce(Vec<u8>) -> S + Send + 'static,
    S: FnMut(),
{
    let out = out_dir(tag);
    let inst = instance(tag);
    let mut ctl = controller(&inst, &out);
    let cmd = free_port();
    let stats = out.join("bridge.json");
    let mut args = vec!["--stats-out", stats.to_str().unwrap()];
    args.extend_from_slice(extra);
    let child = spawn_bridge(&inst, nmea_in, cmd, "50", "150", &args);
    let t0 = std::time::Instant::now();
    let pid = child.id();
    let feed = feed.to_vec();
    let feeder = std::thread::spawn(move || {
        let mut send = sender(feed);
        // Until the bridge is gone (its stats file is written at the end), at most 30 s.
        let alive = || std::path::Path::new(&format!("/proc/{pid}")).exists();
        while alive() && t0.elapsed() < Duration::from_secs(30) {
            send();
            std::thread::sleep(Duration::from_millis(20));
        }
    });
    let o = child.wait_with_output().unwrap();
    let _ = feeder.join();
    let _ = ctl.kill();
    let _ = ctl.wait();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    let v = std::fs::read_to_string(&stats)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null);
    (o.status.code(), err, v)
}

/// Real sentences (MediaTek GGA at 55°43.5' N 12°21.2' E, iXblue THS).
const GOOD: &[u8] = b"$GNGGA,201153.000,5543.5012,N,01221.2129,E,1,15,0.77,68.8,M,41.7,M,,*4F\r\n\
                      $HETHS,191.75,A*16\r\n";

/// Catches a bridge that stops, panics or accepts garbage on a stream of it: the run
/// ends normally after its 150 ticks, every garbage line is counted as malformed or bad
/// checksum, and the good sentences in the same datagrams still make valid states.
#[test]
fn a_garbage_stream_is_counted_and_the_bridge_keeps_running() {
    let mut feed: Vec<u8> = (0..600u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    feed.extend_from_slice(b"\n$GPGGA,1,2,3*00\r\n$HETHS,191.75,A*17\r\n");
    feed.extend_from_slice(GOOD);
    let (code, err, v) = bridge_with_feed("bridge-garbage", &[], &feed);
    assert_eq!(code, Some(0), "{err}\n{v}");
    assert_eq!(v["ticks"]["ticks"], 150, "{v}");
    let l = &v["lines"];
    assert!(l["malformed"].as_u64().unwrap() > 10, "{v}");
    assert!(l["bad_checksum"].as_u64().unwrap() > 10, "{v}");
    assert!(l["accepted"].as_u64().unwrap() > 10, "{v}");
    // Valid states once the good sentences arrived: far fewer invalid ticks than ticks.
    assert!(v["invalid_ticks"].as_u64().unwrap() < 20, "{v}");
    // ROR + TRC every tick; nobody listens here, so the refused ones are counted.
    let tried = v["commands_sent"].as_u64().unwrap() + v["commands_not_sent"].as_u64().unwrap();
    assert!(tried >= 2 * 149, "{v}");
}

/// Catches a serial input that does not open, configure or read its device: the bridge
/// reads `serial:PTY?baud=4800` (one end of a socat pty pair) while the test writes real
/// sentences to the other end; it runs its 150 ticks, the sentences are accepted and the
/// states are valid. A missing device is exit 2 naming it and its baud rate, and a bad
/// baud rate is exit 2 naming `baud`.
#[test]
fn a_serial_input_over_a_socat_pty_pair_makes_valid_states() {
    let out = out_dir("bridge-serial");
    let (a, b) = (out.join("ttyA"), out.join("ttyB"));
    let mut socat = std::process::Command::new("socat")
        .args([
            "-d",
            "-d",
            &format!("pty,raw,echo=0,link={}", a.display()),
            &format!("pty,raw,echo=0,link={}", b.display()),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("socat (Debian package socat; .ci/run installs it)");
    assert!(
        common::wait_for_file(&a, Duration::from_secs(10))
            && common::wait_for_file(&b, Duration::from_secs(10)),
        "socat made no pty pair"
    );
    let b2 = b.clone();
    let (code, err, v) = bridge_fed_by(
        "bridge-serial",
        &format!("serial:{}?baud=4800", a.display()),
        &[],
        move |feed| {
            use std::io::Write;
            use std::os::unix::fs::OpenOptionsExt;
            // Non-blocking: a full pty buffer (the bridge not reading yet, or gone) must
            // not hang the feeder; such writes are dropped.
            let mut tty = std::fs::OpenOptions::new()
                .write(true)
                .custom_flags(libc::O_NONBLOCK)
                .open(&b2)
                .unwrap();
            move || {
                let _ = tty.write_all(&feed);
            }
        },
        GOOD,
    );
    let _ = socat.kill();
    let _ = socat.wait();
    assert_eq!(code, Some(0), "{err}\n{v}");
    assert_eq!(v["ticks"]["ticks"], 150, "{v}");
    assert!(v["lines"]["accepted"].as_u64().unwrap() > 50, "{v}");
    assert!(v["invalid_ticks"].as_u64().unwrap() < 20, "{v}");
    // A missing device and a bad baud rate: exit 2, named.
    for (url, needle) in [
        (
            "serial:/dev/nonexistent-tty-404?baud=9600",
            "/dev/nonexistent-tty-404 at 9600 baud",
        ),
        ("serial:/dev/ttyS0?baud=4801", "baud must be one of"),
    ] {
        refused_input(url, "bridge-serial-bad", needle);
    }
}

/// Catches a real GNSS + gyro feed the controller holds on (the issue: a public
/// recording replayed through `sensor-bridge run` with a controller was 150 of 150 ticks
/// `DEGRADED`): the R/V Nathaniel B. Palmer Seapath 330 excerpt (GGA, RMC, VTG, ZDA, HDT
/// behind a logger's timestamps; bridge/tests/data, OpenRVDAS, MIT) replayed at twice its
/// pace against a controller for 150 ticks at 50 Hz (the excerpt's 11 s last 5.5 s at
/// that pace: the 3 s of ticks end before the file does; at 5× the file ended after 109): no tick is `DEGRADED`, only the
/// start-up ticks before the first fix and heading are invalid, the hold limit never
/// sends the safe orders, and an order goes out every tick.
#[test]
fn a_public_seapath_recording_replayed_through_the_bridge_is_acted_on() {
    let out = out_dir("bridge-recording");
    let inst = instance("bridge-recording");
    let mut ctl = controller(&inst, &out);
    let stats = out.join("bridge.json");
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../bridge/tests/data/nbp1406_seapath330.nmea"
    );
    let child = spawn_bridge(
        &inst,
        &format!("file:{file}"),
        free_port(),
        "50",
        "150",
        &[
            "--replay-speed",
            "2",
            "--stats-out",
            stats.to_str().unwrap(),
        ],
    );
    let o = common::wait(child, Duration::from_secs(60));
    let _ = ctl.kill();
    let _ = ctl.wait();
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    eprintln!(
        "recording replay: {} ticks, {} degraded, {} invalid, reference_lost {}, {} orders sent",
        v["state_ticks"],
        v["degraded_ticks"],
        v["invalid_ticks"],
        v["reference_lost"]["episodes"],
        v["commands_sent"]
    );
    assert_eq!(v["ticks"]["ticks"], 150, "{v}");
    assert_eq!(v["degraded_ticks"], 0, "{v}");
    assert!(v["invalid_ticks"].as_u64().unwrap() < 15, "{v}");
    assert_eq!(v["reference_lost"]["episodes"], 0, "{v}");
    assert!(v["commands_sent"].as_u64().unwrap() >= 149, "{v}");
}

/// Catches a datum far from the fixes passing unnoticed (the flat-earth frame is wrong
/// there) or killing the bridge: documented handling is "counted": every state with a
/// position is flagged DEGRADED with reason position_far_from_datum, and the run goes on.
#[test]
fn a_datum_100_km_from_the_fixes_flags_every_state_and_is_counted() {
    // 0.9° of latitude north of the fixes ≈ 100 km.
    let (code, err, v) = bridge_with_feed("bridge-datum", &["--datum", "56.625,12.3535"], GOOD);
    assert_eq!(code, Some(0), "{err}\n{v}");
    let far = v["ticks_by_reason"]["position_far_from_datum"]
        .as_u64()
        .unwrap();
    let missing = v["ticks_by_reason"]["position_missing"].as_u64().unwrap();
    assert!(far > 100, "{v}");
    assert_eq!(far + missing, v["state_ticks"].as_u64().unwrap(), "{v}");
    assert!(v["degraded_ticks"].as_u64().unwrap() >= far, "{v}");
}

/// `sensor-bridge run --nmea-in URL` refused: exit 2, `needle` in the message.
fn refused_input(url: &str, tag: &str, needle: &str) {
    let o = run(&[
        "sensor-bridge",
        "run",
        "--nmea-in",
        url,
        "--commands-out",
        "udp://127.0.0.1:9",
        "--instance",
        &instance(tag),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains(needle),
        "{}",
        text(&o)
    );
}

/// Catches a missing input file that starts a bridge anyway, fails with exit 1, or
/// hides which file: exit 2 with the path in the message, before any IPC.
#[test]
fn a_missing_file_is_exit_2_with_the_path() {
    let p = "/nonexistent-dir/recording-404.nmea";
    refused_input(&format!("file:{p}"), "bridge-missing", p);
    // And a bad datum is exit 2 naming the option.
    let o = run(&[
        "sensor-bridge",
        "run",
        "--nmea-in",
        "udp://127.0.0.1:0",
        "--commands-out",
        "udp://127.0.0.1:9",
        "--datum",
        "95,0",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--datum"),
        "{}",
        text(&o)
    );
}

/// `HELD` with a GNSS receiver that loses 98 % of its 1 Hz fixes (seeded), the gyro,
/// rate of turn and log exact.
fn held_gnss_dropouts() -> String {
    HELD.to_string()
        + r#"
[sensors]
seed = 3

[sensors.gnss]
sigma_m = 0.5
rate_hz = 1.0
dropout = 0.98
"#
}

/// Catches staleness judged on the bridge's receive clock: at 200 Hz the vessel runs
/// ~170× faster than real time, so with 98 % of the GNSS fixes lost a fix is ~50 s of
/// ship time old on average but under 0.3 s of wall time — by receive time not one tick
/// was stale (the issue's finding). The bridge now takes its clock from the vessel's
/// ZDA/GGA times: most ticks are flagged position-stale, the hold limit then sends the
/// safe orders (counted), and the bridge's `t_sim` follows the vessel's (hundreds of
/// seconds, not the ~2 s of wall time the run lasts).
#[test]
fn gnss_dropouts_in_a_200_hz_run_raise_the_stale_flags() {
    let out = out_dir("bridge-dropouts");
    let file = out.join("scenario.toml");
    std::fs::write(&file, held_gnss_dropouts()).unwrap();
    let inst = instance("bridge-dropouts");
    // The ship drifts off under the safe orders (1.55 L in one CI run): that is the
    // position alarm's business (`position_lost`, exit 1), not this test's.
    let o = run(&[
        "run",
        "--bridge",
        "--scenario",
        file.to_str().unwrap(),
        "--position-alarm-l",
        "1000",
        "--rate-hz",
        "200",
        "--out",
        out.to_str().unwrap(),
        "--instance",
        &inst,
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let j = common::json_of(&o);
    let b = &j["bridge"];
    let ticks = b["state_ticks"].as_u64().unwrap();
    let stale = b["ticks_by_reason"]["position_stale"].as_u64().unwrap();
    assert!(ticks >= 290, "{b}");
    assert!(
        stale * 2 > ticks,
        "{stale} of {ticks} ticks position-stale: {b}"
    );
    eprintln!(
        "{stale} of {ticks} ticks position-stale; reference_lost {}",
        b["reference_lost"]
    );
    // The hold limit then sends the safe orders, and says so.
    assert!(
        b["reference_lost"]["episodes"].as_u64().unwrap() >= 1,
        "{b}"
    );
    // And the report lists each listed episode as a `reference_lost` fault and alarm
    // with its tick range.
    let ranges = b["reference_lost"]["ranges"].as_array().unwrap();
    let lost: Vec<_> = common::faults_of(&j, "reference_lost")
        .into_iter()
        .filter(|f| {
            f["detail"]
                .as_str()
                .is_some_and(|d| d.starts_with("sensor bridge"))
        })
        .collect();
    assert_eq!(lost.len(), ranges.len(), "{}", j["faults"]);
    for (f, r) in lost.iter().zip(ranges) {
        assert_eq!(f["tick"], r["first_tick"], "{f}");
        let range = format!("ticks {}-{}", r["first_tick"], r["last_tick"]);
        assert!(f["detail"].as_str().unwrap().contains(&range), "{f} {r}");
    }
    let alarms = j["alarms"].as_array().unwrap();
    assert!(
        ranges.iter().all(|r| alarms
            .iter()
            .any(|a| a["alarm"] == "reference_lost" && a["tick"] == r["first_tick"])),
        "{}",
        j["alarms"]
    );
    // The bridge's clock is the vessel's: the logged states' t_sim reach the ship time.
    let truth = std::fs::read_to_string(out.join("truth.csv")).unwrap();
    let last_truth_t: f64 = truth
        .lines()
        .last()
        .and_then(|l| l.split(',').nth(1))
        .and_then(|t| t.parse().ok())
        .unwrap();
    let csv = out.join("csv");
    let o = run(&[
        "export",
        out.join("run.dplog").to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let states = std::fs::read_to_string(csv.join("state.csv")).unwrap();
    let last_state_t: f64 = states
        .lines()
        .last()
        .and_then(|l| l.split(',').nth(1))
        .and_then(|t| t.parse().ok())
        .unwrap();
    assert!(
        last_state_t > 0.5 * last_truth_t && last_truth_t > 100.0,
        "bridge t_sim {last_state_t} s, vessel {last_truth_t} s"
    );
}

/// Catches silent input with an unbounded consequence (the issue: the last orders,
/// rudder −21.7° and thrust 100 %, kept going out for 8.2 s), and a report that does not
/// raise it: a feed of position and heading, stamped with advancing UTC, stops for 5 s
/// once the bridge is running, then resumes. In the bridge's own (ship) time, as logged:
/// every tick before the safe orders is within the hold limit (2 s) of the last usable
/// state and the first safe-order tick is past it; the orders received late in the
/// silence are all the safe ones (rudder 0, thrust 0); the summary has exactly one
/// `reference_lost` episode, ended when the feed came back; and `bench report` on the
/// run lists it as a `reference_lost` fault and alarm at its first tick, with its range.
#[test]
fn silent_input_for_5_s_brings_the_safe_orders_after_the_hold_limit_and_the_alarm() {
    use std::time::Instant;
    let out = out_dir("bridge-silent");
    let inst = instance("bridge-silent");
    let (logger, log) = common::start_logger(&inst, &out, "50");
    let mut ctl = controller(&inst, &out);
    let nmea = free_port();
    // The orders' port is the test's: bound here and kept (no race for it).
    let orders = UdpSocket::bind("127.0.0.1:0").unwrap();
    orders
        .set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let cmd = orders.local_addr().unwrap().port();
    let stats = out.join("bridge.json");
    let mut child = spawn_bridge(
        &inst,
        &format!("udp://127.0.0.1:{nmea}"),
        cmd,
        "50",
        "600",
        &["--stats-out", stats.to_str().unwrap()],
    );
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let t0 = Instant::now();
    let mut first_order: Option<Instant> = None;
    let mut late_in_silence: Vec<String> = Vec::new();
    let mut buf = [0u8; 256];
    let mut last_feed = Instant::now() - Duration::from_secs(1);
    while matches!(child.try_wait(), Ok(None)) && t0.elapsed() < Duration::from_secs(60) {
        let since = first_order.map(|t| t.elapsed());
        // Feed until 1 s after the first order, then 5 s of silence, then feed again.
        let silent =
            since.is_some_and(|d| d > Duration::from_secs(1) && d < Duration::from_secs(6));
        if !silent && last_feed.elapsed() >= Duration::from_millis(50) {
            let t = 43_200.0 + t0.elapsed().as_secs_f64();
            let (h, m, sec) = ((t / 3600.0) as u32, (t / 60.0) as u32 % 60, t % 60.0);
            let body = format!(
                "GPGGA,{h:02}{m:02}{sec:06.3},5543.5012,N,01221.2129,E,1,15,0.77,68.8,M,41.7,M,,"
            );
            let cs = body.bytes().fold(0u8, |a, b| a ^ b);
            let feed = format!("${body}*{cs:02X}\r\n$HETHS,191.75,A*16\r\n");
            let _ = tx.send_to(feed.as_bytes(), ("127.0.0.1", nmea));
            last_feed = Instant::now();
        }
        if let Ok(n) = orders.recv(&mut buf) {
            first_order.get_or_insert_with(Instant::now);
            let in_last_second_of_silence =
                since.is_some_and(|d| d > Duration::from_secs(5) && d < Duration::from_secs(6));
            if in_last_second_of_silence {
                late_in_silence.push(String::from_utf8_lossy(&buf[..n]).to_string());
            }
        }
    }
    let o = common::wait(child, Duration::from_secs(30));
    let _ = ctl.kill();
    let _ = ctl.wait();
    let lo = common::wait(logger, Duration::from_secs(30));
    assert!(o.status.success(), "{}", text(&o));
    assert!(lo.status.success(), "logger: {}", text(&lo));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let lost = &v["reference_lost"];
    assert_eq!(lost["hold_limit_s"], 2.0, "{v}");
    assert_eq!(lost["episodes"], 1, "{v}");
    let e = &lost["ranges"][0];
    let (first, last) = (
        e["first_tick"].as_u64().unwrap(),
        e["last_tick"].as_u64().unwrap(),
    );
    let last_usable = e["last_usable_t_s"].as_f64().unwrap();
    eprintln!("reference_lost: {lost}");
    // Ended when the feed came back, before the run did.
    assert!(last < 599, "{e}");
    assert!(!late_in_silence.is_empty(), "no orders late in the silence");
    for o in &late_in_silence {
        assert!(
            o.starts_with("$AGROR,0.0,A") || o.starts_with("$AGTRC,1,0.0,"),
            "not the safe orders late in the silence: {o}"
        );
    }
    // Held at most the limit, in the bridge's time: the logged state of the tick before
    // the first safe orders is within 2 s of the last usable one, that tick's is past it.
    let csv = out.join("csv");
    let x = run(&[
        "export",
        log.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(x.status.success(), "{}", text(&x));
    let states = std::fs::read_to_string(csv.join("state.csv")).unwrap();
    let t_of = |seq: u64| -> f64 {
        states
            .lines()
            .skip(1)
            .map(|l| l.split(',').collect::<Vec<_>>())
            .find(|f| f[0].parse::<u64>().ok() == Some(seq))
            .and_then(|f| f[1].parse().ok())
            .unwrap_or_else(|| panic!("no logged state of tick {seq}"))
    };
    let (before, at) = (t_of(first - 1) - last_usable, t_of(first) - last_usable);
    eprintln!(
        "held {before:.3} s at tick {}, {at:.3} s at tick {first}",
        first - 1
    );
    assert!(before <= 2.0 && at > 2.0, "{before} {at} {e}");
    // The report raises it: a `reference_lost` fault and alarm at the first tick.
    let r = run(&["report", out.to_str().unwrap(), "--json"]);
    assert!(r.status.success(), "{}", text(&r));
    let j = common::json_of(&r);
    let faults: Vec<_> = common::faults_of(&j, "reference_lost")
        .into_iter()
        .filter(|f| {
            f["detail"]
                .as_str()
                .is_some_and(|d| d.starts_with("sensor bridge"))
        })
        .collect();
    assert_eq!(faults.len(), 1, "{}", j["faults"]);
    assert_eq!(faults[0]["tick"], first, "{}", faults[0]);
    let range = format!("ticks {first}-{last}");
    assert!(
        faults[0]["detail"].as_str().unwrap().contains(&range),
        "{}",
        faults[0]
    );
    assert!(
        j["alarms"]
            .as_array()
            .unwrap()
            .iter()
            .any(|a| a["alarm"] == "reference_lost" && a["tick"] == first),
        "{}",
        j["alarms"]
    );
    eprintln!(
        "ROW | silent NMEA input for 5 s (bridge, 50 Hz) | at the hold limit: safe orders {at:.3} s after the last usable state (tick {first}), `reference_lost` fault and alarm | when the feed came back (tick {}) | — (orders: the last ones for {before:.3} s, then rudder 0, thrust 0) | {:?} | `silent_input_for_5_s_brings_the_safe_orders_after_the_hold_limit_and_the_alarm` | {} |",
        last + 1,
        o.status.code(),
        common::load1()
    );
}

/// Catches a simulated vessel that a real NMEA client cannot use (the issue: gpsd read
/// fixes with no time, speed or course — GGA only, no date, no RMC/VTG): during a full
/// closed loop (controller, vessel, bridge) a copy of every datagram the vessel sends
/// goes to gpsd 3.22 (Debian's `gpsd`, installed by `.ci/run`), and `gpspipe` reports TPV
/// fixes of mode 3 with a time on the vessel's clock (2026-01-01), a speed and a course.
/// Meanwhile the bridge serves own-ship sentences on a TCP port: a client reading it
/// receives RMC and HDT, a second client that never reads does not stop the loop (the
/// bridge runs all its ticks; both clients were accepted).
#[test]
fn gpsd_reads_the_simulated_vessel_during_a_closed_loop_as_3d_fixes_with_time_speed_course() {
    let out = out_dir("bridge-gpsd");
    let inst = instance("bridge-gpsd");
    let sc = out.join("held.toml");
    std::fs::write(&sc, HELD).unwrap();
    let sc = sc.to_str().unwrap();
    let (vessel_out, bridge_in, gpsd_in, gpsd_port, cmd, serve) = (
        free_port(),
        free_port(),
        free_port(),
        free_port(),
        free_port(),
        free_port(),
    );
    let stats = out.join("bridge.json");
    // The ship's network: every datagram of the vessel to the bridge and to gpsd.
    let tee = UdpSocket::bind(("127.0.0.1", vessel_out)).unwrap();
    tee.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let stop2 = stop.clone();
    let teed = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let teed2 = teed.clone();
    let teeing = std::thread::spawn(move || {
        let mut buf = [0u8; 9000];
        while !stop2.load(std::sync::atomic::Ordering::Relaxed) {
            if let Ok(n) = tee.recv(&mut buf) {
                for port in [bridge_in, gpsd_in] {
                    let _ = tee.send_to(&buf[..n], ("127.0.0.1", port));
                }
                teed2.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            }
        }
        teed2.load(std::sync::atomic::Ordering::Relaxed)
    });
    let mut gpsd = std::process::Command::new("gpsd")
        .args([
            "-N",
            "-n",
            "-S",
            &gpsd_port.to_string(),
            &format!("udp://127.0.0.1:{gpsd_in}"),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("gpsd (Debian packages gpsd and gpsd-clients; .ci/run installs them)");
    let ctl = controller(&inst, &out);
    let vessel = spawn_vessel(
        sc,
        "100",
        "1000",
        &format!("udp://127.0.0.1:{vessel_out}"),
        cmd,
    );
    let serve_url = format!("tcp://127.0.0.1:{serve}");
    let bridge = spawn_bridge(
        &inst,
        &format!("udp://127.0.0.1:{bridge_in}"),
        cmd,
        "100",
        "1000",
        &[
            "--datum",
            "55.7,12.6",
            "--nmea-serve",
            &serve_url,
            "--stats-out",
            stats.to_str().unwrap(),
        ],
    );
    // Two clients of the serve port: one that never reads, one that reads 20 lines.
    let connect = || {
        let t = std::time::Instant::now();
        loop {
            match std::net::TcpStream::connect(("127.0.0.1", serve)) {
                Ok(s) => break s,
                Err(e) if t.elapsed() > Duration::from_secs(30) => panic!("serve port: {e}"),
                Err(_) => std::thread::sleep(Duration::from_millis(50)),
            }
        }
    };
    let _stalled = connect();
    let served = connect();
    served
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let served = std::thread::spawn(move || {
        use std::io::BufRead;
        std::io::BufReader::new(served)
            .lines()
            .take(20)
            .map_while(Result::ok)
            .collect::<Vec<String>>()
    });
    // A client while the loop runs: once the vessel's datagrams are flowing to gpsd
    // (100 teed, ~1 s of the loop) and gpsd accepts clients (at most 30 s), 40 reports
    // (TPV, SKY, …), at most 30 s.
    let t = std::time::Instant::now();
    while t.elapsed() < Duration::from_secs(30)
        && (teed.load(std::sync::atomic::Ordering::Relaxed) < 100
            || std::net::TcpStream::connect(("127.0.0.1", gpsd_port)).is_err())
    {
        std::thread::sleep(Duration::from_millis(20));
    }
    let pipe = std::process::Command::new("gpspipe")
        .args(["-w", "-n", "40", &format!("localhost:{gpsd_port}")])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("gpspipe (Debian package gpsd-clients)");
    let piped = common::wait(pipe, Duration::from_secs(30));
    let b = common::wait(bridge, Duration::from_secs(60));
    let v = common::wait(vessel, Duration::from_secs(60));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let datagrams = teeing.join().unwrap();
    let _ = gpsd.kill();
    let _ = gpsd.wait();
    let mut ctl = ctl;
    let _ = ctl.kill();
    let _ = ctl.wait();
    assert!(b.status.success(), "bridge: {}", text(&b));
    let served = served.join().unwrap();
    assert!(
        served.iter().any(|l| l.starts_with("$GPRMC,"))
            && served.iter().any(|l| l.starts_with("$HEHDT,")),
        "{served:?}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(summary["ticks"]["ticks"], 1000, "{summary}");
    assert_eq!(summary["nmea_serve"]["clients_accepted"], 2, "{summary}");
    eprintln!("serve port: {}", summary["nmea_serve"]);
    assert!(v.status.success(), "vessel: {}", text(&v));
    assert!(datagrams > 500, "{datagrams} datagrams");
    let reports = String::from_utf8_lossy(&piped.stdout);
    let tpv: Vec<serde_json::Value> = reports
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|j| j["class"] == "TPV")
        .collect();
    let full: Vec<&serde_json::Value> = tpv
        .iter()
        .filter(|t| {
            t["mode"] == 3
                && t["time"]
                    .as_str()
                    .is_some_and(|s| s.starts_with("2026-01-01T"))
                && t["speed"].is_number()
                && t["track"].is_number()
        })
        .collect();
    eprintln!(
        "{} TPV, {} of mode 3 with time, speed and course; last: {}",
        tpv.len(),
        full.len(),
        tpv.last().cloned().unwrap_or_default()
    );
    assert!(full.len() >= 5, "{}\n{}", reports, text(&piped));
}
