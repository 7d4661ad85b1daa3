//! iceoryx2 services for the wire payloads: pose in, robot state in, hazard flags out,
//! predictions out — each a publish-subscribe service paired with an event service of the
//! same name for wake-ups.
//!
//! Input → output: [`ServiceNames`] + [`Capacities`] → an [`Ipc`] node that hands out
//! [`Sender`]s (publisher + notifier) and [`Receiver`]s (subscriber + listener) for
//! [`PoseFrame`], [`RobotState`], [`HazardFlags`] and [`Prediction`]. Called by `forewarn run`
//! ([`crate::run`]), `replay`, `robot-sim`, `demo`, the latency tools and the tests.
//!
//! # Service layout (DESIGN.md §3)
//! | service (default name)  | payload        | publishers | overflow | buffer (default) |
//! |-------------------------|----------------|------------|----------|------------------|
//! | `forewarn/pose`         | [`PoseFrame`]  | [`Capacities::max_trackers`] (1) | no: publisher retries, bounded | 256 |
//! | `forewarn/robot`        | [`RobotState`] | 1: the robot loop | yes (newest wins) | 4 |
//! | `forewarn/hazard`       | [`HazardFlags`]| 1: the sidecar | yes (newest wins) | 256 |
//! | `forewarn/prediction`   | [`Prediction`] | 1: the sidecar | yes (newest wins) | 4 |
//!
//! Pose frames are never overwritten in the sidecar's queue: a full queue makes the pose
//! publisher retry for up to [`Capacities::pose_backpressure`] and then fail that send with
//! [`IpcSendError::NotDelivered`] (counted and logged by the publisher), so every frame that
//! was sent is answered. The output services overwrite the oldest sample when a reader falls
//! behind, so a stuck reader can never stall the sidecar; every [`HazardFlags`] carries its own
//! `seq`, so a reader sees such a gap.
//!
//! # One writer, and who creates the services
//! iceoryx2 refuses a publisher (or notifier) beyond a service's slots, so a stray process
//! cannot publish flags next to the sidecar's ([`SINGLE_WRITER`]). Capacities are fixed when a
//! service is created. The sidecar's node ([`Ipc::open_sidecar`], [`Role::Sidecar`]) creates
//! the services, or checks that one it finds has exactly its settings and refuses to start
//! otherwise ([`IpcSetupError::Settings`] names the setting). Every other node ([`Ipc::open`])
//! opens a service asking only for its payload type and overflow behaviour, so it never asks
//! for more than the sidecar created, and creates it with its own [`Capacities`] only when it
//! does not exist yet; a peer in another language opens the sidecar's services the same way
//! (`examples/python/peer.py`). Only the sidecar's node publishes flags and predictions. This
//! is an accident guard, not a defence against a hostile process of the same user
//! (docs/threat-model.md).
//!
//! # Publisher ids
//! [`Receiver::receive_with_origin`] returns each sample's [`PublisherOrigin`], for a control
//! loop that latches STOP when the publisher of its flags changes.
//!
//! # Dead nodes
//! [`Ipc::open`] removes what dead iceoryx2 nodes (killed processes) left behind before it
//! opens any service, and logs how many it found.
//!
//! # Cost and allocation
//! Setup allocates. [`Sender::send`] is `loan_uninit → write_payload → send → notify`: one copy
//! of the payload into shared memory, no heap allocation in forewarn's code (iceoryx2 0.10's
//! `loan_uninit` allocates a small shared-state object per sample internally; see issue 7).
//! [`Receiver::receive`] copies the payload out of shared memory.

use core::fmt;
use core::time::Duration;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event as event_factory, publish_subscribe as ps_factory};

use crate::wire::{HazardFlags, PoseFrame, Prediction, RobotState};

/// The iceoryx2 service flavour used throughout: inter-process, shared memory.
pub type IpcService = ipc::Service;

/// Service names (each is used for a publish-subscribe and an event service).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    /// Pose frames in (default `forewarn/pose`).
    pub pose: String,
    /// Robot state in (default `forewarn/robot`).
    pub robot: String,
    /// Hazard flags out (default `forewarn/hazard`).
    pub hazard: String,
    /// Predictions out (default `forewarn/prediction`).
    pub prediction: String,
}

impl Default for ServiceNames {
    fn default() -> Self {
        Self::with_prefix("forewarn")
    }
}

impl ServiceNames {
    /// `<prefix>/pose`, `<prefix>/robot`, `<prefix>/hazard`, `<prefix>/prediction`.
    pub fn with_prefix(prefix: &str) -> Self {
        Self {
            pose: format!("{prefix}/pose"),
            robot: format!("{prefix}/robot"),
            hazard: format!("{prefix}/hazard"),
            prediction: format!("{prefix}/prediction"),
        }
    }

    /// Checks every name is a valid iceoryx2 service name; the error names the offender.
    pub fn check(&self) -> Result<(), IpcSetupError> {
        for (topic, name) in self.iter() {
            service_name(topic, name)?;
        }
        Ok(())
    }

    fn iter(&self) -> [(Topic, &str); 4] {
        [
            (Topic::Pose, self.pose.as_str()),
            (Topic::Robot, self.robot.as_str()),
            (Topic::Hazard, self.hazard.as_str()),
            (Topic::Prediction, self.prediction.as_str()),
        ]
    }
}

/// Capacities fixed when the services are created: the sidecar creates its four services with
/// them and, finding a service another process created, refuses to start unless it has exactly
/// these settings ([`IpcSetupError::Settings`]). A peer that creates a service first (it starts
/// before the sidecar) creates it with its own `Capacities`, so peers and sidecar must agree;
/// a peer that opens an existing service asks for nothing beyond its payload type and overflow
/// behaviour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Capacities {
    /// Queue length of a pose subscriber (frames buffered before the publisher must wait).
    pub pose_buffer: usize,
    /// Queue length of a robot-state subscriber.
    pub robot_buffer: usize,
    /// Queue length of a hazard-flags subscriber.
    pub hazard_buffer: usize,
    /// Queue length of a prediction subscriber.
    pub prediction_buffer: usize,
    /// Pose publishers (trackers) the pose service takes at once; a further one is refused by
    /// iceoryx2 at publisher creation. The robot, hazard and prediction services take
    /// [`SINGLE_WRITER`] publisher each.
    pub max_trackers: usize,
    /// Subscribers per service.
    pub max_subscribers: usize,
    /// Listeners per event service.
    pub max_event_ports: usize,
    /// Nodes (processes) per service.
    pub max_nodes: usize,
    /// How long a pose publisher retries on a full subscriber queue before it gives up on
    /// that frame for that subscriber.
    pub pose_backpressure: Duration,
}

