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

use iceoryx2::node::NodeCreationFailure;
use iceoryx2::port::listener::ListenerCreateError;
use iceoryx2::port::notifier::NotifierCreateError;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::{LoanError, SendError};
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;

use crate::cli::CliError;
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

/// IPC failures, each with the service it concerns and iceoryx2's own error as source.
///
/// [`IpcError::is_bad_input`] splits them for the exit code: a bad instance name, an
/// instance already served by another plant or controller, or an instance whose running
/// processes were built with another sample layout or other settings are the user's to
/// fix (exit 2); everything else is a runtime failure (exit 1).
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// The instance name is not usable.
    #[error(transparent)]
    Instance(#[from] InstanceNameError),
    /// A node name iceoryx2 does not accept.
    #[error("{name:?} is not a valid iceoryx2 node name: {source}")]
    NodeName {
        /// The name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: SemanticStringError,
    },
    /// A service name iceoryx2 does not accept (e.g. too long an instance name).
    #[error("{name:?} is not a valid iceoryx2 service name: {source}")]
    ServiceName {
        /// The name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: iceoryx2::service::service_name::ServiceNameError,
    },
    /// The node could not be created.
    #[error("iceoryx2 node {name:?} could not be created: {source}")]
    Node {
        /// Node name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: NodeCreationFailure,
    },
    /// The service exists with another payload type: the processes already on this
    /// instance were built with a different layout of the sample (its fingerprinted type
    /// name, size or alignment differ).
    #[error(
        "{service}: refused: the processes on this instance use another layout of the \
         sample {sample} (this build's type is {type_name}; rebuild them from the same \
         sources or use another --instance): {source}"
    )]
    IncompatibleSample {
        /// Service name.
        service: String,
        /// The sample's base name (e.g. `dp::StateSample/v1`).
        sample: &'static str,
        /// This build's full type name, fingerprint included.
        type_name: &'static str,
        /// iceoryx2's error.
        #[source]
        source: PublishSubscribeOpenOrCreateError,
    },
    /// The service exists with other settings (buffer sizes, publishers, overflow).
    #[error(
        "{service}: refused: the service exists with other settings (a process of \
         another version on this instance?): {source}"
    )]
    IncompatibleSettings {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: PublishSubscribeOpenOrCreateError,
    },
    /// The publish-subscribe service could not be opened or created for another reason.
    #[error("{service}: cannot open or create the service: {source}")]
    Service {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: PublishSubscribeOpenOrCreateError,
    },
    /// The event service could not be opened or created.
    #[error("{service}: cannot open or create the event service: {source}")]
    Event {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: EventOpenOrCreateError,
    },
    /// iceoryx2's records of a service could not be read.
    #[error("{service}: cannot read the service's records: {detail}")]
    Discovery {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// Another process already publishes this topic on this instance.
    #[error(
        "{service}: another process already publishes here (is a second plant or \
         controller running on this instance?)"
    )]
    Busy {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: PublisherCreateError,
    },
    /// The publisher could not be created for another reason.
    #[error("{service}: cannot create the publisher: {source}")]
    Publisher {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: PublisherCreateError,
    },
    /// The subscriber could not be created.
    #[error("{service}: cannot create the subscriber: {source}")]
    Subscriber {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: SubscriberCreateError,
    },
    /// The notifier could not be created.
    #[error("{service}: cannot create the notifier: {source}")]
    Notifier {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: NotifierCreateError,
    },
    /// The listener could not be created.
    #[error("{service}: cannot create the listener: {source}")]
    Listener {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: ListenerCreateError,
    },
    /// No sample could be loaned from the publisher's shared memory.
    #[error("cannot loan a sample to publish: {0}")]
    Loan(#[source] LoanError),
    /// A loaned sample could not be sent.
    #[error("cannot send a sample: {0}")]
    Send(#[source] SendError),
}

impl IpcError {
    /// Whether the failure is the user's input to fix (exit code 2): the instance name,
    /// a busy instance, or processes of another build on it. Otherwise a runtime
    /// failure (exit code 1).
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            IpcError::Instance(_)
                | IpcError::NodeName { .. }
                | IpcError::ServiceName { .. }
                | IpcError::Busy { .. }
                | IpcError::IncompatibleSample { .. }
                | IpcError::IncompatibleSettings { .. }
        )
    }
}

