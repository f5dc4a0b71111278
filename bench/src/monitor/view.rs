//! Drawing a [`Snapshot`] (and the trail) into a ratatui frame; no terminal code, so
//! tests draw into ratatui's `TestBackend` and read the frame.
//!
//! Layout: a title line (instance, tick, simulated time, mode, run state); left, the plan
//! view (north up, east right: the scenario's x axis up, y to the right) with the trail,
//! the ship as an arrow along its heading, the target as a cross with its heading line,
//! the scenario's current as an arrow in the top-left corner;
//! right, the ship's figures, the misses by cause (last 10 s and the run), the stage
//! percentiles (last 10 s: p50, p99, max; the run: p99, max; µs), faults and alarms,
//! the monitor's own losses, the logger's live losses and the run's real-time settings.

use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line as TextLine, Span};
use ratatui::widgets::canvas::{Canvas, Line, Points};
use ratatui::widgets::{Block, Borders, Paragraph};
use ratatui::Frame;

use super::model::{CauseCounts, Snapshot};
use crate::analysis::LATENCY_NAMES;

/// Whether the monitor is attached to a run, for the title.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    /// Attached and receiving.
    Attached,
    /// Waiting for a run on the instance.
    Waiting,
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

fn us(v: Option<u64>) -> String {
    v.map_or("-".into(), |x| format!("{:.1}", x as f64 / 1e3))
}