/// Publishers (and event notifiers) of the robot, hazard and prediction services: one writer
/// each — the robot's control loop, and the sidecar twice. A second publisher on one of them
/// is refused by iceoryx2 itself (`ExceedsMaxSupportedPublishers`). This guards against
/// accidents and stray processes, not against a hostile process of the same user
/// (docs/threat-model.md).
pub const SINGLE_WRITER: usize = 1;

impl Default for Capacities {
    fn default() -> Self {
        Self {
            pose_buffer: 256,
            robot_buffer: 4,
            hazard_buffer: 256,
            prediction_buffer: 4,
            max_trackers: 1,
            max_subscribers: 8,
            max_event_ports: 16,
            max_nodes: 16,
            pose_backpressure: Duration::from_millis(100),
        }
    }
}

impl Capacities {
    /// How the publish-subscribe service of `topic` is built.
    pub fn shape(&self, topic: Topic) -> ServiceShape {
        let (buffer, safe_overflow) = match topic {
            Topic::Pose => (self.pose_buffer, false),
            Topic::Robot => (self.robot_buffer, true),
            Topic::Hazard => (self.hazard_buffer, true),
            Topic::Prediction => (self.prediction_buffer, true),
        };
        ServiceShape {
            buffer,
            safe_overflow,
            max_publishers: self.writers(topic),
            max_subscribers: self.max_subscribers,
            max_nodes: self.max_nodes,
        }
    }

    /// Publishers (and notifiers) the service of `topic` takes.
    pub fn writers(&self, topic: Topic) -> usize {
        match topic {
            Topic::Pose => self.max_trackers,
            Topic::Robot | Topic::Hazard | Topic::Prediction => SINGLE_WRITER,
        }
    }
}

/// Which service an error or counter refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// Pose frames.
    Pose,
    /// Robot state.
    Robot,
    /// Hazard flags.
    Hazard,
    /// Predictions.
    Prediction,
}

impl fmt::Display for Topic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Topic::Pose => "pose",
            Topic::Robot => "robot",
            Topic::Hazard => "hazard",
            Topic::Prediction => "prediction",
        })
    }
}

/// Setting up the node, a service or a port failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IpcSetupError {
    /// Another live sidecar already publishes hazard flags on this service.
    #[error(
        "another sidecar is already running: the hazard service {name:?} already has {publishers} \
         live publisher(s); stop it or choose other service names (--service-prefix)"
    )]
    AlreadyServed {
        /// The hazard service name.
        name: String,
        /// Live publishers found.
        publishers: usize,
    },
    /// A service name is not valid for iceoryx2.
    #[error("invalid {topic} service name {name:?}: {cause}")]
    ServiceName {
        /// Which service.
        topic: Topic,
        /// The name given.
        name: String,
        /// What iceoryx2 said.
        cause: String,
    },
    /// The node name is not valid.
    #[error("invalid iceoryx2 node name {name:?}: {cause}")]
    NodeName {
        /// The name given.
        name: String,
        /// What iceoryx2 said.
        cause: String,
    },
    /// The iceoryx2 node could not be created (shared memory or permissions unavailable?).
    #[error("cannot create the iceoryx2 node {name:?}: {cause} (is /dev/shm writable?)")]
    Node {
        /// Node name.
        name: String,
        /// What iceoryx2 said.
        cause: String,
    },
    /// A publish-subscribe or event service could not be opened or created.
    #[error("cannot open or create the {kind} service {name:?} ({topic}): {cause}")]
    Service {
        /// Which service.
        topic: Topic,
        /// `publish-subscribe` or `event`.
        kind: &'static str,
        /// Its name.
        name: String,
        /// What iceoryx2 said.
        cause: String,
    },
    /// A service that another process created has a setting that differs from what this
    /// process needs: for the sidecar, any setting that is not exactly its own.
    #[error(
        "the {kind} service {name:?} ({topic}) already exists with {setting} = {existing}, but {} needs {expected}: \
         another process created it with other settings. Stop the processes that use it and start the sidecar first, \
         or give every process the same [ipc] settings",
        .role.who()
    )]
    Settings {
        /// Which service.
        topic: Topic,
        /// `publish-subscribe` or `event`.
        kind: &'static str,
        /// Its name.
        name: String,
        /// The setting that differs (`max_publishers`, `subscriber buffer`, …).
        setting: &'static str,
        /// Its value in the existing service.
        existing: String,
        /// The value this process creates it with.
        expected: String,
        /// Which side found it.
        role: Role,
    },
    /// Every writer slot of a service is taken: the pose service takes `ipc.max_trackers`
    /// publishers, the others one.
    #[error(
        "cannot create a {port} on the {topic} service {name:?}: it takes {max} and that is taken \
         (another process publishes there; the pose service takes ipc.max_trackers publishers, \
         robot, hazard and prediction one each)"
    )]
    WritersTaken {
        /// Which service.
        topic: Topic,
        /// `publisher` or `notifier`.
        port: &'static str,
        /// Service name.
        name: String,
        /// Writers the service takes.
        max: usize,
    },
    /// Hazard flags and predictions are published by the sidecar's node only
    /// ([`Ipc::open_sidecar`]).
    #[error("only the sidecar publishes on the {topic} service {name:?} (open its node with Ipc::open_sidecar)")]
    NotSidecar {
        /// Which service.
        topic: Topic,
        /// Service name.
        name: String,
    },
    /// A port (publisher, subscriber, notifier, listener) could not be created.
    #[error("cannot create a {port} on the {topic} service {name:?}: {cause}")]
    Port {
        /// Which service.
        topic: Topic,
        /// Port kind.
        port: &'static str,
        /// Service name.
        name: String,
        /// What iceoryx2 said.
        cause: String,
    },
}

/// Sending one sample failed. Small and `Copy`: it is returned on the per-frame path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IpcSendError {
    /// No shared-memory sample could be loaned (all in flight).
    Loan,
    /// The sample was not delivered to every subscriber (queue full past the retry bound,
    /// or a broken connection).
    NotDelivered,
    /// The sample was sent but the wake-up notification failed.
    Notify,
}

impl fmt::Display for IpcSendError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            IpcSendError::Loan => "no shared-memory sample available to loan",
            IpcSendError::NotDelivered => "sample not delivered to every subscriber",
            IpcSendError::Notify => "wake-up notification failed",
        })
    }
}

