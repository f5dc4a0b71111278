//! The monitor's side of iceoryx2: finding running instances, attaching to one with its
//! own node and subscribers, draining them into a [`Model`], detaching when the run ends.
//!
//! Read-only and never in the loop's way: the monitor only subscribes (no publisher, no
//! event notifier), and the services use safe overflow ([`shared::ipc`]), so a monitor
//! that falls behind has its oldest unread samples overwritten — the plant and the
//! controller never wait for it. The loss shows as gaps in `seq` ([`Model`] counts them).
//!
//! The monitor attaches only while a process other than a monitor or the logger (the
//! plant, the sensor bridge, the controller) is alive on the instance: it never creates
//! an instance's services on its own, so it does not make an idle instance look in use
//! to `bench run` ([`shared::ipc::instance_users`]). It detaches after the run's final
//! state, or when no state came for [`QUIET`] and no such process is alive any more, and
//! then waits for the next run on the same instance.

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

use super::model::Model;
use shared::ipc::{self, IpcError, IpcNode, Sub, Svc};
use shared::service::Topic;
use shared::{describe, logstatus};
use shared::{CommandSample, StateSample, TickSample, TimingSample};

/// Node name of every monitor (skipped when telling whether a run is alive).
pub const NODE_NAME: &str = "dp-monitor";
/// Subscriber buffer per topic: 1 s at 1 kHz between two drains.
pub const BUFFER: usize = 1024;
/// No state for this long (and no live source) ends the attachment.
pub const QUIET: Duration = Duration::from_secs(2);
/// Wait after the final state for the last commands, timings and ticks.
pub const FINAL_GRACE: Duration = Duration::from_millis(300);
/// How often the run descriptions are read while attached.
pub const DESCRIBE_EVERY: Duration = Duration::from_secs(1);
/// How often the logger's live counts are read while attached.
pub const STATUS_EVERY: Duration = Duration::from_millis(250);

