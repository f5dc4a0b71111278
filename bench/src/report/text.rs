//! The text summary `bench report` and `bench run` print: what was run, the deadline and
//! how every scheduled period went, misses by cause, latencies, station keeping, the
//! log's health, and the files written (once).

use std::fmt::Write as _;

use super::{Report, LATENCY_NAMES};
use crate::analysis::{Deadline, Miss};

fn us(v: Option<u64>) -> String {
    v.map_or("-".to_string(), |v| format!("{:.1}", v as f64 / 1000.0))
}

fn ms(ns: u64) -> String {
    format!("{:.3} ms", ns as f64 / 1e6)
}

/// The deadline's definition in words, as the header line and `run.deadline` say it.
pub fn deadline_words(d: &Deadline) -> String {
    if d.timed {
        format!(
            "due + {:.2}·P = {} after each tick's due time",
            d.fraction,
            ms(d.offset_ns)
        )
    } else {
        "lock-step: no schedule; each tick waits for its command up to the startup timeout"
            .to_string()
    }
}

fn miss_label(m: &Miss) -> String {
    let mut s = match (m.seq, m.count) {
        (Some(_), _) => format!("{}:{}", m.period, m.cause.name()),
        (None, 1) => format!("{}:skipped→{}", m.period, m.cause.name()),
        (None, n) => format!(
            "{}–{}:skipped→{}",
            m.period,
            m.period + n - 1,
            m.cause.name()
        ),
    };
    let flags: Vec<&str> = m.flags.iter().map(|f| f.name()).collect();
    if !flags.is_empty() {
        let _ = write!(s, "[+{}]", flags.join("+"));
    }
    s
}

/// The report as the text [`print_report`] prints.
pub fn render(r: &Report) -> String {
    let mut s = String::new();
    let run = &r.run;
    let _ = writeln!(
        s,
        "DP run report: {} (scenario {}, controller {}, mode {}, period {})",
        r.dir.display(),
        if run.scenario.is_empty() {
            "?"
        } else {
            &run.scenario
        },
        if run.controller.is_empty() {
            "?"
        } else {
            &run.controller
        },
        if run.mode.is_empty() { "?" } else { &run.mode },
        ms(run.period_ns),
    );
    let _ = writeln!(
        s,
        "deadline: {}; a period is in time iff the plant received its command by then",
        run.deadline
    );
    let _ = writeln!(
        s,
        "periods: {} scheduled: {} in time, {} missed ({} ticks late, {} skipped), {} unknown (tick lost by the logger or bad); {} ticks logged of {} planned",
        r.periods_scheduled,
        r.periods_in_time,
        r.deadline_misses,
        r.missed_ticks,
        r.skipped_periods,
        r.unknown_periods,
        r.steps,
        run.steps_planned
    );
    let c = &r.misses_by_cause;
    let known = r.periods_scheduled.saturating_sub(r.unknown_periods);
    let pct = if known > 0 {
        100.0 * r.deadline_misses as f64 / known as f64
    } else {
        0.0
    };
    let _ = writeln!(
        s,
        "deadline misses: {} ({pct:.2}% of known periods): core overrun {}, preempted {}, late wake-up (scheduling) {}, ipc (transport) {}, controller absent {}; longest run {}; late commands dropped {}",
        r.deadline_misses, c.core_overrun, c.preempted, c.late_wakeup, c.ipc, c.controller_absent,
        r.longest_miss_run, r.late_commands_dropped
    );
    if r.deadline_misses > 0 {
        let f = serde_json::to_value(r.miss_flags).unwrap_or_default();
        let flags: Vec<String> = f
            .as_object()
            .map(|o| {
                o.iter()
                    .filter(|(_, v)| v.as_u64().unwrap_or(0) > 0)
                    .map(|(k, v)| format!("{k} {v}"))
                    .collect()
            })
            .unwrap_or_default();
        let b = &r.budgets_ns;
        let _ = writeln!(
            s,
            "  also over their share: {}; budgets: plant wake {}, state {}, core {}, command {}, plant wait {} µs",
            if flags.is_empty() { "none".to_string() } else { flags.join(", ") },
            us(Some(b.plant_wake)),
            us(Some(b.state_delivery)),
            us(Some(b.core)),
            us(Some(b.command_delivery)),
            us(Some(b.plant_wait)),
        );
        let first: Vec<String> = r.misses.iter().take(8).map(miss_label).collect();
        let more = if r.misses.len() > 8 { " …" } else { "" };
        let _ = writeln!(s, "  missed periods: {}{more}", first.join(", "));
    }
    let _ = writeln!(
        s,
        "\n{:<18} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "latency (µs)", "p50", "p90", "p99", "p99.9", "max", "mean", "count"
    );
    for name in LATENCY_NAMES {
        if let Some(l) = r.latency_ns.get(name) {
            let _ = writeln!(
                s,
                "{:<18} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
                name,
                us(l.p50),
                us(l.p90),
                us(l.p99),
                us(l.p999),
                us(l.max),
                l.mean.map_or("-".into(), |m| format!("{:.1}", m / 1000.0)),
                l.count
            );
        }
    }
    if let Some(l) = &r.nmea_link_ns {
        let _ = writeln!(
            s,
            "NMEA link (one way, vessel send → bridge parse, µs): p50 {} p90 {} p99 {} p99.9 {} max {} (n = {})",
            us(l.p50),
            us(l.p90),
            us(l.p99),
            us(l.p999),
            us(l.max),
            l.count
        );
    }
    match &r.control {
        Some(q) => {
            let _ = writeln!(
                s,
                "\nstation keeping ({}): final error {:.4} L, {:.2}°; settled {}; hold (last third) RMS {:.4} L, max {:.4} L, max heading {:.2}°; E = {:.4}; max |rudder| {:.1}°, {} reversals",
                r.control_source,
                q.final_pos_err_l,
                q.final_heading_err_deg,
                q.settling_time.map_or("never".to_string(), |t| format!("at t = {t:.2} L/U0")),
                q.hold_rms_pos_err_l,
                q.hold_max_pos_err_l,
                q.hold_max_heading_err_deg,
                q.mean_pose_error_e,
                q.max_abs_rudder_deg,
                q.rudder_reversals
            );
        }
        None => {
            let _ = writeln!(s, "\nstation keeping: no figures (no scenario in the log)");
        }
    }
    if let Some(q) = &r.control_measured {
        let _ = writeln!(
            s,
            "  as the controller saw it (bridge states): hold RMS {:.4} L, max {:.4} L; E = {:.4}",
            q.hold_rms_pos_err_l, q.hold_max_pos_err_l, q.mean_pose_error_e
        );
    }
    let l = &r.log;
    let lost = &l.logger_lost;
    let _ = writeln!(
        s,
        "log: {} records, {}; lost by the logger: state {}, command {}, timing {}, tick {}; states unanswered by the controller {}; bad records {}",
        l.records,
        if l.truncated { "TRUNCATED" } else { "complete" },
        lost.state,
        lost.command,
        lost.timing,
        lost.tick,
        l.unanswered,
        l.bad_records
    );
    if l.timings_cut > 0 {
        let _ = writeln!(
            s,
            "  timing records never published (the controller ended between a command and its timing): {}",
            l.timings_cut
        );
    }
    let rt = &r.realtime;
    let _ = writeln!(
        s,
        "real time: pinned {}; SCHED_FIFO {}; mlockall {}; busy-poll {}; pre-spin {}",
        rt.pinned.summary(),
        rt.fifo.summary(),
        rt.mlock.summary(),
        rt.busy_poll.summary(),
        rt.pre_spin.summary()
    );
    render_faults(&mut s, r);
    for w in &r.warnings {
        let _ = writeln!(s, "warning: {w}");
    }
    if r.files.is_empty() {
        let _ = writeln!(s, "files: none written");
    } else {
        let _ = writeln!(s, "files in {}: {}", r.dir.display(), r.files.join(", "));
    }
    s
}

