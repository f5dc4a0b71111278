//! The `plant` binary's command line: outputs, JSON keys and bad-input handling.

use std::process::{Command, Output};

fn plant(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_plant"))
        .args(args)
        .output()
        .expect("spawn plant")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn json(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "{}", stderr(o));
    serde_json::from_slice(&o.stdout).expect("JSON on stdout")
}

/// A bad-input run: exit code 2, exactly one line on stderr naming `needle`, no panic.
fn assert_bad_input(o: &Output, needle: &str) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains(needle), "expected {needle:?} in {e:?}");
    assert_eq!(e.trim_end().lines().count(), 1, "{e:?}");
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn turn_json_has_the_documented_keys() {
    let j = json(&plant(&["maneuver", "turn", "--rudder", "20", "--json"]));
    for k in [
        "advance_90_L",
        "transfer_90_L",
        "tactical_diameter_L",
        "steady_diameter_L",
        "steady_speed_ratio",
    ] {
        assert!(j[k].as_f64().is_some_and(f64::is_finite), "{k} in {j}");
    }
    let td = j["tactical_diameter_L"].as_f64().unwrap_or(0.0);
    assert!(td > 3.0 && td < 12.0, "{j}");
}

#[test]
fn zigzag_json_has_at_least_four_overshoots() {
    let j = json(&plant(&[
        "maneuver",
        "zigzag",
        "--rudder",
        "10",
        "--heading",
        "10",
        "--json",
    ]));
    let o = j["overshoots_deg"].as_array().expect("array");
    assert!(o.len() >= 4, "{j}");
    assert!(
        j["first_reversal_s"].as_f64().is_some_and(|t| t > 0.0),
        "{j}"
    );
}

#[test]
fn csv_has_a_header_with_units_and_one_row_per_step() {
    let dir = std::env::temp_dir().join(format!("plant-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let path = dir.join("zz.csv");
    let p = path.to_string_lossy().into_owned();
    let o = plant(&[
        "maneuver",
        "zigzag",
        "--rudder",
        "10",
        "--heading",
        "10",
        "--csv",
        &p,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&path).expect("csv written");
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("t_s,x_m,y_m,psi_rad,u_mps,v_mps,r_radps,rudder_rad,thrust_nd")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|f| f.parse().expect("number")).collect())
        .collect();
    assert!(rows.len() > 100 && rows.iter().all(|r| r.len() == 9));
    // Time strictly increases by one step.
    assert!(rows.windows(2).all(|w| w[1][0] > w[0][0]));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn rudder_beyond_the_vessel_maximum_is_bad_input() {
    let o = plant(&["maneuver", "turn", "--rudder", "90"]);
    assert_bad_input(&o, "--rudder");
    assert!(stderr(&o).contains("(0, 40]"), "{}", stderr(&o));
}

#[test]
fn negative_rudder_rate_is_bad_input() {
    let o = plant(&["maneuver", "turn", "--rudder", "10", "--rudder-rate", "-1"]);
    assert_bad_input(&o, "--rudder-rate");
}

#[test]
fn malformed_vessel_files_are_bad_input() {
    let dir = std::env::temp_dir().join(format!("plant-vessel-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let good = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../vessels/mariner.toml"
    ))
    .expect("vessels/mariner.toml");
    let cases = [
        ("syntax.toml", "[vessel\n".to_string(), "line 1"),
        (
            "range.toml",
            good.replace("max_rudder_deg = 40.0", "max_rudder_deg = 90.0"),
            "limits.max_rudder_deg",
        ),
        ("unknown.toml", good.replace("nvvd =", "nvvq ="), "nvvq"),
        (
            "type.toml",
            good.replace("length_m = 160.93", "length_m = \"long\""),
            "line",
        ),
    ];
    for (name, text, needle) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).expect("write");
        let o = plant(&[
            "maneuver",
            "turn",
            "--rudder",
            "10",
            "--vessel",
            &path.to_string_lossy(),
        ]);
        assert_bad_input(&o, needle);
    }
    let o = plant(&[
        "maneuver",
        "turn",
        "--rudder",
        "10",
        "--vessel",
        "/nonexistent/v.toml",
    ]);
    assert_bad_input(&o, "/nonexistent/v.toml");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn shipped_vessel_file_is_the_builtin_mariner() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../vessels/mariner.toml");
    let builtin = json(&plant(&["maneuver", "turn", "--rudder", "15", "--json"]));
    let file = json(&plant(&[
        "maneuver", "turn", "--rudder", "15", "--json", "--vessel", path,
    ]));
    assert_eq!(builtin, file);
}
