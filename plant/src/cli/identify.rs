//! `plant identify`: prints the vessel's one-step input sensitivities as the vessel
//! file's `[sensitivity]` table (the output decomposition's known linear part).

use clap::Args;

use super::{CliError, VesselArgs};
use crate::identify;
use crate::model::Mariner;
use shared::config::{check_range, DEFAULT_DT_ND};

/// `plant identify`.
#[derive(Debug, Args)]
pub struct IdentifyArgs {
    #[command(flatten)]
    vessel: VesselArgs,
    /// Step (non-dimensional time) the sensitivities are measured over; must equal the
    /// controller's step.
    #[arg(long, default_value_t = DEFAULT_DT_ND, allow_negative_numbers = true)]
    dt: f64,
    /// Print the whole vessel file with the table filled in, not only the table.
    #[arg(long)]
    full: bool,
}

/// Runs `plant identify`.
pub fn run(a: IdentifyArgs) -> Result<(), CliError> {
    let vessel = a.vessel.load()?;
    check_range("--dt (L/U0)", a.dt, 0.0, 1.0, true)?;
    let model = Mariner::from_config(&vessel)?;
    let s = identify::measure(&model, a.dt).map_err(|e| CliError::Failed(e.to_string()))?;
    if a.full {
        print!("{}", identify::with_sensitivity(vessel, s).to_toml_string());
    } else {
        println!("# one-step sensitivities: increase of [x_body m, y_body m, psi rad, u m/s, v m/s, r rad/s]");
        println!(
            "# per rad of rudder (positive = starboard) and per unit of thrust X°, over dt_nd"
        );
        print!("{}", identify::to_toml(&s));
    }
    Ok(())
}
