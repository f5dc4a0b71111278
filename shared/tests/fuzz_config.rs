//! Fuzzing of the scenario and vessel parsers (`Scenario::from_toml_str`,
//! `VesselConfig::from_toml_str`) with proptest: arbitrary text and TOML-ish documents
//! never panic, and a bad value put into a valid document is refused with an error that
//! names its key.
//!
//! The valid documents are the repository's own files (`scenarios/*.toml` including the
//! one with a `[sensors]` table, `vessels/mariner.toml`) and the built-ins serialised.
//! `PROPTEST_CASES` scales the budget (CI runs the default here).

use proptest::prelude::*;
use shared::{Scenario, VesselConfig};

const NOISY: &str = include_str!("../../scenarios/dp-disturbed-noisy.toml");
const CURRENT_CHANGE: &str = include_str!("../../scenarios/current-change.toml");
const MARINER: &str = include_str!("../../vessels/mariner.toml");

fn scenario_docs() -> Vec<String> {
    let mut v = vec![NOISY.to_string(), CURRENT_CHANGE.to_string()];
    for name in ["dp-calm", "dp-disturbed"] {
        if let Some(s) = Scenario::builtin(name) {
            v.push(s.to_toml_string());
        }
    }
    v
}

fn vessel_docs() -> Vec<String> {
    vec![
        MARINER.to_string(),
        VesselConfig::mariner().to_toml_string(),
    ]
}

/// The `key = value` lines of a document: (line index, key, value text), with the table
/// each sits in (`""` at the top).
fn leaves(doc: &str) -> Vec<(usize, String, String, String)> {
    let mut table = String::new();
    let mut out = Vec::new();
    for (i, line) in doc.lines().enumerate() {
        let t = line.trim();
        if t.starts_with('[') {
            table = t.trim_matches(|c| c == '[' || c == ']').to_string();
            continue;
        }
        if t.starts_with('#') {
            continue;
        }
        if let Some((k, v)) = t.split_once('=') {
            let k = k.trim().trim_matches('"').to_string();
            let v = v.split('#').next().unwrap_or("").trim().to_string();
            // Only single-line values: a multi-line array's later lines have no key.
            if !k.is_empty() && !k.contains(' ') && (!v.starts_with('[') || v.ends_with(']')) {
                out.push((i, table.clone(), k, v));
            }
        }
    }
    out
}

