//! Station-keeping figures of a run from its logged states.

use shared::{Scenario, VesselConfig};

use crate::metrics::{self, Quality, Step};
use crate::recorder::RunLog;
use shared::StateSample;

/// The vessel of a run: the `vessel_toml` the launcher put into the header's config, or
/// the built-in Mariner.
pub fn vessel_of(log: &RunLog) -> VesselConfig {
    serde_json::from_str::<serde_json::Value>(&log.header.config)
        .ok()
        .and_then(|c| {
            c.get("vessel_toml")
                .and_then(|v| v.as_str())
                .map(str::to_string)
        })
        .and_then(|t| VesselConfig::from_toml_str(&t, "run log header").ok())
        .unwrap_or_else(VesselConfig::mariner)
}

/// The scenario of the header, or why there is none.
pub fn scenario_of(log: &RunLog) -> Result<Scenario, String> {
    let h = &log.header;
    if h.scenario_toml.trim().is_empty() {
        return Err("the log's header holds no scenario".into());
    }
    Scenario::from_toml_str(&h.scenario_toml, "header.scenario_toml").map_err(|e| e.to_string())
}

/// Non-dimensional steps of `states` (one per seq, in seq order).
pub fn steps_of(states: &[&StateSample], vessel: &VesselConfig) -> Vec<Step> {
    let u = vessel.units();
    let mut states = states.to_vec();
    states.sort_by_key(|s| s.seq);
    states.dedup_by_key(|s| s.seq);
    states
        .iter()
        .map(|s| Step {
            t: u.time_to_nd(s.t_sim),
            x: u.length_to_nd(s.x),
            y: u.length_to_nd(s.y),
            psi: s.psi,
            u: u.speed_to_nd(s.u),
            v: u.speed_to_nd(s.v),
            r: u.yaw_rate_to_nd(s.r),
            rudder: s.rudder,
            thrust: s.thrust,
        })
        .collect()
}

/// The station-keeping quality of `steps` against the scenario's target.
pub fn quality(steps: &[Step], sc: &Scenario) -> Quality {
    metrics::quality_with_heading(steps, (sc.target.x, sc.target.y), |t| {
        sc.reference_heading_at(t)
    })
}

/// (seq, distance from the scenario's station in ship lengths) of `states`, one per seq
/// in seq order.
pub fn station_error(
    states: &[&StateSample],
    vessel: &VesselConfig,
    sc: &Scenario,
) -> Vec<(u64, f64)> {
    let u = vessel.units();
    let t = sc.target;
    let mut states = states.to_vec();
    states.sort_by_key(|s| s.seq);
    states.dedup_by_key(|s| s.seq);
    states
        .iter()
        .map(|s| {
            let dx = u.length_to_nd(s.x) - t.x;
            let dy = u.length_to_nd(s.y) - t.y;
            (s.seq, dx.hypot(dy))
        })
        .collect()
}

/// (seq, |heading − the scenario's reference heading| in degrees) of `states`, one per
/// seq in seq order.
pub fn heading_error(
    states: &[&StateSample],
    vessel: &VesselConfig,
    sc: &Scenario,
) -> Vec<(u64, f64)> {
    let u = vessel.units();
    let mut states = states.to_vec();
    states.sort_by_key(|s| s.seq);
    states.dedup_by_key(|s| s.seq);
    states
        .iter()
        .map(|s| {
            let reference = sc.reference_heading_at(u.time_to_nd(s.t_sim));
            (
                s.seq,
                controller::cost::wrap_pi(s.psi - reference)
                    .abs()
                    .to_degrees(),
            )
        })
        .collect()
}