impl core::error::Error for IpcSendError {}

/// Receiving failed. Small and `Copy`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IpcReceiveError {
    /// Too many samples borrowed at once (cannot happen with [`Receiver::receive`], which
    /// returns each sample at once).
    ExceedsMaxBorrows,
    /// The connection to a publisher failed.
    Connection,
    /// Consuming wake-up notifications failed.
    Listener,
}

impl fmt::Display for IpcReceiveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            IpcReceiveError::ExceedsMaxBorrows => "too many samples borrowed",
            IpcReceiveError::Connection => "connection to a publisher failed",
            IpcReceiveError::Listener => "reading wake-up notifications failed",
        })
    }
}

impl core::error::Error for IpcReceiveError {}

/// What the dead-node cleanup at start found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CleanupReport {
    /// Dead nodes whose resources were removed.
    pub cleaned: u64,
    /// Dead nodes that could not be removed (permissions, or another process cleaning).
    pub failed: u64,
    /// Nodes alive at the time (including this one).
    pub alive: u64,
}

/// iceoryx2 logs to the console on its own; keep it to errors unless `IOX2_LOG_LEVEL` says
/// otherwise (forewarn logs what matters through `tracing`).
fn quiet_iceoryx2_log() {
    iceoryx2::prelude::set_log_level_from_env_or(LogLevel::Error);
}

fn service_name(topic: Topic, name: &str) -> Result<ServiceName, IpcSetupError> {
    ServiceName::new(name).map_err(|e| IpcSetupError::ServiceName { topic, name: name.to_string(), cause: format!("{e:?}") })
}

/// How a publish-subscribe service is built (fixed when it is created).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceShape {
    /// Queue length of each subscriber.
    pub buffer: usize,
    /// Overwrite the oldest sample when a subscriber's queue is full (else the publisher's
    /// backpressure strategy applies).
    pub safe_overflow: bool,
    /// Publishers per service (also the notifiers of its event service).
    pub max_publishers: usize,
    /// Subscribers per service.
    pub max_subscribers: usize,
    /// Nodes per service.
    pub max_nodes: usize,
}

/// History kept for late subscribers: none (a late reader must not act on an old level).
const HISTORY: usize = 0;
/// Samples a subscriber may hold at once ([`Receiver::receive`] returns each at once).
const BORROWED: usize = 2;

/// Which side of the services an [`Ipc`] node is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The sidecar: it owns the four services. It creates them, or, finding one that another
    /// process created, checks that every setting is exactly its own and refuses to start
    /// otherwise ([`IpcSetupError::Settings`]).
    Sidecar,
    /// Every other process (tracker, robot loop, viewer, tools, tests): it opens a service
    /// asking only for its payload type and overflow behaviour — never for more publishers,
    /// queue or nodes than the sidecar created — and creates it with its own [`Capacities`]
    /// only when it does not exist yet.
    Peer,
}

impl Role {
    fn who(&self) -> &'static str {
        match self {
            Role::Sidecar => "the sidecar",
            Role::Peer => "this process",
        }
    }
}

/// How long opening or creating one service may take when other processes create or remove it
/// at the same moment (iceoryx2 reports such a race as "hangs in creation", "is marked for
/// destruction" or "already exists"; each is retried).
const SERVICE_SETUP_LIMIT: Duration = Duration::from_secs(5);

/// What a failed open or create attempt means for the next attempt.
enum Attempt<T> {
    Done(T),
    /// The service does not exist: create it.
    Missing,
    /// Another process is creating or removing it (what iceoryx2 said): try again shortly.
    Busy(String),
    Failed(String),
}

