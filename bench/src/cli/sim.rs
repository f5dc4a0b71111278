//! `bench sim`: one deterministic in-process closed-loop run.

use clap::Args;
use std::path::PathBuf;

use super::CliError;
use crate::keepers::{build_with, target_of, Kind, Tuning};
use crate::sim;
use controller::arma::{ArmaConfig, InputResponse};
use controller::cost::{intermediate_heading, phi_moves, CostWeights};
use controller::guidance::look_ahead;
use controller::observer::{ObserverConfig, ObserverMode};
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
    #[arg(long, default_value_t = DEFAULT_HORIZON)]
    pub horizon: usize,
    /// Search method of the optimiser (exact, the product's default: the quadratic cost's
    /// box-constrained minimum in closed form, Newton for the exact-model baseline;
    /// grid: 7×7 + 3 refinements; newton: 3×3 start then projected Newton steps).
    #[arg(long, value_enum, default_value_t = SearchKind::Exact)]
    pub search: SearchKind,
    /// Newton iterations with `--search newton`.
    #[arg(long, default_value_t = 4)]
    pub newton_iterations: usize,
    /// Where `arma` takes the candidate's effect from (see `controller::arma::InputResponse`).
    #[arg(long, value_enum, default_value_t = ResponseKind::Decomposition)]
    pub input_response: ResponseKind,
    /// Override cost weight C1 (surge speed).
    #[arg(long)]
    pub c1: Option<f64>,
    /// Override cost weight C2 (yaw rate).
    #[arg(long)]
    pub c2: Option<f64>,
    /// Override cost weight C3 (rudder change).
    #[arg(long)]
    pub c3: Option<f64>,
    /// Override the L1 rudder-rate weight C4 (default: 0 with exact instruments,
    /// `controller::cost::NOISY_INSTRUMENTS_C4` when the scenario's `[sensors]` add noise).
    #[arg(long)]
    pub c4: Option<f64>,
    /// Override the L1 thrust-move weight C5 (default: 0 with exact instruments,
    /// `controller::cost::NOISY_INSTRUMENTS_C5` when the scenario's `[sensors]` add noise).
    #[arg(long)]
    pub c5: Option<f64>,
    /// Override the sway-speed weight.
    #[arg(long)]
    pub cv: Option<f64>,
    /// Override the heading weight.
    #[arg(long)]
    pub cpsi: Option<f64>,
    /// Override the look-ahead X_ahead (L).
    #[arg(long)]
    pub x_ahead: Option<f64>,
    /// Override the look-ahead at the station (L).
    #[arg(long)]
    pub x_ahead_near: Option<f64>,
    /// Override the distance (L) over which the look-ahead shrinks (0 = constant).
    #[arg(long)]
    pub near_zone: Option<f64>,
    /// Override the integral action's rate (per L/U0; 0 = the paper's cost).
    #[arg(long)]
    pub ki: Option<f64>,
    /// Override the zone (L) within which the position error is integrated.
    #[arg(long)]
    pub ki_zone: Option<f64>,
    /// Override the load-heading rate under weathervane (rad per L per L/U0; 0 = the
    /// heading into the current only).
    #[arg(long)]
    pub kb: Option<f64>,
    /// Override the extra heading weight under weathervane while the heading is off the
    /// load (`CostWeights::cpsi_turn`; 0 = off).
    #[arg(long)]
    pub cpsi_turn: Option<f64>,
    /// Override the sideways drift (U0) at which half the extra heading weight applies.
    #[arg(long)]
    pub turn_drift: Option<f64>,
    /// Override the lead (L/U0) of the weathervane heading on the rate at which the
    /// estimated load turns (`CostWeights::turn_lead`; 0 = off).
    #[arg(long)]
    pub turn_lead: Option<f64>,
    /// Vessel file; the built-in Mariner if omitted.
    #[arg(long, value_name = "FILE")]
    pub vessel: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Write the time history as CSV.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Write figures (path with heading marks, rudder and thrust, x, y, ψ) into DIR.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// Which quantities the keeper takes from the DP observer's estimate: `fill` (the
    /// default: missing and held ones) or `filter` (every noisy one).
    #[arg(long, value_enum, default_value_t = ObserverMode::Fill)]
    pub observer: ObserverMode,
    /// Run the scenario once per sensor seed in A-B (inclusive; the scenario needs a
    /// `[sensors]` table) and print each seed's figures and their median and worst.
    #[arg(long, value_name = "A-B", value_parser = parse_seeds)]
    pub seeds: Option<(u64, u64)>,
    /// `arma`'s horizon beyond 0.2 L from the station (steps; 0, the default, =
    /// `--horizon` everywhere; see `controller::arma::ArmaConfig::far_horizon`).
    #[arg(long)]
    pub far_horizon: Option<usize>,
}

