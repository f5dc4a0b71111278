//! Publication-style SVG figures for the bench's reports and paper reproductions.
//!
//! Three figure kinds, all written as standalone SVG files with plotters' SVG backend
//! (text is emitted as SVG `<text>` elements, so no system fonts and no bitmap backend
//! are needed):
//!
//! * [`panels_svg`]: stacked panels sharing one x axis (e.g. rudder, y and ψ against time);
//! * [`xy_svg`]: a single x–y chart, optionally with equal units on both axes so that
//!   trajectories are not distorted;
//! * [`percentile_svg`]: latency against percentile on HdrHistogram's log-scaled
//!   "1 − q" axis (0%, 90%, 99%, 99.9%, …), the latency on a logarithmic axis (a 5 µs
//!   median and a 2 ms maximum both readable), the legend in a band right of the
//!   plotting area so that it never covers a curve.
//!
//! Axis ranges come from the data with a 5% margin. Points with a NaN or infinite
//! coordinate (or a magnitude above 10³⁰⁰, which could not be given a finite margin) are
//! skipped: lines are broken there rather than joined across the gap. If nothing finite
//! is left to draw, the functions return [`PlotError::Empty`] and write no file. No input
//! makes them panic; drawing and I/O failures come back as [`PlotError::Draw`].
//!
//! Layout, in pixels: figures are [`FIG_WIDTH`] wide with a [`TITLE_HEIGHT`] title band;
//! a stacked figure gives each panel [`PANEL_HEIGHT`] (plus the x-axis label band under the
//! last one); an x–y chart is [`XY_HEIGHT`] tall, or, with `equal_aspect`, as tall as the
//! data's aspect ratio asks for within [`XY_MIN_HEIGHT`]..=[`XY_MAX_HEIGHT`].
//!
//! This is not a hot path: clarity is preferred over avoiding every allocation.

use std::borrow::Cow;
use std::fmt::Display;
use std::path::Path;

use plotters::chart::{MeshStyle, SeriesAnno};
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// One line on a chart.
#[derive(Clone, Debug, PartialEq)]
pub struct Series<'a> {
    /// Legend text (shown when the chart has more than one series; empty: no entry).
    pub label: &'a str,
    /// Data points `(x, y)`, drawn in order; non-finite points break the line.
    pub points: Vec<(f64, f64)>,
    /// How the series is drawn.
    pub style: Style,
}

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    /// A continuous line.
    Solid,
    /// A dashed line.
    Dashed,
    /// A filled circle at each point, no line.
    Markers,
}

/// One panel of a stacked figure: its own y axis, sharing the x axis with the others.
#[derive(Clone, Debug, PartialEq)]
pub struct Panel<'a> {
    /// Description of this panel's y axis.
    pub y_label: &'a str,
    /// The series drawn in this panel (distinct colours, legend if more than one).
    pub series: Vec<Series<'a>>,
}

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Plotters or the file system failed while drawing or writing `path`.
    #[error("cannot draw {path}: {message}")]
    Draw {
        /// The figure's file path.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// No finite point to plot in the figure at this path; no file was written.
    #[error("nothing to plot in {0}")]
    Empty(String),
}

/// Width of every figure (px).
pub const FIG_WIDTH: u32 = 900;
/// Height of the title band at the top of every figure (px).
pub const TITLE_HEIGHT: u32 = 40;
/// Height of one panel of a stacked figure, including its vertical margins (px).
pub const PANEL_HEIGHT: u32 = 220;
/// Height of an x–y chart without `equal_aspect` (px).
pub const XY_HEIGHT: u32 = 600;
/// Smallest height of an equal-aspect x–y chart (px).
pub const XY_MIN_HEIGHT: u32 = 300;
/// Largest height of an equal-aspect x–y chart (px).
pub const XY_MAX_HEIGHT: u32 = 1200;
/// Most panels [`panels_svg`] accepts in one figure (keeps pixel sizes far from overflow).
pub const MAX_PANELS: usize = 100;

/// Band under the plotting area holding the x tick labels and description (px).
const X_LABEL_AREA: u32 = 45;
/// Band left of the plotting area holding the y tick labels and description (px).
const Y_LABEL_AREA: u32 = 75;
/// Margins around a chart's label areas (px); the right one leaves room for the last tick label.
const MARGIN_TOP: u32 = 10;
const MARGIN_BOTTOM: u32 = 10;
const MARGIN_LEFT: u32 = 10;
const MARGIN_RIGHT: u32 = 25;
/// Fraction of the data span added on each side of an axis.
const AXIS_MARGIN: f64 = 0.05;
/// Coordinates beyond this magnitude are treated like non-finite ones.
const MAX_ABS: f64 = 1e300;

const FONT: &str = "sans-serif";
const TITLE_FONT_SIZE: u32 = 26;
const DESC_FONT_SIZE: u32 = 18;
const TICK_FONT_SIZE: u32 = 16;
const LEGEND_FONT_SIZE: u32 = 16;
const LINE_WIDTH: u32 = 2;
const MARKER_RADIUS: i32 = 3;
const DASH_LENGTH: i32 = 8;
const DASH_GAP: i32 = 5;
/// Length of the line sample in a legend entry (px).
const LEGEND_SAMPLE: i32 = 22;

/// Series colours, cycled in order (matplotlib's "tab10", readable in print and on screen).
const PALETTE: [RGBColor; 10] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
    RGBColor(0xe3, 0x77, 0xc2),
    RGBColor(0x7f, 0x7f, 0x7f),
    RGBColor(0xbc, 0xbd, 0x22),
    RGBColor(0x17, 0xbe, 0xcf),
];

/// Plotters' error type for drawing into an [`SVGBackend`].
type DrawError = DrawingAreaErrorKind<std::io::Error>;

/// Plotters' error type for drawing into any backend `DB`.
type DbError<DB> = DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>;

/// A chart with an f64 x axis of type `X` (linear, or [`NinesAxis`]) and an f64 y axis
/// of type `Y` (linear, or [`LogAxis`]).
type Chart<'a, DB, X, Y = RangedCoordf64> = ChartContext<'a, DB, Cartesian2d<X, Y>>;

/// Smallest value on a [`percentile_svg`] axis: smaller ones (a latency of 0) are drawn
/// here (1 ns when the values are in µs).
pub const LOG_FLOOR: f64 = 1e-3;

/// Width of the legend band right of a [`percentile_svg`] plotting area (px).
pub const LEGEND_BAND: u32 = 190;

