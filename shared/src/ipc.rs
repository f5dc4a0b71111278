//! Opening the DP instance's iceoryx2 services with one set of settings, so that every
//! process (plant, bridge, controller, logger) agrees on them.
//!
//! Each topic has exactly one publisher: a second plant (or controller) on the same
//! instance is refused by iceoryx2 when it creates its publisher, and
//! [`IpcError::Busy`] says so. Publishers use safe overflow (the oldest unread sample is
//! overwritten): a slow subscriber such as the logger never slows the control loop; it
//! detects the loss as a gap in `seq`.

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use crate::service::{service_name, InstanceNameError, Topic};

/// The iceoryx2 service flavour used by every process (inter-process, shared memory).
pub type Svc = ipc::Service;

/// A publisher of `T`.
pub type Pub<T> = Publisher<Svc, T, ()>;
/// A subscriber of `T`.
pub type Sub<T> = Subscriber<Svc, T, ()>;
/// An event notifier.
pub type Notif = Notifier<Svc>;
/// An event listener.
pub type Listen = Listener<Svc>;
/// An iceoryx2 node.
pub type IpcNode = Node<Svc>;

/// Largest subscriber buffer any subscriber may ask for (the logger's).
pub const MAX_BUFFER: usize = 4096;
/// Subscribers allowed per topic (controller, logger, tools, tests).
pub const MAX_SUBSCRIBERS: usize = 8;

/// IPC failures, each with the service it concerns.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// The instance name is not usable.
    #[error(transparent)]
    Instance(#[from] InstanceNameError),
    /// Another process already publishes this topic on this instance.
    #[error("{service}: another process already publishes here (is a second plant or controller running on this instance?): {detail}")]
    Busy {
        /// Service name.
        service: String,
        /// iceoryx2's message.
        detail: String,
    },
    /// The service exists with another sample layout (different build) or settings.
    #[error("{service}: cannot open: {detail} (a process built with a different sample layout or settings is running on this instance?)")]
    Incompatible {
        /// Service name.
        service: String,
        /// iceoryx2's message.
        detail: String,
    },
    /// Anything else iceoryx2 reported.
    #[error("{service}: {detail}")]
    Other {
        /// Service name (or `node`).
        service: String,
        /// iceoryx2's message.
        detail: String,
    },
}

fn other(service: &str, e: impl core::fmt::Debug) -> IpcError {
    IpcError::Other {
        service: service.to_string(),
        detail: format!("{e:?}"),
    }
}

/// Creates this process's iceoryx2 node; dead nodes of crashed processes are cleaned up
/// by iceoryx2 when services are opened.
pub fn node(name: &str) -> Result<Node<Svc>, IpcError> {
    // iceoryx2 warns on stdout/stderr that no config file exists; the defaults are ours.
    set_log_level(LogLevel::Error);
    let node_name = NodeName::new(name).map_err(|e| other("node", e))?;
    NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| other("node", e))
}

/// Opens (or creates) the publish-subscribe service of `topic` for payload `T`.
pub fn pubsub<T: ZeroCopySend + core::fmt::Debug + 'static>(
    node: &Node<Svc>,
    instance: &str,
    topic: Topic,
) -> Result<(String, PubSubFactory<Svc, T, ()>), IpcError> {
    let name = service_name(instance, topic)?;
    let sname: ServiceName = name.as_str().try_into().map_err(|e| other(&name, e))?;
    let f = node
        .service_builder(&sname)
        .publish_subscribe::<T>()
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .subscriber_max_buffer_size(MAX_BUFFER)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| IpcError::Incompatible {
            service: name.clone(),
            detail: format!("{e:?}"),
        })?;
    Ok((name, f))
}

/// The one publisher of `topic`.
pub fn publisher<T: ZeroCopySend + core::fmt::Debug + 'static>(
    node: &Node<Svc>,
    instance: &str,
    topic: Topic,
) -> Result<Publisher<Svc, T, ()>, IpcError> {
    let (name, f) = pubsub::<T>(node, instance, topic)?;
    f.publisher_builder().create().map_err(|e| IpcError::Busy {
        service: name,
        detail: format!("{e:?}"),
    })
}