fn retry_setup<F, T>(
    topic: Topic,
    kind: &'static str,
    name: &str,
    mut open: impl FnMut() -> Attempt<F>,
    mut create: impl FnMut() -> Attempt<F>,
    check: impl Fn(&F) -> Result<T, IpcSetupError>,
) -> Result<(F, T), IpcSetupError> {
    let fail = |cause: String| IpcSetupError::Service { topic, kind, name: name.to_string(), cause };
    let t0 = std::time::Instant::now();
    loop {
        let found = match open() {
            Attempt::Missing => create(),
            other => other,
        };
        match found {
            Attempt::Done(f) => {
                let t = check(&f)?;
                return Ok((f, t));
            }
            Attempt::Failed(cause) => return Err(fail(cause)),
            Attempt::Missing => {}
            Attempt::Busy(cause) => {
                if t0.elapsed() > SERVICE_SETUP_LIMIT {
                    return Err(fail(format!(
                        "{cause} for {SERVICE_SETUP_LIMIT:?} (another process creating or removing it, or what a killed \
                         process left behind: `iox2 service list`, files under /dev/shm and /tmp/iceoryx2)"
                    )));
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        }
    }
}

fn settings_err(
    topic: Topic,
    kind: &'static str,
    name: &str,
    role: Role,
) -> impl Fn(&'static str, String, String) -> IpcSetupError {
    let name = name.to_string();
    move |setting, existing, expected| IpcSetupError::Settings {
        topic,
        kind,
        name: name.clone(),
        setting,
        existing,
        expected,
        role,
    }
}

/// Opens the publish-subscribe service `name` for `T`, or creates it with `shape`, and checks
/// what it found as `role` requires ([`Role`]). `topic` only names the service in errors.
///
/// # Errors
/// [`IpcSetupError::ServiceName`], [`IpcSetupError::Service`] (cannot open or create; other
/// payload type) or [`IpcSetupError::Settings`] (exists with other settings).
fn open_publish_subscribe<T: fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<IpcService>,
    topic: Topic,
    name: &str,
    shape: &ServiceShape,
    role: Role,
) -> Result<ps_factory::PortFactory<IpcService, T, ()>, IpcSetupError> {
    use iceoryx2::service::builder::publish_subscribe::{PublishSubscribeCreateError as C, PublishSubscribeOpenError as O};
    let sn = service_name(topic, name)?;
    let kind = "publish-subscribe";
    let open = || match node.service_builder(&sn).publish_subscribe::<T>().open() {
        Ok(f) => Attempt::Done(f),
        Err(O::DoesNotExist) => Attempt::Missing,
        Err(e @ (O::HangsInCreation | O::IsMarkedForDestruction | O::ServiceInCorruptedState)) => Attempt::Busy(format!("{e:?}")),
        Err(O::IncompatibleTypes) => Attempt::Failed(format!(
            "it exists with another payload type than {} ({} bytes): a peer of another forewarn version?",
            core::any::type_name::<T>(),
            core::mem::size_of::<T>()
        )),
        Err(e) => Attempt::Failed(format!("{e:?}")),
    };
    let create = || match node
        .service_builder(&sn)
        .publish_subscribe::<T>()
        .enable_safe_overflow(shape.safe_overflow)
        .subscriber_max_buffer_size(shape.buffer)
        .history_size(HISTORY)
        .subscriber_max_borrowed_samples(BORROWED)
        .max_publishers(shape.max_publishers)
        .max_subscribers(shape.max_subscribers)
        .max_nodes(shape.max_nodes)
        .create()
    {
        Ok(f) => Attempt::Done(f),
        Err(e @ (C::AlreadyExists | C::IsBeingCreatedByAnotherInstance | C::HangsInCreation)) => Attempt::Busy(format!("{e:?}")),
        Err(e) => Attempt::Failed(format!("{e:?}")),
    };
    let differs = settings_err(topic, kind, name, role);
    let check = |f: &ps_factory::PortFactory<IpcService, T, ()>| -> Result<(), IpcSetupError> {
        use iceoryx2::service::port_factory::PortFactory as _;
        let c = f.static_config();
        let mut found: Vec<(&'static str, String, String)> =
            vec![("safe overflow", c.has_safe_overflow().to_string(), shape.safe_overflow.to_string())];
        if role == Role::Sidecar {
            let counts = [
                ("max_publishers", c.max_publishers(), shape.max_publishers),
                ("subscriber buffer", c.subscriber_max_buffer_size(), shape.buffer),
                ("max_subscribers", c.max_subscribers(), shape.max_subscribers),
                ("max_nodes", c.max_nodes(), shape.max_nodes),
                ("history", c.history_size(), HISTORY),
                ("borrowed samples", c.subscriber_max_borrowed_samples(), BORROWED),
            ];
            found.extend(counts.iter().map(|&(k, a, b)| (k, a.to_string(), b.to_string())));
        }
        match found.into_iter().find(|(_, a, b)| a != b) {
            Some((setting, existing, expected)) => Err(differs(setting, existing, expected)),
            None => Ok(()),
        }
    };
    retry_setup(topic, kind, name, open, create, check).map(|(f, ())| f)
}

/// Opens the event service `name`, or creates it with `notifiers` notifiers and `listeners`
/// listeners, and checks what it found as `role` requires.
fn open_event(
    node: &Node<IpcService>,
    topic: Topic,
    name: &str,
    notifiers: usize,
    listeners: usize,
    max_nodes: usize,
    role: Role,
) -> Result<event_factory::PortFactory<IpcService>, IpcSetupError> {
    use iceoryx2::service::builder::event::{EventCreateError as C, EventOpenError as O};
    let sn = service_name(topic, name)?;
    let kind = "event";
    let open = || match node.service_builder(&sn).event().open() {
        Ok(f) => Attempt::Done(f),
        Err(O::DoesNotExist) => Attempt::Missing,
        Err(e @ (O::HangsInCreation | O::IsMarkedForDestruction | O::ServiceInCorruptedState)) => Attempt::Busy(format!("{e:?}")),
        Err(e) => Attempt::Failed(format!("{e:?}")),
    };
    let create = || match node
        .service_builder(&sn)
        .event()
        .max_notifiers(notifiers)
        .max_listeners(listeners)
        .max_nodes(max_nodes)
        .create()
    {
        Ok(f) => Attempt::Done(f),
        Err(e @ (C::AlreadyExists | C::IsBeingCreatedByAnotherInstance)) => Attempt::Busy(format!("{e:?}")),
        Err(e) => Attempt::Failed(format!("{e:?}")),
    };
    let differs = settings_err(topic, kind, name, role);
    let check = |f: &event_factory::PortFactory<IpcService>| -> Result<(), IpcSetupError> {
        use iceoryx2::service::port_factory::PortFactory as _;
        if role != Role::Sidecar {
            return Ok(());
        }
        let c = f.static_config();
        let counts = [
            ("max_notifiers", c.max_notifiers(), notifiers),
            ("max_listeners", c.max_listeners(), listeners),
            ("max_nodes", c.max_nodes(), max_nodes),
        ];
        if let Some(&(setting, a, b)) = counts.iter().find(|(_, a, b)| a != b) {
            return Err(differs(setting, a.to_string(), b.to_string()));
        }
        if let Some(d) = c.deadline() {
            return Err(differs("deadline", format!("{d:?}"), "none".into()));
        }
        Ok(())
    };
    retry_setup(topic, kind, name, open, create, check).map(|(f, ())| f)
}

/// A forewarn iceoryx2 node with the service names and capacities every port is made with.
pub struct Ipc {
    node: Node<IpcService>,
    names: ServiceNames,
    caps: Capacities,
    role: Role,
    cleanup: CleanupReport,
}

impl fmt::Debug for Ipc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Ipc")
            .field("node", &self.node.name())
            .field("names", &self.names)
            .field("caps", &self.caps)
            .field("role", &self.role)
            .finish()
    }
}

impl Ipc {
    /// A peer's node ([`Role::Peer`]): a tracker, a robot loop, a viewer, a tool, a test.
    /// Creates the node `node_name`, removes what dead nodes left behind, and checks the names.
    ///
    /// iceoryx2 installs its SIGINT/SIGTERM handler with the node; [`Ipc::termination_requested`]
    /// and a [`WaitSet`] report such a signal.
    ///
    /// # Errors
    /// [`IpcSetupError`] naming the node or service that failed.
    pub fn open(node_name: &str, names: &ServiceNames, caps: &Capacities) -> Result<Self, IpcSetupError> {
        Self::open_as(node_name, names, caps, Role::Peer)
    }

    /// The sidecar's node ([`Role::Sidecar`]): as [`Ipc::open`], and every service it opens
    /// must have exactly the settings of `caps` ([`IpcSetupError::Settings`] otherwise).
    ///
    /// # Errors
    /// As [`Ipc::open`].
    pub fn open_sidecar(node_name: &str, names: &ServiceNames, caps: &Capacities) -> Result<Self, IpcSetupError> {
        Self::open_as(node_name, names, caps, Role::Sidecar)
    }

