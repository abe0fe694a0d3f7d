//! # beltsim-telemetry
//!
//! The wire between the workers of a study and its aggregator: one iceoryx2 publish-subscribe
//! service (a `#[repr(C)]` [`Header`] and a slice of `f64`) and one event service to wake the
//! aggregator, both under a prefix unique to the study, so that two studies on one machine never
//! see each other. The coordinator creates the services with capacities sized for its ensemble;
//! workers and the aggregator only open them.
//!
//! Overflow is safe (a slow aggregator never blocks a worker); every message carries a sequence
//! number per run and attempt, so the aggregator detects and counts any loss ([`Counters`]);
//! [`fn@validate`] checks each message against the study it claims to belong to.

#![forbid(unsafe_code)]

pub mod counters;
pub mod validate;

pub use counters::Counters;
pub use validate::{validate, Rejection};

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2_bb_posix::process::{Process, ProcessId};
use iceoryx2_bb_posix::signal::{NonFatalFetchableSignal, Signal, SignalHandler};

/// Version of the wire format; a message of another version is dropped and counted.
pub const WIRE_VERSION: u32 = 1;

/// Progress of a run (cycle, simulated time).
pub const KIND_PROGRESS: u32 = 1;
/// A completed block: payload = per-bin counts, then per-bin sums of v_x.
pub const KIND_BLOCK: u32 = 2;
/// The run finished and persisted its record.
pub const KIND_FINAL: u32 = 3;
/// The run was stopped by a guard.
pub const KIND_FAILED: u32 = 4;

const DATA_SERVICE: &str = "beltsim/telemetry";
const WAKE_SERVICE: &str = "beltsim/wakeup";
/// Event id sent when a worker's notifier is found dead.
pub const DEAD_EVENT: usize = 3;

/// Header of every message.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("BeltsimTelemetryHeaderV1")]
pub struct Header {
    /// [`WIRE_VERSION`].
    pub version: u32,
    /// One of the `KIND_*` constants.
    pub kind: u32,
    /// Random tag of the study invocation (foreign messages carry another).
    pub study_tag: u64,
    /// Run id in the study's plan.
    pub run_id: u32,
    /// Attempt (0 = first, then retries).
    pub attempt: u32,
    /// Sequence number of the message within (run, attempt), from 0.
    pub seq: u64,
    /// Shaking cycles done.
    pub cycle: u64,
    /// Shaking cycles of the run.
    pub cycles_total: u64,
    /// Index of the block in the averaging window (KIND_BLOCK).
    pub block_index: u32,
    /// Profile bins (the payload holds `2 * bins` values for KIND_BLOCK).
    pub bins: u32,
    /// Samples in the block.
    pub samples: u64,
    /// Simulated time of the phase (s).
    pub sim_time_s: f64,
    /// Wall time since the worker started (s).
    pub wall_time_s: f64,
    /// Mean V_x of the block (m/s).
    pub vx_m_s: f64,
    /// Mean kinetic energy of the block (`<m> m^2/s^2`).
    pub kinetic: f64,
    /// Largest overlap fraction of the block.
    pub max_overlap: f64,
}

/// Telemetry failures.
#[derive(Debug, thiserror::Error)]
pub enum TelemetryError {
    /// An iceoryx2 call failed.
    #[error("telemetry: {what}: {detail}")]
    Ipc {
        /// What was being done.
        what: &'static str,
        /// The iceoryx2 error.
        detail: String,
    },
    /// The payload does not fit the publisher's slice.
    #[error("telemetry: payload of {len} values exceeds the maximum of {max}")]
    TooLarge {
        /// Values.
        len: usize,
        /// Maximum.
        max: usize,
    },
}

fn ipc<E: std::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> TelemetryError {
    move |e| TelemetryError::Ipc {
        what,
        detail: format!("{e:?}"),
    }
}

/// Capacities of a study's services.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Capacity {
    /// Publishers alive at once (workers, retries overlapping a dead worker, probes).
    pub publishers: usize,
    /// Nodes alive at once.
    pub nodes: usize,
    /// Messages the aggregator's subscriber buffers before the oldest is overwritten.
    pub buffer: usize,
    /// Largest payload (values).
    pub max_slice: usize,
}

