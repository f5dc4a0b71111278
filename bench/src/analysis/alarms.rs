//! The alarms of a run as a DP console lists them, each with its time: derived from the
//! faults ([`super::faults`]) and from the ship's distance from the station. Pure.
//!
//! | alarm | raised at | cleared at |
//! |---|---|---|
//! | `position_warning` | distance from the station above [`POSITION_WARNING_L`] (after first coming within it) | back within it |
//! | `position_alarm` | above the position alarm limit (`--position-alarm-l`, [`POSITION_ALARM_L`]) | back within it |
//! | `heading_warning` | heading error above `--heading-warning-deg` ([`HEADING_WARNING_DEG`]; after first coming within it) | back within it |
//! | `heading_alarm` | heading error above `--heading-alarm-deg` ([`HEADING_ALARM_DEG`]; after first coming within it) | back within it |
//! | `reference_lost` | a `reference_lost` fault | its recovery |
//! | `controller_fault` | a `controller_lost` or `controller_hung` fault | its recovery (automatic control again) |
//! | `logging_fault` | a `logger_lost` or `logger_hung` fault | its recovery |
//! | `plant_fault` | a `plant_lost` or `plant_stalled` fault | its recovery |
//! | `overload` | an `overload` fault | its recovery |

use serde::Serialize;

use super::faults::{Fault, FaultKind};

/// The default position alarm limit (ship lengths from the station): the `position_lost`
/// fault's rule, owned by [`super::faults`] (which never imports this module).
pub use super::faults::POSITION_ALARM_L;
/// The default position warning limit (L): half the alarm limit.
pub const POSITION_WARNING_L: f64 = 0.25;

/// The default heading warning limit (degrees from the reference heading).
pub const HEADING_WARNING_DEG: f64 = 3.0;
/// The default heading alarm limit (degrees from the reference heading).
pub const HEADING_ALARM_DEG: f64 = 5.0;

/// The excursion limits of the alarms that are not faults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlarmLimits {
    /// Heading warning limit (degrees).
    pub heading_warning_deg: f64,
    /// Heading alarm limit (degrees).
    pub heading_alarm_deg: f64,
}

impl Default for AlarmLimits {
    fn default() -> Self {
        Self {
            heading_warning_deg: HEADING_WARNING_DEG,
            heading_alarm_deg: HEADING_ALARM_DEG,
        }
    }
}

impl AlarmLimits {
    /// Each limit in (0°, 180°], the warning not above the alarm; the error names the
    /// flag and its range.
    pub fn validate(&self) -> Result<(), String> {
        for (flag, v) in [
            ("--heading-warning-deg", self.heading_warning_deg),
            ("--heading-alarm-deg", self.heading_alarm_deg),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 180.0) {
                return Err(format!("{flag} = {v}: allowed (0, 180] degrees"));
            }
        }
        if self.heading_warning_deg > self.heading_alarm_deg {
            return Err(format!(
                "--heading-warning-deg = {} is above --heading-alarm-deg = {}: the warning \
                 limit must not exceed the alarm limit",
                self.heading_warning_deg, self.heading_alarm_deg
            ));
        }
        Ok(())
    }
}

/// The ship's excursions the alarms are derived from, one entry per good state in seq
/// order.
pub struct Excursions<'a> {
    /// (seq, distance from the station in L).
    pub position_l: &'a [(u64, f64)],
    /// (seq, |heading − reference heading| in degrees).
    pub heading_deg: &'a [(u64, f64)],
}

/// One alarm (an entry of `report.json`'s `alarms`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Alarm {
    /// `position_warning`, `position_alarm`, `heading_warning`, `heading_alarm`,
    /// `reference_lost`, `controller_fault`, `logging_fault`, `plant_fault`, `overload`.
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

