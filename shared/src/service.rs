//! iceoryx2 service names: `dp/<instance>/<topic>`.
//!
//! Every run has an instance name (default `default`); tests use a unique one each so
//! that parallel runs never share shared memory.

/// Instance used when none is given.
pub const DEFAULT_INSTANCE: &str = "default";

/// The topics a DP instance publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// Plant (or sensor bridge) → controller, logger: [`crate::StateSample`].
    State,
    /// Controller → plant, logger: [`crate::CommandSample`].
    Command,
    /// Controller → logger: [`crate::TimingSample`].
    Timing,
    /// Plant → logger: [`crate::sample::TickSample`].
    Tick,
    /// Event service paired with `State` (wake-ups).
    StateEvent,
    /// Event service paired with `Command` (wake-ups).
    CommandEvent,
    /// Blackboard with the state source's run description ([`crate::describe`]).
    SourceDescription,
    /// Blackboard with the controller's run description ([`crate::describe`]).
    ControllerDescription,
    /// Blackboard with the logger's live counts ([`crate::logstatus`]).
    LoggerStatus,
}

impl Topic {
    fn suffix(self) -> &'static str {
        match self {
            Topic::State => "state",
            Topic::Command => "command",
            Topic::Timing => "timing",
            Topic::Tick => "tick",
            Topic::StateEvent => "state/event",
            Topic::CommandEvent => "command/event",
            Topic::SourceDescription => "describe/source",
            Topic::ControllerDescription => "describe/controller",
            Topic::LoggerStatus => "logger/status",
        }
    }
}

/// Error for an instance name that cannot be part of a service name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid instance name {0:?}: use 1-64 characters from [A-Za-z0-9_-]")]
pub struct InstanceNameError(pub String);

/// Checks that an instance name is 1–64 characters of `[A-Za-z0-9_-]`.
pub fn validate_instance(instance: &str) -> Result<(), InstanceNameError> {
    let ok = !instance.is_empty()
        && instance.len() <= 64
        && instance
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(InstanceNameError(instance.to_string()))
    }
}

/// The full service name of `topic` for `instance`, e.g. `dp/default/state`.
pub fn service_name(instance: &str, topic: Topic) -> Result<String, InstanceNameError> {
    validate_instance(instance)?;
    Ok(format!("dp/{instance}/{}", topic.suffix()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_design_scheme() {
        assert_eq!(
            service_name("default", Topic::State).unwrap(),
            "dp/default/state"
        );
        assert_eq!(
            service_name("t-1", Topic::Command).unwrap(),
            "dp/t-1/command"
        );
        assert_eq!(service_name("x", Topic::Timing).unwrap(), "dp/x/timing");
        assert_eq!(
            service_name("x", Topic::StateEvent).unwrap(),
            "dp/x/state/event"
        );
        assert_eq!(
            service_name("x", Topic::ControllerDescription).unwrap(),
            "dp/x/describe/controller"
        );
    }

    #[test]
    fn bad_instance_names_are_rejected() {
        for bad in ["", "a/b", "white space", &"x".repeat(65)] {
            assert!(service_name(bad, Topic::State).is_err(), "{bad:?}");
        }
    }
}
