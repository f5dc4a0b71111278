//! HdrHistogram's percentile distribution text (`.hgrm`), as `outputPercentileDistribution`
//! writes it, so HdrHistogram's plotters read it.

use std::fmt::Write as _;

use hdrhistogram::Histogram;

/// Sub-bucket count of a histogram with `sigfig` digits (HdrHistogram's rule).
fn sub_bucket_count(sigfig: u8) -> u64 {
    (2 * 10u64.pow(u32::from(sigfig))).next_power_of_two()
}

/// HdrHistogram's percentile distribution text (`outputPercentileDistribution`, 5 ticks
/// per half distance), values divided by `scale` (1000: ns → µs).
pub fn hgrm_text(h: &Histogram<u64>, scale: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>12} {:>14} {:>10} {:>14}\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    if !h.is_empty() {
        let mut total = 0u64;
        for v in h.iter_quantiles(5) {
            total += v.count_since_last_iteration();
            let q = v.quantile_iterated_to();
            let value = v.value_iterated_to() as f64 / scale;
            if q < 1.0 {
                let _ = writeln!(
                    s,
                    "{value:12.3} {q:2.12} {total:10} {:14.2}",
                    1.0 / (1.0 - q)
                );
            } else {
                let _ = writeln!(s, "{value:12.3} {q:2.12} {total:10}");
            }
        }
    }
    let (mean, sd, max) = if h.is_empty() {
        (0.0, 0.0, 0.0)
    } else {
        (h.mean() / scale, h.stdev() / scale, h.max() as f64 / scale)
    };
    let _ = writeln!(s, "#[Mean    = {mean:12.3}, StdDeviation   = {sd:12.3}]");
    let _ = writeln!(
        s,
        "#[Max     = {max:12.3}, Total count    = {:12}]",
        h.len()
    );
    let _ = writeln!(
        s,
        "#[Buckets = {:12}, SubBuckets     = {:12}]",
        h.buckets(),
        sub_bucket_count(h.sigfig())
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::latency::new_hist;

    /// Catches a percentile file HdrHistogram's tools would not read: the header, row
    /// layout, last row and footer of `outputPercentileDistribution`.
    #[test]
    fn hgrm_has_hdrhistogram_lines() {
        let mut h = new_hist();
        for v in 1..=1000u64 {
            h.saturating_record(v * 1000); // 1..1000 µs
        }
        let t = hgrm_text(&h, 1000.0);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(
            lines[0],
            "       Value     Percentile TotalCount 1/(1-Percentile)"
        );
        assert_eq!(lines[1], "");
        // First row: smallest value, quantile 0, count 1.
        let first: Vec<&str> = lines[2].split_whitespace().collect();
        assert_eq!(first, ["1.000", "0.000000000000", "1", "1.00"]);
        assert_eq!(lines[2].len(), 12 + 1 + 14 + 1 + 10 + 1 + 14);
        // Last data row: quantile 1, the whole count, no 1/(1-q) column.
        let last = lines.iter().rev().find(|l| !l.starts_with('#')).unwrap();
        let f: Vec<&str> = last.split_whitespace().collect();
        assert_eq!(f.len(), 3, "{last}");
        assert_eq!(f[1], "1.000000000000");
        assert_eq!(f[2], "1000");
        let n = lines.len();
        assert!(lines[n - 3].starts_with("#[Mean    = "), "{}", lines[n - 3]);
        assert!(lines[n - 3].contains(", StdDeviation   = "));
        assert!(lines[n - 2].starts_with("#[Max     = "));
        assert!(
            lines[n - 2].ends_with("Total count    =         1000]"),
            "{}",
            lines[n - 2]
        );
        assert!(lines[n - 1].starts_with("#[Buckets = "));
        assert!(
            lines[n - 1].ends_with("SubBuckets     =         2048]"),
            "{}",
            lines[n - 1]
        );
        let mean: f64 = lines[n - 3][12..24].trim().parse().unwrap();
        assert!((mean - 500.5).abs() < 1.0, "{mean}");
        // Empty histogram: header and footer only.
        let e = hgrm_text(&new_hist(), 1000.0);
        assert_eq!(e.lines().count(), 5);
    }
}