/// The alarms of a run, by tick: one per fault of an alarmed kind, one per excursion of
/// the position beyond `position_warning_l` and one per excursion of the heading beyond
/// each of `limits`' heading limits; `t_of` gives a tick's time (s).
pub fn derive(
    faults: &[Fault],
    ex: &Excursions,
    position_warning_l: f64,
    limits: &AlarmLimits,
    t_of: &dyn Fn(u64) -> f64,
) -> Vec<Alarm> {
    let mut out: Vec<Alarm> = faults
        .iter()
        .filter_map(|f| {
            let alarm = match f.kind {
                FaultKind::ReferenceLost => "reference_lost",
                FaultKind::ControllerLost | FaultKind::ControllerHung => "controller_fault",
                FaultKind::LoggerLost | FaultKind::LoggerHung | FaultKind::LogLost => {
                    "logging_fault"
                }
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
    let limit = |alarm, limit, unit, what| Limit {
        alarm,
        limit,
        unit,
        what,
    };
    excursions(
        ex.position_l,
        &limit("position_warning", position_warning_l, "L", "the station"),
        t_of,
        &mut out,
    );
    for l in [
        limit(
            "heading_warning",
            limits.heading_warning_deg,
            "°",
            "the reference heading",
        ),
        limit(
            "heading_alarm",
            limits.heading_alarm_deg,
            "°",
            "the reference heading",
        ),
    ] {
        excursions(ex.heading_deg, &l, t_of, &mut out);
    }
    out.sort_by(|a, b| a.tick.cmp(&b.tick).then(a.alarm.cmp(b.alarm)));
    out
}

/// An excursion alarm: its name, its limit, and words for its detail.
struct Limit {
    alarm: &'static str,
    limit: f64,
    unit: &'static str,
    what: &'static str,
}

/// Appends one `l.alarm` per excursion of `e` (seq, value) above `l.limit`, armed once
/// the value has first come within the limit (the approach from a far start is no
/// excursion); a NaN value neither raises nor clears.
fn excursions(e: &[(u64, f64)], l: &Limit, t_of: &dyn Fn(u64) -> f64, out: &mut Vec<Alarm>) {
    let Some(arm) = e.iter().position(|&(_, d)| d <= l.limit) else {
        return;
    };
    let e = &e[arm..];
    let mut i = 0;
    while i < e.len() {
        if e[i].1 <= l.limit || e[i].1.is_nan() {
            i += 1;
            continue;
        }
        let j = e[i..]
            .iter()
            .position(|&(_, d)| d <= l.limit)
            .map(|n| i + n);
        let max = e[i..j.unwrap_or(e.len())]
            .iter()
            .map(|&(_, d)| d)
            .fold(0.0, f64::max);
        out.push(Alarm {
            alarm: l.alarm,
            tick: e[i].0,
            t_s: t_of(e[i].0),
            cleared_tick: j.map(|j| e[j].0),
            detail: format!(
                "{max:.3} {} from {} (limit {} {})",
                l.unit, l.what, l.limit, l.unit
            ),
        });
        i = j.unwrap_or(e.len());
    }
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
        let ex = Excursions {
            position_l: &e,
            heading_deg: &[],
        };
        let a = derive(&[f], &ex, 0.25, &AlarmLimits::default(), &|k| k as f64);
        let warn: Vec<_> = a.iter().filter(|a| a.alarm == "position_warning").collect();
        assert_eq!(warn.len(), 2, "{a:?}");
        assert_eq!((warn[0].tick, warn[0].cleared_tick), (3, Some(5)));
        assert_eq!((warn[1].tick, warn[1].cleared_tick), (6, None));
        let c: Vec<_> = a.iter().filter(|a| a.alarm == "controller_fault").collect();
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].cleared_tick, Some(5));
    }

    /// Catches heading excursions that raise no warning or alarm, an alarm raised at the
    /// warning limit (or the other way round), one raised on the first states (before
    /// the heading first came within the limit), a missing clear tick, a NaN heading
    /// that clears an alarm, or the limits not taken from the settings.
    #[test]
    fn heading_excursions_raise_warnings_and_alarms_at_their_limits() {
        let h: Vec<(u64, f64)> = [20.0, 1.0, 4.0, 7.0, f64::NAN, 6.0, 2.0, 4.0]
            .iter()
            .enumerate()
            .map(|(k, &d)| (k as u64, d))
            .collect();
        let ex = Excursions {
            position_l: &[],
            heading_deg: &h,
        };
        let a = derive(&[], &ex, 0.25, &AlarmLimits::default(), &|k| k as f64 * 0.5);
        let of = |n: &str| -> Vec<(u64, Option<u64>, f64)> {
            a.iter()
                .filter(|a| a.alarm == n)
                .map(|a| (a.tick, a.cleared_tick, a.t_s))
                .collect()
        };
        assert_eq!(
            of("heading_warning"),
            vec![(2, Some(6), 1.0), (7, None, 3.5)],
            "{a:?}"
        );
        assert_eq!(of("heading_alarm"), vec![(3, Some(6), 1.5)], "{a:?}");
        assert!(a[0].detail.contains("limit 3 °"), "{a:?}");
        let wide = AlarmLimits {
            heading_warning_deg: 8.0,
            heading_alarm_deg: 10.0,
        };
        let a = derive(&[], &ex, 0.25, &wide, &|k| k as f64);
        assert!(a.is_empty(), "{a:?}");
    }

    /// Catches a heading limit that is not range-checked (zero, negative, NaN, above
    /// 180°) or a warning limit above the alarm limit accepted.
    #[test]
    fn heading_limits_out_of_range_are_refused_naming_the_flag() {
        assert_eq!(AlarmLimits::default().validate(), Ok(()));
        for (w, a, flag) in [
            (0.0, 5.0, "--heading-warning-deg"),
            (3.0, f64::NAN, "--heading-alarm-deg"),
            (3.0, 181.0, "--heading-alarm-deg"),
            (6.0, 5.0, "--heading-warning-deg"),
        ] {
            let l = AlarmLimits {
                heading_warning_deg: w,
                heading_alarm_deg: a,
            };
            let e = l.validate().unwrap_err();
            assert!(e.starts_with(flag), "{e}");
        }
    }
}