    fn open_as(node_name: &str, names: &ServiceNames, caps: &Capacities, role: Role) -> Result<Self, IpcSetupError> {
        names.check()?;
        quiet_iceoryx2_log();
        let nn = NodeName::new(node_name)
            .map_err(|e| IpcSetupError::NodeName { name: node_name.to_string(), cause: format!("{e:?}") })?;
        let node = NodeBuilder::new()
            .name(&nn)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<IpcService>()
            .map_err(|e| IpcSetupError::Node { name: node_name.to_string(), cause: format!("{e:?}") })?;
        let mut ipc = Self { node, names: names.clone(), caps: *caps, role, cleanup: CleanupReport::default() };
        ipc.cleanup = ipc.cleanup_dead_nodes();
        Ok(ipc)
    }

    /// Removes the resources of every dead iceoryx2 node (processes that were killed) and
    /// counts the nodes alive. Called by [`Ipc::open`]; cheap enough to call again.
    pub fn cleanup_dead_nodes(&self) -> CleanupReport {
        let mut alive = 0u64;
        let mut dead = 0u64;
        let listed = Node::<IpcService>::list(self.node.config(), |state| {
            match state {
                NodeState::Alive(_) => alive += 1,
                NodeState::Dead(_) => dead += 1,
                _ => {}
            }
            CallbackProgression::Continue
        });
        if let Err(e) = listed {
            tracing::warn!("listing iceoryx2 nodes failed: {e:?}");
        }
        let state = self.node.blocking_cleanup_dead_nodes(Duration::from_millis(500));
        if dead > 0 || state.cleanups > 0 || state.failed_cleanups > 0 {
            tracing::info!(
                dead_found = dead,
                cleaned = state.cleanups,
                failed = state.failed_cleanups,
                "removed resources of dead iceoryx2 nodes"
            );
        }
        CleanupReport { cleaned: state.cleanups, failed: state.failed_cleanups, alive }
    }

    /// What the cleanup in [`Ipc::open`] found.
    pub fn cleanup_report(&self) -> CleanupReport {
        self.cleanup
    }

    /// The underlying node (for a [`WaitSet`] or [`Node::wait`]).
    pub fn node(&self) -> &Node<IpcService> {
        &self.node
    }

    /// The service names in use.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// The capacities in use.
    pub fn capacities(&self) -> &Capacities {
        &self.caps
    }

    /// True once SIGINT or SIGTERM was received. Sleeps for `pause` first (zero: just checks).
    pub fn termination_requested(&self, pause: Duration) -> bool {
        self.node.wait(pause).is_err()
    }

    fn ps_service<T: fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: Topic,
    ) -> Result<ps_factory::PortFactory<IpcService, T, ()>, IpcSetupError> {
        open_publish_subscribe::<T>(&self.node, topic, self.name_of(topic), &self.caps.shape(topic), self.role)
    }

    fn event_service(&self, topic: Topic) -> Result<event_factory::PortFactory<IpcService>, IpcSetupError> {
        let c = &self.caps;
        open_event(&self.node, topic, self.name_of(topic), c.writers(topic), c.max_event_ports, c.max_nodes, self.role)
    }

    /// Which side of the services this node is on.
    pub fn role(&self) -> Role {
        self.role
    }

    fn name_of(&self, topic: Topic) -> &str {
        match topic {
            Topic::Pose => &self.names.pose,
            Topic::Robot => &self.names.robot,
            Topic::Hazard => &self.names.hazard,
            Topic::Prediction => &self.names.prediction,
        }
    }

    fn taken(&self, topic: Topic, port: &'static str) -> IpcSetupError {
        IpcSetupError::WritersTaken { topic, port, name: self.name_of(topic).to_string(), max: self.caps.writers(topic) }
    }

    fn port_err(&self, topic: Topic, port: &'static str, cause: impl fmt::Debug) -> IpcSetupError {
        IpcSetupError::Port { topic, port, name: self.name_of(topic).to_string(), cause: format!("{cause:?}") }
    }

    fn sender<T: fmt::Debug + ZeroCopySend + Copy + 'static>(&self, topic: Topic) -> Result<Sender<T>, IpcSetupError> {
        if matches!(topic, Topic::Hazard | Topic::Prediction) && self.role != Role::Sidecar {
            return Err(IpcSetupError::NotSidecar { topic, name: self.name_of(topic).to_string() });
        }
        let service = self.ps_service::<T>(topic)?;
        if topic == Topic::Hazard {
            // One sidecar per set of services: a second one would answer every frame twice.
            // Publishers of dead processes were removed by the dead-node cleanup in `open`.
            use iceoryx2::service::port_factory::PortFactory as _;
            let existing = service.dynamic_config().number_of_publishers();
            if existing > 0 {
                return Err(IpcSetupError::AlreadyServed { name: self.name_of(topic).to_string(), publishers: existing });
            }
        }
        let event = self.event_service(topic)?;
        let builder = service.publisher_builder().max_loaned_samples(2);
        let discarded = Arc::new(AtomicU64::new(0));
        let builder = if topic == Topic::Pose {
            let limit = self.caps.pose_backpressure;
            let flag = Arc::clone(&discarded);
            builder.backpressure_strategy(BackpressureStrategy::RetryUntilDelivered).set_backpressure_handler(
                move |info: &BackpressureInfo| {
                    if info.elapsed_time >= limit {
                        flag.fetch_add(1, Ordering::Relaxed);
                        BackpressureAction::DiscardData
                    } else {
                        BackpressureAction::Retry
                    }
                },
            )
        } else {
            builder
        };
        let publisher = builder.create().map_err(|e| match e {
            iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers => self.taken(topic, "publisher"),
            e => self.port_err(topic, "publisher", e),
        })?;
        let notifier = event.notifier_builder().create().map_err(|e| match e {
            iceoryx2::port::notifier::NotifierCreateError::ExceedsMaxSupportedNotifiers => self.taken(topic, "notifier"),
            e => self.port_err(topic, "notifier", e),
        })?;
        Ok(Sender { publisher, notifier, topic, discarded, _service: service, _event: event })
    }

    fn receiver<T: fmt::Debug + ZeroCopySend + Copy + 'static>(&self, topic: Topic) -> Result<Receiver<T>, IpcSetupError> {
        let service = self.ps_service::<T>(topic)?;
        let event = self.event_service(topic)?;
        let subscriber = service.subscriber_builder().create().map_err(|e| self.port_err(topic, "subscriber", e))?;
        let listener = event.listener_builder().create().map_err(|e| self.port_err(topic, "listener", e))?;
        Ok(Receiver { subscriber, listener, topic, _service: service, _event: event })
    }

    /// Publisher of pose frames (a tracker, `replay`, a peer).
    pub fn pose_sender(&self) -> Result<Sender<PoseFrame>, IpcSetupError> {
        self.sender(Topic::Pose)
    }
    /// Subscriber of pose frames (the sidecar).
    pub fn pose_receiver(&self) -> Result<Receiver<PoseFrame>, IpcSetupError> {
        self.receiver(Topic::Pose)
    }
    /// Publisher of robot state (the robot loop, `robot-sim`).
    pub fn robot_sender(&self) -> Result<Sender<RobotState>, IpcSetupError> {
        self.sender(Topic::Robot)
    }
    /// Subscriber of robot state (the sidecar).
    pub fn robot_receiver(&self) -> Result<Receiver<RobotState>, IpcSetupError> {
        self.receiver(Topic::Robot)
    }
    /// Publisher of hazard flags (the sidecar).
    pub fn hazard_sender(&self) -> Result<Sender<HazardFlags>, IpcSetupError> {
        self.sender(Topic::Hazard)
    }
    /// Subscriber of hazard flags (the robot loop, a viewer, the tests).
    pub fn hazard_receiver(&self) -> Result<Receiver<HazardFlags>, IpcSetupError> {
        self.receiver(Topic::Hazard)
    }
    /// Publisher of predictions (the sidecar).
    pub fn prediction_sender(&self) -> Result<Sender<Prediction>, IpcSetupError> {
        self.sender(Topic::Prediction)
    }
    /// Subscriber of predictions (viewers, `demo`).
    pub fn prediction_receiver(&self) -> Result<Receiver<Prediction>, IpcSetupError> {
        self.receiver(Topic::Prediction)
    }
}

