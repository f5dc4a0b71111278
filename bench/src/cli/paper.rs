//! `bench paper`: the paper's predictor experiments with its error table, the parameter
//! sweep, and the figures in the style of the paper's Figs. 6–13.

use clap::Args;
use std::path::{Path, PathBuf};

use super::CliError;
use crate::paper::{self, ErrorTable, Experiments, Predictions, PAPER};
use crate::plot::{self, Panel, Series, Style};
use controller::predictor::PredictorConfig;
use shared::VesselConfig;

/// `bench paper` arguments.
#[derive(Debug, Args)]
pub struct PaperArgs {
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Rerun both cases over K, m_u = m_y and N_f and print where accuracy degrades.
    #[arg(long)]
    pub sweep: bool,
    /// Directory for the figures (SVG).
    #[arg(long, value_name = "DIR", default_value = "out/paper")]
    pub plots: PathBuf,
    /// Vessel file; the built-in Mariner if omitted.
    #[arg(long, value_name = "FILE")]
    pub vessel: Option<PathBuf>,
}

fn failed(e: impl std::fmt::Display) -> CliError {
    CliError::Failed(e.to_string())
}

fn table_json(t: &ErrorTable) -> serde_json::Value {
    serde_json::json!({
        "zigzag": {
            "avg_err_y_pct_L": t.zigzag_y_pct_l.avg,
            "max_err_y_pct_L": t.zigzag_y_pct_l.max,
            "avg_err_psi_rad": t.zigzag_psi_rad.avg,
            "max_err_psi_rad": t.zigzag_psi_rad.max,
        },
        "turning": {
            "avg_err_x_pct_L": t.turning_x_pct_l.avg,
            "max_err_x_pct_L": t.turning_x_pct_l.max,
            "avg_err_y_pct_L": t.turning_y_pct_l.avg,
            "max_err_y_pct_L": t.turning_y_pct_l.max,
            "avg_err_psi_rad": t.turning_psi_rad.avg,
            "max_err_psi_rad": t.turning_psi_rad.max,
        },
    })
}

/// The table's JSON with the naive baseline beside it (`naive`, same keys) and the
/// ARMA's error over the naive one's (`arma_to_naive`, same keys; < 1: the ARMA is better).
fn tables_json(e: &Experiments) -> serde_json::Value {
    let ratio = ErrorTable::ratio(&e.table, &e.naive);
    let mut j = table_json(&e.table);
    if let Some(o) = j.as_object_mut() {
        o.insert("naive".into(), table_json(&e.naive));
        o.insert("arma_to_naive".into(), table_json(&ratio));
    }
    j
}

/// A ratio with three significant figures at most (826, 0.784).
fn times(r: f64) -> String {
    if r >= 100.0 {
        format!("{r:.0}")
    } else {
        format!("{r:.3}")
    }
}

fn print_table(e: &Experiments) {
    println!(
        "| case | quantity | paper avg | paper max | ARMA avg | ARMA max | naive avg | naive max | paper/ARMA (avg) | ARMA/naive (avg) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for ((s, n), (case, q, pa, pm)) in e.table.rows().iter().zip(e.naive.rows()).zip(PAPER) {
        println!(
            "| {case} | {q} | {pa} | {pm} | {:.2e} | {:.2e} | {:.2e} | {:.2e} | {}x | {:.3} |",
            s.avg,
            s.max,
            n.avg,
            n.max,
            times(pa / s.avg),
            s.avg / n.avg
        );
    }
}

fn series(
    p: &Predictions,
    f: impl Fn(&[f64; 6]) -> f64,
    label: &'static str,
) -> [Series<'static>; 2] {
    let t = |i: usize| p.t_s[i];
    [
        Series {
            label: "simulation",
            points: (0..p.t_s.len()).map(|i| (t(i), f(&p.actual[i]))).collect(),
            style: Style::Solid,
        },
        Series {
            label,
            points: (0..p.t_s.len())
                .map(|i| (t(i), f(&p.predicted[i])))
                .collect(),
            style: Style::Dashed,
        },
    ]
}

