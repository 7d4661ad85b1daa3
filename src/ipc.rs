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
//! | service (default name)  | payload        | overflow | buffer (default) |
//! |-------------------------|----------------|----------|------------------|
//! | `forewarn/pose`         | [`PoseFrame`]  | no: publisher retries, bounded | 256 |
//! | `forewarn/robot`        | [`RobotState`] | yes (newest wins) | 4 |
//! | `forewarn/hazard`       | [`HazardFlags`]| yes (newest wins) | 256 |
//! | `forewarn/prediction`   | [`Prediction`] | yes (newest wins) | 4 |
//!
//! Pose frames are never overwritten in the sidecar's queue: a full queue makes the pose
//! publisher retry for up to [`Capacities::pose_backpressure`] and then fail that send with
//! [`IpcSendError::NotDelivered`] (counted and logged by the publisher), so every frame that
//! was sent is answered. The output services overwrite the oldest sample when a reader falls
//! behind, so a stuck reader can never stall the sidecar; every [`HazardFlags`] carries its own
//! `seq`, so a reader sees such a gap.
//!
//! Capacities are fixed by the builders when a service is created; every forewarn process
//! opens the services with the same [`Capacities`], and a peer in another language states the
//! same values (see `examples/python/peer.py`).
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

/// Capacities fixed when the services are created. All processes must agree.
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
    /// Publishers per service.
    pub max_publishers: usize,
    /// Subscribers per service.
    pub max_subscribers: usize,
    /// Notifiers and listeners per event service.
    pub max_event_ports: usize,
    /// Nodes (processes) per service.
    pub max_nodes: usize,
    /// How long a pose publisher retries on a full subscriber queue before it gives up on
    /// that frame for that subscriber.
    pub pose_backpressure: Duration,
}

impl Default for Capacities {
    fn default() -> Self {
        Self {
            pose_buffer: 256,
            robot_buffer: 4,
            hazard_buffer: 256,
            prediction_buffer: 4,
            max_publishers: 4,
            max_subscribers: 8,
            max_event_ports: 16,
            max_nodes: 16,
            pose_backpressure: Duration::from_millis(100),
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
    #[error(
        "cannot open or create the {kind} service {name:?} ({topic}): {cause} \
         (another process may have created it with other capacities or payload type)"
    )]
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

/// How a publish-subscribe service is built (fixed when it is created; every opener must agree).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceShape {
    /// Queue length of each subscriber.
    pub buffer: usize,
    /// Overwrite the oldest sample when a subscriber's queue is full (else the publisher's
    /// backpressure strategy applies).
    pub safe_overflow: bool,
    /// Publishers per service.
    pub max_publishers: usize,
    /// Subscribers per service.
    pub max_subscribers: usize,
    /// Nodes per service.
    pub max_nodes: usize,
}

/// Opens or creates the publish-subscribe service `name` for `T` with `shape` (no history,
/// at most two borrowed samples per subscriber) on `node`. [`Ipc`] builds its four services
/// with it; the latency tool its own. `topic` only names the service in errors.
///
/// # Errors
/// [`IpcSetupError::ServiceName`] or [`IpcSetupError::Service`].
pub fn open_publish_subscribe<T: fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<IpcService>,
    topic: Topic,
    name: &str,
    shape: &ServiceShape,
) -> Result<ps_factory::PortFactory<IpcService, T, ()>, IpcSetupError> {
    let sn = service_name(topic, name)?;
    node.service_builder(&sn)
        .publish_subscribe::<T>()
        .enable_safe_overflow(shape.safe_overflow)
        .subscriber_max_buffer_size(shape.buffer)
        .history_size(0)
        .subscriber_max_borrowed_samples(2)
        .max_publishers(shape.max_publishers)
        .max_subscribers(shape.max_subscribers)
        .max_nodes(shape.max_nodes)
        .open_or_create()
        .map_err(|e| IpcSetupError::Service { topic, kind: "publish-subscribe", name: name.to_string(), cause: format!("{e:?}") })
}