impl Capacity {
    /// Capacities for `jobs` concurrent workers and profiles of `bins` bins.
    pub fn for_ensemble(jobs: usize, bins: usize) -> Self {
        Self {
            publishers: 2 * jobs + 4,
            nodes: 2 * jobs + 8,
            // The aggregator drains every 50 ms; a worker sends ~300 messages per second. Every
            // publisher's shared-memory segment holds subscribers x buffer samples, so the
            // buffer is sized to the need (a 2048-message margin), not to the maximum.
            buffer: 2048,
            max_slice: (2 * bins).max(1),
        }
    }
}

/// The iceoryx2 configuration of a study: its own prefix on every resource.
pub fn config(prefix: &str) -> Result<Config, TelemetryError> {
    // iceoryx2 reports recoverable conditions (no config file, storage already cleaned up by a
    // peer) as warnings on stderr; the study reports what matters itself.
    set_log_level(LogLevel::Error);
    let mut c = Config::default();
    c.global.prefix = FileName::new(prefix.as_bytes()).map_err(ipc("study prefix"))?;
    Ok(c)
}

fn node(prefix: &str, name: &str) -> Result<Node<ipc::Service>, TelemetryError> {
    let c = config(prefix)?;
    let name = NodeName::new(name).map_err(ipc("node name"))?;
    NodeBuilder::new()
        .name(&name)
        .config(&c)
        .create::<ipc::Service>()
        .map_err(ipc("create node"))
}

fn service_name(s: &str) -> Result<ServiceName, TelemetryError> {
    ServiceName::new(s).map_err(ipc("service name"))
}

type DataFactory =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [f64], Header>;
type WakeFactory = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

/// A signal that asks the process to stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopSignal {
    /// SIGINT (Ctrl-C).
    Interrupt,
    /// SIGTERM (`kill`, a scheduler's time limit).
    Terminate,
}

impl StopSignal {
    /// The exit status of a process that a signal stopped, by the shell's convention
    /// (128 + the signal number): 130 for SIGINT, 143 for SIGTERM.
    pub fn exit_code(self) -> u8 {
        match self {
            StopSignal::Interrupt => 130,
            StopSignal::Terminate => 143,
        }
    }

    /// The signal's name.
    pub fn name(self) -> &'static str {
        match self {
            StopSignal::Interrupt => "SIGINT",
            StopSignal::Terminate => "SIGTERM",
        }
    }
}

/// The termination signal (SIGINT or SIGTERM) received since the last call, if any. The first
/// call installs iceoryx2's handler, which records these signals instead of letting them end
/// the process: a process that wants to stop cleanly calls this once before its work and then
/// at the points where it can stop.
pub fn stop_requested() -> Option<StopSignal> {
    match SignalHandler::last_signal() {
        Some(NonFatalFetchableSignal::Interrupt) => Some(StopSignal::Interrupt),
        Some(NonFatalFetchableSignal::Terminate) => Some(StopSignal::Terminate),
        _ => None,
    }
}

/// Ask process `pid` (a child not yet reaped, so that the id cannot have been reused) to stop,
/// with SIGTERM.
pub fn ask_to_stop(pid: u32) -> Result<(), TelemetryError> {
    let pid = i32::try_from(pid).map_err(|_| TelemetryError::Ipc {
        what: "signal a process",
        detail: format!("process id {pid} out of range"),
    })?;
    Process::from_pid(ProcessId::new(pid))
        .send_signal(Signal::Terminate)
        .map_err(|e| TelemetryError::Ipc {
            what: "signal a process",
            detail: format!("{e:?}"),
        })
}

/// The coordinator's handle: it creates the services and keeps them alive for the study.
#[derive(Debug)]
pub struct Owner {
    node: Node<ipc::Service>,
    _data: DataFactory,
    _wake: WakeFactory,
    /// The capacities the services were created with.
    pub capacity: Capacity,
}

impl Owner {
    /// Create the services of the study under `prefix`.
    pub fn create(prefix: &str, capacity: Capacity) -> Result<Self, TelemetryError> {
        let node = node(prefix, "beltsim-coordinator")?;
        let data = node
            .service_builder(&service_name(DATA_SERVICE)?)
            .publish_subscribe::<[f64]>()
            .user_header::<Header>()
            .max_publishers(capacity.publishers)
            .max_subscribers(2)
            .max_nodes(capacity.nodes)
            .subscriber_max_buffer_size(capacity.buffer)
            .subscriber_max_borrowed_samples(4)
            .history_size(0)
            .enable_safe_overflow(true)
            .create()
            .map_err(ipc("create the data service"))?;
        let wake = node
            .service_builder(&service_name(WAKE_SERVICE)?)
            .event()
            .max_notifiers(capacity.publishers)
            .max_listeners(4)
            .max_nodes(capacity.nodes)
            .notifier_dead_event(EventId::new(DEAD_EVENT))
            .create()
            .map_err(ipc("create the wake-up service"))?;
        Ok(Self {
            node,
            _data: data,
            _wake: wake,
            capacity,
        })
    }

