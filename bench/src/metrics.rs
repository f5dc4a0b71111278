//! Station-keeping quality of a run: the figures `bench sim` and the report print.
//!
//! Position error d (ship lengths) and heading error h from the target; the holding
//! phase is the last third of the run; E = mean of d + 0.75^d·h (h in rad) is the
//! VRX-style mean pose error.

use serde::Serialize;

/// One step of a closed-loop run (non-dimensional; rudder in rad).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Step {
    /// Time (L/U0).
    pub t: f64,
    /// Ground x (L).
    pub x: f64,
    /// Ground y (L).
    pub y: f64,
    /// Heading (rad).
    pub psi: f64,
    /// Surge speed (U0).
    pub u: f64,
    /// Sway speed (U0).
    pub v: f64,
    /// Yaw rate (r·L/U0).
    pub r: f64,
    /// Rudder in force over the step that ends here (rad).
    pub rudder: f64,
    /// Thrust in force over the step that ends here (X°).
    pub thrust: f64,
}

/// Station-keeping figures (JSON keys as documented in the README).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quality {
    /// Position error at the end (L).
    #[serde(rename = "final_pos_err_L")]
    pub final_pos_err_l: f64,
    /// Heading error at the end (deg).
    pub final_heading_err_deg: f64,
    /// Time after which position error < 0.1 L and heading error < 2° for good (L/U0).
    pub settling_time: Option<f64>,
    /// Max position error over the last third (L).
    #[serde(rename = "hold_max_pos_err_L")]
    pub hold_max_pos_err_l: f64,
    /// Max heading error over the last third (deg).
    pub hold_max_heading_err_deg: f64,
    /// RMS position error over the last third (L).
    #[serde(rename = "hold_rms_pos_err_L")]
    pub hold_rms_pos_err_l: f64,
    /// Mean of d + 0.75^d·h over the run.
    #[serde(rename = "mean_pose_error_E")]
    pub mean_pose_error_e: f64,
    /// Largest |rudder| (deg).
    pub max_abs_rudder_deg: f64,
    /// Reversals of the rudder's direction of motion (moves under 0.05° ignored).
    pub rudder_reversals: u32,
    /// Total variation of the thrust over the run, Σ|ΔX°|: how much the propeller is
    /// worked (noise that reaches the thrust raises it).
    pub thrust_total_variation: f64,
    /// Share of the steps (0–1) with the thrust at its limit (|X°| within 1e-6 of
    /// [`THRUST_LIMIT`]).
    pub thrust_at_limit_share: f64,
}

/// The thrust limit |X°| the figures count against (the paper's 0.05).
pub const THRUST_LIMIT: f64 = 0.05;

/// Wraps into (−π, π].
fn wrap(a: f64) -> f64 {
    controller::cost::wrap_pi(a)
}

/// Computes the figures for a run toward target (x, y in L, ψ in rad).
pub fn quality(steps: &[Step], target: (f64, f64, f64)) -> Quality {
    quality_with_heading(steps, (target.0, target.1), |_| target.2)
}

/// As [`quality`], with the reference heading (rad) a function of time (L/U0), e.g. the
/// heading into the current for a weathervane target
/// ([`shared::Scenario::reference_heading_at`]).
pub fn quality_with_heading(
    steps: &[Step],
    target: (f64, f64),
    heading: impl Fn(f64) -> f64,
) -> Quality {
    let d = |s: &Step| (s.x - target.0).hypot(s.y - target.1);
    let h = |s: &Step| wrap(s.psi - heading(s.t)).abs();
    let n = steps.len();
    if n == 0 {
        return Quality {
            final_pos_err_l: f64::NAN,
            final_heading_err_deg: f64::NAN,
            settling_time: None,
            hold_max_pos_err_l: f64::NAN,
            hold_max_heading_err_deg: f64::NAN,
            hold_rms_pos_err_l: f64::NAN,
            mean_pose_error_e: f64::NAN,
            max_abs_rudder_deg: f64::NAN,
            rudder_reversals: 0,
            thrust_total_variation: f64::NAN,
            thrust_at_limit_share: f64::NAN,
        };
    }
    let last = &steps[n - 1];
    let inside = |s: &Step| d(s) < 0.1 && h(s) < 2f64.to_radians();
    let settling_time = match steps.iter().rposition(|s| !inside(s)) {
        None => Some(steps[0].t),
        Some(i) if i + 1 < n => Some(steps[i + 1].t),
        Some(_) => None,
    };
    let hold = &steps[n - n / 3..];
    let hold_max_pos = hold.iter().map(d).fold(0.0, f64::max);
    let hold_max_h = hold.iter().map(h).fold(0.0, f64::max);
    let hold_rms =
        (hold.iter().map(|s| d(s).powi(2)).sum::<f64>() / hold.len().max(1) as f64).sqrt();
    let e = steps
        .iter()
        .map(|s| d(s) + 0.75f64.powf(d(s)) * h(s))
        .sum::<f64>()
        / n as f64;
    let max_rudder = steps.iter().map(|s| s.rudder.abs()).fold(0.0, f64::max);
    let mut reversals = 0;
    let mut last_dir = 0.0f64;
    for w in steps.windows(2) {
        let dd = w[1].rudder - w[0].rudder;
        if dd.abs() < 0.05f64.to_radians() {
            continue;
        }
        let dir = dd.signum();
        if last_dir != 0.0 && dir != last_dir {
            reversals += 1;
        }
        last_dir = dir;
    }
    let thrust_tv = steps
        .windows(2)
        .map(|w| (w[1].thrust - w[0].thrust).abs())
        .sum::<f64>();
    let at_limit = steps
        .iter()
        .filter(|s| s.thrust.abs() >= THRUST_LIMIT - 1e-6)
        .count() as f64
        / n as f64;
    Quality {
        final_pos_err_l: d(last),
        final_heading_err_deg: h(last).to_degrees(),
        settling_time,
        hold_max_pos_err_l: hold_max_pos,
        hold_max_heading_err_deg: hold_max_h.to_degrees(),
        hold_rms_pos_err_l: hold_rms,
        mean_pose_error_e: e,
        max_abs_rudder_deg: max_rudder.to_degrees(),
        rudder_reversals: reversals,
        thrust_total_variation: thrust_tv,
        thrust_at_limit_share: at_limit,
    }
}