/// A forewarn iceoryx2 node with the service names and capacities every port is made with.
pub struct Ipc {
    node: Node<IpcService>,
    names: ServiceNames,
    caps: Capacities,
    cleanup: CleanupReport,
}

impl fmt::Debug for Ipc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Ipc").field("node", &self.node.name()).field("names", &self.names).field("caps", &self.caps).finish()
    }
}

impl Ipc {
    /// Creates the node `node_name`, removes what dead nodes left behind, and checks the names.
    ///
    /// iceoryx2 installs its SIGINT/SIGTERM handler with the node; [`Ipc::termination_requested`]
    /// and a [`WaitSet`] report such a signal.
    ///
    /// # Errors
    /// [`IpcSetupError`] naming the node or service that failed.
    pub fn open(node_name: &str, names: &ServiceNames, caps: &Capacities) -> Result<Self, IpcSetupError> {
        names.check()?;
        quiet_iceoryx2_log();
        let nn = NodeName::new(node_name)
            .map_err(|e| IpcSetupError::NodeName { name: node_name.to_string(), cause: format!("{e:?}") })?;
        let node = NodeBuilder::new()
            .name(&nn)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<IpcService>()
            .map_err(|e| IpcSetupError::Node { name: node_name.to_string(), cause: format!("{e:?}") })?;
        let mut ipc = Self { node, names: names.clone(), caps: *caps, cleanup: CleanupReport::default() };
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
        let (buffer, safe_overflow) = match topic {
            Topic::Pose => (self.caps.pose_buffer, false),
            Topic::Robot => (self.caps.robot_buffer, true),
            Topic::Hazard => (self.caps.hazard_buffer, true),
            Topic::Prediction => (self.caps.prediction_buffer, true),
        };
        let shape = ServiceShape {
            buffer,
            safe_overflow,
            max_publishers: self.caps.max_publishers,
            max_subscribers: self.caps.max_subscribers,
            max_nodes: self.caps.max_nodes,
        };
        open_publish_subscribe::<T>(&self.node, topic, self.name_of(topic), &shape)
    }

    fn event_service(&self, topic: Topic) -> Result<event_factory::PortFactory<IpcService>, IpcSetupError> {
        let name_str = self.name_of(topic);
        let name = service_name(topic, name_str)?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(self.caps.max_event_ports)
            .max_listeners(self.caps.max_event_ports)
            .max_nodes(self.caps.max_nodes)
            .open_or_create()
            .map_err(|e| IpcSetupError::Service { topic, kind: "event", name: name_str.to_string(), cause: format!("{e:?}") })
    }

    fn name_of(&self, topic: Topic) -> &str {
        match topic {
            Topic::Pose => &self.names.pose,
            Topic::Robot => &self.names.robot,
            Topic::Hazard => &self.names.hazard,
            Topic::Prediction => &self.names.prediction,
        }
    }

    fn port_err(&self, topic: Topic, port: &'static str, cause: impl fmt::Debug) -> IpcSetupError {
        IpcSetupError::Port { topic, port, name: self.name_of(topic).to_string(), cause: format!("{cause:?}") }
    }

    fn sender<T: fmt::Debug + ZeroCopySend + Copy + 'static>(&self, topic: Topic) -> Result<Sender<T>, IpcSetupError> {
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
        let publisher = builder.create().map_err(|e| self.port_err(topic, "publisher", e))?;
        let notifier = event.notifier_builder().create().map_err(|e| self.port_err(topic, "notifier", e))?;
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
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(iceoryx2::port::ReceiveError::ExceedsMaxBorrows) => Err(IpcReceiveError::ExceedsMaxBorrows),
            Err(_) => Err(IpcReceiveError::Connection),
        }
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
        let ipc = Ipc::open("forewarn-ipc-test", &names, &caps).expect("open node");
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
}
