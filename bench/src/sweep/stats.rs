//! Seeds as a dimension: the spread of a cell (current, direction, start, controller)
//! over its seeds — median, a percentile and the worst.

use super::{kind_name, Row};
use crate::keepers::Kind;

/// The `p`-th percentile (0–100) of `v` by the nearest-rank rule (the smallest value with
/// at least p % of the values at or below it; p = 0 gives the smallest, 100 the
/// largest); NaN for an empty list. NaN values sort last (as the worst).
pub fn percentile(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let rank = ((p / 100.0) * s.len() as f64).ceil() as usize;
    s[rank.clamp(1, s.len()) - 1]
}

/// The median (the 50th percentile by nearest rank: the lower middle of an even list).
pub fn median(v: &[f64]) -> f64 {
    percentile(v, 50.0)
}

/// One cell's spread over its seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// A row of the cell (its case with the first seed).
    pub first: Row,
    /// Seeds in the cell.
    pub seeds: usize,
    /// Seeds that settled with hold RMS < 0.05 L.
    pub held: usize,
    /// Hold RMS (L): median, percentile, worst.
    pub rms: [f64; 3],
    /// Worst hold max excursion (L).
    pub max_worst: f64,
    /// Median E.
    pub e_median: f64,
}

/// Groups rows into cells (same current, direction, start and controller), in the order
/// each cell first appears, and summarises each over its seeds with percentile `p`.
pub fn cells(rows: &[Row], p: f64) -> Vec<Cell> {
    let key = |r: &Row| {
        (
            r.case.current.to_bits(),
            r.case.direction_deg.to_bits(),
            r.case.start[0].to_bits(),
            r.case.start[1].to_bits(),
            r.controller,
        )
    };
    let mut groups: Vec<(_, Vec<&Row>)> = Vec::new();
    for r in rows {
        let k = key(r);
        match groups.iter_mut().find(|(g, _)| *g == k) {
            Some((_, v)) => v.push(r),
            None => groups.push((k, vec![r])),
        }
    }
    groups
        .into_iter()
        .map(|(_, g)| {
            let rms: Vec<f64> = g.iter().map(|r| r.quality.hold_rms_pos_err_l).collect();
            let max: Vec<f64> = g.iter().map(|r| r.quality.hold_max_pos_err_l).collect();
            let e: Vec<f64> = g.iter().map(|r| r.quality.mean_pose_error_e).collect();
            Cell {
                first: *g[0],
                seeds: g.len(),
                held: g
                    .iter()
                    .filter(|r| {
                        r.quality.settling_time.is_some() && r.quality.hold_rms_pos_err_l < 0.05
                    })
                    .count(),
                rms: [median(&rms), percentile(&rms, p), percentile(&rms, 100.0)],
                max_worst: percentile(&max, 100.0),
                e_median: median(&e),
            }
        })
        .collect()
}

/// Markdown: one line per cell and controller (controllers in `controllers`' order).
pub fn markdown(rows: &[Row], controllers: &[Kind], p: f64) -> String {
    let mut out = format!(
        "| current (U0) | from (deg) | start (L) | controller | seeds | held | hold RMS median / p{p} / worst (L) | worst hold max (L) | median E |\n\
         |---|---|---|---|---|---|---|---|---|\n"
    );
    let mut cells = cells(rows, p);
    // Cells appear case by case; keep that, controllers in the given order.
    cells.sort_by_key(|c| {
        controllers
            .iter()
            .position(|&k| k == c.first.controller)
            .unwrap_or(usize::MAX)
    });
    let mut order: Vec<&Cell> = cells.iter().collect();
    let first_index = |c: &Cell| {
        rows.iter()
            .position(|r| {
                r.case.current == c.first.case.current
                    && r.case.direction_deg == c.first.case.direction_deg
                    && r.case.start == c.first.case.start
            })
            .unwrap_or(usize::MAX)
    };
    order.sort_by_key(|c| first_index(c));
    for c in order {
        let k = &c.first.case;
        out += &format!(
            "| {} | {} | ({}, {}) | {} | {} | {} | {:.4} / {:.4} / {:.4} | {:.4} | {:.3} |\n",
            k.current,
            k.direction_deg,
            k.start[0],
            k.start[1],
            kind_name(c.first.controller),
            c.seeds,
            c.held,
            c.rms[0],
            c.rms[1],
            c.rms[2],
            c.max_worst,
            c.e_median
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches an off-by-one in the nearest-rank percentile or a median that averages:
    /// known lists give known members, and an empty list gives NaN rather than a panic.
    #[test]
    fn nearest_rank_percentiles() {
        let v = [5.0, 1.0, 4.0, 2.0, 3.0];
        assert_eq!(median(&v), 3.0);
        assert_eq!(percentile(&v, 100.0), 5.0);
        assert_eq!(percentile(&v, 0.0), 1.0);
        assert_eq!(percentile(&v, 80.0), 4.0);
        assert_eq!(percentile(&v, 81.0), 5.0);
        assert_eq!(median(&[1.0, 2.0]), 1.0);
        assert!(percentile(&[], 50.0).is_nan());
        assert!(percentile(&[1.0, f64::NAN], 100.0).is_nan());
    }
}