/// A live process attached to one of an instance's services ([`instance_users`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InstanceUser {
    /// Its iceoryx2 node name (`plant`, `controller`, …), or `?` if unreadable.
    pub node: String,
    /// Its process id (0 if unreadable).
    pub pid: i32,
}

impl std::fmt::Display for InstanceUser {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} (pid {})", self.node, self.pid)
    }
}

/// The live processes using `instance`: every node that is alive and attached to one
/// of its services (the four topics, their events, the run descriptions, the logger's
/// status), each once.
/// Nodes of dead processes do not count (iceoryx2 cleans their resources up when the
/// services are next opened). Only reads iceoryx2's service and node records: it
/// creates no node, service or port, so it cannot disturb the run it finds.
pub fn instance_users(instance: &str) -> Result<Vec<InstanceUser>, IpcError> {
    use iceoryx2::node::NodeView;
    let topics = [
        (Topic::State, MessagingPattern::PublishSubscribe),
        (Topic::Command, MessagingPattern::PublishSubscribe),
        (Topic::Timing, MessagingPattern::PublishSubscribe),
        (Topic::Tick, MessagingPattern::PublishSubscribe),
        (Topic::StateEvent, MessagingPattern::Event),
        (Topic::CommandEvent, MessagingPattern::Event),
        (Topic::SourceDescription, MessagingPattern::Blackboard),
        (Topic::ControllerDescription, MessagingPattern::Blackboard),
        (Topic::LoggerStatus, MessagingPattern::Blackboard),
    ];
    set_log_level(LogLevel::Error);
    let mut users: Vec<InstanceUser> = Vec::new();
    for (topic, pattern) in topics {
        let name = service_name(instance, topic)?;
        let sname = service_name_of(&name)?;
        let details =
            <Svc as Service>::details(&sname, Config::global_config(), pattern).map_err(|e| {
                IpcError::Discovery {
                    service: name.clone(),
                    detail: e.to_string(),
                }
            })?;
        let nodes = details
            .and_then(|d| d.dynamic_details)
            .map(|d| d.nodes)
            .unwrap_or_default();
        for n in nodes {
            if let NodeState::Alive(view) = n {
                let user = match view.details() {
                    Some(d) => InstanceUser {
                        node: d.name().to_string(),
                        pid: d.process_id().value(),
                    },
                    None => InstanceUser {
                        node: "?".into(),
                        pid: 0,
                    },
                };
                if !users.contains(&user) {
                    users.push(user);
                }
            }
        }
    }
    Ok(users)
}

impl From<IpcError> for CliError {
    fn from(e: IpcError) -> Self {
        if e.is_bad_input() {
            CliError::BadInput(e.to_string())
        } else {
            CliError::Failed(e.to_string())
        }
    }
}

fn service_name_of(name: &str) -> Result<ServiceName, IpcError> {
    name.try_into().map_err(|source| IpcError::ServiceName {
        name: name.to_string(),
        source,
    })
}

/// Creates this process's iceoryx2 node; dead nodes of crashed processes are cleaned up
/// by iceoryx2 when services are opened.
pub fn node(name: &str) -> Result<Node<Svc>, IpcError> {
    // iceoryx2 warns on stdout/stderr that no config file exists; the defaults are ours.
    set_log_level(LogLevel::Error);
    let node_name = NodeName::new(name).map_err(|source| IpcError::NodeName {
        name: name.to_string(),
        source,
    })?;
    NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|source| IpcError::Node {
            name: name.to_string(),
            source,
        })
}

