//! `bench monitor`: watch a running instance live (see [`crate::monitor`]).

use std::time::{Duration, Instant};

use clap::Args;

use super::CliError;
use crate::monitor::attach::{self, InstanceInfo, Monitor, MonitorError, Status};
use crate::monitor::Model;

/// `bench monitor` arguments.
#[derive(Debug, Args)]
pub struct MonitorArgs {
    /// The instance to watch (`bench run --instance NAME`). Without it: the one running
    /// instance, or (with `--once`) the list of running instances.
    #[arg(long)]
    pub instance: Option<String>,
    /// Collect for `--collect-ms`, print one snapshot and exit (no terminal UI).
    #[arg(long)]
    pub once: bool,
    /// With `--once`: print JSON instead of text.
    #[arg(long, requires = "once")]
    pub json: bool,
    /// With `--once`: how long to collect samples (ms).
    #[arg(long, default_value_t = 1000, requires = "once")]
    pub collect_ms: u64,
    /// With `--once --instance`: how long to wait for a run to appear on the instance (s).
    #[arg(long, default_value_t = 10.0, requires = "once")]
    pub wait_s: f64,
}

fn failed(e: MonitorError) -> CliError {
    match e {
        MonitorError::Ipc(e) => e.into(),
        other => CliError::Failed(other.to_string()),
    }
}

fn list_text(list: &[InstanceInfo]) -> String {
    list.iter()
        .map(|i| format!("{}  {}", i.instance, i.processes.join(", ")))
        .collect::<Vec<_>>()
        .join("\n")
}

const NONE_RUNNING: &str = "no running instance found (start one with `bench run`, or the \
     plant and controller by hand with --instance NAME)";

/// Runs `bench monitor`.
pub fn run(a: MonitorArgs) -> Result<(), CliError> {
    if !(a.wait_s.is_finite() && (0.0..=3600.0).contains(&a.wait_s)) {
        return Err(CliError::BadInput(format!(
            "--wait-s: {} is out of range [0, 3600]",
            a.wait_s
        )));
    }
    if !(1..=600_000).contains(&a.collect_ms) {
        return Err(CliError::BadInput(format!(
            "--collect-ms: {} is out of range [1, 600000]",
            a.collect_ms
        )));
    }
    let instance = match a.instance {
        Some(i) => {
            shared::service::validate_instance(&i)
                .map_err(|e| CliError::BadInput(format!("--instance: {e}")))?;
            i
        }
        None => {
            let list = attach::running_instances().map_err(failed)?;
            if list.is_empty() {
                return Err(CliError::BadInput(NONE_RUNNING.into()));
            }
            if a.once {
                if a.json {
                    let json = serde_json::to_string_pretty(&list)
                        .map_err(|e| CliError::Failed(e.to_string()))?;
                    println!("{json}");
                } else {
                    println!("{}", list_text(&list));
                }
                return Ok(());
            }
            if list.len() > 1 {
                return Err(CliError::BadInput(format!(
                    "several instances run; pick one with --instance NAME:\n{}",
                    list_text(&list)
                )));
            }
            list[0].instance.clone()
        }
    };
    let mut monitor = Monitor::new(&instance).map_err(failed)?;
    let mut model = Model::new(&instance);
    if !a.once {
        return crate::monitor::terminal::run(&mut monitor, &mut model).map_err(failed);
    }
    // Wait for the run, then collect.
    let start = Instant::now();
    let wait = Duration::from_secs_f64(a.wait_s);
    let collect = Duration::from_millis(a.collect_ms);
    let mut attached_at: Option<Instant> = None;
    loop {
        let status = monitor.poll(&mut model).map_err(failed)?;
        if matches!(status, Status::Attached(_)) {
            attached_at.get_or_insert_with(Instant::now);
        }
        match attached_at {
            Some(t) if t.elapsed() >= collect || !monitor.attached() => break,
            None if start.elapsed() >= wait => {
                return Err(CliError::BadInput(format!(
                    "no run on instance {instance} within --wait-s {} s; running: {}",
                    a.wait_s,
                    match attach::running_instances() {
                        Ok(l) if !l.is_empty() => l
                            .iter()
                            .map(|i| i.instance.as_str())
                            .collect::<Vec<_>>()
                            .join(", "),
                        _ => "none".into(),
                    }
                )));
            }
            _ => {}
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    model.flush();
    let snap = model.snapshot();
    if a.json {
        let json =
            serde_json::to_string_pretty(&snap).map_err(|e| CliError::Failed(e.to_string()))?;
        println!("{json}");
    } else {
        for line in crate::monitor::view::text_lines(&snap) {
            println!("{line}");
        }
    }
    Ok(())
}
