//! `plant maneuver turn|zigzag`: the standard trials, as a table or JSON.

use clap::{Args, Subcommand};
use std::path::PathBuf;

use super::{CliError, VesselArgs};
use crate::integrator::Integration;
use crate::manoeuvre::{self, Side, TrialConfig, TrialError};
use crate::model::Mariner;
use shared::config::{check_range, DEFAULT_DT_ND};

/// Which trial.
#[derive(Debug, Subcommand)]
pub enum Maneuver {
    /// Turning circle: advance, transfer, tactical and steady diameters, speed loss.
    Turn(TurnArgs),
    /// Zigzag: overshoot angles and time of the first rudder reversal.
    Zigzag(ZigzagArgs),
}

/// Options common to the trials.
#[derive(Debug, Args)]
pub struct CommonArgs {
    #[command(flatten)]
    vessel: VesselArgs,
    /// Rudder rate (deg/s); the vessel's maximum if omitted.
    #[arg(long, value_name = "DEG_PER_S", allow_negative_numbers = true)]
    rudder_rate: Option<f64>,
    /// Step (non-dimensional time, units of L/U0).
    #[arg(long, default_value_t = DEFAULT_DT_ND, allow_negative_numbers = true)]
    dt: f64,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Also write the time history as CSV.
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
}

/// `plant maneuver turn`.
#[derive(Debug, Args)]
pub struct TurnArgs {
    /// Rudder angle (deg).
    #[arg(long, allow_negative_numbers = true)]
    rudder: f64,
    /// Side to turn to.
    #[arg(long, value_enum, default_value_t = Side::Starboard)]
    side: Side,
    #[command(flatten)]
    common: CommonArgs,
}

/// `plant maneuver zigzag`.
#[derive(Debug, Args)]
pub struct ZigzagArgs {
    /// Rudder angle (deg).
    #[arg(long, allow_negative_numbers = true)]
    rudder: f64,
    /// Heading change that triggers each reversal (deg).
    #[arg(long, allow_negative_numbers = true)]
    heading: f64,
    /// Number of overshoot angles to measure.
    #[arg(long, default_value_t = 4)]
    overshoots: usize,
    #[command(flatten)]
    common: CommonArgs,
}

fn setup(c: &CommonArgs) -> Result<(Mariner, TrialConfig), CliError> {
    let vessel = c.vessel.load()?;
    let model = Mariner::from_config(&vessel)?;
    let max_rate = vessel.limits.max_rudder_rate_deg_s;
    let rate = c.rudder_rate.unwrap_or(max_rate);
    check_range("--rudder-rate (deg/s)", rate, 0.0, max_rate, true)?;
    check_range("--dt (L/U0)", c.dt, 0.0, 1.0, true)?;
    let units = vessel.units();
    let cfg = TrialConfig {
        dt_s: units.time_to_si(c.dt),
        rudder_rate: rate.to_radians(),
        max_rudder: vessel.limits.max_rudder_deg.to_radians(),
        approach_s: 0.5 * units.time_scale_s(),
        integration: Integration::default(),
    };
    Ok((model, cfg))
}

fn trial_error(e: TrialError) -> CliError {
    match e {
        TrialError::Config(c) => c.into(),
        other => CliError::Failed(other.to_string()),
    }
}

fn write_csv(path: &Option<PathBuf>, h: &[manoeuvre::Record]) -> Result<(), CliError> {
    if let Some(p) = path {
        manoeuvre::write_csv(p, h)
            .map_err(|e| CliError::Failed(format!("cannot write {}: {e}", p.display())))?;
    }
    Ok(())
}

/// Runs a trial subcommand.
pub fn run(m: Maneuver) -> Result<(), CliError> {
    match m {
        Maneuver::Turn(a) => {
            let (model, cfg) = setup(&a.common)?;
            let t =
                manoeuvre::turning_circle(&model, cfg, a.rudder, a.side).map_err(trial_error)?;
            write_csv(&a.common.csv, &t.history)?;
            if a.common.json {
                let j = serde_json::json!({
                    "rudder_deg": a.rudder,
                    "side": a.side,
                    "advance_90_L": t.advance_90_l,
                    "transfer_90_L": t.transfer_90_l,
                    "tactical_diameter_L": t.tactical_diameter_l,
                    "steady_diameter_L": t.steady_diameter_l,
                    "steady_speed_ratio": t.steady_speed_ratio,
                    "time_to_90_s": t.time_to_90_s,
                });
                println!("{j}");
            } else {
                println!("turning circle, rudder {} deg to {:?}", a.rudder, a.side);
                println!("  advance at 90 deg      {:7.3} L", t.advance_90_l);
                println!("  transfer at 90 deg     {:7.3} L", t.transfer_90_l);
                println!("  tactical diameter      {:7.3} L", t.tactical_diameter_l);
                println!("  steady diameter        {:7.3} L", t.steady_diameter_l);
                println!("  steady speed           {:7.3} U0", t.steady_speed_ratio);
                println!("  time to 90 deg         {:7.1} s", t.time_to_90_s);
            }
        }
        Maneuver::Zigzag(a) => {
            let (model, cfg) = setup(&a.common)?;
            check_range("--overshoots", a.overshoots as f64, 1.0, 50.0, false)?;
            let z = manoeuvre::zigzag(&model, cfg, a.rudder, a.heading, a.overshoots)
                .map_err(trial_error)?;
            write_csv(&a.common.csv, &z.history)?;
            if a.common.json {
                let j = serde_json::json!({
                    "rudder_deg": a.rudder,
                    "heading_deg": a.heading,
                    "overshoots_deg": z.overshoots_deg,
                    "first_reversal_s": z.first_reversal_s,
                    "reversals_s": z.reversals_s,
                });
                println!("{j}");
            } else {
                println!("zigzag {}/{}", a.rudder, a.heading);
                for (i, o) in z.overshoots_deg.iter().enumerate() {
                    println!("  overshoot {}            {:6.2} deg", i + 1, o);
                }
                println!("  first reversal         {:6.1} s", z.first_reversal_s);
            }
        }
    }
    Ok(())
}