/// Stacked panels over a shared x axis (e.g. rudder, y, ψ vs time), one SVG file.
///
/// Panels are drawn top to bottom in slice order, each [`PANEL_HEIGHT`] px tall with its
/// own y range; only the bottom panel carries x tick labels and `x_label`. A panel with
/// no finite point is drawn as empty axes. Returns [`PlotError::Empty`] if no panel has a
/// finite point, and [`PlotError::Draw`] for more than [`MAX_PANELS`] panels.
pub fn panels_svg(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[Panel<'_>],
) -> Result<(), PlotError> {
    if panels.len() > MAX_PANELS {
        return Err(draw_error(
            path,
            format!("{} panels (at most {MAX_PANELS})", panels.len()),
        ));
    }
    let all_points = panels
        .iter()
        .flat_map(|p| p.series.iter())
        .flat_map(|s| s.points.iter().copied());
    let (x, _) = Extent::of_points(all_points).ok_or_else(|| empty(path))?;
    let x = x.padded();
    let y_ranges: Vec<Extent> = panels
        .iter()
        .map(|p| {
            Extent::of_points(p.series.iter().flat_map(|s| s.points.iter().copied()))
                .map_or(Extent::DEFAULT, |(_, y)| y.padded())
        })
        .collect();

    // At most MAX_PANELS panels, so this cannot overflow.
    let n = panels.len() as u32;
    let height = TITLE_HEIGHT + n * PANEL_HEIGHT + X_LABEL_AREA;
    render(path, (FIG_WIDTH, height), |root| {
        let body = draw_title(root, title)?;
        let breaks: Vec<u32> = (1..n).map(|k| k * PANEL_HEIGHT).collect();
        let areas = body.split_by_breakpoints::<u32, u32, _, _>([], breaks);
        for (i, ((panel, area), y)) in panels.iter().zip(&areas).zip(&y_ranges).enumerate() {
            let last = i + 1 == panels.len();
            let mut chart = ChartBuilder::on(area)
                .margin_top(MARGIN_TOP)
                .margin_bottom(MARGIN_BOTTOM)
                .margin_left(MARGIN_LEFT)
                .margin_right(MARGIN_RIGHT)
                .x_label_area_size(if last { X_LABEL_AREA } else { 0 })
                .y_label_area_size(Y_LABEL_AREA)
                .build_cartesian_2d(x.lo..x.hi, y.lo..y.hi)?;
            let mut mesh = chart.configure_mesh();
            style_mesh(&mut mesh)
                .x_label_formatter(&tick_label)
                .y_desc(svg_text(panel.y_label));
            if last {
                mesh.x_desc(svg_text(x_label));
            }
            mesh.draw()?;
            draw_frame(&chart)?;
            draw_all_series(&mut chart, &panel.series)?;
        }
        Ok(())
    })
}

/// A single x–y chart (e.g. a trajectory y vs x). With `equal_aspect`, one unit has the same length on both axes (trajectories must not be distorted).
///
/// Without `equal_aspect` the figure is [`FIG_WIDTH`] × [`XY_HEIGHT`] px and each axis
/// spans its own data. With it, the height follows the data's aspect ratio (clamped to
/// [`XY_MIN_HEIGHT`]..=[`XY_MAX_HEIGHT`]) and the range of the axis with fewer units per
/// pixel is widened about its centre until both axes have the same units per pixel.
/// Returns [`PlotError::Empty`] if no series has a finite point.
pub fn xy_svg(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series<'_>],
    equal_aspect: bool,
) -> Result<(), PlotError> {
    let (x, y) = Extent::of_points(series.iter().flat_map(|s| s.points.iter().copied()))
        .ok_or_else(|| empty(path))?;
    let (mut x, mut y) = (x.padded(), y.padded());
    let mut height = XY_HEIGHT;
    if equal_aspect {
        (height, x, y) = equal_aspect_layout(x, y);
    }
    render(path, (FIG_WIDTH, height), |root| {
        let body = draw_title(root, title)?;
        let mut chart = xy_builder(&body).build_cartesian_2d(x.lo..x.hi, y.lo..y.hi)?;
        let mut mesh = chart.configure_mesh();
        style_mesh(&mut mesh)
            .x_label_formatter(&tick_label)
            .x_desc(svg_text(x_label))
            .y_desc(svg_text(y_label));
        mesh.draw()?;
        draw_frame(&chart)?;
        draw_all_series(&mut chart, series)
    })
}

/// A histogram-style latency plot: x = percentile (log-scaled "1 − q" axis like HdrHistogram's plots: 0%, 90%, 99%, 99.9%, 99.99%), y = value on a logarithmic axis; one series per metric.
///
/// Each series is `(label, points)` with points `(q, value)`, q the quantile in `[0, 1)`;
/// points are sorted by q and joined by a solid line. The x position is `−log10(1 − q)`,
/// so each decade of "nines" gets the same width; the axis runs from 0% to the first
/// whole number of nines at or above the largest q (at least 90%). The y position is
/// `log10(value)`, ticks at the decades (and at 2 and 5 × each decade when the data
/// span fewer than two), labelled with the value ([`LogAxis`]). Points with q outside
/// `[0, 1)` or a non-finite value are skipped, values below [`LOG_FLOOR`] (zero) are
/// drawn at it; [`PlotError::Empty`] if none remain. The legend (one entry per labelled series) is drawn in a band
/// [`LEGEND_BAND`] px wide right of the plotting area, outside the curves. The figure is
/// [`FIG_WIDTH`] × [`XY_HEIGHT`] px.
pub fn percentile_svg(
    path: &Path,
    title: &str,
    y_label: &str,
    series: &[(&str, Vec<(f64, f64)>)],
) -> Result<(), PlotError> {
    let converted: Vec<Series<'_>> = series
        .iter()
        .map(|(label, points)| {
            let mut points: Vec<(f64, f64)> = points
                .iter()
                .filter(|&&(q, v)| (0.0..1.0).contains(&q) && plottable(v))
                .map(|&(q, v)| (q, v.max(LOG_FLOOR)))
                .collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            let points = points
                .into_iter()
                .map(|(q, v)| (nines(q), v.log10()))
                .collect();
            Series {
                label,
                points,
                style: Style::Solid,
            }
        })
        .collect();
    let (x, y) = Extent::of_points(converted.iter().flat_map(|s| s.points.iter().copied()))
        .ok_or_else(|| empty(path))?;
    let y = y.padded();
    // Whole numbers of nines; q < 1 in f64 keeps this below 17.
    // (The tolerance keeps 0.9999 at 4 nines despite rounding in 1 − q.)
    let decades = (x.hi - 1e-9).ceil().max(1.0);
    let x_margin = decades * AXIS_MARGIN / 2.0;
    let x_axis = NinesAxis {
        linear: (-x_margin..decades + x_margin).into(),
        decades: decades as u32,
    };
    let y_axis = LogAxis {
        linear: (y.lo..y.hi).into(),
    };
    render(path, (FIG_WIDTH, XY_HEIGHT), |root| {
        let body = draw_title(root, title)?;
        let (plot_area, legend_area) = body.split_horizontally(FIG_WIDTH - LEGEND_BAND);
        let mut chart = xy_builder(&plot_area).build_cartesian_2d(x_axis, y_axis)?;
        let mut mesh = chart.configure_mesh();
        style_mesh(&mut mesh)
            .y_label_formatter(&log_tick)
            .x_desc("percentile")
            .y_desc(svg_text(y_label));
        mesh.draw()?;
        draw_frame(&chart)?;
        draw_series(&mut chart, &converted, false)?;
        draw_legend_beside(&legend_area, &converted)
    })
}

/// The legend of `series` in `area` (a band beside the plotting area): one line sample
/// and label per labelled series, from the top, in palette order.
fn draw_legend_beside<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    series: &[Series<'_>],
) -> Result<(), DbError<DB>> {
    let style = TextStyle::from((FONT, LEGEND_FONT_SIZE).into_font())
        .pos(Pos::new(HPos::Left, VPos::Center));
    let x0 = 8;
    let mut y = (MARGIN_TOP + 12) as i32;
    for (i, s) in series.iter().enumerate() {
        if s.label.is_empty() {
            continue;
        }
        let colour = PALETTE[i % PALETTE.len()];
        let line = colour.stroke_width(LINE_WIDTH);
        let w = LEGEND_SAMPLE;
        match s.style {
            Style::Solid => area.draw(&PathElement::new([(x0, y), (x0 + w, y)], line))?,
            Style::Dashed => area.draw(&DashedPathElement::new(
                [(x0, y), (x0 + w, y)],
                DASH_LENGTH / 2,
                DASH_GAP / 2,
                line,
            ))?,
            Style::Markers => area.draw(&Circle::new(
                (x0 + w / 2, y),
                MARKER_RADIUS,
                colour.filled(),
            ))?,
        }
        area.draw_text(&svg_text(s.label), &style, (x0 + w + 8, y))?;
        y += LEGEND_FONT_SIZE as i32 + 8;
    }
    Ok(())
}

/// A closed interval `[lo, hi]` of one axis.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Extent {
    lo: f64,
    hi: f64,
}