fn ticks(v: Option<u64>) -> String {
    v.map_or("-".to_string(), |v| v.to_string())
}

/// The faults section: one line per fault, or "none".
fn render_faults(s: &mut String, r: &Report) {
    if let Some(w) = &r.startup {
        let _ = writeln!(
            s,
            "start-up: {} states without a valid fix held on until tick {} ({:.3} s; not a fault)",
            w.states_not_valid, w.first_accepted_tick, w.t_s
        );
    }
    if let Some(st) = &r.stopped {
        let _ = writeln!(
            s,
            "stopped by the operator after tick {} ({:.3} s; not a fault)",
            st.tick, st.t_s
        );
    }
    render_alarms(s, r);
    if r.faults.is_empty() {
        let _ = writeln!(s, "faults: none");
        return;
    }
    let _ = writeln!(s, "faults: {}", r.faults.len());
    for f in &r.faults {
        let _ = write!(
            s,
            "  {} at tick {} (t = {:.3} s): detected after {} ticks, recovered after {} ticks",
            f.kind.name(),
            f.tick,
            f.t_s,
            ticks(f.detected_after_ticks),
            ticks(f.recovered_after_ticks)
        );
        if let Some(x) = f.max_excursion_l {
            let _ = write!(
                s,
                ", largest distance from station {x:.4} L (from {:.4} L at the fault",
                f.start_error_l.unwrap_or(f64::NAN)
            );
        }
        if let Some(x) = f.end_error_l {
            let _ = write!(s, ", {x:.4} L at the end)");
        }
        if let Some(d) = f.duration_s {
            let _ = write!(s, ", {d:.3} s without progress");
        }
        let _ = writeln!(s, "\n    {}", f.detail);
    }
}

/// The alarms section: one line per alarm with its time, or "none".
fn render_alarms(s: &mut String, r: &Report) {
    if r.alarms.is_empty() {
        let _ = writeln!(s, "alarms: none");
        return;
    }
    let _ = writeln!(s, "alarms: {}", r.alarms.len());
    for a in &r.alarms {
        let _ = writeln!(
            s,
            "  {:<17} t = {:8.3} s, tick {}, {}",
            a.alarm,
            a.t_s,
            a.tick,
            match a.cleared_tick {
                Some(c) => format!("cleared at tick {c}"),
                None => "active at the end".to_string(),
            }
        );
    }
}

/// Prints the report to stdout.
pub fn print_report(r: &Report) {
    // A console that cannot be written (a full disk) loses the text, never the run:
    // report.json is written already.
    shared::console::write(
        shared::console::Stream::Out,
        format_args!("{}", render(r)),
        false,
    );
}