fn error_series(p: &Predictions, i: usize, scale: f64, label: &'static str) -> Series<'static> {
    Series {
        label,
        points: (0..p.t_s.len())
            .map(|k| (p.t_s[k], scale * (p.predicted[k][i] - p.actual[k][i])))
            .collect(),
        style: Style::Solid,
    }
}

fn figures(dir: &Path, e: &Experiments) -> Result<Vec<PathBuf>, CliError> {
    std::fs::create_dir_all(dir)
        .map_err(|err| failed(format!("cannot create {}: {err}", dir.display())))?;
    let mut written = Vec::new();
    let mut out = |name: &str| {
        let p = dir.join(name);
        written.push(p.clone());
        p
    };
    let nn = "network";
    for (case, p) in [("zigzag", &e.zigzag), ("turning", &e.turning)] {
        let rudder = Series {
            label: "rudder",
            points: p
                .t_s
                .iter()
                .zip(&p.rudder)
                .map(|(t, r)| (*t, r.to_degrees()))
                .collect(),
            style: Style::Solid,
        };
        plot::panels_svg(
            &out(&format!("{case}_states.svg")),
            &format!("{case}: rudder, position and heading, simulation vs one-step prediction"),
            "t (s)",
            &[
                Panel {
                    y_label: "rudder (deg)",
                    series: vec![rudder],
                },
                Panel {
                    y_label: "x_g (L)",
                    series: series(p, |y| y[0], nn).into(),
                },
                Panel {
                    y_label: "y_g (L)",
                    series: series(p, |y| y[1], nn).into(),
                },
                Panel {
                    y_label: "psi (deg)",
                    series: series(p, |y| y[2].to_degrees(), nn).into(),
                },
            ],
        )
        .map_err(failed)?;
        let traj = |v: &[[f64; 6]]| v.iter().map(|y| (y[1], y[0])).collect::<Vec<_>>();
        plot::xy_svg(
            &out(&format!("{case}_trajectory.svg")),
            &format!("{case}: trajectory of the centre of gravity"),
            "y_g (L)",
            "x_g (L)",
            &[
                Series {
                    label: "simulation",
                    points: traj(&p.actual),
                    style: Style::Solid,
                },
                Series {
                    label: nn,
                    points: traj(&p.predicted),
                    style: Style::Dashed,
                },
            ],
            true,
        )
        .map_err(failed)?;
        plot::panels_svg(
            &out(&format!("{case}_velocities.svg")),
            &format!("{case}: translation and rotation velocities"),
            "t (s)",
            &[
                Panel {
                    y_label: "u (U0)",
                    series: series(p, |y| y[3], nn).into(),
                },
                Panel {
                    y_label: "v (U0)",
                    series: series(p, |y| y[4], nn).into(),
                },
                Panel {
                    y_label: "r (L/U0)",
                    series: series(p, |y| y[5], nn).into(),
                },
            ],
        )
        .map_err(failed)?;
        plot::panels_svg(
            &out(&format!("{case}_errors.svg")),
            &format!("{case}: one-step prediction errors"),
            "t (s)",
            &[
                Panel {
                    y_label: "x_g error (% L)",
                    series: vec![error_series(p, 0, 100.0, "x_g")],
                },
                Panel {
                    y_label: "y_g error (% L)",
                    series: vec![error_series(p, 1, 100.0, "y_g")],
                },
                Panel {
                    y_label: "psi error (rad)",
                    series: vec![error_series(p, 2, 1.0, "psi")],
                },
            ],
        )
        .map_err(failed)?;
    }
    Ok(written)
}

/// One row of the sweep table: `label` is "parameter | value".
fn print_sweep_row(label: &str, t: &ErrorTable) {
    println!(
        "| {label} | {:.2e} / {:.2e} | {:.2e} / {:.2e} | {:.2e} / {:.2e} | {} |",
        t.zigzag_y_pct_l.avg,
        t.zigzag_y_pct_l.max,
        t.zigzag_psi_rad.avg,
        t.zigzag_psi_rad.max,
        t.turning_y_pct_l.avg,
        t.turning_y_pct_l.max,
        if t.meets_paper() { "yes" } else { "no" }
    );
}

fn sweep(vessel: &VesselConfig) -> Result<(), CliError> {
    println!("parameter sweep: each row changes one parameter from the defaults (K=15, m_u=m_y=5, N_f=5)");
    println!("| parameter | value | zigzag avg/max y (%L) | zigzag avg/max psi (rad) | turning avg/max y (%L) | meets paper |");
    println!("|---|---|---|---|---|---|");
    let base = PredictorConfig::default();
    let mut rows: Vec<(String, PredictorConfig)> = Vec::new();
    use controller::predictor::TrainingMethod;
    for method in [
        TrainingMethod::DualRidge,
        TrainingMethod::PrimalRidge,
        TrainingMethod::GaussNewton,
    ] {
        rows.push((
            format!("method | {method:?}"),
            PredictorConfig {
                method,
                ..base.clone()
            },
        ));
    }
    for k in [5, 10, 15, 20, 30] {
        rows.push((format!("K | {k}"), PredictorConfig { k, ..base.clone() }));
    }
    for m in 2..=6 {
        rows.push((
            format!("m_u = m_y | {m}"),
            PredictorConfig {
                m_u: m,
                m_y: m,
                ..base.clone()
            },
        ));
    }
    for m in [2, 4, 6] {
        rows.push((
            format!("m_u (m_y = 5) | {m}"),
            PredictorConfig {
                m_u: m,
                ..base.clone()
            },
        ));
        rows.push((
            format!("m_y (m_u = 5) | {m}"),
            PredictorConfig {
                m_y: m,
                ..base.clone()
            },
        ));
    }
    for n_f in [0, 2, 4, 5, 8] {
        rows.push((
            format!("N_f | {n_f}"),
            PredictorConfig {
                n_f,
                ..base.clone()
            },
        ));
    }
    let off = paper::experiments(vessel, &base, false)
        .map_err(failed)?
        .table;
    print_sweep_row("decomposition | off", &off);
    for (label, cfg) in rows {
        match paper::experiments(vessel, &cfg, true) {
            Ok(e) => print_sweep_row(&label, &e.table),
            Err(e) => println!("| {label} | failed: {e} | | | |"),
        }
    }
    Ok(())
}

/// The paper's two station-keeping cases (§3.1, §3.2) for every controller: figures in
/// the style of Figs. 14–21 and the JSON
/// `dp_case1.{arma,exact,oracle,pid,arma_h1,exact_h1,oracle_h1}`, `dp_case2.{…}` (the
/// first four at the product's default horizon, drawn in the figures).
fn station_cases(
    vessel: &VesselConfig,
    dir: &Path,
    print: bool,
) -> Result<serde_json::Value, CliError> {
    use crate::dpfigs::{station_figures, Trace};
    use crate::keepers::{build, Kind, Tuning};
    let default_h = super::sim::DEFAULT_HORIZON;
    let tuning = |horizon| Tuning {
        horizon,
        weights: controller::cost::CostWeights::default(),
        search: controller::arma::ArmaConfig::default().search,
    };
    let mut out = serde_json::Map::new();
    if print {
        println!();
        println!("station keeping (paper §3; default horizon {default_h}; hold = last third of 60 L/U0):");
        println!("| case | controller | horizon | final pos (L) | hold max pos (L) | hold max heading (deg) | hold RMS (L) | settling | E | reversals |");
        println!("|---|---|---|---|---|---|---|---|---|---|");
    }
    for (key, name) in [("dp_case1", "dp-calm"), ("dp_case2", "dp-disturbed")] {
        let sc = shared::Scenario::builtin(name).ok_or_else(|| failed(name))?;
        let mut case = serde_json::Map::new();
        let mut runs = Vec::new();
        for (label, kind, h) in [
            ("arma", Kind::Arma, default_h),
            ("exact", Kind::Exact, default_h),
            ("oracle", Kind::Oracle, default_h),
            ("pid", Kind::Pid, 1),
            ("arma_h1", Kind::Arma, 1),
            ("exact_h1", Kind::Exact, 1),
            ("oracle_h1", Kind::Oracle, 1),
        ] {
            let mut k = build(kind, &sc, vessel, tuning(h))?;
            let r = crate::sim::run(&sc, vessel, k.as_mut()).map_err(failed)?;
            let q = r.quality;
            if print {
                println!(
                    "| {name} | {label} | {h} | {:.3} | {:.3} | {:.2} | {:.3} | {} | {:.3} | {} |",
                    q.final_pos_err_l,
                    q.hold_max_pos_err_l,
                    q.hold_max_heading_err_deg,
                    q.hold_rms_pos_err_l,
                    q.settling_time
                        .map_or("never".into(), |t| format!("{t:.1}")),
                    q.mean_pose_error_e,
                    q.rudder_reversals
                );
            }
            case.insert(label.into(), serde_json::to_value(q).map_err(failed)?);
            runs.push((label, r));
        }
        let traces: Vec<Trace<'_>> = runs
            .iter()
            .take(4)
            .map(|(l, r)| Trace {
                label: l,
                steps: &r.steps,
            })
            .collect();
        station_figures(
            dir,
            key,
            &format!("{name} (paper case {})", &key[7..]),
            &traces,
            (sc.target.x, sc.target.y),
        )
        .map_err(failed)?;
        out.insert(key.into(), serde_json::Value::Object(case));
    }
    Ok(serde_json::Value::Object(out))
}

/// Runs `bench paper`.
pub fn run(a: PaperArgs) -> Result<(), CliError> {
    let vessel = super::sim::load_vessel(&a.vessel)?;
    if a.sweep {
        return sweep(&vessel);
    }
    let e = paper::experiments(&vessel, &PredictorConfig::default(), true).map_err(failed)?;
    let noise = shared::scenario::Sensors::reference_noise();
    let seen = |s| paper::experiments_with(&vessel, &PredictorConfig::default(), true, s);
    let noisy = seen(paper::Seen::Measured(&noise)).map_err(failed)?;
    let observed = seen(paper::Seen::Observed(&noise)).map_err(failed)?;
    let files = figures(&a.plots, &e)?;
    if a.json {
        let mut j = tables_json(&e);
        if let Some(o) = j.as_object_mut() {
            o.insert("noisy".into(), tables_json(&noisy));
            o.insert("noisy_observed".into(), tables_json(&observed));
        }
        let cases = station_cases(&vessel, &a.plots, false)?;
        if let (Some(o), serde_json::Value::Object(c)) = (j.as_object_mut(), cases) {
            o.extend(c);
        }
        println!("{j}");
    } else {
        println!("one-step prediction errors, ARMA-FLN K=15 m_u=m_y=5 N_f=5 (zigzag 15/10, turning 10 deg)");
        print_table(&e);
        println!();
        println!("the same with the reference sensor noise on (GNSS 1 Hz σ 1 m, 5 % dropouts; heading 10 Hz σ 0.1°; rate of turn 10 Hz σ 0.02°/s; log 1 Hz σ 0.05 m/s; seed 1), errors against the true next sample:");
        print_table(&noisy);
        println!();
        println!("the same noisy measurements through the DP observer (its estimate is the predictor's and the naive baseline's input):");
        print_table(&observed);
        station_cases(&vessel, &a.plots, true)?;
        println!("figures (with the station-keeping cases' dp_case*_{{path,actuators,states}}.svg) in {}:", a.plots.display());
        for f in files {
            println!("  {}", f.display());
        }
    }
    Ok(())
}