/// The base of a fingerprinted type name: `dp::StateSample/v1#…` → `dp::StateSample/v1`.
fn sample_base(type_name: &'static str) -> &'static str {
    type_name.split('#').next().unwrap_or(type_name)
}

/// Classifies a failure to open or create a publish-subscribe service.
fn pubsub_error<T: ZeroCopySend>(service: &str, e: PublishSubscribeOpenOrCreateError) -> IpcError {
    use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError as O;
    let service = service.to_string();
    match e {
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(O::IncompatibleTypes) => {
            // SAFETY: type_name only returns the type's constant name.
            let type_name = unsafe { <T as ZeroCopySend>::type_name() };
            IpcError::IncompatibleSample {
                service,
                sample: sample_base(type_name),
                type_name,
                source: e,
            }
        }
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
            O::IncompatibleMessagingPattern
            | O::IncompatibleAttributes
            | O::IncompatibleOverflowBehavior
            | O::DoesNotSupportRequestedMinBufferSize
            | O::DoesNotSupportRequestedMinHistorySize
            | O::DoesNotSupportRequestedMinSubscriberBorrowedSamples
            | O::DoesNotSupportRequestedAmountOfPublishers
            | O::DoesNotSupportRequestedAmountOfSubscribers
            | O::DoesNotSupportRequestedAmountOfNodes,
        ) => IpcError::IncompatibleSettings { service, source: e },
        _ => IpcError::Service { service, source: e },
    }
}

/// Opens (or creates) the publish-subscribe service of `topic` for payload `T`.
pub fn pubsub<T: ZeroCopySend + core::fmt::Debug + 'static>(
    node: &Node<Svc>,
    instance: &str,
    topic: Topic,
) -> Result<(String, PubSubFactory<Svc, T, ()>), IpcError> {
    let name = service_name(instance, topic)?;
    let sname = service_name_of(&name)?;
    let f = node
        .service_builder(&sname)
        .publish_subscribe::<T>()
        .max_publishers(1)
        .max_subscribers(MAX_SUBSCRIBERS)
        .subscriber_max_buffer_size(MAX_BUFFER)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| pubsub_error::<T>(&name, e))?;
    Ok((name, f))
}

/// The one publisher of `topic`.
pub fn publisher<T: ZeroCopySend + core::fmt::Debug + 'static>(
    node: &Node<Svc>,
    instance: &str,
    topic: Topic,
) -> Result<Publisher<Svc, T, ()>, IpcError> {
    let (service, f) = pubsub::<T>(node, instance, topic)?;
    f.publisher_builder()
        .create()
        .map_err(|source| match source {
            PublisherCreateError::ExceedsMaxSupportedPublishers => {
                IpcError::Busy { service, source }
            }
            _ => IpcError::Publisher { service, source },
        })
}

/// A subscriber of `topic` with a buffer of `buffer` samples (at most [`MAX_BUFFER`]).
pub fn subscriber<T: ZeroCopySend + core::fmt::Debug + 'static>(
    node: &Node<Svc>,
    instance: &str,
    topic: Topic,
    buffer: usize,
) -> Result<Subscriber<Svc, T, ()>, IpcError> {
    let (service, f) = pubsub::<T>(node, instance, topic)?;
    f.subscriber_builder()
        .buffer_size(buffer.clamp(1, MAX_BUFFER))
        .create()
        .map_err(|source| IpcError::Subscriber { service, source })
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
    let sname = service_name_of(&name)?;
    let f = node
        .service_builder(&sname)
        .event()
        .open_or_create()
        .map_err(|source| IpcError::Event {
            service: name.clone(),
            source,
        })?;
    Ok((name, f))
}

/// A notifier on the event service paired with a topic (`StateEvent`, `CommandEvent`).
pub fn notifier(node: &Node<Svc>, instance: &str, topic: Topic) -> Result<Notifier<Svc>, IpcError> {
    let (service, f) = event_service(node, instance, topic)?;
    f.notifier_builder()
        .create()
        .map_err(|source| IpcError::Notifier { service, source })
}

/// A listener on the event service paired with a topic.
pub fn listener(node: &Node<Svc>, instance: &str, topic: Topic) -> Result<Listener<Svc>, IpcError> {
    let (service, f) = event_service(node, instance, topic)?;
    f.listener_builder()
        .create()
        .map_err(|source| IpcError::Listener { service, source })
}