/// Parses `--seeds A-B` (A ≤ B, at most 10 000 seeds).
fn parse_seeds(v: &str) -> Result<(u64, u64), String> {
    let bad =
        || format!("--seeds: expected A-B with integers 0 ≤ A ≤ B and B − A < 10000, got {v:?}");
    let (a, b) = v.split_once('-').ok_or_else(bad)?;
    let (a, b): (u64, u64) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if a > b || b - a >= 10_000 {
        return Err(bad());
    }
    Ok((a, b))
}

/// Median and worst (largest) of `v`.
fn median_worst(v: &mut [f64]) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let med = if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    };
    (med, v[n - 1])
}

/// The figures of one run that the seed summary reports, per seed.
fn seed_row(
    seed: u64,
    q: &crate::metrics::Quality,
    length_m: f64,
    lost: usize,
    event: Option<crate::metrics::EventResponse>,
) -> serde_json::Value {
    serde_json::json!({
        "event": event,
        "seed": seed,
        "hold_rms_pos_err_L": q.hold_rms_pos_err_l,
        "hold_rms_pos_err_m": q.hold_rms_pos_err_l * length_m,
        "hold_max_pos_err_L": q.hold_max_pos_err_l,
        "hold_max_heading_err_deg": q.hold_max_heading_err_deg,
        "settling_time": q.settling_time,
        "rudder_reversals": q.rudder_reversals,
        "thrust_total_variation": q.thrust_total_variation,
        "thrust_at_limit_share": q.thrust_at_limit_share,
        "reference_lost_steps": lost,
    })
}

