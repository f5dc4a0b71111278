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
    let (nmea_url, cmd_url) = (
        format!("udp://127.0.0.1:{nmea}"),
        format!("udp://127.0.0.1:{cmd}"),
    );
    let vessel = common::spawn(&[
        "plant",
        "run",
        "--scenario",
        sc,
        "--rate-hz",
        "100",
        "--steps",
        "300",
        "--nmea-out",
        &nmea_url,
        "--nmea-cmd-in",
        &cmd_url,
        "--nmea-datum",
        "55.7,12.6",
        "--startup-timeout",
        "60",
    ]);
    let bridge = common::spawn(&[
        "sensor-bridge",
        "run",
        "--nmea-in",
        &nmea_url,
        "--commands-out",
        &cmd_url,
        "--datum",
        "55.7,12.6",
        "--rate-hz",
        "100",
        "--steps",
        "300",
        "--instance",
        &inst,
    ]);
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

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Runs `bench sensor-bridge run` for 150 ticks at 50 Hz with `extra` arguments while
/// the test sends `feed` to its NMEA input every 20 ms; returns the exit status, stderr
/// and the stats summary.
fn bridge_with_feed(
    tag: &str,
    extra: &[&str],
    feed: &[u8],
) -> (Option<i32>, String, serde_json::Value) {
    let out = out_dir(tag);
    let inst = instance(tag);
    let mut ctl = controller(&inst, &out);
    let (nmea, cmd) = (free_port(), free_port());
    let stats = out.join("bridge.json");
    let mut args: Vec<String> = [
        "sensor-bridge",
        "run",
        "--nmea-in",
        &format!("udp://127.0.0.1:{nmea}"),
        "--commands-out",
        &format!("udp://127.0.0.1:{cmd}"),
        "--rate-hz",
        "50",
        "--steps",
        "150",
        "--instance",
        &inst,
        "--stats-out",
        stats.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend(extra.iter().map(|s| s.to_string()));
    let child = bench()
        .args(&args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let t0 = std::time::Instant::now();
    let pid = child.id();
    let feed = feed.to_vec();
    let feeder = std::thread::spawn(move || {
        // Until the bridge is gone (its stats file is written at the end), at most 30 s.
        let alive = || std::path::Path::new(&format!("/proc/{pid}")).exists();
        while alive() && t0.elapsed() < Duration::from_secs(30) {
            let _ = tx.send_to(&feed, ("127.0.0.1", nmea));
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

/// Catches a missing input file that starts a bridge anyway, fails with exit 1, or
/// hides which file: exit 2 with the path in the message, before any IPC.
#[test]
fn a_missing_file_is_exit_2_with_the_path() {
    let p = "/nonexistent-dir/recording-404.nmea";
    let o = run(&[
        "sensor-bridge",
        "run",
        "--nmea-in",
        &format!("file:{p}"),
        "--commands-out",
        "udp://127.0.0.1:9",
        "--instance",
        &instance("bridge-missing"),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains(p),
        "{}",
        text(&o)
    );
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
/// rudder −21.7° and thrust 100 %, kept going out for 8.2 s): a feed of position and
/// heading, stamped with advancing UTC, stops for 5 s once the bridge is running, then
/// resumes. The bridge passes the controller's orders on for at most its hold limit
/// (2 s of its clock) after the last usable state, then sends the safe orders (rudder
/// 0, thrust 0) — the orders received late in the silence are all safe — and its
/// summary has exactly one `reference_lost` episode, which ended when the feed came
/// back.
#[test]
fn silent_input_for_5_s_brings_the_safe_orders_after_the_hold_limit() {
    use std::time::Instant;
    let out = out_dir("bridge-silent");
    let inst = instance("bridge-silent");
    let mut ctl = controller(&inst, &out);
    let nmea = free_port();
    let orders = UdpSocket::bind("127.0.0.1:0").unwrap();
    orders
        .set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let cmd = orders.local_addr().unwrap().port();
    let stats = out.join("bridge.json");
    let mut child = bench()
        .args([
            "sensor-bridge",
            "run",
            "--nmea-in",
            &format!("udp://127.0.0.1:{nmea}"),
            "--commands-out",
            &format!("udp://127.0.0.1:{cmd}"),
            "--rate-hz",
            "50",
            "--steps",
            "600",
            "--instance",
            &inst,
            "--stats-out",
            stats.to_str().unwrap(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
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
    let o = child.wait_with_output().unwrap();
    let _ = ctl.kill();
    let _ = ctl.wait();
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let lost = &v["reference_lost"];
    assert_eq!(lost["hold_limit_s"], 2.0, "{v}");
    assert_eq!(lost["episodes"], 1, "{v}");
    let e = &lost["ranges"][0];
    let held_for = e["t_s"].as_f64().unwrap() - e["last_usable_t_s"].as_f64().unwrap();
    eprintln!("reference_lost: {lost}; orders held {held_for:.3} s");
    // Held the limit, and no more than it plus a tick (20 ms) and that tick's lateness.
    assert!(held_for > 2.0 && held_for < 2.5, "{e}");
    // Ended when the feed came back, before the run did.
    assert!(e["last_tick"].as_u64().unwrap() < 599, "{e}");
    assert!(!late_in_silence.is_empty(), "no orders late in the silence");
    for o in &late_in_silence {
        assert!(
            o.starts_with("$AGROR,0.0,A") || o.starts_with("$AGTRC,1,0.0,"),
            "not the safe orders late in the silence: {o}"
        );
    }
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
    let teeing = std::thread::spawn(move || {
        let mut buf = [0u8; 9000];
        let mut n_sent = 0u64;
        while !stop2.load(std::sync::atomic::Ordering::Relaxed) {
            if let Ok(n) = tee.recv(&mut buf) {
                for port in [bridge_in, gpsd_in] {
                    let _ = tee.send_to(&buf[..n], ("127.0.0.1", port));
                }
                n_sent += 1;
            }
        }
        n_sent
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
    let vessel = common::spawn(&[
        "plant",
        "run",
        "--scenario",
        sc,
        "--rate-hz",
        "100",
        "--steps",
        "1000",
        "--nmea-out",
        &format!("udp://127.0.0.1:{vessel_out}"),
        "--nmea-cmd-in",
        &format!("udp://127.0.0.1:{cmd}"),
        "--nmea-datum",
        "55.7,12.6",
        "--startup-timeout",
        "60",
    ]);
    let bridge = common::spawn(&[
        "sensor-bridge",
        "run",
        "--nmea-in",
        &format!("udp://127.0.0.1:{bridge_in}"),
        "--commands-out",
        &format!("udp://127.0.0.1:{cmd}"),
        "--datum",
        "55.7,12.6",
        "--rate-hz",
        "100",
        "--steps",
        "1000",
        "--instance",
        &inst,
        "--nmea-serve",
        &format!("tcp://127.0.0.1:{serve}"),
        "--stats-out",
        stats.to_str().unwrap(),
    ]);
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
    // A client while the loop runs: 40 reports (TPV, SKY, …), at most 30 s.
    std::thread::sleep(Duration::from_secs(2));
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