fn causes(c: &CauseCounts) -> [(&'static str, u64); 5] {
    [
        ("core_overrun", c.core_overrun),
        ("preempted", c.preempted),
        ("late_wakeup", c.late_wakeup),
        ("ipc", c.ipc),
        ("controller_absent", c.controller_absent),
    ]
}

/// The title line.
fn title(s: &Snapshot, link: Link) -> String {
    let state = match (link, s.ended) {
        (Link::Waiting, _) => "waiting for a run",
        (Link::Attached, true) => "run ended",
        (Link::Attached, false) => "live",
    };
    format!(
        " bench monitor  instance {}  tick {}  t {} s  mode {}  [{}]  q/Esc quit ",
        s.instance,
        s.tick.map_or("-".into(), |t| t.to_string()),
        opt(s.t_sim_s, 1),
        s.mode.unwrap_or("-"),
        state
    )
}

/// The figures panel as text lines (also the text form of `bench monitor --once`).
pub fn text_lines(s: &Snapshot) -> Vec<String> {
    let mut out = Vec::new();
    out.push(format!(
        "ship: position {} m, heading {}°, distance to target {} m, rudder {}°, thrust {}",
        s.position
            .map_or("-".into(), |p| format!("({:.1}, {:.1})", p[0], p[1])),
        opt(s.heading_deg, 1),
        opt(s.distance_m, 1),
        opt(s.rudder_deg, 1),
        opt(s.thrust, 3)
    ));
    out.push(format!(
        "target: {}",
        s.target
            .map_or("- (no run description yet)".into(), |t| format!(
                "({:.1}, {:.1}) m, heading {}",
                t.x_m,
                t.y_m,
                t.heading_deg
                    .map_or("weathervane".into(), |h| format!("{h:.1}°"))
            ))
    ));
    out.push(format!(
        "current (scenario): {}",
        s.current.map_or("-".into(), |c| format!(
            "{:.2} m/s ({:.3} U0) toward {:.0}°",
            c.speed_mps, c.speed_u0, c.toward_deg
        ))
    ));
    out.push(format!(
        "misses: {} of {} periods ({} skipped, {} unknown)",
        s.deadline_misses, s.periods.scheduled, s.periods.skipped, s.periods.unknown
    ));
    out.push(format!("{:<18} {:>8} {:>8}", "cause", "10 s", "run"));
    for ((name, recent), (_, total)) in causes(&s.misses_last_10s)
        .into_iter()
        .zip(causes(&s.misses_by_cause))
    {
        out.push(format!("{name:<18} {recent:>8} {total:>8}"));
    }
    out.push(format!(
        "{:<17} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "latency (µs)", "p50", "p99", "max", "run p99", "run max"
    ));
    for name in LATENCY_NAMES {
        let (w, t) = (&s.latency_window_ns[name], &s.latency_ns[name]);
        if t.count == 0 {
            continue;
        }
        out.push(format!(
            "{name:<17} {:>8} {:>8} {:>8} {:>8} {:>8}",
            us(w.p50),
            us(w.p99),
            us(w.max),
            us(t.p99),
            us(t.max)
        ));
    }
    let f = &s.faults;
    out.push(format!(
        "alarms: {}",
        if s.alarms.is_empty() {
            "none".to_string()
        } else {
            s.alarms.join(", ")
        }
    ));
    let mut rej: Vec<String> = f
        .rejections
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    if rej.is_empty() {
        rej.push("none".into());
    }
    out.push(format!(
        "faults: invalid {}, degraded {}, stale {}, safe mode {}, safe ticks {}; rejections: {}",
        f.invalid_states,
        f.degraded_states,
        f.stale_states,
        f.safe_mode_states,
        f.safe_ticks,
        rej.join(", ")
    ));
    for e in s.events.iter().rev().take(3) {
        out.push(format!("  tick {} (t {:.1} s): {}", e.tick, e.t_s, e.what));
    }
    out.push(format!(
        "monitor lost: state {}, tick {}; commands missing {}",
        s.monitor.state, s.monitor.tick, s.monitor.command_gaps
    ));
    out.push(match &s.logger {
        Some(l) => format!(
            "logger lost: state {}, command {}, timing {}, tick {} (of {} received); receive errors {}",
            l.lost[0],
            l.lost[1],
            l.lost[2],
            l.lost[3],
            l.received.iter().sum::<u64>(),
            l.receive_errors
        ),
        None => "logger lost: - (no logger publishing)".into(),
    });
    if let Some(rt) = &s.realtime {
        out.push(format!(
            "real time: pinned {}; SCHED_FIFO {}; mlockall {}; busy-poll {}; pre-spin {}",
            rt.pinned.summary(),
            rt.fifo.summary(),
            rt.mlock.summary(),
            rt.busy_poll.summary(),
            rt.pre_spin.summary()
        ));
    }
    out
}

/// Bounds of the plan view: the trail, the ship and the target with a margin, square
/// in metres (east range, north range).
fn bounds(s: &Snapshot, trail: &[[f64; 2]]) -> ([f64; 2], [f64; 2]) {
    let mut pts: Vec<[f64; 2]> = trail.to_vec();
    pts.extend(s.position);
    pts.extend(s.target.map(|t| [t.x_m, t.y_m]));
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in &pts {
        xmin = xmin.min(p[0]);
        xmax = xmax.max(p[0]);
        ymin = ymin.min(p[1]);
        ymax = ymax.max(p[1]);
    }
    if pts.is_empty() {
        return ([-100.0, 100.0], [-100.0, 100.0]);
    }
    let half = ((xmax - xmin).max(ymax - ymin) / 2.0 + s.ship_length_m * 0.5).max(10.0);
    let (cx, cy) = ((xmin + xmax) / 2.0, (ymin + ymax) / 2.0);
    // East (y) is horizontal, north (x) vertical.
    ([cy - half, cy + half], [cx - half, cx + half])
}

/// An arrow from `from` (east, north) of length `len` along bearing `a` (rad, 0 =
/// north, clockwise), with its head.
fn arrow(
    ctx: &mut ratatui::widgets::canvas::Context<'_>,
    from: (f64, f64),
    a: f64,
    len: f64,
    color: Color,
) {
    let (e, n) = from;
    let tip = (e + len * a.sin(), n + len * a.cos());
    ctx.draw(&Line {
        x1: e,
        y1: n,
        x2: tip.0,
        y2: tip.1,
        color,
    });
    for side in [-1.0, 1.0] {
        let b = a + side * 2.6;
        ctx.draw(&Line {
            x1: tip.0,
            y1: tip.1,
            x2: tip.0 + len * 0.27 * b.sin(),
            y2: tip.1 + len * 0.27 * b.cos(),
            color,
        });
    }
}

fn plan_view(f: &mut Frame, area: Rect, s: &Snapshot, trail: &[[f64; 2]]) {
    let (east, north) = bounds(s, trail);
    let scale = (east[1] - east[0]) / 10.0;
    let coords: Vec<(f64, f64)> = trail.iter().map(|p| (p[1], p[0])).collect();
    let canvas = Canvas::default()
        .block(Block::default().borders(Borders::ALL).title(format!(
            " plan view (north up, {:.0} m across) ",
            east[1] - east[0]
        )))
        .x_bounds(east)
        .y_bounds(north)
        .paint(move |ctx| {
            ctx.draw(&Points {
                coords: &coords,
                color: Color::DarkGray,
            });
            if let Some(t) = s.target {
                let d = scale * 0.3;
                for (dx, dy) in [(d, d), (d, -d)] {
                    ctx.draw(&Line {
                        x1: t.y_m - dx,
                        y1: t.x_m - dy,
                        x2: t.y_m + dx,
                        y2: t.x_m + dy,
                        color: Color::Green,
                    });
                }
                if let Some(h) = t.heading_deg {
                    let h = h.to_radians();
                    ctx.draw(&Line {
                        x1: t.y_m,
                        y1: t.x_m,
                        x2: t.y_m + scale * h.sin(),
                        y2: t.x_m + scale * h.cos(),
                        color: Color::Green,
                    });
                }
                ctx.print(t.y_m + scale * 0.4, t.x_m - scale * 0.4, "target");
            }
            if let Some(c) = s.current.filter(|c| c.speed_u0 > 0.0) {
                // A fixed-length arrow in the top-left corner, along the flow.
                let a = c.toward_deg.to_radians();
                let (e0, n0) = (east[0] + scale * 1.5, north[1] - scale * 1.5);
                arrow(ctx, (e0, n0), a, scale, Color::Cyan);
                ctx.print(e0 - scale * 1.2, n0 - scale * 1.4, "current");
            }
            if let (Some(p), Some(h)) = (s.position, s.heading_deg) {
                let h = h.to_radians();
                let (e, n) = (p[1], p[0]);
                let back = (e - scale * 0.5 * h.sin(), n - scale * 0.5 * h.cos());
                arrow(ctx, back, h, scale * 1.5, Color::Yellow);
                ctx.print(e + scale * 0.4, n + scale * 0.4, "ship");
            }
        });
    f.render_widget(canvas, area);
}

/// Draws the whole monitor screen.
pub fn draw(f: &mut Frame, s: &Snapshot, trail: &[[f64; 2]], link: Link) {
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Length(1), Constraint::Min(5)])
        .split(f.area());
    f.render_widget(
        Paragraph::new(title(s, link)).style(
            Style::default()
                .add_modifier(Modifier::REVERSED)
                .add_modifier(Modifier::BOLD),
        ),
        rows[0],
    );
    let cols = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Percentage(42), Constraint::Percentage(58)])
        .split(rows[1]);
    plan_view(f, cols[0], s, trail);
    let lines: Vec<TextLine> = text_lines(s)
        .into_iter()
        .map(|l| {
            let style = if l.starts_with("alarms:") && !l.ends_with("none") {
                Style::default().fg(Color::Red)
            } else {
                Style::default()
            };
            TextLine::from(Span::styled(l, style))
        })
        .collect();
    f.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(" run ")),
        cols[1],
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::monitor::Model;
    use ratatui::backend::TestBackend;
    use ratatui::Terminal;

    /// The screen's text, one string per row.
    fn screen(m: &Model, link: Link, w: u16, h: u16) -> Vec<String> {
        let mut t = Terminal::new(TestBackend::new(w, h)).expect("test terminal");
        let trail: Vec<[f64; 2]> = m.trail().collect();
        let snap = m.snapshot();
        t.draw(|f| draw(f, &snap, &trail, link)).expect("draw");
        let buf = t.backend().buffer().clone();
        (0..h)
            .map(|y| (0..w).map(|x| buf[(x, y)].symbol().to_string()).collect())
            .collect()
    }

    /// The plan view's columns (the left 42 %) of the rows below the title.
    fn plan_part(rows: &[String], width: usize) -> String {
        let w = width * 42 / 100;
        rows.iter()
            .skip(1)
            .map(|r| r.chars().take(w).collect::<String>())
            .collect::<Vec<_>>()
            .join("\n")
    }

    fn recorded() -> Model {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("src/monitor/testdata/run-400hz.dplog");
        let log = crate::recorder::read_log(&path).expect("fixture");
        let mut m = Model::new("fixture");
        for d in &log.descriptions {
            m.describe(d);
        }
        for s in &log.states {
            m.state(s);
        }
        for c in &log.commands {
            m.command(c);
        }
        for t in &log.timings {
            m.timing(t);
        }
        for t in &log.ticks {
            m.tick(t);
        }
        m.flush();
        m
    }

    /// Catches a frame that leaves out what the monitor must show: the instance and
    /// mode in the title, the ship and target in the plan view, every miss cause with
    /// the run's counts, the stage percentiles, the alarms line.
    #[test]
    fn the_frame_shows_ship_target_misses_and_percentiles() {
        let m = recorded();
        let s = m.snapshot();
        let rows = screen(&m, Link::Attached, 160, 45);
        let all = rows.join("\n");
        assert!(rows[0].contains("instance fixture"), "{}", rows[0]);
        assert!(
            rows[0].contains(&format!("mode {}", s.mode.unwrap_or("?"))),
            "{}",
            rows[0]
        );
        assert!(rows[0].contains("run ended"), "{}", rows[0]);
        let plan = plan_part(&rows, 160);
        assert!(plan.contains("ship"), "{plan}");
        assert!(plan.contains("target"), "{plan}");
        let late = rows
            .iter()
            .find(|r| r.contains("late_wakeup"))
            .expect("late_wakeup row");
        let total = s.misses_by_cause.late_wakeup;
        assert!(total > 0);
        assert!(
            late.split_whitespace().any(|w| w == total.to_string()),
            "{late}"
        );
        let core = rows
            .iter()
            .find(|r| r.contains("core ") && r.contains('.'))
            .expect("core row");
        let p99 = format!("{:.1}", s.latency_ns["core"].p99.unwrap_or(0) as f64 / 1e3);
        assert!(core.contains(&p99), "{core} lacks {p99}");
        assert!(all.contains("alarms: none"), "{all}");
    }

    /// Catches a ship drawn in the wrong place: with the ship alone (no target), its
    /// label is in the plan view's left half, whose centre is the ship.
    #[test]
    fn the_ship_is_drawn_in_the_plan_view() {
        let mut m = Model::new("ship");
        m.state(&shared::StateSample {
            seq: 1,
            x: 50.0,
            y: -20.0,
            flags: shared::sample::state_flags::VALID,
            ..Default::default()
        });
        let rows = screen(&m, Link::Waiting, 120, 30);
        assert!(rows[0].contains("waiting for a run"), "{}", rows[0]);
        let plan = plan_part(&rows, 120);
        assert!(plan.contains("ship"), "{plan}");
        assert!(!plan.contains("target"), "{plan}");
    }

    /// Catches a plan view without the current's arrow, or a figures panel without the
    /// current or the logger's live losses: the recorded run's scenario has a current
    /// (1 U0 toward 180°), and a logger status with losses is shown per topic.
    #[test]
    fn the_current_and_the_logger_losses_are_shown() {
        let mut m = recorded();
        m.logger_status(&shared::logstatus::LoggerStatus {
            pid: 1,
            received: [400, 399, 399, 398],
            lost: [3, 0, 1, 2],
            ..Default::default()
        });
        let rows = screen(&m, Link::Attached, 160, 45);
        let plan = plan_part(&rows, 160);
        assert!(plan.contains("current"), "{plan}");
        let all = rows.join("\n");
        assert!(all.contains("toward 180°"), "{all}");
        assert!(
            all.contains("logger lost: state 3, command 0, timing 1, tick 2 (of 1596 received)"),
            "{all}"
        );
        let mut calm = Model::new("calm");
        calm.state(&shared::StateSample {
            seq: 1,
            flags: shared::sample::state_flags::VALID,
            ..Default::default()
        });
        let rows = screen(&calm, Link::Attached, 160, 45);
        assert!(
            !plan_part(&rows, 160).contains("current"),
            "no scenario, no arrow"
        );
        assert!(rows.join("\n").contains("no logger publishing"));
    }
}