/// `--seeds`: the scenario once per seed, each seed's figures, then median and worst.
fn run_seeds(
    a: &SimArgs,
    sc: &Scenario,
    vessel: &VesselConfig,
    tuning: Tuning,
    arma: &ArmaConfig,
    (from, to): (u64, u64),
) -> Result<(), CliError> {
    let Some(sensors) = sc.sensors else {
        return Err(CliError::BadInput(format!(
            "--seeds: scenario {} has no [sensors] table, so there is no seed to vary",
            sc.scenario.name
        )));
    };
    let length_m = vessel.units().length_m;
    let mut rows = Vec::new();
    let mut name = "";
    for seed in from..=to {
        let sc = Scenario {
            sensors: Some(shared::scenario::Sensors { seed, ..sensors }),
            ..sc.clone()
        };
        let mut keeper = build_with(a.controller, &sc, vessel, tuning, arma.clone())?;
        name = keeper.name();
        let r =
            sim::run(&sc, vessel, keeper.as_mut()).map_err(|e| CliError::Failed(e.to_string()))?;
        let lost = r
            .decisions
            .iter()
            .filter(|d| d.rejection == shared::sample::rejection::REFERENCE_LOST)
            .count();
        let row = seed_row(
            seed,
            &r.quality,
            length_m,
            lost,
            sim::event_of(&sc, vessel.units(), &r),
        );
        if a.json {
            println!("{row}");
        }
        rows.push(row);
    }
    let keys = [
        "hold_rms_pos_err_L",
        "hold_rms_pos_err_m",
        "hold_max_pos_err_L",
        "rudder_reversals",
        "thrust_total_variation",
        "thrust_at_limit_share",
        "reference_lost_steps",
    ];
    let mut summary = serde_json::json!({
        "summary": true,
        "scenario": sc.scenario.name,
        "controller": name,
        "observer": format!("{:?}", a.observer).to_lowercase(),
        "seeds": format!("{from}-{to}"),
        "runs": rows.len(),
    });
    for k in keys {
        let mut v: Vec<f64> = rows.iter().filter_map(|r| r[k].as_f64()).collect();
        let (med, worst) = median_worst(&mut v);
        summary[k] = serde_json::json!({"median": med, "worst": worst});
    }
    if rows.iter().any(|r| !r["event"].is_null()) {
        // The event figures; a run that never recovered counts in `never`, not in the
        // median and worst.
        let mut event = serde_json::Map::new();
        for k in [
            "excursion_L",
            "pre_event_max_L",
            "recovered_after",
            "resettled_after",
        ] {
            let mut v: Vec<f64> = rows.iter().filter_map(|r| r["event"][k].as_f64()).collect();
            let never = rows.len() - v.len();
            let (med, worst) = median_worst(&mut v);
            event.insert(
                k.into(),
                serde_json::json!({"median": med, "worst": worst, "never": never}),
            );
        }
        summary["event"] = event.into();
    }
    if a.json {
        println!("{summary}");
    } else {
        println!(
            "{name} on {} over sensor seeds {from}-{to} (observer {})",
            sc.scenario.name, summary["observer"]
        );
        println!(
            "{:>6} {:>10} {:>8} {:>10} {:>9} {:>9} {:>8} {:>6}",
            "seed",
            "hold RMS L",
            "RMS m",
            "hold max L",
            "reversals",
            "thrust TV",
            "at limit",
            "lost"
        );
        for r in &rows {
            println!(
                "{:>6} {:>10.4} {:>8.2} {:>10.4} {:>9} {:>9.3} {:>8.3} {:>6}",
                r["seed"],
                r["hold_rms_pos_err_L"].as_f64().unwrap_or(f64::NAN),
                r["hold_rms_pos_err_m"].as_f64().unwrap_or(f64::NAN),
                r["hold_max_pos_err_L"].as_f64().unwrap_or(f64::NAN),
                r["rudder_reversals"],
                r["thrust_total_variation"].as_f64().unwrap_or(f64::NAN),
                r["thrust_at_limit_share"].as_f64().unwrap_or(f64::NAN),
                r["reference_lost_steps"]
            );
        }
        if let Some(e) = summary.get("event") {
            println!("  after the scenario's event (median / worst / runs never back): {e}");
        }
        for (label, which) in [("median", "median"), ("worst", "worst")] {
            let g = |k: &str| summary[k][which].as_f64().unwrap_or(f64::NAN);
            println!(
                "{label:>6} {:>10.4} {:>8.2} {:>10.4} {:>9.1} {:>9.3} {:>8.3} {:>6}",
                g("hold_rms_pos_err_L"),
                g("hold_rms_pos_err_m"),
                g("hold_max_pos_err_L"),
                g("rudder_reversals"),
                g("thrust_total_variation"),
                g("thrust_at_limit_share"),
                g("reference_lost_steps")
            );
        }
    }
    Ok(())
}

/// The product's default horizon (`ArmaConfig::default().horizon`).
pub const DEFAULT_HORIZON: usize = 1;

/// `--search`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SearchKind {
    /// `Search::Exact`.
    Exact,
    /// `Search::Grid { n: 7, refinements: 3 }`.
    Grid,
    /// `Search::Newton { iterations: --newton-iterations }`.
    Newton,
}

