//! Public recordings of vessels with GNSS and a gyro (excerpts committed verbatim in
//! tests/data, each with its source and licence in its header): decoded as
//! `sensor-bridge decode --json` decodes them, at least 90 % of the states from the first
//! usable one on are `usable` — a position from the GNSS and a heading from the gyro are
//! enough; the rate of turn and the speeds through the water are `missing`, left to the
//! controller's observer, not a reason to hold.

use bridge::decode::{decode_file, DecodeOptions};

/// The recordings: file, and the quantities their instruments do not give.
const RECORDINGS: [(&str, &[&str]); 3] = [
    // Saab R4 AIS/GPS with the gyro's HDT and ROT: only the log is missing.
    ("saab_r4_gnss_gyro.nmea", &["surge", "sway"]),
    // Seapath 330 (INS): position and heading, no rate sentence, no log.
    ("nbp1406_seapath330.nmea", &["yaw_rate", "surge", "sway"]),
    // Seapath + a separate gyro (HDT at 10 Hz).
    ("lmg1903_seapath_gyro.nmea", &["yaw_rate", "surge", "sway"]),
];

fn decoded(name: &str) -> (serde_json::Value, Vec<serde_json::Value>) {
    let p = std::path::PathBuf::from(format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR")));
    let mut out = Vec::new();
    let opts = DecodeOptions {
        json: true,
        ..DecodeOptions::default()
    };
    decode_file(&p, opts, &mut out, &mut std::io::sink()).unwrap();
    let mut lines: Vec<serde_json::Value> = String::from_utf8(out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let summary = lines.pop().unwrap();
    (summary, lines)
}

/// Catches real GNSS + gyro feeds decoded as unusable (the issue: 0 of 6 573 states
/// usable, every one `DEGRADED` for `rate_missing`/`speed_fallback`), or usable while
/// hiding what was not measured: on each of the three recordings ≥ 90 % of the states
/// after the first usable one are usable, the last usable state names exactly the missing
/// quantities, and the recording's sentences are accepted (not counted malformed).
#[test]
fn three_public_gnss_gyro_recordings_give_at_least_90_percent_usable_states() {
    for (name, missing) in RECORDINGS {
        let (s, records) = decoded(name);
        let after = s["states_after_first_usable"].as_u64().unwrap();
        let usable = s["usable_after_first_usable"].as_u64().unwrap();
        let share = usable as f64 / after.max(1) as f64;
        eprintln!(
            "{name}: {usable} of {after} states usable after the first usable ({:.1} %), \
             {} states, {} lines, {} accepted, {} malformed",
            100.0 * share,
            s["states"],
            s["lines"],
            s["accepted"],
            s["malformed"]
        );
        assert!(after >= 20, "{name}: {s}");
        assert!(share >= 0.9, "{name}: {s}");
        assert_eq!(s["malformed"], 0, "{name}: {s}");
        // Once every instrument has spoken (the last usable state: at the first, the
        // gyro's ROT may not have arrived yet), exactly the recording's missing ones.
        let last = records.iter().rev().find(|r| r["usable"] == true).unwrap();
        assert_eq!(
            last["missing"],
            serde_json::json!(missing),
            "{name}: {last}"
        );
    }
}
