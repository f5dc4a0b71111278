//! The report's SVG figures: `latency.svg` (all distributions, latency on a log axis,
//! legend beside the curves), `path.svg` (y vs x, equal aspect: the track with heading
//! marks along it, the target with its heading, the current as an arrow through the
//! target) and `actuators.svg` (rudder, thrust and position error vs time).
//! A figure that cannot be drawn is a warning, not an error.

use hdrhistogram::Histogram;

use super::Report;
use crate::analysis::station::vessel_of;
use crate::metrics::Step;
use crate::plot::{self, Panel, Series, Style};
use crate::recorder::RunLog;
use shared::Scenario;

fn plot_warning(report: &mut Report, name: &str, r: Result<(), plot::PlotError>) {
    match r {
        Ok(()) => report.files.push(name.to_string()),
        Err(e) => report.warnings.push(format!("{name} not drawn: {e}")),
    }
}

/// Draws the three figures into `report.dir`, noting each in `report.files` (or a
/// warning).
pub fn draw(
    report: &mut Report,
    log: &RunLog,
    scenario: Option<&Scenario>,
    hists: &[(&'static str, Histogram<u64>)],
    steps: &[Step],
) {
    // Percentile curves of the non-empty histograms.
    let curves: Vec<(&str, Vec<(f64, f64)>)> = hists
        .iter()
        .filter(|(_, h)| !h.is_empty())
        .map(|(n, h)| {
            let pts = h
                .iter_quantiles(5)
                .map(|v| {
                    (
                        v.quantile_iterated_to(),
                        v.value_iterated_to() as f64 / 1000.0,
                    )
                })
                .collect();
            (*n, pts)
        })
        .collect();
    let p = report.dir.join("latency.svg");
    let r = plot::percentile_svg(&p, "Latency distributions", "latency (µs)", &curves);
    plot_warning(report, "latency.svg", r);

    if let Some(s) = scenario {
        let labels = PathLabels::of(s, steps);
        let series = path_series(s, steps, &labels);
        let p = report.dir.join("path.svg");
        let r = plot::xy_svg(&p, "Ship path", "x (L)", "y (L)", &series, true);
        plot_warning(report, "path.svg", r);
        let u = vessel_of(log).units();
        let t = |st: &Step| u.time_to_si(st.t);
        let (tx, ty) = (s.target.x, s.target.y);
        let panels = [
            Panel {
                y_label: "rudder (deg)",
                series: vec![Series {
                    label: "",
                    points: steps
                        .iter()
                        .map(|st| (t(st), st.rudder.to_degrees()))
                        .collect(),
                    style: Style::Solid,
                }],
            },
            Panel {
                y_label: "thrust X°",
                series: vec![Series {
                    label: "",
                    points: steps.iter().map(|st| (t(st), st.thrust)).collect(),
                    style: Style::Solid,
                }],
            },
            Panel {
                y_label: "position error (L)",
                series: vec![Series {
                    label: "",
                    points: steps
                        .iter()
                        .map(|st| (t(st), (st.x - tx).hypot(st.y - ty)))
                        .collect(),
                    style: Style::Solid,
                }],
            },
        ];
        let p = report.dir.join("actuators.svg");
        let r = plot::panels_svg(&p, "Actuators and position error", "t (s)", &panels);
        plot_warning(report, "actuators.svg", r);
    }
}

/// Heading marks drawn along the track.
pub const HEADING_MARKS: usize = 24;

/// The legend texts of the path figure's heading and current series.
pub struct PathLabels {
    target_heading: String,
    current: String,
}

impl PathLabels {
    /// The labels for `sc` over `steps` (the current and a weathervane heading as in
    /// force at the last step).
    pub fn of(sc: &Scenario, steps: &[Step]) -> Self {
        let t_end = steps.last().map_or(0.0, |s| s.t);
        let (speed, toward) = sc.current_at(t_end);
        let target_heading = if sc.target.is_weathervane() {
            format!(
                "target heading (weathervane, {:.0}° at the end)",
                sc.reference_heading_at(t_end)
                    .to_degrees()
                    .rem_euclid(360.0)
            )
        } else {
            format!("target heading {:.0}°", sc.target.psi_deg)
        };
        let changes = if sc.current_change.is_empty() {
            ""
        } else {
            " at the end"
        };
        PathLabels {
            target_heading,
            current: format!("current {speed:.2} U0 toward {toward:.0}°{changes}"),
        }
    }
}

/// The path figure's series: the track, its start, the target, heading marks along
/// the track ([`HEADING_MARKS`] short lines from the ship's position along its heading),
/// the target's heading (a dashed line from the target) and the current in force at
/// the end (an arrow through the target along the flow; none in still water). Lengths
/// are fractions of the track's extent, so the marks read at any zoom. Directions:
/// ψ = 0 along +x, 90° along +y, as the scenario's headings and current directions.
pub fn path_series<'a>(sc: &Scenario, steps: &[Step], labels: &'a PathLabels) -> Vec<Series<'a>> {
    let track: Vec<(f64, f64)> = steps.iter().map(|s| (s.x, s.y)).collect();
    let start: Vec<(f64, f64)> = steps.first().map(|s| (s.x, s.y)).into_iter().collect();
    let (tx, ty) = (sc.target.x, sc.target.y);
    let (mut lo, mut hi) = ((tx, ty), (tx, ty));
    for &(x, y) in track.iter().filter(|(x, y)| x.is_finite() && y.is_finite()) {
        lo = (lo.0.min(x), lo.1.min(y));
        hi = (hi.0.max(x), hi.1.max(y));
    }
    let span = (hi.0 - lo.0).max(hi.1 - lo.1).max(0.02);
    let mark = span / 15.0;
    let along = |(x, y): (f64, f64), a: f64, len: f64| (x + len * a.cos(), y + len * a.sin());
    let gap = (f64::NAN, f64::NAN);
    let mut marks = Vec::new();
    let every = steps.len().div_ceil(HEADING_MARKS).max(1);
    for st in steps.iter().step_by(every) {
        marks.extend([(st.x, st.y), along((st.x, st.y), st.psi, mark), gap]);
    }
    let t_end = steps.last().map_or(0.0, |s| s.t);
    let psi_t = sc.reference_heading_at(t_end);
    let heading = vec![(tx, ty), along((tx, ty), psi_t, 2.0 * mark)];
    let mut series = vec![
        Series {
            label: "path",
            points: track,
            style: Style::Solid,
        },
        Series {
            label: "start",
            points: start,
            style: Style::Markers,
        },
        Series {
            label: "target",
            points: vec![(tx, ty)],
            style: Style::Markers,
        },
        Series {
            label: "heading",
            points: marks,
            style: Style::Solid,
        },
        Series {
            label: &labels.target_heading,
            points: heading,
            style: Style::Dashed,
        },
    ];
    let (speed, toward) = sc.current_at(t_end);
    if speed > 0.0 {
        let a = toward.to_radians();
        let len = 3.0 * mark;
        let tail = along((tx, ty), a, -len / 2.0);
        let tip = along((tx, ty), a, len / 2.0);
        let head = len * 0.3;
        series.push(Series {
            label: &labels.current,
            points: vec![
                tail,
                tip,
                gap,
                along(tip, a + 2.6, head),
                tip,
                along(tip, a - 2.6, head),
            ],
            style: Style::Solid,
        });
    }
    series
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steps(n: usize, psi: f64) -> Vec<Step> {
        (0..n)
            .map(|k| Step {
                t: k as f64 * 0.1,
                x: 0.01 * k as f64,
                y: 0.005 * k as f64,
                psi,
                u: 0.0,
                v: 0.0,
                r: 0.0,
                rudder: 0.0,
                thrust: 0.0,
            })
            .collect()
    }

    fn dir(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("dp-plots-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// Catches a path figure without heading marks along the track, marks that do not
    /// point along the heading, a target heading missing or not the scenario's, and a
    /// current arrow missing or pointing the wrong way; and the figure not drawing them.
    #[test]
    fn the_path_shows_heading_marks_the_target_heading_and_the_current() {
        let mut sc = Scenario::resolve("dp-disturbed").unwrap();
        sc.target.psi = None;
        sc.target.psi_deg = 90.0;
        sc.current.speed = 0.2;
        sc.current.direction_deg = 180.0;
        sc.current_change.clear();
        let st = steps(100, 0.0);
        let labels = PathLabels::of(&sc, &st);
        let series = path_series(&sc, &st, &labels);
        let by = |l: &str| {
            series
                .iter()
                .find(|s| s.label.starts_with(l))
                .unwrap_or_else(|| panic!("no {l} series"))
        };
        // Marks: pairs (position, position + len along ψ = 0: +x only), broken by NaN.
        let marks = &by("heading").points;
        let n = marks.iter().filter(|p| p.0.is_nan()).count();
        assert!(
            (HEADING_MARKS / 2..=HEADING_MARKS + 1).contains(&n),
            "{n} marks"
        );
        for m in marks.chunks(3) {
            assert!(m[1].0 > m[0].0 && (m[1].1 - m[0].1).abs() < 1e-12, "{m:?}");
        }
        // Target heading 90°: along +y from the target.
        let h = &by("target heading 90°").points;
        assert_eq!(h[0], (sc.target.x, sc.target.y));
        assert!(h[1].1 > h[0].1 && (h[1].0 - h[0].0).abs() < 1e-12, "{h:?}");
        // Current toward 180°: the arrow's tip is on the −x side of its tail.
        let c = &by("current 0.20 U0 toward 180°").points;
        assert!(c[1].0 < c[0].0 && (c[1].1 - c[0].1).abs() < 1e-12, "{c:?}");
        let d = dir("path");
        let p = d.join("path.svg");
        crate::plot::xy_svg(&p, "Ship path", "x (L)", "y (L)", &series, true).unwrap();
        let svg = std::fs::read_to_string(&p).unwrap();
        for l in [
            "heading",
            "target heading 90°",
            "current 0.20 U0 toward 180°",
        ] {
            assert!(svg.contains(l), "{l} not in the figure");
        }
        // Still water: no arrow; a weathervane target says so.
        sc.current.speed = 0.0;
        sc.target.psi = Some(shared::scenario::TargetHeading::Weathervane);
        let labels = PathLabels::of(&sc, &st);
        let series = path_series(&sc, &st, &labels);
        assert!(!series.iter().any(|s| s.label.starts_with("current")));
        assert!(series
            .iter()
            .any(|s| s.label.starts_with("target heading (weathervane")));
        std::fs::remove_dir_all(&d).ok();
    }
}