/// How the ship weathered one event of its scenario (a position-reference outage, a
/// change of the current) that lasted from `start` to `end` (L/U0; equal for a step
/// change).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EventResponse {
    /// When the event began (L/U0).
    pub start: f64,
    /// When it ended (L/U0).
    pub end: f64,
    /// Largest distance from the station from `start` on (L).
    #[serde(rename = "excursion_L")]
    pub excursion_l: f64,
    /// Largest distance from the station over the [`PRE_EVENT_WINDOW`] before `start`
    /// (L): how well the ship held before.
    #[serde(rename = "pre_event_max_L")]
    pub pre_event_max_l: f64,
    /// Time after `end` (L/U0) until the ship is back within
    /// [`pre_event_max_l`](Self::pre_event_max_l), the band it held before: the first
    /// time from which the distance stays within it for [`RECOVERY_CONFIRM`] (or to the
    /// end of the run, if that is sooner); 0 if it was within at `end`; `None` if never.
    /// (Not "within to the end of the run": a noisy hold leaves a band taken as the
    /// maximum over 5 L/U0 again at some time over a long run, and the recovery would
    /// then read the last noise peak.)
    pub recovered_after: Option<f64>,
    /// The same for 0.1 L (the settling band of [`Quality::settling_time`], position
    /// only); `None` if never back below it.
    pub resettled_after: Option<f64>,
}

/// The window (L/U0) before an event over which [`EventResponse::pre_event_max_l`] is
/// taken. 5: `gnss-outage`'s outage starts 23 L/U0 after the ship settles. (With the
/// outage 7 L/U0 after settling, 10 and even 5 reached back into the approach, 0.37 and
/// 0.074 L, which made every recovery trivially immediate.)
pub const PRE_EVENT_WINDOW: f64 = 5.0;

/// How long (L/U0) the ship must stay within a band for [`EventResponse`] to count it as
/// back (1 L/U0 ≈ 21 s on the Mariner, 25 control steps): a single step inside while
/// still swinging out is not a recovery.
pub const RECOVERY_CONFIRM: f64 = 1.0;