/// `--input-response`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ResponseKind {
    /// Free response from the network, the candidate's effect from the sensitivities.
    Decomposition,
    /// As decomposition, the held change carried by the network (comparison only).
    Shadow,
    /// The network's own input weights (the paper's literal method; diverges).
    Network,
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
    let mut weights = CostWeights::for_scenario(&sc);
    // Each override: finite, non-negative and at most `hi` (C1–C3, Cv, Cψ, C4 are
    // weights; the look-aheads and zones are lengths in L, and X_ahead must be > 0).
    for (flag, slot, v, lo_open, hi) in [
        ("--c1", &mut weights.c1, a.c1, false, 1e6),
        ("--c2", &mut weights.c2, a.c2, false, 1e6),
        ("--c3", &mut weights.c3, a.c3, false, 1e6),
        ("--c4", &mut weights.c4, a.c4, false, 1.0),
        ("--c5", &mut weights.c5, a.c5, false, 1.0),
        ("--cv", &mut weights.cv, a.cv, false, 1e6),
        ("--cpsi", &mut weights.cpsi, a.cpsi, false, 1e6),
        ("--x-ahead", &mut weights.x_ahead, a.x_ahead, true, 1e4),
        (
            "--x-ahead-near",
            &mut weights.x_ahead_near,
            a.x_ahead_near,
            true,
            1e4,
        ),
        (
            "--near-zone",
            &mut weights.near_zone,
            a.near_zone,
            false,
            1e4,
        ),
        ("--ki", &mut weights.ki, a.ki, false, 1e6),
        ("--ki-zone", &mut weights.ki_zone, a.ki_zone, false, 1e4),
        ("--kb", &mut weights.kb, a.kb, false, 10.0),
        (
            "--cpsi-turn",
            &mut weights.cpsi_turn,
            a.cpsi_turn,
            false,
            1e6,
        ),
        (
            "--turn-drift",
            &mut weights.turn_drift,
            a.turn_drift,
            true,
            10.0,
        ),
        (
            "--turn-lead",
            &mut weights.turn_lead,
            a.turn_lead,
            false,
            100.0,
        ),
    ] {
        if let Some(v) = v {
            check_range(flag, v, 0.0, hi, lo_open)?;
            *slot = v;
        }
    }
    let search = match a.search {
        SearchKind::Exact => Search::Exact,
        SearchKind::Grid => Search::default(),
        SearchKind::Newton => Search::Newton {
            iterations: a.newton_iterations,
        },
    };
    let tuning = Tuning {
        horizon: a.horizon,
        weights,
        search,
    };
    let arma = ArmaConfig {
        input_response: match a.input_response {
            ResponseKind::Decomposition => InputResponse::Decomposition,
            ResponseKind::Shadow => InputResponse::Shadow,
            ResponseKind::Network => InputResponse::Network,
        },
        observer: ObserverConfig {
            mode: a.observer,
            ..ObserverConfig::default()
        },
        far_horizon: match a.far_horizon {
            Some(h) => {
                check_range("--far-horizon", h as f64, 0.0, 200.0, false)?;
                h
            }
            None => ArmaConfig::default().far_horizon,
        },
        ..ArmaConfig::default()
    };
    if let Some(seeds) = a.seeds {
        return run_seeds(&a, &sc, &vessel, tuning, &arma, seeds);
    }
    let mut keeper = build_with(a.controller, &sc, &vessel, tuning, arma)?;
    let t_run = std::time::Instant::now();
    let r = sim::run(&sc, &vessel, keeper.as_mut()).map_err(|e| CliError::Failed(e.to_string()))?;
    let wall_s = t_run.elapsed().as_secs_f64();
    // Cost per step over the steps that optimised, and the realised Φ: eq. 21 evaluated on
    // the state actually reached one step after each decision (what every search aims at).
    let opt: Vec<_> = r.decisions.iter().filter(|d| d.evaluations > 0).collect();
    let n_opt = opt.len().max(1) as f64;
    let mean_evals = opt.iter().map(|d| d.evaluations as f64).sum::<f64>() / n_opt;
    let max_evals = opt.iter().map(|d| d.evaluations).max().unwrap_or(0);
    let mean_opt_us = opt.iter().map(|d| d.optimise_ns as f64).sum::<f64>() / n_opt / 1e3;
    let max_opt_us = opt.iter().map(|d| d.optimise_ns).max().unwrap_or(0) as f64 / 1e3;
    let mean_pred_us = opt.iter().map(|d| d.predict_ns as f64).sum::<f64>() / n_opt / 1e3;
    let target = target_of(&sc);
    let mut phi_sum = 0.0;
    let mut phi_n = 0usize;
    for (k, d) in r.decisions.iter().enumerate() {
        if d.evaluations == 0 {
            continue;
        }
        let (s0, s1) = (&r.steps[k], &r.steps[k + 1]);
        let y0 = [s0.x, s0.y, s0.psi, s0.u, s0.v, s0.r];
        let psi_d = intermediate_heading(&target, s0.x, s0.y, look_ahead(&weights, &target, &y0));
        let y = [s1.x, s1.y, s1.psi, s1.u, s1.v, s1.r];
        phi_sum += phi_moves(
            &weights,
            &target,
            psi_d,
            &y,
            [s1.rudder - s0.rudder, s1.thrust - s0.thrust],
        );
        phi_n += 1;
    }
    let mean_phi = phi_sum / phi_n.max(1) as f64;
    if let Some(dir) = &a.plots {
        std::fs::create_dir_all(dir)
            .map_err(|e| CliError::Failed(format!("cannot create {}: {e}", dir.display())))?;
        let traces = [crate::dpfigs::Trace {
            label: keeper.name(),
            steps: &r.steps,
        }];
        crate::dpfigs::station_figures(
            dir,
            "sim",
            &sc.scenario.name,
            &traces,
            (sc.target.x, sc.target.y),
        )
        .map_err(|e| CliError::Failed(e.to_string()))?;
    }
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
        j["search"] = format!("{search:?}").into();
        j["mean_realised_phi"] = mean_phi.into();
        j["mean_evaluations"] = mean_evals.into();
        j["max_evaluations"] = max_evals.into();
        j["mean_optimise_us"] = mean_opt_us.into();
        j["max_optimise_us"] = max_opt_us.into();
        j["mean_predict_us"] = mean_pred_us.into();
        j["run_wall_s"] = wall_s.into();
        j["hold_rms_pos_err_m"] = (q.hold_rms_pos_err_l * vessel.units().length_m).into();
        j["reference_lost_steps"] = r
            .decisions
            .iter()
            .filter(|d| d.rejection == shared::sample::rejection::REFERENCE_LOST)
            .count()
            .into();
        j["event"] = serde_json::to_value(sim::event_of(&sc, vessel.units(), &r))
            .map_err(|e| CliError::Failed(e.to_string()))?;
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
        println!("  thrust total variation  {:8.3}", q.thrust_total_variation);
        println!(
            "  thrust at its limit     {:8.1} % of steps",
            100.0 * q.thrust_at_limit_share
        );
        println!("  mean realised Φ         {mean_phi:8.5}");
        println!("  evaluations per step    {mean_evals:8.1} (max {max_evals})");
        println!("  optimise time per step  {mean_opt_us:8.1} µs (max {max_opt_us:.1})");
        if let Some(e) = sim::event_of(&sc, vessel.units(), &r) {
            let after = |t: Option<f64>| t.map_or("never".to_string(), |t| format!("{t:.2} L/U0"));
            println!(
                "  event {:.1}–{:.1} L/U0: excursion {:.4} L (before: {:.4} L), back within it after {}, below 0.1 L after {}",
                e.start,
                e.end,
                e.excursion_l,
                e.pre_event_max_l,
                after(e.recovered_after),
                after(e.resettled_after)
            );
        }
    }
    Ok(())
}