/// A publisher and the notifier that wakes its readers.
pub struct Sender<T: fmt::Debug + ZeroCopySend + Copy + 'static> {
    publisher: Publisher<IpcService, T, ()>,
    notifier: Notifier<IpcService>,
    topic: Topic,
    /// Deliveries given up by the backpressure handler (pose only), ever.
    discarded: Arc<AtomicU64>,
    _service: ps_factory::PortFactory<IpcService, T, ()>,
    _event: event_factory::PortFactory<IpcService>,
}

impl<T: fmt::Debug + ZeroCopySend + Copy + 'static> fmt::Debug for Sender<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Sender").field("topic", &self.topic).finish()
    }
}

impl<T: fmt::Debug + ZeroCopySend + Copy + 'static> Sender<T> {
    /// Writes `value` into a loaned shared-memory sample, sends it and notifies the readers.
    /// Returns the number of subscribers it reached.
    ///
    /// # Errors
    /// [`IpcSendError`]; on `Notify` the sample was delivered.
    ///
    /// # Allocation
    /// None in forewarn's code.
    pub fn send(&self, value: &T) -> Result<usize, IpcSendError> {
        let n = self.send_quiet(value)?;
        self.notify()?;
        Ok(n)
    }

    /// Sends without notifying (to batch several samples under one wake-up).
    ///
    /// # Errors
    /// [`IpcSendError::Loan`] or [`IpcSendError::NotDelivered`].
    pub fn send_quiet(&self, value: &T) -> Result<usize, IpcSendError> {
        let before = self.discarded.load(Ordering::Relaxed);
        let sample = self.publisher.loan_uninit().map_err(|_| IpcSendError::Loan)?;
        let sample = sample.write_payload(*value);
        let n = sample.send().map_err(|e| match e {
            iceoryx2::port::SendError::LoanError(_) => IpcSendError::Loan,
            _ => IpcSendError::NotDelivered,
        })?;
        if self.discarded.load(Ordering::Relaxed) != before {
            return Err(IpcSendError::NotDelivered);
        }
        Ok(n)
    }

    /// Deliveries this sender gave up on (full subscriber queue past the retry bound).
    pub fn discarded(&self) -> u64 {
        self.discarded.load(Ordering::Relaxed)
    }

    /// Wakes every listener of this service.
    ///
    /// # Errors
    /// [`IpcSendError::Notify`].
    pub fn notify(&self) -> Result<(), IpcSendError> {
        self.notifier.notify().map(|_| ()).map_err(|_| IpcSendError::Notify)
    }

    /// Which service this sends on.
    pub fn topic(&self) -> Topic {
        self.topic
    }
}

/// The publisher a received sample came from: iceoryx2's system-wide unique publisher port id
/// (`UniquePublisherId`; pid, creation time and a counter). Every sample of one publisher port
/// carries the same origin; two publisher ports — in two processes, or one process restarted —
/// never share one. iceoryx2 takes it from the connection the sample arrived on (the publisher
/// registered in the service), not from a field the publisher writes into the sample.
///
/// `Copy`, compared and hashed as a `u128`; `u128::from(origin)` for logs and other languages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PublisherOrigin(u128);

impl PublisherOrigin {
    /// The id as a number.
    pub fn value(self) -> u128 {
        self.0
    }
}

impl From<PublisherOrigin> for u128 {
    fn from(o: PublisherOrigin) -> u128 {
        o.0
    }
}

impl fmt::Display for PublisherOrigin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:032x}", self.0)
    }
}

/// A subscriber and the listener that is woken when new samples arrive.
pub struct Receiver<T: fmt::Debug + ZeroCopySend + Copy + 'static> {
    subscriber: Subscriber<IpcService, T, ()>,
    listener: Listener<IpcService>,
    topic: Topic,
    _service: ps_factory::PortFactory<IpcService, T, ()>,
    _event: event_factory::PortFactory<IpcService>,
}

impl<T: fmt::Debug + ZeroCopySend + Copy + 'static> fmt::Debug for Receiver<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Receiver").field("topic", &self.topic).finish()
    }
}

