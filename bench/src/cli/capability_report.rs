//! What `bench capability` and `bench capability merge` print and write from a
//! capability analysis's bisections: the table or JSON, the CSV and the polar plot.

use clap::Args;
use std::path::PathBuf;

use super::shard_args::write;
use super::CliError;
use crate::capability::{self, Entry, Spec};

/// The outputs of `bench capability` and of its merge.
#[derive(Debug, Clone, Args)]
pub struct OutputArgs {
    /// Print the result as JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Write the CSV table here.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Write the polar capability plot here (SVG, one curve per controller).
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
}

/// Writes the outputs of `entries` (in item order; a shard's may be a subset) and prints
/// the table (or the JSON), then `tail`.
pub fn report(
    spec: &Spec,
    entries: &[Entry],
    out: &OutputArgs,
    tail: &str,
) -> Result<(), CliError> {
    if let Some(p) = &out.csv {
        write(p, &capability::csv(entries))?;
    }
    let result = capability::by_controller(spec, entries);
    if let Some(p) = &out.svg {
        let labels: Vec<String> = result
            .iter()
            .map(|(k, _)| crate::sweep::kind_name(*k).to_string())
            .collect();
        let curves: Vec<crate::plot::PolarCurve<'_>> = result
            .iter()
            .zip(&labels)
            .map(|((_, pts), l)| crate::plot::PolarCurve {
                label: l,
                points: pts
                    .iter()
                    .map(|p| (p.direction_deg, p.max_current.unwrap_or(0.0)))
                    .collect(),
            })
            .collect();
        let title = format!(
            "Mariner current capability: hold RMS ≤ {} L, excursion ≤ {} L, {} seeds",
            spec.footprint.max_rms_l,
            spec.footprint.max_excursion_l,
            spec.seeds.len()
        ) + &spec.load.map_or(String::new(), |l| {
            format!(
                ", steady load {} from {}° off the current",
                l.force, l.offset_deg
            )
        });
        crate::plot::polar_svg(
            p,
            &title,
            "largest current held (U0), from direction off the target heading",
            spec.range[1],
            &curves,
        )
        .map_err(|e| CliError::Failed(e.to_string()))?;
    }
    if out.json {
        println!("{}", capability::json(spec, entries));
        eprintln!("{tail}");
        return Ok(());
    }
    let mut md = String::from("| direction (deg) |");
    let mut rule = String::from("|---|");
    for (k, _) in &result {
        md += &format!(" {} max current (U0) |", crate::sweep::kind_name(*k));
        rule += "---|";
    }
    md += "\n";
    md += &rule;
    md += "\n";
    for d in &spec.directions_deg {
        md += &format!("| {d} |");
        for (_, pts) in &result {
            md += &match pts.iter().find(|p| p.direction_deg == *d) {
                None => " – |".to_string(),
                Some(p) => match (p.max_current, p.limit) {
                    (None, _) => format!(" < {} |", spec.range[0]),
                    (Some(m), capability::Limit::AboveRange) => format!(" ≥ {m} |"),
                    (Some(m), _) => format!(" {m:.3} |"),
                },
            };
        }
        md += "\n";
    }
    md += &format!("\n{tail}\n");
    print!("{md}");
    Ok(())
}