impl Extent {
    /// Range for an axis with no data.
    const DEFAULT: Extent = Extent { lo: -1.0, hi: 1.0 };

    /// Bounding ranges `(x, y)` of the plottable points; `None` if there is none.
    fn of_points(points: impl IntoIterator<Item = (f64, f64)>) -> Option<(Extent, Extent)> {
        points
            .into_iter()
            .filter(|&p| plottable_point(p))
            .fold(None, |acc, (x, y)| match acc {
                None => Some((Extent { lo: x, hi: x }, Extent { lo: y, hi: y })),
                Some((ex, ey)) => Some((ex.including(x), ey.including(y))),
            })
    }

    fn including(self, v: f64) -> Extent {
        Extent {
            lo: self.lo.min(v),
            hi: self.hi.max(v),
        }
    }

    fn span(self) -> f64 {
        self.hi - self.lo
    }

    fn centre(self) -> f64 {
        self.lo + self.span() / 2.0
    }

    /// The range widened by [`AXIS_MARGIN`] of its span on each side. A range that is
    /// (numerically) a single value becomes ±5% of that value, or ±1 around zero, so
    /// that the axis never has zero length.
    fn padded(self) -> Extent {
        let span = self.span();
        let scale = self.lo.abs().max(self.hi.abs());
        if span <= scale * 1e-9 {
            let half = if scale > 1e-100 {
                scale * AXIS_MARGIN
            } else {
                1.0
            };
            Extent::around(self.centre(), 2.0 * half)
        } else {
            let m = span * AXIS_MARGIN;
            Extent {
                lo: self.lo - m,
                hi: self.hi + m,
            }
        }
    }

    /// The range of length `span` centred on `centre`.
    fn around(centre: f64, span: f64) -> Extent {
        Extent {
            lo: centre - span / 2.0,
            hi: centre + span / 2.0,
        }
    }
}

/// Figure height and axis ranges for an equal-aspect x–y chart over the padded ranges
/// `x`, `y` (both of positive, finite span).
fn equal_aspect_layout(x: Extent, y: Extent) -> (u32, Extent, Extent) {
    let (overhead_w, overhead_h) = xy_plot_overhead();
    let pw = f64::from(FIG_WIDTH - overhead_w);
    let wanted_ph = pw * y.span() / x.span();
    // `clamp` also maps an infinite ratio to the largest height.
    let height = (wanted_ph + f64::from(overhead_h))
        .round()
        .clamp(f64::from(XY_MIN_HEIGHT), f64::from(XY_MAX_HEIGHT)) as u32;
    let ph = f64::from(height - overhead_h);
    let units_per_px = (x.span() / pw).max(y.span() / ph);
    (
        height,
        Extent::around(x.centre(), units_per_px * pw),
        Extent::around(y.centre(), units_per_px * ph),
    )
}

/// Pixels of an x–y figure outside its plotting area: `(horizontal, vertical)`.
fn xy_plot_overhead() -> (u32, u32) {
    (
        MARGIN_LEFT + Y_LABEL_AREA + MARGIN_RIGHT,
        TITLE_HEIGHT + MARGIN_TOP + X_LABEL_AREA + MARGIN_BOTTOM,
    )
}

/// The percentile axis: linear in "nines" (`−log10(1 − q)`), ticks at whole numbers of
/// nines labelled as percentiles.
struct NinesAxis {
    linear: RangedCoordf64,
    /// Ticks are drawn at 0, 1, …, `decades`.
    decades: u32,
}

impl Ranged for NinesAxis {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.linear.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            return Vec::new();
        }
        let wanted = self.decades as usize + 1;
        let step = wanted.div_ceil(hint.max_num_points().max(1));
        (0..=self.decades)
            .step_by(step.max(1))
            .map(f64::from)
            .collect()
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.linear.range()
    }
}

impl ValueFormatter<f64> for NinesAxis {
    fn format(value: &f64) -> String {
        percentile_label(*value)
    }
}

/// A logarithmic value axis: the data are given as `log10(value)`; ticks at the whole
/// decades, and at 2 and 5 × each decade when the range spans fewer than two, labelled
/// with the value ([`log_label`]: "1", "20", "0.5", "1e6").
struct LogAxis {
    linear: RangedCoordf64,
}

impl LogAxis {
    /// The tick positions (log10 of the values) within `lo..=hi`, at most `max`.
    fn ticks(lo: f64, hi: f64, max: usize) -> Vec<f64> {
        // Data are at most 1e300 and at least 5e-324 in value: ±400 decades bound it.
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return Vec::new();
        }
        let (lo, hi) = (lo.max(-400.0), hi.min(400.0));
        let first = lo.floor() as i32;
        let last = hi.floor() as i32;
        let inside = |v: &f64| *v >= lo - 1e-9 && *v <= hi + 1e-9;
        let decades: Vec<f64> = (first..=last).map(f64::from).filter(inside).collect();
        let mut pts = decades.clone();
        if decades.len() < 2 {
            pts = (first..=last)
                .flat_map(|k| [1.0f64, 2.0, 5.0].map(|m| f64::from(k) + m.log10()))
                .filter(inside)
                .collect();
        }
        let max = max.max(1);
        if pts.len() > max {
            let step = pts.len().div_ceil(max);
            pts = decades.into_iter().step_by(step.max(1)).collect();
        }
        pts
    }
}

impl Ranged for LogAxis {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.linear.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            return Vec::new();
        }
        let r = self.linear.range();
        LogAxis::ticks(r.start, r.end, hint.max_num_points())
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.linear.range()
    }
}

impl ValueFormatter<f64> for LogAxis {
    fn format(value: &f64) -> String {
        log_label(*value)
    }
}

/// [`log_label`] as a mesh label formatter.
fn log_tick(x: &f64) -> String {
    log_label(*x)
}

/// The value at log10 position `x`, rounded to one significant digit (ticks are at 1,
/// 2 and 5 × 10^k): "1", "20", "0.05", and "1e6" from a million up.
fn log_label(x: f64) -> String {
    let e = (x + 1e-9).floor();
    let m = 10f64.powf(x - e).round();
    if e >= 6.0 {
        format!("{m}e{e}")
    } else if e >= 0.0 {
        format!("{}", (m * 10f64.powf(e)).round())
    } else {
        let decimals = (-e) as usize;
        format!("{:.*}", decimals, m * 10f64.powf(e))
    }
}

/// Whether one coordinate can be placed on an axis.
fn plottable(v: f64) -> bool {
    v.is_finite() && v.abs() <= MAX_ABS
}

fn plottable_point((x, y): (f64, f64)) -> bool {
    plottable(x) && plottable(y)
}

/// Position of quantile `q` in `[0, 1)` on the percentile axis: the number of nines.
fn nines(q: f64) -> f64 {
    -(1.0 - q).log10()
}

/// Tick label for a linear axis: plotters' default (e.g. "0.5", "20.0") for ordinary
/// magnitudes, short scientific notation (e.g. "2.5e-7", "1e16") for very large or small ones.
fn tick_label(v: &f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-4..1e6).contains(&a) {
        let sci = format!("{v:.3e}");
        match sci.split_once('e') {
            Some((mantissa, exponent)) if mantissa.contains('.') => {
                let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
                format!("{mantissa}e{exponent}")
            }
            _ => sci,
        }
    } else {
        <RangedCoordf64 as ValueFormatter<f64>>::format(v)
    }
}