/// The [`EventResponse`] of a run toward the station `target` (x, y in L) to an event
/// from `start` to `end` (L/U0).
pub fn event_response(steps: &[Step], target: (f64, f64), start: f64, end: f64) -> EventResponse {
    let d = |s: &Step| (s.x - target.0).hypot(s.y - target.1);
    let pre_event_max_l = steps
        .iter()
        .filter(|s| s.t >= start - PRE_EVENT_WINDOW && s.t < start)
        .map(d)
        .fold(0.0, f64::max);
    let excursion_l = steps
        .iter()
        .filter(|s| s.t >= start)
        .map(d)
        .fold(0.0, f64::max);
    let after: Vec<&Step> = steps.iter().filter(|s| s.t >= end).collect();
    let back_within = |band: f64| {
        (0..after.len()).find_map(|i| {
            let until = after[i].t + RECOVERY_CONFIRM;
            after[i..]
                .iter()
                .take_while(|s| s.t <= until)
                .all(|s| d(s) <= band)
                .then(|| after[i].t - end)
        })
    };
    EventResponse {
        start,
        end,
        excursion_l,
        pre_event_max_l,
        recovered_after: back_within(pre_event_max_l),
        resettled_after: back_within(0.1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(t: f64, x: f64, y: f64, psi: f64, rudder: f64) -> Step {
        Step {
            t,
            x,
            y,
            psi,
            u: 1.0,
            v: 0.0,
            r: 0.0,
            rudder,
            thrust: 0.0,
        }
    }

    #[test]
    fn figures_of_a_known_run() {
        // 9 steps: far away for 3, then at 0.05 L, heading 1°, rudder wiggling.
        let mut s = Vec::new();
        for k in 0..9 {
            let (x, psi) = if k < 3 {
                (1.0, 0.5)
            } else {
                (0.05, 1f64.to_radians())
            };
            let rudder = if k % 2 == 0 { 0.01 } else { -0.01 };
            s.push(step(k as f64, x, 0.0, psi, rudder));
        }
        let q = quality(&s, (0.0, 0.0, 0.0));
        assert_eq!(q.settling_time, Some(3.0));
        assert!((q.final_pos_err_l - 0.05).abs() < 1e-12);
        assert!((q.final_heading_err_deg - 1.0).abs() < 1e-9);
        assert!((q.hold_rms_pos_err_l - 0.05).abs() < 1e-12);
        assert!((q.hold_max_heading_err_deg - 1.0).abs() < 1e-9);
        assert_eq!(q.rudder_reversals, 7);
        assert!((q.max_abs_rudder_deg - 0.01f64.to_degrees()).abs() < 1e-9);
        assert_eq!(
            (q.thrust_total_variation, q.thrust_at_limit_share),
            (0.0, 0.0)
        );
        let e_far = 1.0 + 0.75 * 0.5;
        let e_near = 0.05 + 0.75f64.powf(0.05) * 1f64.to_radians();
        assert!((q.mean_pose_error_e - (3.0 * e_far + 6.0 * e_near) / 9.0).abs() < 1e-12);
    }

    /// Catches a thrust activity figure that misses chatter or counts the limit wrong:
    /// a thrust that alternates 0.05 / −0.05 / 0 has a known total variation and share
    /// of steps at the limit.
    #[test]
    fn thrust_activity_of_a_known_run() {
        let s: Vec<Step> = (0..6)
            .map(|k| Step {
                thrust: [0.05, -0.05, 0.0][k % 3],
                ..step(k as f64, 0.0, 0.0, 0.0, 0.0)
            })
            .collect();
        let q = quality(&s, (0.0, 0.0, 0.0));
        // |−0.1| + |0.05| + |0.05| + |−0.1| + |0.05| = 0.35
        assert!((q.thrust_total_variation - 0.35).abs() < 1e-12);
        assert!((q.thrust_at_limit_share - 4.0 / 6.0).abs() < 1e-12);
    }

    #[test]
    fn never_settling_gives_none() {
        let s: Vec<Step> = (0..5).map(|k| step(k as f64, 1.0, 0.0, 0.0, 0.0)).collect();
        assert_eq!(quality(&s, (0.0, 0.0, 0.0)).settling_time, None);
    }

    /// Catches an event response that reads the wrong window or off-by-one recovery
    /// times: a ship 0.02 L off until t = 20.5, pushed out to 0.3 L, back to 0.05 L at
    /// t = 22.5 and to 0.02 L from t = 24.5, with one later noise peak of 0.03 L at
    /// t = 27 and a one-step dip to 0.02 L at t = 23 while still out: excursion 0.3,
    /// pre-event max 0.02, back below 0.1 L 2.5 L/U0 after the event (t = 20), back to
    /// 0.02 L 4.5 after — neither the dip (not held for 1 L/U0) nor the later peak (the
    /// ship was back before it; "within to the end" read 7.1) moves it; a run that ends
    /// outside the band has not recovered.
    #[test]
    fn event_response_measures_excursion_and_recovery() {
        let d = |t: f64| match t {
            t if t < 20.5 => 0.02,
            t if t < 22.5 => 0.3,
            t if (22.95..23.05).contains(&t) => 0.02,
            t if t < 24.5 => 0.05,
            t if (26.95..27.05).contains(&t) => 0.03,
            _ => 0.02,
        };
        let steps: Vec<Step> = (0..=300)
            .map(|i| {
                let t = 0.1 * i as f64;
                step(t, 5.0 + d(t), 0.0, 0.0, 0.0)
            })
            .collect();
        let e = event_response(&steps, (5.0, 0.0), 20.0, 20.0);
        assert!((e.excursion_l - 0.3).abs() < 1e-9, "{e:?}");
        assert!((e.pre_event_max_l - 0.02).abs() < 1e-9, "{e:?}");
        let near = |a: Option<f64>, b: f64| a.is_some_and(|a| (a - b).abs() < 1e-6);
        assert!(near(e.resettled_after, 2.5), "{e:?}");
        assert!(near(e.recovered_after, 4.5), "{e:?}");
        let cut = event_response(&steps[..235], (5.0, 0.0), 20.0, 20.0);
        assert_eq!(cut.recovered_after, None, "{cut:?}");
        assert!(near(cut.resettled_after, 2.5), "{cut:?}");
    }
}