/// A subscriber of `topic` with a buffer of `buffer` samples (at most [`MAX_BUFFER`]).
pub fn subscriber<T: ZeroCopySend + core::fmt::Debug + 'static>(
    node: &Node<Svc>,
    instance: &str,
    topic: Topic,
    buffer: usize,
) -> Result<Subscriber<Svc, T, ()>, IpcError> {
    let (name, f) = pubsub::<T>(node, instance, topic)?;
    f.subscriber_builder()
        .buffer_size(buffer.clamp(1, MAX_BUFFER))
        .create()
        .map_err(|e| other(&name, e))
}

fn event_service(
    node: &Node<Svc>,
    instance: &str,
    topic: Topic,
) -> Result<
    (
        String,
        iceoryx2::service::port_factory::event::PortFactory<Svc>,
    ),
    IpcError,
> {
    let name = service_name(instance, topic)?;
    let sname: ServiceName = name.as_str().try_into().map_err(|e| other(&name, e))?;
    let f = node
        .service_builder(&sname)
        .event()
        .open_or_create()
        .map_err(|e| IpcError::Incompatible {
            service: name.clone(),
            detail: format!("{e:?}"),
        })?;
    Ok((name, f))
}

/// A notifier on the event service paired with a topic (`StateEvent`, `CommandEvent`).
pub fn notifier(node: &Node<Svc>, instance: &str, topic: Topic) -> Result<Notifier<Svc>, IpcError> {
    let (name, f) = event_service(node, instance, topic)?;
    f.notifier_builder().create().map_err(|e| other(&name, e))
}

/// A listener on the event service paired with a topic.
pub fn listener(node: &Node<Svc>, instance: &str, topic: Topic) -> Result<Listener<Svc>, IpcError> {
    let (name, f) = event_service(node, instance, topic)?;
    f.listener_builder().create().map_err(|e| other(&name, e))
}

/// Sends one sample (loan, write, send), with no allocation.
pub fn send<T: ZeroCopySend + core::fmt::Debug + Copy + 'static>(
    p: &Publisher<Svc, T, ()>,
    value: T,
) -> Result<(), IpcError> {
    let s = p.loan_uninit().map_err(|e| other("publisher", e))?;
    s.write_payload(value)
        .send()
        .map(|_| ())
        .map_err(|e| other("publisher", e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::StateSample;

    fn unique(tag: &str) -> String {
        format!(
            "t-{tag}-{}-{}",
            std::process::id(),
            crate::clock::monotonic_ns() % 1_000_000_007
        )
    }

    #[test]
    fn a_published_state_reaches_a_subscriber() {
        let inst = unique("rt");
        let n = node("test").unwrap();
        let sub = subscriber::<StateSample>(&n, &inst, Topic::State, 4).unwrap();
        let pubr = publisher::<StateSample>(&n, &inst, Topic::State).unwrap();
        let s = StateSample {
            seq: 7,
            x: 1.5,
            ..Default::default()
        };
        send(&pubr, s).unwrap();
        let got = sub.receive().unwrap().map(|x| *x.payload());
        assert_eq!(got, Some(s));
    }

    #[test]
    fn a_second_publisher_on_the_same_instance_is_busy() {
        let inst = unique("busy");
        let n = node("test").unwrap();
        let _first = publisher::<StateSample>(&n, &inst, Topic::State).unwrap();
        let second = publisher::<StateSample>(&n, &inst, Topic::State);
        match second {
            Err(IpcError::Busy { service, .. }) => assert!(service.ends_with("/state")),
            other => panic!("expected Busy, got {other:?}"),
        }
    }

    #[test]
    fn a_different_layout_on_the_same_service_is_incompatible() {
        #[derive(Debug, Clone, Copy, ZeroCopySend)]
        #[type_name("dp::StateSample/v0-test")]
        #[repr(C)]
        struct OldState {
            seq: u64,
        }
        let inst = unique("layout");
        let n = node("test").unwrap();
        let _p = publisher::<StateSample>(&n, &inst, Topic::State).unwrap();
        let e = publisher::<OldState>(&n, &inst, Topic::State).unwrap_err();
        assert!(matches!(e, IpcError::Incompatible { .. }), "{e}");
    }
}