impl<T: fmt::Debug + ZeroCopySend + Copy + 'static> Receiver<T> {
    /// The oldest queued sample, copied out, or `None` when the queue is empty.
    ///
    /// # Errors
    /// [`IpcReceiveError`].
    ///
    /// # Allocation
    /// None in forewarn's code.
    pub fn receive(&self) -> Result<Option<T>, IpcReceiveError> {
        Ok(self.receive_with_origin()?.map(|(value, _)| value))
    }

    /// As [`Receiver::receive`], with the [`PublisherOrigin`] of the publisher that sent the
    /// sample. A robot control loop keeps the origin of the `HazardFlags` it acts on and latches
    /// STOP when it changes (README, "For robot control loops").
    ///
    /// # Errors
    /// [`IpcReceiveError`].
    ///
    /// # Allocation
    /// None in forewarn's code.
    pub fn receive_with_origin(&self) -> Result<Option<(T, PublisherOrigin)>, IpcReceiveError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some((*sample.payload(), PublisherOrigin(sample.origin().value())))),
            Ok(None) => Ok(None),
            Err(iceoryx2::port::ReceiveError::ExceedsMaxBorrows) => Err(IpcReceiveError::ExceedsMaxBorrows),
            Err(_) => Err(IpcReceiveError::Connection),
        }
    }

    /// True when a sample is queued (a look without taking it: the sidecar's spin before a
    /// frame is due polls this).
    ///
    /// # Errors
    /// [`IpcReceiveError::Connection`].
    ///
    /// # Allocation
    /// None.
    pub fn has_samples(&self) -> Result<bool, IpcReceiveError> {
        self.subscriber.has_samples().map_err(|_| IpcReceiveError::Connection)
    }

    /// Consumes pending wake-up notifications (call after a wake-up, before draining the
    /// queue with [`Receiver::receive`]). Returns how many there were.
    ///
    /// # Errors
    /// [`IpcReceiveError::Listener`].
    pub fn consume_wakeups(&self) -> Result<u64, IpcReceiveError> {
        self.listener.try_wait(|_| {}).map_err(|_| IpcReceiveError::Listener)
    }

    /// Blocks up to `timeout` for a wake-up (simple clients; the sidecar waits on
    /// [`Receiver::listener`] directly). Returns the number of notifications.
    ///
    /// # Errors
    /// [`IpcReceiveError::Listener`] (also on SIGINT/SIGTERM).
    pub fn wait_wakeup(&self, timeout: Duration) -> Result<u64, IpcReceiveError> {
        let mut n = 0u64;
        self.listener.timed_wait(|_| n += 1, timeout).map_err(|_| IpcReceiveError::Listener)?;
        Ok(n)
    }

    /// The listener, to wait on (`Listener::timed_wait`) or attach to a [`WaitSet`].
    pub fn listener(&self) -> &Listener<IpcService> {
        &self.listener
    }

    /// Which service this receives from.
    pub fn topic(&self) -> Topic {
        self.topic
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::ALL_JOINTS_VALID;

    fn unique(tag: &str) -> ServiceNames {
        ServiceNames::with_prefix(&format!("forewarn-test-{tag}-{}", std::process::id()))
    }

    #[test]
    fn pose_frames_and_flags_round_trip_through_shared_memory() {
        let names = unique("roundtrip");
        let caps = Capacities::default();
        let ipc = Ipc::open_sidecar("forewarn-ipc-test", &names, &caps).expect("open node");
        let rx = ipc.pose_receiver().expect("pose receiver");
        let tx = ipc.pose_sender().expect("pose sender");
        for seq in 1..=100u64 {
            let mut f =
                PoseFrame { seq, stamp_ns: seq * 1000, person: (seq % 3) as u32, valid: ALL_JOINTS_VALID, ..Default::default() };
            f.joints[9] = [seq as f32, -1.0, 0.5];
            assert_eq!(tx.send(&f), Ok(1));
        }
        assert!(rx.consume_wakeups().expect("wake-ups") >= 1);
        let mut got = Vec::new();
        while let Some(f) = rx.receive().expect("receive") {
            got.push(f);
        }
        assert_eq!(got.len(), 100);
        for (i, f) in got.iter().enumerate() {
            assert_eq!(f.seq, i as u64 + 1);
            assert_eq!(f.person, ((i + 1) % 3) as u32);
            assert_eq!(f.joints[9], [(i + 1) as f32, -1.0, 0.5]);
        }

        let hrx = ipc.hazard_receiver().expect("hazard receiver");
        let htx = ipc.hazard_sender().expect("hazard sender");
        let flags = HazardFlags { seq: 7, pose_seq: 42, level: 1, reasons: 0b101, ..Default::default() };
        htx.send(&flags).expect("send flags");
        assert_eq!(hrx.wait_wakeup(Duration::from_secs(1)), Ok(1));
        assert_eq!(hrx.receive(), Ok(Some(flags)));
        assert_eq!(hrx.receive(), Ok(None));
    }

    #[test]
    fn full_pose_queue_fails_the_send_after_the_retry_bound() {
        let names = unique("backpressure");
        let caps = Capacities { pose_buffer: 4, pose_backpressure: Duration::from_millis(5), ..Default::default() };
        let ipc = Ipc::open("forewarn-ipc-bp", &names, &caps).expect("open node");
        let rx = ipc.pose_receiver().expect("pose receiver");
        let tx = ipc.pose_sender().expect("pose sender");
        // A subscriber's side of a connection comes up on its first receive call.
        assert_eq!(rx.receive(), Ok(None));
        let f = PoseFrame::default();
        for _ in 0..4 {
            assert_eq!(tx.send(&f), Ok(1));
        }
        assert_eq!(tx.send(&f), Err(IpcSendError::NotDelivered));
        assert_eq!(tx.discarded(), 1);
        // The queued four are intact, nothing was overwritten.
        let mut n = 0;
        while rx.receive().expect("receive").is_some() {
            n += 1;
        }
        assert_eq!(n, 4);
    }

    #[test]
    fn invalid_service_name_is_named_in_the_error() {
        let names = ServiceNames { pose: String::new(), ..ServiceNames::default() };
        let err = Ipc::open("forewarn-ipc-bad", &names, &Capacities::default()).expect_err("empty name");
        let msg = err.to_string();
        assert!(msg.contains("pose service name"), "{msg}");
    }

    /// A raw iceoryx2 node of its own, as a process that does not use this module would have.
    fn foreign_node(name: &str) -> Node<IpcService> {
        quiet_iceoryx2_log();
        NodeBuilder::new().name(&NodeName::new(name).expect("node name")).create::<IpcService>().expect("foreign node")
    }

    #[test]
    fn a_foreign_process_may_read_the_hazard_service_but_cannot_publish_on_it() {
        let names = unique("single-writer");
        let caps = Capacities::default();
        let sidecar = Ipc::open_sidecar("forewarn-ipc-sw-sidecar", &names, &caps).expect("sidecar node");
        let tx = sidecar.hazard_sender().expect("the sidecar's hazard sender");

        // Opened with nothing asked beyond the payload type, as a stray script would.
        let node = foreign_node("forewarn-ipc-sw-stray");
        let sn = ServiceName::new(&names.hazard).expect("name");
        let service = node.service_builder(&sn).publish_subscribe::<HazardFlags>().open().expect("open hazard");
        let sub = service.subscriber_builder().create().expect("a foreign subscriber is fine");
        let refused = service.publisher_builder().create().map(|_| ()).expect_err("a second publisher");
        assert_eq!(refused, iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers);
        let ev = node.service_builder(&sn).event().open().expect("open hazard event");
        assert!(ev.notifier_builder().create().is_err(), "a second hazard notifier");

        // The sidecar's publisher still reaches the foreign reader.
        assert_eq!(sub.receive().map(|s| s.is_none()), Ok(true));
        let flags = HazardFlags { seq: 1, level: 2, ..Default::default() };
        assert_eq!(tx.send(&flags), Ok(1));
        assert_eq!(sub.receive().expect("receive").map(|s| *s.payload()), Some(flags));

        // Through this module a peer is refused before it reaches iceoryx2, and a second
        // robot loop is refused by iceoryx2 with a message that says what is taken.
        let peer = Ipc::open("forewarn-ipc-sw-peer", &names, &caps).expect("peer node");
        let err = peer.hazard_sender().expect_err("a peer publishing hazard flags");
        assert!(matches!(err, IpcSetupError::NotSidecar { topic: Topic::Hazard, .. }), "{err}");
        let err = peer.prediction_sender().expect_err("a peer publishing predictions");
        assert!(matches!(err, IpcSetupError::NotSidecar { topic: Topic::Prediction, .. }), "{err}");
        let _robot = peer.robot_sender().expect("the robot loop");
        let other = Ipc::open("forewarn-ipc-sw-robot2", &names, &caps).expect("second peer");
        let err = other.robot_sender().expect_err("a second robot publisher");
        assert!(matches!(err, IpcSetupError::WritersTaken { topic: Topic::Robot, max: 1, .. }), "{err}");
        assert!(err.to_string().contains("takes 1"), "{err}");
        // The pose service takes ipc.max_trackers (default 1) trackers.
        let _tracker = peer.pose_sender().expect("the tracker");
        let err = other.pose_sender().expect_err("a tracker too many");
        assert!(matches!(err, IpcSetupError::WritersTaken { topic: Topic::Pose, max: 1, .. }), "{err}");
    }

    #[test]
    fn the_sidecar_refuses_a_service_created_with_other_settings_and_names_the_setting() {
        let names = unique("settings");
        let caps = Capacities::default();
        let node = foreign_node("forewarn-ipc-settings-stray");
        let sn = ServiceName::new(&names.hazard).expect("name");
        // Everything as the sidecar makes it, except four publisher slots.
        let _stray = node
            .service_builder(&sn)
            .publish_subscribe::<HazardFlags>()
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(caps.hazard_buffer)
            .history_size(HISTORY)
            .subscriber_max_borrowed_samples(BORROWED)
            .max_publishers(4)
            .max_subscribers(caps.max_subscribers)
            .max_nodes(caps.max_nodes)
            .create()
            .expect("stray service");
        let sidecar = Ipc::open_sidecar("forewarn-ipc-settings-sidecar", &names, &caps).expect("node");
        let err = sidecar.hazard_sender().expect_err("settings differ");
        match &err {
            IpcSetupError::Settings { topic, setting, existing, expected, .. } => {
                assert_eq!((*topic, *setting, existing.as_str(), expected.as_str()), (Topic::Hazard, "max_publishers", "4", "1"));
            }
            e => panic!("unexpected error: {e}"),
        }
        let msg = err.to_string();
        assert!(msg.contains("max_publishers = 4") && msg.contains("the sidecar needs 1"), "{msg}");

        // A peer opens the same service without asking for more (it reads, it does not own).
        let peer = Ipc::open("forewarn-ipc-settings-peer", &names, &caps).expect("peer");
        assert!(peer.hazard_receiver().is_ok());

        // A pose service made with another queue length is refused too, naming that setting.
        let other = Capacities { pose_buffer: 64, ..caps };
        let early = Ipc::open("forewarn-ipc-settings-tracker", &names, &other).expect("tracker");
        let _tracker = early.pose_sender().expect("the tracker creates the pose service first");
        let err = sidecar.pose_receiver().expect_err("queue length differs");
        assert!(matches!(err, IpcSetupError::Settings { setting: "subscriber buffer", .. }), "{err}");
    }

    #[test]
    fn publisher_origin_is_one_per_publisher_port() {
        let names = unique("origin");
        let caps = Capacities { max_trackers: 2, ..Capacities::default() };
        let sidecar = Ipc::open_sidecar("forewarn-ipc-origin-sidecar", &names, &caps).expect("sidecar");
        let rx = sidecar.pose_receiver().expect("pose receiver");
        assert_eq!(rx.receive(), Ok(None));
        let a = Ipc::open("forewarn-ipc-origin-a", &names, &caps).expect("tracker a");
        let b = Ipc::open("forewarn-ipc-origin-b", &names, &caps).expect("tracker b");
        let (ta, tb) = (a.pose_sender().expect("a"), b.pose_sender().expect("b"));
        assert_eq!(rx.receive(), Ok(None)); // attaches to both
        for seq in 1..=3 {
            ta.send(&PoseFrame { seq, person: 1, ..Default::default() }).expect("send a");
            tb.send(&PoseFrame { seq, person: 2, ..Default::default() }).expect("send b");
        }
        let mut by_person: std::collections::BTreeMap<u32, Vec<PublisherOrigin>> = Default::default();
        while let Some((f, origin)) = rx.receive_with_origin().expect("receive") {
            by_person.entry(f.person).or_default().push(origin);
        }
        let (oa, ob) = (&by_person[&1], &by_person[&2]);
        assert_eq!((oa.len(), ob.len()), (3, 3));
        assert!(oa.iter().all(|o| *o == oa[0]), "one publisher, one origin: {oa:?}");
        assert!(ob.iter().all(|o| *o == ob[0]), "one publisher, one origin: {ob:?}");
        assert_ne!(oa[0], ob[0], "two publishers, two origins");
        assert_eq!(u128::from(oa[0]), oa[0].value());

        // A publisher made again (a restarted sidecar, say) is a new origin.
        let hrx = sidecar.hazard_receiver().expect("hazard receiver");
        let first = sidecar.hazard_sender().expect("hazard sender");
        first.send(&HazardFlags { seq: 1, ..Default::default() }).expect("send");
        let (_, o1) = hrx.receive_with_origin().expect("receive").expect("a sample");
        drop(first);
        let second = sidecar.hazard_sender().expect("hazard sender again");
        second.send(&HazardFlags { seq: 1, ..Default::default() }).expect("send");
        let (_, o2) = hrx.receive_with_origin().expect("receive").expect("a sample");
        assert_ne!(o1, o2);
    }
}