/// An event listener waited on the cheap way: a non-blocking drain, then `ppoll` on its
/// file descriptor.
///
/// The listener's own `timed_wait` costs seven system calls a wake-up on Linux (it
/// switches the Unix datagram socket to blocking and back with two `fcntl` pairs and sets
/// `SO_RCVTIMEO` before each receive, then receives until the queue is empty), and the
/// kernel rounds that receive timeout up to scheduler ticks (a 2.2 ms wait measured
/// 7–12 ms). Here the socket stays non-blocking and `ppoll`'s timeout is a
/// high-resolution timer; and the notifications are drained *before* the wait, not
/// after the wake-up, so between the wake-up and the caller's work there is one system
/// call (`ppoll` returning), as with a blocking socket receive. The drain runs while the
/// other side is still working on its answer.
pub struct EventWait {
    listener: Listener<Svc>,
    fd: i32,
}

impl EventWait {
    /// Waits on `listener`.
    pub fn new(listener: Listener<Svc>) -> Self {
        // SAFETY: the descriptor stays owned by the listener, which lives as long as
        // `self`; it is only polled here, never closed or read.
        let fd = unsafe { listener.file_descriptor().native_handle() };
        Self { listener, fd }
    }

    /// Drains the notifications received so far, then returns at once if `pending()`
    /// (the caller's queue has what it waits for), else blocks until a notification
    /// comes or `timeout_ns` has passed. May return early (a signal): the caller
    /// re-checks its queue and clock.
    ///
    /// No notification is lost: a sample published after `pending()` looked is followed
    /// by a notification the drain did not take, which ends the wait.
    pub fn wait(&self, timeout_ns: u64, pending: impl FnOnce() -> bool) {
        let _ = self.listener.try_wait(|_| {});
        if pending() {
            return;
        }
        poll_readable(self.fd, timeout_ns);
    }
}

