//! Station-keeping figures in the style of the paper's Figs. 14–21: the path with heading
//! marks, rudder and thrust against time, and x, y, ψ against time.

use std::path::{Path, PathBuf};

use crate::metrics::Step;
use crate::plot::{self, Panel, PlotError, Series, Style};

/// One controller's run to draw.
pub struct Trace<'a> {
    /// Legend label.
    pub label: &'a str,
    /// The run's steps.
    pub steps: &'a [Step],
}

/// Heading marks every `every` steps: short segments from the position along ψ, as one
/// series broken by NaN points. The path plot has y_g across (starboard to the right)
/// and x_g up.
fn heading_marks(steps: &[Step], every: usize, len: f64) -> Vec<(f64, f64)> {
    let mut pts = Vec::new();
    for s in steps.iter().step_by(every.max(1)) {
        pts.push((s.y, s.x));
        pts.push((s.y + len * s.psi.sin(), s.x + len * s.psi.cos()));
        pts.push((f64::NAN, f64::NAN));
    }
    pts
}

/// Writes `<stem>_path.svg`, `<stem>_actuators.svg` and `<stem>_states.svg` into `dir`;
/// the first trace gets the heading marks and the actuator panels.
pub fn station_figures(
    dir: &Path,
    stem: &str,
    title: &str,
    traces: &[Trace<'_>],
    target: (f64, f64),
) -> Result<Vec<PathBuf>, PlotError> {
    let mut written = Vec::new();
    let Some(main) = traces.first() else {
        return Err(PlotError::Empty(stem.to_string()));
    };
    let mut path_series: Vec<Series<'_>> = traces
        .iter()
        .enumerate()
        .map(|(i, t)| Series {
            label: t.label,
            points: t.steps.iter().map(|s| (s.y, s.x)).collect(),
            style: if i == 0 { Style::Solid } else { Style::Dashed },
        })
        .collect();
    path_series.push(Series {
        label: "heading",
        points: heading_marks(main.steps, 50, 0.4),
        style: Style::Solid,
    });
    path_series.push(Series {
        label: "target",
        points: vec![(target.1, target.0)],
        style: Style::Markers,
    });
    let p = dir.join(format!("{stem}_path.svg"));
    plot::xy_svg(
        &p,
        &format!("{title}: path and heading"),
        "y_g (L)",
        "x_g (L)",
        &path_series,
        true,
    )?;
    written.push(p);
    let over = |f: &dyn Fn(&Step) -> f64| -> Vec<Series<'_>> {
        traces
            .iter()
            .enumerate()
            .map(|(i, t)| Series {
                label: t.label,
                points: t.steps.iter().map(|s| (s.t, f(s))).collect(),
                style: if i == 0 { Style::Solid } else { Style::Dashed },
            })
            .collect()
    };
    let p = dir.join(format!("{stem}_actuators.svg"));
    plot::panels_svg(
        &p,
        &format!("{title}: rudder and thrust increase"),
        "t (L/U0)",
        &[
            Panel {
                y_label: "rudder (deg)",
                series: over(&|s| s.rudder.to_degrees()),
            },
            Panel {
                y_label: "thrust X°",
                series: over(&|s| s.thrust),
            },
        ],
    )?;
    written.push(p);
    let p = dir.join(format!("{stem}_states.svg"));
    plot::panels_svg(
        &p,
        &format!("{title}: position and heading"),
        "t (L/U0)",
        &[
            Panel {
                y_label: "x_g (L)",
                series: over(&|s| s.x),
            },
            Panel {
                y_label: "y_g (L)",
                series: over(&|s| s.y),
            },
            Panel {
                y_label: "psi (deg)",
                series: over(&|s| s.psi.to_degrees()),
            },
        ],
    )?;
    written.push(p);
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_three_figures_with_heading_marks() {
        let steps: Vec<Step> = (0..200)
            .map(|k| {
                let t = k as f64 * 0.04;
                Step {
                    t,
                    x: t,
                    y: 4.0 - t * 0.5,
                    psi: -0.3,
                    u: 1.0,
                    v: 0.0,
                    r: 0.0,
                    rudder: 0.01,
                    thrust: 0.0,
                }
            })
            .collect();
        let dir = std::env::temp_dir().join(format!("dpfigs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let files = station_figures(
            &dir,
            "case",
            "case",
            &[Trace {
                label: "arma",
                steps: &steps,
            }],
            (5.0, 0.0),
        )
        .unwrap();
        assert_eq!(files.len(), 3);
        for f in &files {
            let text = std::fs::read_to_string(f).unwrap();
            assert!(
                text.contains("<svg") && text.contains("case"),
                "{}",
                f.display()
            );
        }
        assert_eq!(heading_marks(&steps, 50, 1.0).len(), 12);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
