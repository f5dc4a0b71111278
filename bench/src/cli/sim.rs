//! `bench sim`: one deterministic in-process closed-loop run.

use clap::Args;
use std::path::PathBuf;

use super::CliError;
use crate::keepers::{build, Kind, Tuning};
use crate::sim;
use controller::cost::CostWeights;
use controller::optimiser::Search;
use shared::config::check_range;
use shared::{Scenario, VesselConfig};

/// `bench sim` arguments.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Built-in scenario name (dp-calm, dp-disturbed) or a scenario file.
    #[arg(long, default_value = "dp-disturbed")]
    pub scenario: String,
    /// Controller.
    #[arg(long, value_enum, default_value_t = Kind::Arma)]
    pub controller: Kind,
    /// Steps each candidate command is held for (1 = the paper's one-step cost).
    #[arg(long, default_value_t = 1)]
    pub horizon: usize,
    /// Override cost weight C1 (surge speed).
    #[arg(long)]
    pub c1: Option<f64>,
    /// Override cost weight C2 (yaw rate).
    #[arg(long)]
    pub c2: Option<f64>,
    /// Override cost weight C3 (rudder change).
    #[arg(long)]
    pub c3: Option<f64>,
    /// Override the sway-speed weight.
    #[arg(long)]
    pub cv: Option<f64>,
    /// Override the heading weight.
    #[arg(long)]
    pub cpsi: Option<f64>,
    /// Override the look-ahead X_ahead (L).
    #[arg(long)]
    pub x_ahead: Option<f64>,
    /// Vessel file; the built-in Mariner if omitted.
    #[arg(long, value_name = "FILE")]
    pub vessel: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Write the time history as CSV.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
}

/// Loads the vessel of `--vessel` or the built-in one.
pub fn load_vessel(p: &Option<PathBuf>) -> Result<VesselConfig, CliError> {
    Ok(match p {
        Some(p) => VesselConfig::load(p)?,
        None => VesselConfig::mariner(),
    })
}

/// Runs `bench sim`.
pub fn run(a: SimArgs) -> Result<(), CliError> {
    let sc = Scenario::resolve(&a.scenario)?;
    let vessel = load_vessel(&a.vessel)?;
    check_range("--horizon", a.horizon as f64, 1.0, 200.0, false)?;
    let mut weights = CostWeights::default();
    for (slot, v) in [
        (&mut weights.c1, a.c1),
        (&mut weights.c2, a.c2),
        (&mut weights.c3, a.c3),
        (&mut weights.cv, a.cv),
        (&mut weights.cpsi, a.cpsi),
        (&mut weights.x_ahead, a.x_ahead),
    ] {
        if let Some(v) = v {
            *slot = v;
        }
    }
    let tuning = Tuning {
        horizon: a.horizon,
        weights,
        search: Search::default(),
    };
    let mut keeper = build(a.controller, &sc, &vessel, tuning)?;
    let r = sim::run(&sc, &vessel, keeper.as_mut()).map_err(|e| CliError::Failed(e.to_string()))?;
    if let Some(p) = &a.csv {
        let mut out = String::from("t_nd,x_L,y_L,psi_rad,u_U0,v_U0,r_nd,rudder_rad,thrust_nd\n");
        for s in &r.steps {
            out += &format!(
                "{},{},{},{},{},{},{},{},{}\n",
                s.t, s.x, s.y, s.psi, s.u, s.v, s.r, s.rudder, s.thrust
            );
        }
        std::fs::write(p, out)
            .map_err(|e| CliError::Failed(format!("cannot write {}: {e}", p.display())))?;
    }
    let q = r.quality;
    if a.json {
        let mut j = serde_json::to_value(q).map_err(|e| CliError::Failed(e.to_string()))?;
        j["scenario"] = sc.scenario.name.clone().into();
        j["controller"] = keeper.name().into();
        j["horizon"] = a.horizon.into();
        println!("{j}");
    } else {
        println!(
            "{} on {} (horizon {})",
            keeper.name(),
            sc.scenario.name,
            a.horizon
        );
        println!("  final position error    {:8.4} L", q.final_pos_err_l);
        println!(
            "  final heading error     {:8.3} deg",
            q.final_heading_err_deg
        );
        match q.settling_time {
            Some(t) => println!("  settling time           {t:8.2} L/U0"),
            None => println!("  settling time           never"),
        }
        println!("  hold max position error {:8.4} L", q.hold_max_pos_err_l);
        println!(
            "  hold max heading error  {:8.3} deg",
            q.hold_max_heading_err_deg
        );
        println!("  hold RMS position error {:8.4} L", q.hold_rms_pos_err_l);
        println!("  mean pose error E       {:8.4}", q.mean_pose_error_e);
        println!("  max |rudder|            {:8.2} deg", q.max_abs_rudder_deg);
        println!("  rudder reversals        {:8}", q.rudder_reversals);
    }
    Ok(())
}