    /// The termination signal received since the last call, if any (SIGINT or SIGTERM: the
    /// study should stop). iceoryx2's signal handler, installed with the node, records it.
    pub fn stop_requested(&self) -> Option<StopSignal> {
        stop_requested()
    }

    /// Remove the resources of dead nodes of this study (a killed worker's); returns how many.
    pub fn cleanup_dead(&self) -> u64 {
        self.node.try_cleanup_dead_nodes().cleanups
    }
}

/// Remove the resources that dead processes left under `prefix` (any prefix's stale nodes are
/// harmless to remove: only dead ones are touched). Returns the number removed.
pub fn remove_stale(prefix: &str) -> Result<u64, TelemetryError> {
    let c = config(prefix)?;
    let mut removed = 0;
    Node::<ipc::Service>::list(&c, |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                removed += 1;
            }
        }
        CallbackProgression::Continue
    })
    .map_err(ipc("list nodes"))?;
    Ok(removed)
}

/// Whether some process still has a live node under `prefix`.
pub fn any_alive(prefix: &str) -> bool {
    let Ok(c) = config(prefix) else {
        return false;
    };
    let mut alive = false;
    let listed = Node::<ipc::Service>::list(&c, |state| {
        if let NodeState::Alive(_) = state {
            alive = true;
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    alive || listed.is_err()
}

/// Remove the files iceoryx2 keeps for `prefix` once no process of it is alive (a clean exit
/// still leaves its small global management segment): the shared-memory files in `/dev/shm`
/// and the entries under iceoryx2's root folder whose names start with the prefix. Returns how
/// many were removed. Call it only when every node of the prefix has ended.
pub fn remove_leftovers(prefix: &str) -> u64 {
    let c = match config(prefix) {
        Ok(c) => c,
        Err(_) => return 0,
    };
    let root = String::from_utf8_lossy(c.global.root_path().as_bytes()).to_string();
    let mut removed = 0;
    let mut sweep = |dir: &std::path::Path| {
        if let Ok(entries) = std::fs::read_dir(dir) {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(prefix) {
                    let p = e.path();
                    let ok = if p.is_dir() {
                        std::fs::remove_dir_all(&p).is_ok()
                    } else {
                        std::fs::remove_file(&p).is_ok()
                    };
                    removed += u64::from(ok);
                }
            }
        }
    };
    sweep(std::path::Path::new("/dev/shm"));
    for sub in ["", "nodes", "services"] {
        sweep(&std::path::Path::new(&root).join(sub));
    }
    removed
}

/// A node named `name` with the study's two services opened.
fn open_services(
    prefix: &str,
    name: &str,
) -> Result<(Node<ipc::Service>, DataFactory, WakeFactory), TelemetryError> {
    let node = node(prefix, name)?;
    let data = node
        .service_builder(&service_name(DATA_SERVICE)?)
        .publish_subscribe::<[f64]>()
        .user_header::<Header>()
        .open()
        .map_err(ipc("open the data service"))?;
    let wake = node
        .service_builder(&service_name(WAKE_SERVICE)?)
        .event()
        .open()
        .map_err(ipc("open the wake-up service"))?;
    Ok((node, data, wake))
}

/// A worker's publisher.
#[derive(Debug)]
pub struct Sender {
    _node: Node<ipc::Service>,
    publisher: Publisher<ipc::Service, [f64], Header>,
    notifier: Notifier<ipc::Service>,
    tag: u64,
    run_id: u32,
    attempt: u32,
    seq: u64,
    max_slice: usize,
}

impl Sender {
    /// Open the study's services as run `run_id`, attempt `attempt`.
    pub fn open(
        prefix: &str,
        study_tag: u64,
        run_id: u32,
        attempt: u32,
        max_slice: usize,
    ) -> Result<Self, TelemetryError> {
        let (node, data, wake) =
            open_services(prefix, &format!("beltsim-worker-{run_id}-{attempt}"))?;
        let publisher = data
            .publisher_builder()
            .initial_max_slice_len(max_slice.max(1))
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(2)
            .create()
            .map_err(ipc("create the publisher"))?;
        let notifier = wake
            .notifier_builder()
            .create()
            .map_err(ipc("create the notifier"))?;
        Ok(Self {
            _node: node,
            publisher,
            notifier,
            tag: study_tag,
            run_id,
            attempt,
            seq: 0,
            max_slice: max_slice.max(1),
        })
    }

    /// Send `header` (identity fields are filled in) with `payload`. The aggregator is woken
    /// only for the end of a run (KIND_FINAL, KIND_FAILED); it collects the rest when it polls,
    /// so that a stream of blocks costs it a few wake-ups per second, not one per message.
    pub fn send(&mut self, mut header: Header, payload: &[f64]) -> Result<(), TelemetryError> {
        if payload.len() > self.max_slice {
            return Err(TelemetryError::TooLarge {
                len: payload.len(),
                max: self.max_slice,
            });
        }
        header.version = WIRE_VERSION;
        header.study_tag = self.tag;
        header.run_id = self.run_id;
        header.attempt = self.attempt;
        header.seq = self.seq;
        self.seq += 1;
        let wake = header.kind == KIND_FINAL || header.kind == KIND_FAILED || header.seq == 0;
        self.publish(header, payload, wake)
    }

    /// Loan, fill and send one sample; notify the aggregator if `wake`.
    fn publish(&self, header: Header, payload: &[f64], wake: bool) -> Result<(), TelemetryError> {
        let mut sample = self
            .publisher
            .loan_slice_uninit(payload.len())
            .map_err(ipc("loan a sample"))?;
        *sample.user_header_mut() = header;
        sample
            .write_from_slice(payload)
            .send()
            .map_err(ipc("send"))?;
        if wake {
            self.notifier.notify().map_err(ipc("notify"))?;
        }
        Ok(())
    }

    /// Messages sent so far.
    pub fn sent(&self) -> u64 {
        self.seq
    }
}

/// A raw publisher on a study's data service with a header of the caller's choosing: tests
/// use it to play a foreign or malformed sender.
#[derive(Debug)]
pub struct RawSender {
    inner: Sender,
}

impl RawSender {
    /// Open as [`Sender::open`] does.
    pub fn open(prefix: &str, max_slice: usize) -> Result<Self, TelemetryError> {
        Ok(Self {
            inner: Sender::open(prefix, 0, u32::MAX, 0, max_slice)?,
        })
    }
    /// Send `header` exactly as given.
    pub fn send_raw(&mut self, header: Header, payload: &[f64]) -> Result<(), TelemetryError> {
        self.inner.publish(header, payload, true)
    }
}

/// The aggregator's subscriber and wake-up listener.
#[derive(Debug)]
pub struct Receiver {
    node: Node<ipc::Service>,
    subscriber: Subscriber<ipc::Service, [f64], Header>,
    listener: Listener<ipc::Service>,
}

impl Receiver {
    /// Open the study's services.
    pub fn open(prefix: &str) -> Result<Self, TelemetryError> {
        let (node, data, wake) = open_services(prefix, "beltsim-aggregator")?;
        let subscriber = data
            .subscriber_builder()
            .create()
            .map_err(ipc("create the subscriber"))?;
        let listener = wake
            .listener_builder()
            .create()
            .map_err(ipc("create the listener"))?;
        Ok(Self {
            node,
            subscriber,
            listener,
        })
    }

    /// Wait for a wake-up or `timeout`; returns the number of dead-notifier events seen.
    pub fn wait(&self, timeout: Duration) -> Result<u64, TelemetryError> {
        let mut dead = 0;
        self.listener
            .timed_wait(
                |a| {
                    if a.id == EventId::new(DEAD_EVENT) {
                        dead += a.count;
                    }
                },
                timeout,
            )
            .map_err(ipc("wait"))?;
        Ok(dead)
    }

    /// Hand every buffered message to `f`; returns how many.
    pub fn drain(&self, mut f: impl FnMut(&Header, &[f64])) -> Result<usize, TelemetryError> {
        let mut n = 0;
        while let Some(s) = self.subscriber.receive().map_err(ipc("receive"))? {
            f(s.user_header(), s.payload());
            n += 1;
        }
        Ok(n)
    }

    /// Remove the resources of dead nodes (killed workers).
    pub fn cleanup_dead(&self) -> u64 {
        self.node.try_cleanup_dead_nodes().cleanups
    }
}
