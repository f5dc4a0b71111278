//! The report's SVG figures: `latency.svg` (all distributions), `path.svg` (y vs x,
//! equal aspect) and `actuators.svg` (rudder, thrust and position error vs time).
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
        let path: Vec<(f64, f64)> = steps.iter().map(|s| (s.x, s.y)).collect();
        let start: Vec<(f64, f64)> = steps.first().map(|s| (s.x, s.y)).into_iter().collect();
        let series = [
            Series {
                label: "path",
                points: path,
                style: Style::Solid,
            },
            Series {
                label: "start",
                points: start,
                style: Style::Markers,
            },
            Series {
                label: "target",
                points: vec![(s.target.x, s.target.y)],
                style: Style::Markers,
            },
        ];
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