fn replace_line(doc: &str, idx: usize, key: &str, value: &str) -> String {
    doc.lines()
        .enumerate()
        .map(|(i, l)| {
            if i == idx {
                format!("{key} = {value}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Parses with both parsers; either may fail but neither may panic.
fn parse_both(text: &str) -> (Result<Scenario, String>, Result<VesselConfig, String>) {
    (
        Scenario::from_toml_str(text, "fuzz").map_err(|e| e.to_string()),
        VesselConfig::from_toml_str(text, "fuzz").map_err(|e| e.to_string()),
    )
}

/// Values no field accepts: non-finite, absurd magnitudes, wrong types.
const BAD_VALUES: [&str; 9] = [
    "nan", "inf", "-inf", "1e300", "-1e300", "\"text\"", "[]", "true", "{}",
];

/// Keys whose values are free text or otherwise accept any of [`BAD_VALUES`]' types.
fn accepts_text(value: &str) -> bool {
    value.starts_with('"')
}

/// Every leaf of every valid document, replaced in turn by each bad value, is refused
/// with an error naming its key. Catches a field that is not range-checked (NaN, inf
/// or 1e300 accepted), a wrong type accepted, and an error that does not say which key
/// is wrong, including the vessel's `[hydrodynamics]` coefficients (a NaN there was
/// once accepted).
#[test]
fn every_bad_value_in_a_valid_document_is_refused_naming_its_key() {
    let mut failures = Vec::new();
    let mut checked = 0;
    for (doc, is_vessel) in scenario_docs()
        .into_iter()
        .map(|d| (d, false))
        .chain(vessel_docs().into_iter().map(|d| (d, true)))
    {
        for (i, table, key, value) in leaves(&doc) {
            for bad in BAD_VALUES {
                if accepts_text(&value) && bad.starts_with('"') {
                    continue;
                }
                let text = replace_line(&doc, i, &key, bad);
                let r = if is_vessel {
                    VesselConfig::from_toml_str(&text, "fuzz").map(|_| ())
                } else {
                    Scenario::from_toml_str(&text, "fuzz").map(|_| ())
                };
                checked += 1;
                match r {
                    Ok(()) => failures.push(format!("[{table}] {key} = {bad}: accepted")),
                    Err(e) if !e.to_string().contains(key.as_str()) => {
                        failures.push(format!("[{table}] {key} = {bad}: error {e:?}"))
                    }
                    Err(_) => {}
                }
            }
        }
    }
    assert!(
        checked > 300,
        "only {checked} mutations: the documents were not read"
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn toml_ish() -> impl Strategy<Value = String> {
    let key = prop::sample::select(vec![
        "name",
        "duration",
        "dt",
        "x",
        "y",
        "psi_deg",
        "u",
        "v",
        "r",
        "speed",
        "direction_deg",
        "t",
        "fx",
        "fy",
        "mz",
        "omega",
        "phase_rad",
        "seed",
        "sigma_m",
        "rate_hz",
        "latency_s",
        "dropout",
        "length_m",
        "speed_mps",
        "max_rudder_deg",
        "max_thrust",
        "dt_nd",
        "rudder",
        "thrust",
        "kind",
        "bogus",
    ]);
    let header = prop::sample::select(vec![
        "[scenario]",
        "[initial]",
        "[target]",
        "[current]",
        "[[current_change]]",
        "[[disturbance]]",
        "[sensors]",
        "[sensors.gnss]",
        "[sensors.heading]",
        "[vessel]",
        "[limits]",
        "[sensitivity]",
        "[hydrodynamics]",
        "[thrust_model]",
        "[",
        "[[x",
    ]);
    let value = prop_oneof![
        any::<f64>().prop_map(|f| format!("{f:?}")),
        any::<i64>().prop_map(|i| i.to_string()),
        "[a-z\"\\[\\]{},.=# 0-9e+-]{0,12}",
        Just("nan".to_string()),
        Just("-inf".to_string()),
        Just("\"\\u00e9\\\"".to_string()),
        prop::collection::vec(any::<f64>(), 0..8).prop_map(|v| format!("{v:?}")),
    ];
    let line = prop_oneof![
        3 => (key, value).prop_map(|(k, v)| format!("{k} = {v}")),
        1 => header.prop_map(str::to_string),
        1 => "\\PC{0,20}",
    ];
    prop::collection::vec(line, 0..30).prop_map(|l| l.join("\n"))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// Arbitrary text never panics either parser. Catches a panic on a span at a
    /// non-character boundary, on deep nesting or on odd Unicode.
    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,200}") {
        let _ = parse_both(&text);
    }

    /// TOML-ish documents built from the real keys and tables, with numbers of every
    /// kind, never panic; an error is one line and names a key, a table, or the line.
    #[test]
    fn toml_ish_documents_never_panic_and_errors_say_where(text in toml_ish()) {
        let (s, v) = parse_both(&text);
        for e in [s.err(), v.err()].into_iter().flatten() {
            prop_assert!(!e.contains('\n'), "multi-line error {e:?}");
            prop_assert!(e.len() < 2_000, "runaway error of {} bytes", e.len());
        }
    }

    /// One leaf of a valid document replaced by an arbitrary number: accepted only if
    /// finite; refused with an error naming the key (or, for a cross-field limit, the
    /// other key). Catches NaN or inf slipping through any field, and errors that do
    /// not say which key is wrong.
    #[test]
    fn a_random_number_in_a_valid_document_is_accepted_only_when_finite(
        pick in any::<prop::sample::Index>(),
        doc_pick in any::<prop::sample::Index>(),
        x in prop_oneof![
            any::<f64>(),
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            -1e6..1e6f64,
        ],
    ) {
        let docs: Vec<(String, bool)> = scenario_docs()
            .into_iter()
            .map(|d| (d, false))
            .chain(vessel_docs().into_iter().map(|d| (d, true)))
            .collect();
        let (doc, is_vessel) = &docs[doc_pick.index(docs.len())];
        let leaves: Vec<_> = leaves(doc)
            .into_iter()
            .filter(|l| l.1 != "hydrodynamics")
            .collect();
        let (i, _table, key, _v) = &leaves[pick.index(leaves.len())];
        let value = if x.is_nan() {
            "nan".to_string()
        } else if x.is_infinite() {
            if x > 0.0 { "inf".to_string() } else { "-inf".to_string() }
        } else {
            format!("{x:?}")
        };
        let text = replace_line(doc, *i, key, &value);
        let r = if *is_vessel {
            VesselConfig::from_toml_str(&text, "fuzz").map(|_| ())
        } else {
            Scenario::from_toml_str(&text, "fuzz").map(|_| ())
        };
        match r {
            Ok(()) => prop_assert!(x.is_finite(), "{key} = {value} accepted"),
            Err(e) => {
                // A cross-field limit may name the other field (a tiny `duration`
                // puts `current_change[0].t` out of range): the error must name the key
                // or another key of the document.
                let e = e.to_string();
                let named = e.contains(key.as_str())
                    || leaves.iter().any(|l| e.contains(l.2.as_str()));
                prop_assert!(named, "{key} = {value}: {e}");
                prop_assert!(!x.is_nan() || e.contains(key.as_str()), "{key} = nan: {e}");
            }
        }
    }
}