/// Waits until `fd` is readable or `timeout_ns` has passed (`ppoll`, high-resolution
/// timeout). Interrupted waits and errors just return: the caller re-checks.
pub fn poll_readable(fd: i32, timeout_ns: u64) {
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: (timeout_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (timeout_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask.
    unsafe {
        libc::ppoll(&mut pfd, 1, &ts, std::ptr::null());
    }
}

/// Sends one sample (loan, write, send), with no allocation.
pub fn send<T: ZeroCopySend + core::fmt::Debug + Copy + 'static>(
    p: &Publisher<Svc, T, ()>,
    value: T,
) -> Result<(), IpcError> {
    let s = p.loan_uninit().map_err(IpcError::Loan)?;
    s.write_payload(value)
        .send()
        .map(|_| ())
        .map_err(IpcError::Send)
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

    /// Catches an event wait that does not return on a notification (it would sit out
    /// its 60 s timeout), that leaves earlier notifications undrained (a wait with
    /// nothing pending would return at once instead of blocking for its 20 ms), or that
    /// blocks although its caller's queue already holds a sample whose notification the
    /// drain took (a lost wake-up: again the 60 s). The bounds are one-sided, so a slow
    /// machine cannot fail them.
    #[test]
    fn an_event_wait_drains_checks_the_queue_and_returns_on_a_notification() {
        let inst = unique("ev");
        let n = node("test").unwrap();
        let wait = EventWait::new(listener(&n, &inst, Topic::StateEvent).unwrap());
        let notif = notifier(&n, &inst, Topic::StateEvent).unwrap();
        let sub = subscriber::<StateSample>(&n, &inst, Topic::State, 4).unwrap();
        let pubr = publisher::<StateSample>(&n, &inst, Topic::State).unwrap();
        let long = std::time::Duration::from_secs(30);
        for _ in 0..3 {
            notif.notify().unwrap();
        }
        let t = std::time::Instant::now();
        wait.wait(20_000_000, || false);
        assert!(
            t.elapsed() >= std::time::Duration::from_millis(20),
            "returned after {:?}: the three notifications were not drained",
            t.elapsed()
        );
        // A sample and its notification before the wait: the drain takes the
        // notification, the queue check sees the sample.
        send(&pubr, StateSample::default()).unwrap();
        notif.notify().unwrap();
        let t = std::time::Instant::now();
        wait.wait(60_000_000_000, || sub.has_samples().unwrap_or(true));
        assert!(
            t.elapsed() < long,
            "a pending sample waited {:?}",
            t.elapsed()
        );
        // A notification during the wait ends it.
        let t = std::time::Instant::now();
        std::thread::scope(|sc| {
            let inst = inst.clone();
            sc.spawn(move || {
                let n = node("test-notifier").unwrap();
                let notif = notifier(&n, &inst, Topic::StateEvent).unwrap();
                std::thread::sleep(std::time::Duration::from_millis(50));
                notif.notify().unwrap();
            });
            wait.wait(60_000_000_000, || false);
        });
        assert!(
            t.elapsed() < long,
            "a notification waited {:?}",
            t.elapsed()
        );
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
            Err(e @ IpcError::Busy { .. }) => {
                assert!(e.is_bad_input(), "a busy instance is the user's to fix");
                assert!(e.to_string().contains("/state"), "{e}");
                assert!(
                    std::error::Error::source(&e).is_some(),
                    "iceoryx2's error kept"
                );
            }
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
        assert!(matches!(e, IpcError::IncompatibleSample { .. }), "{e}");
    }

    mod v_a {
        #[derive(Debug, Clone, Copy)]
        #[repr(C)]
        pub struct Same {
            pub seq: u64,
            pub x: f64,
        }
        crate::wire_type!(Same, "dp::StateSample/v1", { seq: u64, x: f64 });
    }
    mod v_b {
        /// The same size, alignment and base name as `v_a::Same`, fields swapped.
        #[derive(Debug, Clone, Copy)]
        #[repr(C)]
        pub struct Same {
            pub x: f64,
            pub seq: u64,
        }
        crate::wire_type!(Same, "dp::StateSample/v1", { x: f64, seq: u64 });
    }

    /// Two definitions of one sample, same size, same alignment, same `/v1` name, fields
    /// reordered: the second is refused at connect with a message naming the sample, and
    /// classified as bad input. Catches a type name without the layout fingerprint (the
    /// two would connect and misread each other) and an open failure reported as
    /// anything but a layout mismatch.
    #[test]
    fn a_same_size_reordered_sample_is_refused_naming_the_sample() {
        assert_eq!(
            core::mem::size_of::<v_a::Same>(),
            core::mem::size_of::<v_b::Same>()
        );
        let inst = unique("fp");
        let n = node("test").unwrap();
        let _p = publisher::<v_a::Same>(&n, &inst, Topic::State).unwrap();
        let e = subscriber::<v_b::Same>(&n, &inst, Topic::State, 4).unwrap_err();
        match &e {
            IpcError::IncompatibleSample {
                sample, type_name, ..
            } => {
                assert_eq!(*sample, "dp::StateSample/v1");
                assert_eq!(*type_name, v_b::Same::TYPE_NAME);
            }
            other => panic!("expected IncompatibleSample, got {other:?}"),
        }
        let msg = e.to_string();
        assert!(
            msg.contains("dp::StateSample/v1") && msg.contains("layout"),
            "{msg}"
        );
        assert!(e.is_bad_input());
        assert_eq!(CliError::from(e).exit_code(), 2);
        // The matching definition still connects.
        subscriber::<v_a::Same>(&n, &inst, Topic::State, 4).unwrap();
    }

    /// Catches runtime failures classified as bad input (a mid-run IPC failure must
    /// exit 1, not 2).
    #[test]
    fn runtime_failures_are_not_bad_input() {
        let e = IpcError::Send(SendError::ConnectionBrokenSinceSenderNoLongerExists);
        assert!(!e.is_bad_input());
        assert_eq!(CliError::from(e).exit_code(), 1);
        let e = IpcError::Loan(LoanError::OutOfMemory);
        assert_eq!(CliError::from(e).exit_code(), 1);
    }
}