/// Tick label at `x` nines on the percentile axis: 0 → "0%", 1 → "90%", 3 → "99.9%".
fn percentile_label(x: f64) -> String {
    let n = x.round().clamp(0.0, 30.0) as usize;
    match n {
        0 => "0%".to_owned(),
        1 => "90%".to_owned(),
        2 => "99%".to_owned(),
        _ => format!("99.{}%", "9".repeat(n - 2)),
    }
}

/// `text` with control characters (not allowed in XML) replaced by spaces; plotters
/// escapes `<`, `&` and quotes itself.
fn svg_text(text: &str) -> Cow<'_, str> {
    if text.chars().any(char::is_control) {
        Cow::Owned(
            text.chars()
                .map(|c| if c.is_control() { ' ' } else { c })
                .collect(),
        )
    } else {
        Cow::Borrowed(text)
    }
}

fn empty(path: &Path) -> PlotError {
    PlotError::Empty(path.display().to_string())
}

fn draw_error(path: &Path, message: impl Display) -> PlotError {
    PlotError::Draw {
        path: path.display().to_string(),
        message: message.to_string(),
    }
}

/// Draws a figure of `size` px into memory with `draw`, then writes it to `path`.
fn render(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), DrawError>,
) -> Result<(), PlotError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE)
            .and_then(|()| draw(&root))
            .and_then(|()| root.present())
            .map_err(|e| draw_error(path, e))?;
    }
    std::fs::write(path, svg).map_err(|e| draw_error(path, e))
}

/// Draws `title` centred in the top band of `root`; returns the area below it.
fn draw_title<'a>(
    root: &DrawingArea<SVGBackend<'a>, Shift>,
    title: &str,
) -> Result<DrawingArea<SVGBackend<'a>, Shift>, DrawError> {
    let (band, body) = root.split_vertically(TITLE_HEIGHT);
    let style = TextStyle::from((FONT, TITLE_FONT_SIZE).into_font())
        .pos(Pos::new(HPos::Center, VPos::Center));
    let centre = ((FIG_WIDTH / 2) as i32, (TITLE_HEIGHT / 2) as i32);
    band.draw_text(&svg_text(title), &style, centre)?;
    Ok(body)
}

/// A chart builder for a single-chart figure body, with the standard margins.
fn xy_builder<'a, 'b, DB: DrawingBackend>(
    body: &'a DrawingArea<DB, Shift>,
) -> ChartBuilder<'a, 'b, DB> {
    let mut builder = ChartBuilder::on(body);
    builder
        .margin_top(MARGIN_TOP)
        .margin_bottom(MARGIN_BOTTOM)
        .margin_left(MARGIN_LEFT)
        .margin_right(MARGIN_RIGHT)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA);
    builder
}

/// Fonts and grid shades shared by every chart.
fn style_mesh<'m, 'a, 'b, X, Y, DB: DrawingBackend>(
    mesh: &'m mut MeshStyle<'a, 'b, X, Y, DB>,
) -> &'m mut MeshStyle<'a, 'b, X, Y, DB>
where
    X: Ranged,
    Y: Ranged<ValueType = f64>,
{
    mesh.label_style((FONT, TICK_FONT_SIZE))
        .y_label_formatter(&tick_label)
        .axis_desc_style((FONT, DESC_FONT_SIZE))
        .bold_line_style(BLACK.mix(0.12))
        .light_line_style(TRANSPARENT)
        .x_labels(10)
        .y_labels(6)
}

/// A thin black box around the plotting area.
fn draw_frame<DB: DrawingBackend, X, Y>(chart: &Chart<'_, DB, X, Y>) -> Result<(), DbError<DB>>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    // In pixels relative to the plotting area's corner; figure sizes are far below i32::MAX.
    let area = chart.plotting_area().strip_coord_spec();
    let (w, h) = area.dim_in_pixel();
    let corner = (
        i32::try_from(w).unwrap_or(i32::MAX).saturating_sub(1),
        i32::try_from(h).unwrap_or(i32::MAX).saturating_sub(1),
    );
    area.draw(&Rectangle::new([(0, 0), corner], BLACK.stroke_width(1)))?;
    Ok(())
}

/// Draws every series in palette order, with a legend if there is more than one series
/// and at least one has a label.
fn draw_all_series<'a, DB: DrawingBackend + 'a, X>(
    chart: &mut Chart<'a, DB, X>,
    series: &[Series<'_>],
) -> Result<(), DbError<DB>>
where
    X: Ranged<ValueType = f64>,
{
    draw_series(chart, series, true)
}

/// Draws every series in palette order; with `legend_inside`, a legend in the plotting
/// area's upper right if there is more than one series and at least one has a label.
fn draw_series<'a, DB: DrawingBackend + 'a, X, Y>(
    chart: &mut Chart<'a, DB, X, Y>,
    series: &[Series<'_>],
    legend_inside: bool,
) -> Result<(), DbError<DB>>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let legend = legend_inside && series.len() > 1 && series.iter().any(|s| !s.label.is_empty());
    for (i, s) in series.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        let line = colour.stroke_width(LINE_WIDTH);
        let dot = colour.filled();
        let mut needs_entry = legend && !s.label.is_empty();
        // Maximal runs of plottable points; a lone point is drawn as a marker.
        for run in s.points.split(|&p| !plottable_point(p)) {
            let anno = match (s.style, run) {
                (_, []) => continue,
                (Style::Markers, _) | (_, [_]) => {
                    chart.draw_series(run.iter().map(|&p| Circle::new(p, MARKER_RADIUS, dot)))?
                }
                (Style::Solid, _) => {
                    chart.draw_series(LineSeries::new(run.iter().copied(), line))?
                }
                (Style::Dashed, _) => chart.draw_series(DashedLineSeries::new(
                    run.iter().copied(),
                    DASH_LENGTH,
                    DASH_GAP,
                    line,
                ))?,
            };
            if needs_entry {
                legend_entry(anno, s, line, dot);
                needs_entry = false;
            }
        }
        if needs_entry {
            // A series with nothing plottable still gets its legend entry.
            let anno = chart.draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?;
            legend_entry(anno, s, line, dot);
        }
    }
    if legend {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .margin(8)
            .label_font((FONT, LEGEND_FONT_SIZE))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .draw()?;
    }
    Ok(())
}

/// Labels `anno` with `series`' label and a sample of its line or marker.
fn legend_entry<DB: DrawingBackend>(
    anno: &mut SeriesAnno<'_, DB>,
    series: &Series<'_>,
    line: ShapeStyle,
    dot: ShapeStyle,
) {
    let w = LEGEND_SAMPLE;
    anno.label(svg_text(series.label));
    match series.style {
        Style::Solid => anno.legend(move |(x, y)| PathElement::new([(x, y), (x + w, y)], line)),
        Style::Dashed => anno.legend(move |(x, y)| {
            DashedPathElement::new([(x, y), (x + w, y)], DASH_LENGTH / 2, DASH_GAP / 2, line)
        }),
        Style::Markers => {
            anno.legend(move |(x, y)| Circle::new((x + w / 2, y), MARKER_RADIUS, dot))
        }
    };
}

/// One curve of a polar plot: a value per direction.
#[derive(Clone, Debug, PartialEq)]
pub struct PolarCurve<'a> {
    /// Legend text.
    pub label: &'a str,
    /// `(direction in degrees, radius)`, drawn in order and closed back to the first;
    /// a non-finite radius is drawn at 0 (nothing held there).
    pub points: Vec<(f64, f64)>,
}

/// Height of a polar figure's plotting square (px; the figure is [`FIG_WIDTH`] wide).
pub const POLAR_SIZE: u32 = 700;