/// Monitor failures.
#[derive(Debug, thiserror::Error)]
pub enum MonitorError {
    /// Opening the node or a subscriber failed.
    #[error("monitor: {0}")]
    Ipc(#[from] IpcError),
    /// Listing iceoryx2's services failed.
    #[error("monitor: cannot list the iceoryx2 services: {0}")]
    List(String),
    /// The terminal could not be set up or drawn on.
    #[error("monitor: terminal: {0}")]
    Terminal(#[from] std::io::Error),
}

/// A running instance found by discovery.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct InstanceInfo {
    /// The instance name (`dp/<name>/state`).
    pub instance: String,
    /// Its live processes (`plant (pid 12)`, …).
    pub processes: Vec<String>,
}

/// Whether a live user of the instance is a run's process (not a monitor or a logger).
fn is_run_process(u: &ipc::InstanceUser) -> bool {
    !(u.node.starts_with(NODE_NAME) || u.node.starts_with("dp-logger"))
}

/// The instances with a live run process, by name. Only reads iceoryx2's records.
pub fn running_instances() -> Result<Vec<InstanceInfo>, MonitorError> {
    set_log_level(LogLevel::Error);
    let mut names: Vec<String> = Vec::new();
    <Svc as Service>::list(Config::global_config(), |s| {
        let name = s.static_details.name().to_string();
        if let Some(inst) = name
            .strip_prefix("dp/")
            .and_then(|r| r.strip_suffix("/state"))
        {
            // Only the state's publish-subscribe service ends in `/state` (its event
            // service is `…/state/event`).
            if !names.iter().any(|n| n == inst) {
                names.push(inst.to_string());
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|e| MonitorError::List(format!("{e:?}")))?;
    names.sort();
    let mut out = Vec::new();
    for instance in names {
        if shared::service::validate_instance(&instance).is_err() {
            continue;
        }
        let users = ipc::instance_users(&instance)?;
        let processes: Vec<String> = users
            .iter()
            .filter(|u| is_run_process(u))
            .map(|u| u.to_string())
            .collect();
        if !processes.is_empty() {
            out.push(InstanceInfo {
                instance,
                processes,
            });
        }
    }
    Ok(out)
}

/// Whether a run process is alive on `instance`.
pub fn run_alive(instance: &str) -> Result<bool, MonitorError> {
    Ok(ipc::instance_users(instance)?.iter().any(is_run_process))
}

/// The subscribers of one attachment.
struct Ports {
    state: Sub<StateSample>,
    command: Sub<CommandSample>,
    timing: Sub<TimingSample>,
    tick: Sub<TickSample>,
    last_state: Instant,
    final_at: Option<Instant>,
    last_described: Option<Instant>,
    last_status: Option<Instant>,
    // Dropped last: the ports belong to it.
    node: IpcNode,
}

/// What [`Monitor::poll`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Waiting for a run on the instance.
    Waiting,
    /// Attached; samples received by this poll.
    Attached(u64),
}

/// A monitor of one instance: attaches, drains, detaches, attaches again.
pub struct Monitor {
    instance: String,
    ports: Option<Ports>,
    /// Receive errors (each skipped).
    pub receive_errors: u64,
}

impl Monitor {
    /// A monitor of `instance` (not attached yet).
    pub fn new(instance: &str) -> Result<Self, MonitorError> {
        shared::service::validate_instance(instance).map_err(IpcError::from)?;
        Ok(Self {
            instance: instance.to_string(),
            ports: None,
            receive_errors: 0,
        })
    }

    /// Whether it is attached now.
    pub fn attached(&self) -> bool {
        self.ports.is_some()
    }

    fn attach(&mut self) -> Result<(), MonitorError> {
        let node = ipc::node(&format!("{NODE_NAME}-{}", std::process::id()))?;
        let i = self.instance.as_str();
        let state = ipc::subscriber::<StateSample>(&node, i, Topic::State, BUFFER)?;
        let command = ipc::subscriber::<CommandSample>(&node, i, Topic::Command, BUFFER)?;
        let timing = ipc::subscriber::<TimingSample>(&node, i, Topic::Timing, BUFFER)?;
        let tick = ipc::subscriber::<TickSample>(&node, i, Topic::Tick, BUFFER)?;
        self.ports = Some(Ports {
            state,
            command,
            timing,
            tick,
            last_state: Instant::now(),
            final_at: None,
            last_described: None,
            last_status: None,
            node,
        });
        Ok(())
    }

    /// Attaches if a run is alive, drains every subscriber into `model`, reads the run
    /// descriptions and the logger's live counts now and then, and detaches when the run is over (module doc).
    pub fn poll(&mut self, model: &mut Model) -> Result<Status, MonitorError> {
        if self.ports.is_none() {
            if !run_alive(&self.instance)? {
                return Ok(Status::Waiting);
            }
            self.attach()?;
        }
        let Some(p) = self.ports.as_mut() else {
            return Ok(Status::Waiting);
        };
        let mut n = 0u64;
        let mut errors = 0u64;
        macro_rules! drain {
            ($sub:expr, $feed:ident) => {
                loop {
                    match $sub.receive() {
                        Ok(Some(s)) => {
                            let v = *s.payload();
                            drop(s);
                            model.$feed(&v);
                            n += 1;
                        }
                        Ok(None) => break,
                        Err(_) => {
                            errors += 1;
                            break;
                        }
                    }
                }
            };
        }
        // The state first: a new run's first state resets the model before its
        // commands and ticks arrive.
        loop {
            match p.state.receive() {
                Ok(Some(s)) => {
                    let v = *s.payload();
                    drop(s);
                    if v.flags & shared::sample::state_flags::FINAL != 0 {
                        p.final_at.get_or_insert_with(Instant::now);
                    } else {
                        p.final_at = None;
                    }
                    p.last_state = Instant::now();
                    model.state(&v);
                    n += 1;
                }
                Ok(None) => break,
                Err(_) => {
                    errors += 1;
                    break;
                }
            }
        }
        drain!(p.command, command);
        drain!(p.timing, timing);
        drain!(p.tick, tick);
        self.receive_errors += errors;
        if p.last_described
            .is_none_or(|t| t.elapsed() >= DESCRIBE_EVERY)
        {
            p.last_described = Some(Instant::now());
            for topic in [Topic::SourceDescription, Topic::ControllerDescription] {
                if let Ok(Some(d)) = describe::read(&p.node, &self.instance, topic) {
                    model.describe(&d);
                }
            }
        }
        if p.last_status.is_none_or(|t| t.elapsed() >= STATUS_EVERY) {
            p.last_status = Some(Instant::now());
            if let Ok(Some(s)) = logstatus::read(&p.node, &self.instance) {
                model.logger_status(&s);
            }
        }
        let ended = p.final_at.is_some_and(|t| t.elapsed() >= FINAL_GRACE);
        let quiet = p.last_state.elapsed() >= QUIET && !run_alive(&self.instance)?;
        if ended || quiet {
            model.flush();
            self.ports = None;
        }
        Ok(Status::Attached(n))
    }
}
