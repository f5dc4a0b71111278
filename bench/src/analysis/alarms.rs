//! The alarms of a run as a DP console lists them, each with its time: derived from the
//! faults ([`super::faults`]) and from the ship's distance from the station. Pure.
//!
//! | alarm | raised at | cleared at |
//! |---|---|---|
//! | `position_warning` | distance from the station above [`POSITION_WARNING_L`] (after first coming within it) | back within it |
//! | `position_alarm` | above the position alarm limit (`--position-alarm-l`, [`POSITION_ALARM_L`]) | back within it |
//! | `reference_lost` | a `reference_lost` fault | its recovery |
//! | `controller_fault` | a `controller_lost` or `controller_hung` fault | its recovery (automatic control again) |
//! | `logging_fault` | a `logger_lost` or `logger_hung` fault | its recovery |
//! | `plant_fault` | a `plant_lost` or `plant_stalled` fault | its recovery |
//! | `overload` | an `overload` fault | its recovery |

use serde::Serialize;

use super::faults::{Fault, FaultKind};

/// The default position alarm limit (ship lengths from the station).
pub const POSITION_ALARM_L: f64 = 0.5;
/// The default position warning limit (L): half the alarm limit.
pub const POSITION_WARNING_L: f64 = 0.25;

/// One alarm (an entry of `report.json`'s `alarms`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Alarm {
    /// `position_warning`, `position_alarm`, `reference_lost`, `controller_fault`,
    /// `logging_fault`, `plant_fault`, `overload`.
    pub alarm: &'static str,
    /// Tick it was raised at.
    pub tick: u64,
    /// Seconds since the run's first tick.
    pub t_s: f64,
    /// Tick it cleared at (`null`: still active at the end).
    pub cleared_tick: Option<u64>,
    /// What raised it.
    pub detail: String,
}

/// The alarms of a run, by tick: one per fault of an alarmed kind, and one per excursion
/// of `station_error` (seq, L) beyond `warning_l`; `t_of` gives a tick's time (s).
pub fn derive(
    faults: &[Fault],
    station_error: &[(u64, f64)],
    warning_l: f64,
    t_of: &dyn Fn(u64) -> f64,
) -> Vec<Alarm> {
    let mut out: Vec<Alarm> = faults
        .iter()
        .filter_map(|f| {
            let alarm = match f.kind {
                FaultKind::ReferenceLost => "reference_lost",
                FaultKind::ControllerLost | FaultKind::ControllerHung => "controller_fault",
                FaultKind::LoggerLost | FaultKind::LoggerHung => "logging_fault",
                FaultKind::PlantLost | FaultKind::PlantStalled => "plant_fault",
                FaultKind::Overload => "overload",
                FaultKind::PositionLost => "position_alarm",
                _ => return None,
            };
            Some(Alarm {
                alarm,
                tick: f.tick,
                t_s: f.t_s,
                cleared_tick: f.recovered_after_ticks.map(|r| f.tick + r),
                detail: format!("{}: {}", f.kind.name(), f.detail),
            })
        })
        .collect();
    // Warnings: armed once the ship has first come within the limit.
    if let Some(arm) = station_error.iter().position(|&(_, d)| d <= warning_l) {
        let e = &station_error[arm..];
        let mut i = 0;
        while i < e.len() {
            if e[i].1 <= warning_l || e[i].1.is_nan() {
                i += 1;
                continue;
            }
            let j = e[i..]
                .iter()
                .position(|&(_, d)| d <= warning_l)
                .map(|n| i + n);
            let max = e[i..j.unwrap_or(e.len())]
                .iter()
                .map(|&(_, d)| d)
                .fold(0.0, f64::max);
            out.push(Alarm {
                alarm: "position_warning",
                tick: e[i].0,
                t_s: t_of(e[i].0),
                cleared_tick: j.map(|j| e[j].0),
                detail: format!("{max:.3} L from the station (warning limit {warning_l} L)"),
            });
            i = j.unwrap_or(e.len());
        }
    }
    out.sort_by(|a, b| a.tick.cmp(&b.tick).then(a.alarm.cmp(b.alarm)));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a warning raised during the approach to the station (before the ship
    /// first came within the limit), one excursion reported twice, a missing clear tick,
    /// or a fault of an alarmed kind that raises no alarm.
    #[test]
    fn warnings_are_armed_on_station_and_faults_raise_their_alarms() {
        let e: Vec<(u64, f64)> = [2.0, 1.0, 0.1, 0.3, 0.4, 0.2, 0.3]
            .iter()
            .enumerate()
            .map(|(k, &d)| (k as u64, d))
            .collect();
        let mut f = crate::analysis::faults::tests_support::fault_of(FaultKind::ControllerHung, 3);
        f.recovered_after_ticks = Some(2);
        let a = derive(&[f], &e, 0.25, &|k| k as f64);
        let warn: Vec<_> = a.iter().filter(|a| a.alarm == "position_warning").collect();
        assert_eq!(warn.len(), 2, "{a:?}");
        assert_eq!((warn[0].tick, warn[0].cleared_tick), (3, Some(5)));
        assert_eq!((warn[1].tick, warn[1].cleared_tick), (6, None));
        let c: Vec<_> = a.iter().filter(|a| a.alarm == "controller_fault").collect();
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].cleared_tick, Some(5));
    }
}