fn xml_escape(t: &str) -> String {
    svg_text(t)
        .replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A polar plot in the style of a DP capability plot (DNV-ST-0111): 0° at the top (the
/// target heading, the bow), angles clockwise, the radius from 0 at the centre to
/// `r_max` at the outer ring (rings every `r_max / 4`, spokes every 30°), one closed
/// curve per series with its points marked, and a legend. Written as plain SVG text (no
/// fonts needed). Returns [`PlotError::Empty`] if no curve has a point, and
/// [`PlotError::Draw`] for a non-positive or non-finite `r_max` or a failed write.
pub fn polar_svg(
    path: &Path,
    title: &str,
    r_label: &str,
    r_max: f64,
    curves: &[PolarCurve<'_>],
) -> Result<(), PlotError> {
    if !(r_max.is_finite() && r_max > 0.0) {
        return Err(draw_error(path, format!("r_max = {r_max} must be > 0")));
    }
    if curves.iter().all(|c| c.points.is_empty()) {
        return Err(empty(path));
    }
    let size = POLAR_SIZE as f64;
    let (cx, cy) = (FIG_WIDTH as f64 / 2.0, size / 2.0 + 20.0);
    let rad = size / 2.0 - 90.0;
    let xy = |deg: f64, r: f64| {
        let a = deg.to_radians();
        let r = if r.is_finite() {
            r.clamp(0.0, r_max)
        } else {
            0.0
        };
        let k = rad * r / r_max;
        (cx + k * a.sin(), cy - k * a.cos())
    };
    let mut out = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{cx}\" y=\"30\" font-family=\"{FONT}\" font-size=\"{DESC_FONT_SIZE}\" text-anchor=\"middle\">{t}</text>\n",
        w = FIG_WIDTH,
        h = POLAR_SIZE + 40,
        t = xml_escape(title),
    );
    for k in 1..=4 {
        let r = rad * k as f64 / 4.0;
        out += &format!(
            "<circle cx=\"{cx:.1}\" cy=\"{cy:.1}\" r=\"{r:.1}\" fill=\"none\" stroke=\"#bbb\" stroke-width=\"1\"/>\n\
             <text x=\"{:.1}\" y=\"{:.1}\" font-family=\"{FONT}\" font-size=\"{TICK_FONT_SIZE}\" fill=\"#555\">{}</text>\n",
            cx + 4.0,
            cy - r - 4.0,
            tick_label(&(r_max * k as f64 / 4.0))
        );
    }
    for k in 0..12 {
        let d = 30.0 * k as f64;
        let (x, y) = xy(d, r_max);
        let (lx, ly) = xy(d, r_max * 1.12);
        out += &format!(
            "<line x1=\"{cx:.1}\" y1=\"{cy:.1}\" x2=\"{x:.1}\" y2=\"{y:.1}\" stroke=\"#ddd\" stroke-width=\"1\"/>\n\
             <text x=\"{lx:.1}\" y=\"{:.1}\" font-family=\"{FONT}\" font-size=\"{TICK_FONT_SIZE}\" text-anchor=\"middle\">{d}°</text>\n",
            ly + 5.0
        );
    }
    for (i, c) in curves.iter().enumerate() {
        let RGBColor(r, g, b) = PALETTE[i % PALETTE.len()];
        let colour = format!("#{r:02x}{g:02x}{b:02x}");
        let pts: Vec<String> = c
            .points
            .iter()
            .map(|&(d, v)| {
                let (x, y) = xy(d, v);
                format!("{x:.1},{y:.1}")
            })
            .collect();
        out += &format!(
            "<polygon points=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"{LINE_WIDTH}\"/>\n",
            pts.join(" ")
        );
        for p in &pts {
            let (x, y) = p.split_once(',').unwrap_or(("0", "0"));
            out += &format!(
                "<circle cx=\"{x}\" cy=\"{y}\" r=\"{MARKER_RADIUS}\" fill=\"{colour}\"/>\n"
            );
        }
        let ly = 60.0 + 22.0 * i as f64;
        out += &format!(
            "<line x1=\"20\" y1=\"{ly:.1}\" x2=\"{:.1}\" y2=\"{ly:.1}\" stroke=\"{colour}\" stroke-width=\"3\"/>\n\
             <text x=\"{:.1}\" y=\"{:.1}\" font-family=\"{FONT}\" font-size=\"{LEGEND_FONT_SIZE}\">{}</text>\n",
            20.0 + LEGEND_SAMPLE as f64,
            26.0 + LEGEND_SAMPLE as f64,
            ly + 5.0,
            xml_escape(c.label)
        );
    }
    out += &format!(
        "<text x=\"{:.1}\" y=\"{:.1}\" font-family=\"{FONT}\" font-size=\"{DESC_FONT_SIZE}\" text-anchor=\"end\">{}</text>\n</svg>\n",
        FIG_WIDTH as f64 - 10.0,
        size + 30.0,
        xml_escape(r_label)
    );
    std::fs::write(path, out).map_err(|e| draw_error(path, e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// A fresh, empty directory for one test's figures, removed when the test passes
    /// (kept for inspection if it fails, or if `BENCH_PLOT_KEEP` is set).
    struct OutDir(PathBuf);

    impl std::ops::Deref for OutDir {
        type Target = Path;
        fn deref(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for OutDir {
        fn drop(&mut self) {
            if !std::thread::panicking() && std::env::var_os("BENCH_PLOT_KEEP").is_none() {
                let _ = std::fs::remove_dir_all(&self.0);
            }
        }
    }

    fn out_dir(test: &str) -> OutDir {
        let dir = std::env::temp_dir().join(format!("bench-plot-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        OutDir(dir)
    }

    /// Catches a polar plot drawn with the wrong orientation or scale, a curve missing,
    /// or bad input written as a broken file: 0° at r_max lands at the top of the outer
    /// ring, 90° to its right, one polygon per curve with the legend labels, a non-finite
    /// radius at the centre, and empty input or a bad r_max refused with no file.
    #[test]
    fn polar_plot_orientation_and_curves() {
        let dir = out_dir("polar");
        let p = dir.join("cap.svg");
        let curves = [
            PolarCurve {
                label: "arma",
                points: vec![(0.0, 1.0), (90.0, 1.0), (180.0, f64::NAN)],
            },
            PolarCurve {
                label: "pid <x>",
                points: vec![(0.0, 0.5), (90.0, 0.5)],
            },
        ];
        polar_svg(&p, "capability", "U0", 1.0, &curves).unwrap();
        let svg = read_svg(&p);
        let polys: Vec<&str> = svg.lines().filter(|l| l.starts_with("<polygon")).collect();
        assert_eq!(polys.len(), 2, "{svg}");
        // Centre (450, 370), outer ring radius 260.
        assert!(
            polys[0].contains("points=\"450.0,110.0 710.0,370.0 450.0,370.0\""),
            "{}",
            polys[0]
        );
        assert!(
            polys[1].contains("points=\"450.0,240.0 580.0,370.0\""),
            "{}",
            polys[1]
        );
        assert!(svg.contains(">arma</text>") && svg.contains(">pid &lt;x&gt;</text>"));
        let none = dir.join("none.svg");
        assert!(matches!(
            polar_svg(&none, "t", "U0", 1.0, &[]),
            Err(PlotError::Empty(_))
        ));
        assert!(matches!(
            polar_svg(&none, "t", "U0", 0.0, &curves),
            Err(PlotError::Draw { .. })
        ));
        assert!(!none.exists());
    }

    /// Reads an SVG and checks it is a non-empty, complete document.
    fn read_svg(path: &Path) -> String {
        let svg = std::fs::read_to_string(path).expect("read svg");
        assert!(
            svg.starts_with("<svg") || svg.starts_with("<?xml"),
            "{svg:.80}"
        );
        assert!(svg.trim_end().ends_with("</svg>"), "unterminated svg");
        assert!(svg.contains("<text"), "no text in svg");
        assert!(
            !svg.contains("NaN") && !svg.contains("inf"),
            "non-finite output"
        );
        svg
    }

    /// The contents of every `<text>` element (plotters puts them on the next line).
    fn texts(svg: &str) -> Vec<&str> {
        let mut lines = svg.lines();
        let mut out = Vec::new();
        while let Some(line) = lines.next() {
            if line.starts_with("<text") {
                out.extend(lines.next());
            }
        }
        out
    }

    /// The value of attribute `name` on the root `<svg>` element.
    fn root_attr(svg: &str, name: &str) -> String {
        let root = &svg[..svg.find('>').expect("root tag")];
        let key = format!(" {name}=\"");
        let start = root.find(&key).expect("attribute") + key.len();
        root[start..]
            .split('"')
            .next()
            .unwrap_or_default()
            .to_owned()
    }

    /// Pixel vertices of every polyline stroked with `colour` (e.g. "#1F77B4").
    fn polylines(svg: &str, colour: &str) -> Vec<Vec<(i32, i32)>> {
        svg.lines()
            .filter(|l| l.starts_with("<polyline") && l.contains(&format!("stroke=\"{colour}\"")))
            .map(|l| {
                let start = l.find("points=\"").expect("points") + "points=\"".len();
                l[start..]
                    .split('"')
                    .next()
                    .unwrap_or_default()
                    .split_whitespace()
                    .map(|xy| {
                        let (x, y) = xy.split_once(',').expect("x,y");
                        (x.parse().expect("x"), y.parse().expect("y"))
                    })
                    .collect()
            })
            .collect()
    }

    fn series(label: &str, points: Vec<(f64, f64)>, style: Style) -> Series<'_> {
        Series {
            label,
            points,
            style,
        }
    }

    fn ramp(n: usize, f: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
        (0..n).map(|i| i as f64 * 0.1).map(|t| (t, f(t))).collect()
    }

    #[test]
    fn panels_write_titled_svg_with_legends() {
        let dir = out_dir("panels");
        let path = dir.join("zigzag.svg");
        let panels = [
            Panel {
                y_label: "rudder (rad)",
                series: vec![
                    series(
                        "commanded",
                        ramp(200, |t| (t / 3.0).sin().signum() * 0.35),
                        Style::Dashed,
                    ),
                    series(
                        "actual",
                        ramp(200, |t| (t / 3.0).sin() * 0.35),
                        Style::Solid,
                    ),
                ],
            },
            Panel {
                y_label: "y (L)",
                series: vec![series("y", ramp(200, |t| t.cos()), Style::Solid)],
            },
            Panel {
                y_label: "heading (rad)",
                series: vec![
                    series("measured", ramp(40, |t| 0.2 * t), Style::Markers),
                    series("model", ramp(200, |t| 0.2 * t), Style::Solid),
                ],
            },
        ];
        panels_svg(&path, "Zigzag 10/10", "t (L/U0)", &panels).expect("draw");
        let svg = read_svg(&path);
        for text in [
            "Zigzag 10/10",
            "t (L/U0)",
            "rudder (rad)",
            "y (L)",
            "heading (rad)",
        ] {
            assert!(svg.contains(text), "missing {text:?}");
        }
        for label in ["commanded", "actual", "measured", "model"] {
            assert!(svg.contains(label), "missing legend label {label:?}");
        }
        assert_eq!(root_attr(&svg, "width"), FIG_WIDTH.to_string());
        let height = TITLE_HEIGHT + 3 * PANEL_HEIGHT + X_LABEL_AREA;
        assert_eq!(root_attr(&svg, "height"), height.to_string());
        // Each panel draws its first series in the first palette colour.
        assert!(!polylines(&svg, "#1F77B4").is_empty());
        assert!(!polylines(&svg, "#FF7F0E").is_empty());
    }

    #[test]
    fn xy_writes_titled_svg_with_legend() {
        let dir = out_dir("xy");
        let path = dir.join("track.svg");
        let track = [
            series("ship", ramp(100, |x| x * x), Style::Solid),
            series("reference", ramp(100, |x| x * x + 0.5), Style::Dashed),
            series(
                "waypoints",
                vec![(0.0, 0.0), (5.0, 25.0), (9.9, 98.0)],
                Style::Markers,
            ),
        ];
        xy_svg(&path, "Turning circle", "x (L)", "y (L)", &track, false).expect("draw");
        let svg = read_svg(&path);
        for text in [
            "Turning circle",
            "x (L)",
            "y (L)",
            "ship",
            "reference",
            "waypoints",
        ] {
            assert!(svg.contains(text), "missing {text:?}");
        }
        assert_eq!(root_attr(&svg, "width"), FIG_WIDTH.to_string());
        assert_eq!(root_attr(&svg, "height"), XY_HEIGHT.to_string());
    }

    #[test]
    fn title_and_labels_are_escaped() {
        let dir = out_dir("escape");
        let path = dir.join("escape.svg");
        let s = [
            series("a<b", vec![(0.0, 0.0), (1.0, 1.0)], Style::Solid),
            series("c&d", vec![(0.0, 1.0), (1.0, 0.0)], Style::Solid),
        ];
        xy_svg(&path, "ψ & r\u{0}\n", "x", "y", &s, false).expect("draw");
        let svg = read_svg(&path);
        assert!(svg.contains("ψ &amp; r") && svg.contains("a&lt;b") && svg.contains("c&amp;d"));
        assert!(!svg.contains('\u{0}'), "control character in svg");
    }

    #[test]
    fn percentile_writes_titled_svg_with_legend_and_nines_axis() {
        let dir = out_dir("percentile");
        let path = dir.join("latency.svg");
        let quantiles = [0.0, 0.5, 0.9, 0.99, 0.999, 0.9999];
        let curve = |scale: f64| -> Vec<(f64, f64)> {
            quantiles
                .iter()
                .map(|&q| (q, scale * (1.0 + nines(q))))
                .collect()
        };
        let metrics = [("loop period", curve(10.0)), ("jitter", curve(2.0))];
        percentile_svg(&path, "Control loop latency", "latency (µs)", &metrics).expect("draw");
        let svg = read_svg(&path);
        for text in [
            "Control loop latency",
            "latency (µs)",
            "loop period",
            "jitter",
            "percentile",
        ] {
            assert!(svg.contains(text), "missing {text:?}");
        }
        let texts = texts(&svg);
        for tick in ["0%", "90%", "99%", "99.9%", "99.99%"] {
            assert!(texts.contains(&tick), "missing tick {tick:?} in {texts:?}");
        }
        assert!(!texts.contains(&"99.999%"), "axis longer than the data");
    }

    /// `(text, x, y)` of every `<text>` element (its anchor point, px).
    fn placed_texts(svg: &str) -> Vec<(String, i32, i32)> {
        let attr = |l: &str, k: &str| -> i32 {
            let key = format!(" {k}=\"");
            l.find(&key)
                .and_then(|i| l[i + key.len()..].split('"').next())
                .and_then(|v| v.parse::<f64>().ok())
                .map_or(i32::MIN, |v| v as i32)
        };
        let mut lines = svg.lines();
        let mut out = Vec::new();
        while let Some(line) = lines.next() {
            if line.starts_with("<text") {
                let t = lines.next().unwrap_or_default().to_string();
                out.push((t, attr(line, "x"), attr(line, "y")));
            }
        }
        out
    }

    /// Catches a latency axis that is linear again (ticks not at the decades, or not
    /// evenly spaced per decade), tick labels that do not name the values, and a legend
    /// drawn inside the plotting area, over the curves.
    #[test]
    fn percentile_latency_axis_is_logarithmic_and_the_legend_beside_it() {
        let dir = out_dir("logaxis");
        let path = dir.join("latency.svg");
        let quantiles = [0.0, 0.5, 0.9, 0.99, 0.999];
        // 2 µs to 5 ms: three and a half decades.
        let curve = |base: f64| -> Vec<(f64, f64)> {
            quantiles
                .iter()
                .map(|&q| (q, base * 10f64.powf(nines(q))))
                .collect()
        };
        let metrics = [("core", curve(2.0)), ("round trip", curve(5.0))];
        percentile_svg(&path, "L", "latency (µs)", &metrics).expect("draw");
        let svg = read_svg(&path);
        let placed = placed_texts(&svg);
        let y_of = |t: &str| {
            placed
                .iter()
                .find(|p| p.0 == t)
                .map(|p| p.2)
                .unwrap_or_else(|| panic!("no tick {t:?} in {placed:?}"))
        };
        let (y10, y100, y1000) = (y_of("10"), y_of("100"), y_of("1000"));
        assert!(y10 > y100 && y100 > y1000, "values grow upwards");
        assert!(
            ((y10 - y100) - (y100 - y1000)).abs() <= 1,
            "decades unevenly spaced: {y10} {y100} {y1000}"
        );
        assert!(
            !placed.iter().any(|p| p.0 == "2000" || p.0 == "500"),
            "linear ticks: {placed:?}"
        );
        let legend_x = FIG_WIDTH - LEGEND_BAND;
        for label in ["core", "round trip"] {
            let (_, x, _) = placed
                .iter()
                .find(|p| p.0 == label)
                .unwrap_or_else(|| panic!("no legend entry {label:?}"));
            assert!(*x >= legend_x as i32, "{label} at x = {x}, inside the plot");
        }
        // Every curve stays left of the legend band.
        for colour in ["#1F77B4", "#FF7F0E"] {
            for run in polylines(&svg, colour) {
                if run.len() > 2 {
                    assert!(run.iter().all(|p| p.0 < legend_x as i32), "{run:?}");
                }
            }
        }
    }

    /// Catches log tick labels that misname their value and ticks off the 1-2-5 grid.
    #[test]
    fn log_ticks_and_labels() {
        assert_eq!(log_label(0.0), "1");
        assert_eq!(log_label(1.0), "10");
        assert_eq!(log_label(3.0), "1000");
        assert_eq!(log_label(2f64.log10() + 1.0), "20");
        assert_eq!(log_label(-1.0), "0.1");
        assert_eq!(log_label(5f64.log10() - 2.0), "0.05");
        assert_eq!(log_label(7.0), "1e7");
        assert_eq!(LogAxis::ticks(-0.5, 3.5, 10), vec![0.0, 1.0, 2.0, 3.0]);
        let fine: Vec<String> = LogAxis::ticks(0.2, 1.8, 10)
            .iter()
            .map(|&v| log_label(v))
            .collect();
        assert_eq!(fine, ["2", "5", "10", "20", "50"]);
        assert_eq!(LogAxis::ticks(0.0, 20.0, 5).len(), 5);
        assert!(LogAxis::ticks(f64::NAN, 1.0, 5).is_empty());
    }

    #[test]
    fn tick_labels_and_percentile_positions() {
        assert_eq!(percentile_label(0.0), "0%");
        assert_eq!(percentile_label(1.0), "90%");
        assert_eq!(percentile_label(2.0), "99%");
        assert_eq!(percentile_label(5.0), "99.999%");
        assert_eq!(tick_label(&0.5), "0.5");
        assert_eq!(tick_label(&0.0), "0.0");
        assert_eq!(tick_label(&-20.0), "-20.0");
        assert_eq!(tick_label(&1e16), "1e16");
        assert_eq!(tick_label(&9.6e15), "9.6e15");
        assert_eq!(tick_label(&-2.5e-7), "-2.5e-7");
        assert!((nines(0.999) - 3.0).abs() < 1e-9);
        assert_eq!(nines(0.0), 0.0);
    }

    #[test]
    fn constant_series_are_drawn() {
        let dir = out_dir("constant");
        let flat = || vec![series("flat", vec![(1.0, 2.0); 5], Style::Solid)];
        let panel = [Panel {
            y_label: "u",
            series: flat(),
        }];
        panels_svg(&dir.join("p.svg"), "Constant", "t", &panel).expect("panels");
        xy_svg(&dir.join("xy.svg"), "Constant", "x", "y", &flat(), false).expect("xy");
        xy_svg(&dir.join("eq.svg"), "Constant", "x", "y", &flat(), true).expect("xy equal");
        let zero = [("zero", vec![(0.5, 0.0), (0.9, 0.0)])];
        percentile_svg(&dir.join("q.svg"), "Constant", "v", &zero).expect("percentile");
        for name in ["p.svg", "xy.svg", "eq.svg", "q.svg"] {
            assert!(read_svg(&dir.join(name)).contains("Constant"));
        }
        assert_eq!(
            Extent { lo: 2.0, hi: 2.0 }.padded(),
            Extent { lo: 1.9, hi: 2.1 }
        );
        assert_eq!(
            Extent { lo: 0.0, hi: 0.0 }.padded(),
            Extent { lo: -1.0, hi: 1.0 }
        );
    }

    #[test]
    fn non_finite_points_are_skipped() {
        let dir = out_dir("nan");
        let (nan, inf) = (f64::NAN, f64::INFINITY);
        let holes = || {
            vec![
                series(
                    "holes",
                    vec![
                        (0.0, 0.0),
                        (1.0, nan),
                        (2.0, 1.0),
                        (3.0, 2.0),
                        (inf, 0.0),
                        (4.0, 1.0),
                    ],
                    Style::Solid,
                ),
                series(
                    "dashed",
                    vec![(nan, nan), (0.0, 1.0), (4.0, -inf), (4.0, 0.0)],
                    Style::Dashed,
                ),
                series(
                    "all bad",
                    vec![(nan, 1.0), (1.0, f64::NEG_INFINITY)],
                    Style::Markers,
                ),
            ]
        };
        let panels = [
            Panel {
                y_label: "a",
                series: holes(),
            },
            Panel {
                y_label: "empty panel",
                series: vec![series("none", vec![(nan, nan)], Style::Solid)],
            },
        ];
        panels_svg(&dir.join("p.svg"), "Holes", "t", &panels).expect("panels");
        xy_svg(&dir.join("xy.svg"), "Holes", "x", "y", &holes(), true).expect("xy");
        let q = [(
            "q",
            vec![
                (0.5, 1.0),
                (nan, 2.0),
                (0.9, nan),
                (1.0, 3.0),
                (-0.1, 1.0),
                (0.99, 4.0),
            ],
        )];
        percentile_svg(&dir.join("q.svg"), "Holes", "v", &q).expect("percentile");
        let p = read_svg(&dir.join("p.svg"));
        for text in ["Holes", "holes", "dashed", "all bad", "empty panel"] {
            assert!(p.contains(text), "missing {text:?}");
        }
        // The broken solid line is drawn as runs, never joined across a hole.
        let xy = read_svg(&dir.join("xy.svg"));
        let runs = polylines(&xy, "#1F77B4");
        assert!(runs.iter().any(|r| r.len() == 2), "{runs:?}");
        read_svg(&dir.join("q.svg"));
        // Extent ignores the non-finite and the absurdly large.
        let e = Extent::of_points([(nan, 1.0), (1.0, 2.0), (f64::MAX, 0.0), (3.0, -1.0)]);
        assert_eq!(
            e,
            Some((Extent { lo: 1.0, hi: 3.0 }, Extent { lo: -1.0, hi: 2.0 }))
        );
    }

    #[test]
    fn nothing_finite_is_empty_and_writes_no_file() {
        let dir = out_dir("empty");
        let nan = f64::NAN;
        let bad = || {
            vec![series(
                "bad",
                vec![(nan, 1.0), (1.0, f64::INFINITY)],
                Style::Solid,
            )]
        };
        let p = dir.join("p.svg");
        let panel = [Panel {
            y_label: "u",
            series: bad(),
        }];
        assert!(matches!(
            panels_svg(&p, "t", "x", &panel),
            Err(PlotError::Empty(_))
        ));
        assert!(matches!(
            panels_svg(&p, "t", "x", &[]),
            Err(PlotError::Empty(_))
        ));
        let xy = dir.join("xy.svg");
        for equal in [false, true] {
            assert!(matches!(
                xy_svg(&xy, "t", "x", "y", &bad(), equal),
                Err(PlotError::Empty(_))
            ));
            assert!(matches!(
                xy_svg(&xy, "t", "x", "y", &[], equal),
                Err(PlotError::Empty(_))
            ));
        }
        let q = dir.join("q.svg");
        let bad_q = [("bad", vec![(nan, 1.0), (0.5, nan), (1.0, 2.0), (-0.5, 1.0)])];
        assert!(matches!(
            percentile_svg(&q, "t", "y", &bad_q),
            Err(PlotError::Empty(_))
        ));
        assert!(matches!(
            percentile_svg(&q, "t", "y", &[]),
            Err(PlotError::Empty(_))
        ));
        for path in [p, xy, q] {
            assert!(!path.exists(), "{} written", path.display());
        }
        let message = xy_svg(&dir.join("e.svg"), "t", "x", "y", &[], false)
            .map(|()| String::new())
            .unwrap_or_else(|e| e.to_string());
        assert!(message.starts_with("nothing to plot in ") && message.ends_with("e.svg"));
    }

    /// Length in pixels of a data square's sides, from its drawn outline.
    fn square_sides(svg: &str) -> (i32, i32) {
        let lines = polylines(svg, "#1F77B4");
        let square = lines.first().expect("square outline");
        assert_eq!(square.len(), 5, "{square:?}");
        let dx = (square[1].0 - square[0].0).abs();
        let dy = (square[2].1 - square[1].1).abs();
        (dx, dy)
    }

    fn unit_square(side: f64) -> Vec<(f64, f64)> {
        vec![
            (0.0, 0.0),
            (side, 0.0),
            (side, side),
            (0.0, side),
            (0.0, 0.0),
        ]
    }

    #[test]
    fn equal_aspect_fits_height_to_data() {
        let dir = out_dir("equal");
        let path = dir.join("wide.svg");
        // Data 0..20 × 0..10: padded spans 22 × 11, so the 790 px wide plotting area wants
        // 395 px of height, plus 105 px of title, margins and x labels.
        let s = [
            series("square", unit_square(10.0), Style::Solid),
            series("far", vec![(20.0, 0.0), (20.0, 10.0)], Style::Markers),
        ];
        xy_svg(&path, "Equal aspect", "x (L)", "y (L)", &s, true).expect("draw");
        let svg = read_svg(&path);
        assert_eq!(root_attr(&svg, "width"), "900");
        assert_eq!(root_attr(&svg, "height"), "500");
        assert_eq!(root_attr(&svg, "viewBox"), "0 0 900 500");
        let (dx, dy) = square_sides(&svg);
        assert!((dx - dy).abs() <= 1, "square drawn {dx} × {dy} px");
        assert!((dx - 359).abs() <= 1, "{dx}"); // 10 units of 22 over 790 px
    }

    #[test]
    fn equal_aspect_pads_the_narrow_axis_when_height_is_clamped() {
        let dir = out_dir("clamped");
        // Tall: 1 × 10 wants ~7900 px height; clamped, so x is widened.
        let tall = [
            series("square", unit_square(1.0), Style::Solid),
            series("top", vec![(0.0, 10.0)], Style::Markers),
        ];
        let path = dir.join("tall.svg");
        xy_svg(&path, "Tall", "x", "y", &tall, true).expect("tall");
        let svg = read_svg(&path);
        assert_eq!(root_attr(&svg, "height"), XY_MAX_HEIGHT.to_string());
        let (dx, dy) = square_sides(&svg);
        assert!(
            (dx - dy).abs() <= 1 && dx > 50,
            "tall: square drawn {dx} × {dy} px"
        );
        // Flat: 100 × 1 wants ~8 px height; clamped, so y is widened.
        let flat = [
            series("square", unit_square(1.0), Style::Solid),
            series("right", vec![(100.0, 0.0)], Style::Markers),
        ];
        let path = dir.join("flat.svg");
        xy_svg(&path, "Flat", "x", "y", &flat, true).expect("flat");
        let svg = read_svg(&path);
        assert_eq!(root_attr(&svg, "height"), XY_MIN_HEIGHT.to_string());
        let (dx, dy) = square_sides(&svg);
        assert!(
            (dx - dy).abs() <= 1 && dx > 3,
            "flat: square drawn {dx} × {dy} px"
        );
    }

    #[test]
    fn extreme_values_do_not_panic() {
        let dir = out_dir("extreme");
        let cases: Vec<Vec<(f64, f64)>> = vec![
            vec![(-1e300, 1e300), (1e300, -1e300)],
            vec![(1e-300, 1e-300), (2e-300, 3e-300)],
            vec![(f64::MIN_POSITIVE, 5e-324), (0.0, -5e-324)],
            vec![(1e16, 1e16), (1e16 + 2.0, 1e16 + 4.0)],
            vec![(0.0, 0.0), (1e-12, 1e12)],
            vec![(3.0, -7.0)],
            (0..20_000)
                .map(|i| (f64::from(i), f64::from(i % 7)))
                .collect(),
        ];
        for (i, points) in cases.into_iter().enumerate() {
            let s = [
                series("a", points.clone(), Style::Dashed),
                series("b", points, Style::Markers),
            ];
            let panel = [Panel {
                y_label: "y",
                series: s.to_vec(),
            }];
            panels_svg(&dir.join(format!("p{i}.svg")), "X", "t", &panel).expect("panels");
            for equal in [false, true] {
                xy_svg(
                    &dir.join(format!("xy{i}{equal}.svg")),
                    "X",
                    "x",
                    "y",
                    &s,
                    equal,
                )
                .expect("xy");
            }
        }
        let q = [(
            "q",
            vec![(0.0, 1.0), (1.0 - f64::EPSILON, 2.0), (0.5, 1e300)],
        )];
        percentile_svg(&dir.join("q.svg"), "X", "v", &q).expect("percentile");
        let many: Vec<Panel<'_>> = (0..=MAX_PANELS)
            .map(|_| Panel {
                y_label: "y",
                series: vec![series("a", vec![(0.0, 0.0)], Style::Solid)],
            })
            .collect();
        let too_many = panels_svg(&dir.join("many.svg"), "X", "t", &many);
        assert!(matches!(too_many, Err(PlotError::Draw { .. })));
    }

    #[test]
    fn write_failure_is_a_draw_error() {
        let dir = out_dir("unwritable");
        let path = dir.join("no such dir").join("f.svg");
        let s = [series("a", vec![(0.0, 0.0), (1.0, 1.0)], Style::Solid)];
        match xy_svg(&path, "t", "x", "y", &s, false) {
            Err(PlotError::Draw { path: p, message }) => {
                assert!(p.ends_with("f.svg") && !message.is_empty());
            }
            other => panic!("expected a draw error, got {other:?}"),
        }
    }
}
