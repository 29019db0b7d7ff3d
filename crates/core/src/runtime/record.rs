//! Crash-safe recording and live telemetry of a session, from one source.
//!
//! The real-time loop copies each cycle into a [`CycleRecord`] (fixed size,
//! no allocation) and pushes it, with every supervisor transition, into
//! lock-free single-producer rings ([`rtrb`]). A writer thread, not real
//! time, drains them and encodes each message once, as JSON:
//!
//! - into an MCAP file (the robotics log standard, zstd-compressed chunks),
//!   closing the open chunk every [`FLUSH_PERIOD`] so that after a kill -9
//!   everything up to the last flushed chunk (at most that old, plus one
//!   drain) is readable; `fdatasync` every [`SYNC_PERIOD`] against power
//!   loss;
//! - onto the same topics of a Foxglove WebSocket server, when asked
//!   ([`RecordConfig::live`]), decimated to [`LIVE_RATE_HZ`] for the cycle
//!   topic (a viewer needs no 2 kHz).
//!
//! Topics (docs/runtime.md, "Recording"): `/exorehab/cycle` (every cycle:
//! measured state, reference, the controller's command, the supervised
//! torque, mode, fault, timing), `/exorehab/transition` (every mode change
//! with its cause), `/tf` (`foxglove.FrameTransforms` of every link, 50 Hz),
//! `/exorehab/handle` (`foxglove.PoseInFrame` of the end effector, 50 Hz),
//! `/robot_description` (the URDF, once). A ring that overflows (the writer
//! more than [`RING_SECONDS`] behind) counts what it drops; the count is in
//! the summary and the status, never silent.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use nalgebra::{Rotation3, UnitQuaternion};
use serde::Serialize;

use super::device::Device;
use super::session::Session;
use super::supervisor::{Fault, Mode, Transition};
use crate::error::{Error, Result};
use crate::multibody::data::Data;
use crate::multibody::kinematics::{forward_kinematics, frame_placement};
use crate::multibody::model::{FrameId, Model};

/// Joints a record holds (the robots have at most 7).
pub const MAX_JOINTS: usize = 8;
/// The open chunk is closed and written out this often (wall time): what a
/// kill -9 can lose at most, plus one drain of the ring.
pub const FLUSH_PERIOD: Duration = Duration::from_millis(100);
/// Written data is synced to the disk this often (against power loss).
pub const SYNC_PERIOD: Duration = Duration::from_secs(1);
/// The rings hold this long of cycles at 2 kHz before they drop (and count).
pub const RING_SECONDS: f64 = 8.0;
/// Rate of `/tf` and `/exorehab/handle` (Hz).
pub const TF_RATE_HZ: f64 = 50.0;
/// Rate of `/exorehab/cycle` on the live stream (Hz; the file has every cycle).
pub const LIVE_RATE_HZ: f64 = 100.0;
/// The writer thread's nice value (it yields to every other thread).
const WRITER_NICE: libc::c_int = 10;
/// The writer's idle wait when the ring is empty.
const IDLE: Duration = Duration::from_millis(2);

/// One cycle as recorded (fixed size: the loop fills it in place).
#[derive(Clone, Copy, Debug)]
pub struct CycleRecord {
    /// Cycle index.
    pub cycle: u64,
    /// The device's time (s).
    pub t: f64,
    /// Joints in use.
    pub n: usize,
    /// Measured joint positions (rad).
    pub q_meas: [f64; MAX_JOINTS],
    /// Measured or estimated joint velocities (rad/s).
    pub qd_meas: [f64; MAX_JOINTS],
    /// Reference position, velocity, acceleration.
    pub q_des: [f64; MAX_JOINTS],
    /// Reference velocity (rad/s).
    pub qd_des: [f64; MAX_JOINTS],
    /// Reference acceleration (rad/s²).
    pub qdd_des: [f64; MAX_JOINTS],
    /// The controller's torque (N·m; NaN when it failed).
    pub command: [f64; MAX_JOINTS],
    /// The torque the supervisor let through to the actuators (N·m).
    pub tau: [f64; MAX_JOINTS],
    /// F/T reading, when fitted.
    pub wrench: Option<[f64; 6]>,
    /// The upper-arm cuff's F/T reading, when fitted.
    pub cuff: Option<[f64; 6]>,
    /// The device's sequence number and status word.
    pub seq: u64,
    /// Status word (`device::status` bits).
    pub status: u32,
    /// The supervisor's mode after this cycle.
    pub mode: Mode,
    /// The latched fault, if any.
    pub fault: Option<Fault>,
    /// The controller failed this cycle.
    pub controller_failed: bool,
    /// The session is paused (the reference held still).
    pub paused: bool,
    /// Wake-up time minus the deadline (ns).
    pub wake_jitter_ns: u64,
    /// The cycle's work (ns).
    pub cycle_ns: u64,
    /// The cycle's work ended after the next deadline.
    pub miss: bool,
}

impl Default for CycleRecord {
    fn default() -> Self {
        CycleRecord {
            cycle: 0,
            t: 0.0,
            n: 0,
            q_meas: [0.0; MAX_JOINTS],
            qd_meas: [0.0; MAX_JOINTS],
            q_des: [0.0; MAX_JOINTS],
            qd_des: [0.0; MAX_JOINTS],
            qdd_des: [0.0; MAX_JOINTS],
            command: [0.0; MAX_JOINTS],
            tau: [0.0; MAX_JOINTS],
            wrench: None,
            cuff: None,
            seq: 0,
            status: 0,
            mode: Mode::RampIn,
            fault: None,
            controller_failed: false,
            paused: false,
            wake_jitter_ns: 0,
            cycle_ns: 0,
            miss: false,
        }
    }
}

fn put(dst: &mut [f64; MAX_JOINTS], src: &[f64]) {
    dst[..src.len()].copy_from_slice(src);
}

impl CycleRecord {
    /// Fill from the session's last cycle (no allocation).
    pub fn capture<D: Device + ?Sized>(&mut self, session: &Session<'_, D>) {
        let s = session.state();
        let m = &s.measurement;
        self.cycle = session.cycles().saturating_sub(1);
        self.t = m.t;
        self.n = m.q.len();
        put(&mut self.q_meas, &m.q);
        put(&mut self.qd_meas, &m.qd);
        let (q, qd, qdd) = session.desired();
        put(&mut self.q_des, q);
        put(&mut self.qd_des, qd);
        put(&mut self.qdd_des, qdd);
        put(&mut self.command, session.controller_command());
        put(&mut self.tau, session.supervised());
        self.wrench = m.wrench;
        self.cuff = m.cuff;
        self.seq = s.seq;
        self.status = s.status;
        self.mode = session.supervisor().mode();
        self.fault = session.supervisor().fault();
        self.controller_failed = session.controller_failed();
        self.paused = session.paused();
    }
}

/// What to record and where to stream it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecordConfig {
    /// The MCAP file to write (`None`: no file, live stream only). Its
    /// folder is made if missing; an existing file is refused, never
    /// overwritten.
    pub path: Option<PathBuf>,
    /// The session's description (robot, controller, task, device, limits, …),
    /// written as the file's `session` metadata.
    pub metadata: BTreeMap<String, String>,
    /// The robot's URDF, for `/robot_description` and an attachment.
    pub urdf: Option<String>,
    /// "HOST:PORT" of a Foxglove WebSocket server to start (port 0: any free).
    pub live: Option<String>,
}

/// What a recording holds when it ends.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecordSummary {
    /// Cycles written.
    pub cycles: u64,
    /// Transitions written.
    pub transitions: u64,
    /// Cycles and transitions the rings dropped (the writer fell behind).
    pub dropped: u64,
    /// Chunks flushed to the file.
    pub flushes: u64,
}

/// The loop's side of a recording (module docs).
pub struct Recorder {
    cycles: Option<rtrb::Producer<CycleRecord>>,
    transitions: Option<rtrb::Producer<Transition>>,
    dropped: Arc<AtomicU64>,
    thread: Option<JoinHandle<Result<RecordSummary>>>,
    live_port: Option<u16>,
}

impl Recorder {
    /// Open the file and the live server (errors name the path or the
    /// address) before anything runs; [`Opened::start`] starts the writer
    /// once the device's rate is known.
    pub fn open(config: RecordConfig) -> Result<Opened> {
        let file = match &config.path {
            Some(p) => Some(open_mcap(p)?),
            None => None,
        };
        let live = match &config.live {
            Some(addr) => Some(Live::start(addr)?),
            None => None,
        };
        Ok(Opened { config, file, live })
    }

    /// [`Recorder::open`] and [`Opened::start`] at once.
    pub fn start(model: &Model, rate_hz: f64, config: RecordConfig) -> Result<Recorder> {
        Recorder::open(config)?.start(model, rate_hz)
    }

    /// Queue a cycle (real-time safe: no allocation, no lock, no wait).
    pub fn push(&mut self, record: &CycleRecord) {
        if let Some(p) = &mut self.cycles {
            if p.push(*record).is_err() {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Queue a transition (real-time safe).
    pub fn push_transition(&mut self, t: &Transition) {
        if let Some(p) = &mut self.transitions {
            if p.push(*t).is_err() {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Cycles the ring can still take before it drops.
    pub fn room(&self) -> usize {
        self.cycles.as_ref().map_or(0, |p| p.slots())
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// The live server's port, when one runs.
    pub fn live_port(&self) -> Option<u16> {
        self.live_port
    }

    /// Write what is queued, the summary and the index, and close the file.
    pub fn finish(mut self) -> Result<RecordSummary> {
        self.close()
    }

    fn close(&mut self) -> Result<RecordSummary> {
        self.cycles = None;
        self.transitions = None;
        match self.thread.take() {
            Some(t) => t.join().unwrap_or_else(|_| Err(Error::argument("record", "the writer thread panicked"))),
            None => Ok(RecordSummary::default()),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        let _ = self.close();
    }
}

/// Write samples that already exist (a finished simulated trial) as a
/// recording with the same topics as a session's (`/exorehab/cycle`, `/tf`,
/// `/exorehab/handle`, `/robot_description`): Foxglove and `exorehab.log` read
/// a simulated trial and a real session alike. Unlike a session, the writer
/// is waited for when its ring is full, so no sample is dropped.
pub fn write_cycles(
    model: &Model,
    rate_hz: f64,
    config: RecordConfig,
    cycles: impl Iterator<Item = CycleRecord>,
) -> Result<RecordSummary> {
    if config.path.is_none() {
        return Err(Error::argument("record", "a path to write to is needed"));
    }
    let mut rec = Recorder::start(model, rate_hz, config)?;
    for r in cycles {
        while rec.room() == 0 {
            std::thread::sleep(Duration::from_micros(200));
        }
        rec.push(&r);
    }
    rec.finish()
}

/// A recording whose file and live server are open, not yet written to.
/// Dropped without being started (the session never began: a device that
/// refused the handshake, a controller that did not fit), its file, which
/// holds no cycle, is removed: it would block the name for the next try.
pub struct Opened {
    config: RecordConfig,
    file: Option<(McapFile, File)>,
    live: Option<Live>,
}

impl Drop for Opened {
    fn drop(&mut self) {
        if let (Some(_), Some(path)) = (self.file.take(), self.config.path.as_ref()) {
            let _ = std::fs::remove_file(path);
        }
    }
}

impl Opened {
    /// The live server's port, when one runs.
    pub fn live_port(&self) -> Option<u16> {
        self.live.as_ref().map(|l| l.port)
    }

    /// Start the writer thread for `model` at `rate_hz` (which sizes the rings and the decimation).
    pub fn start(mut self, model: &Model, rate_hz: f64) -> Result<Recorder> {
        if model.dof() > MAX_JOINTS {
            return Err(Error::argument("record", format!("{} joints; a record holds {MAX_JOINTS}", model.dof())));
        }
        let live_port = self.live_port();
        let capacity = ((RING_SECONDS * rate_hz.max(2000.0)) as usize).max(1024);
        let (cp, cc) = rtrb::RingBuffer::new(capacity);
        let (tp, tc) = rtrb::RingBuffer::new(1024);
        let dropped = Arc::new(AtomicU64::new(0));
        let mut writer = Writer::new(model, rate_hz, &self.config, self.file.take(), self.live.take())?;
        let d = dropped.clone();
        let thread = std::thread::Builder::new()
            .name("exorehab-recorder".into())
            .spawn(move || {
                // The writer yields to everything else on the machine (the
                // device's I/O, an emulator, the console): it has seconds of
                // ring to catch up with. Nice 10 on this thread only (Linux).
                // SAFETY: plain syscalls on the calling thread.
                unsafe {
                    let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
                    libc::setpriority(libc::PRIO_PROCESS, tid, WRITER_NICE);
                }
                writer.run(cc, tc, &d)
            })
            .map_err(|e| Error::argument("record", format!("cannot start the writer thread: {e}")))?;
        Ok(Recorder { cycles: Some(cp), transitions: Some(tp), dropped, thread: Some(thread), live_port })
    }
}

type McapFile = mcap::Writer<BufWriter<File>>;

fn open_mcap(path: &Path) -> Result<(McapFile, File)> {
    let shown = path.display();
    let err = |what: String| Error::argument("record", format!("{shown}: {what}"));
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| err(format!("cannot make its folder ({e})")))?;
    }
    // create_new: an existing recording is never overwritten, and two
    // sessions cannot write one file.
    let f = File::options().write(true).read(true).create_new(true).open(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::AlreadyExists => err("exists; a recording is never overwritten".into()),
        _ => err(format!("cannot be written ({e})")),
    })?;
    let sync = f.try_clone().map_err(|e| err(format!("cannot be written ({e})")))?;
    let opts = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        // Compression on the writer thread itself: zstd's worker threads (the
        // crate's default, one per core) stalled the real-time loop by up to
        // 50 ms under SCHED_FIFO (measured; docs/runtime.md).
        .compression_threads(0)
        .chunk_size(Some(8 << 20))
        .profile("")
        .library(format!("exorehab {}", env!("CARGO_PKG_VERSION")));
    let w = opts.create(BufWriter::with_capacity(1 << 20, f)).map_err(|e| err(format!("cannot be written ({e})")))?;
    Ok((w, sync))
}

/// The Foxglove WebSocket server and the channels it serves.
struct Live {
    ctx: Arc<foxglove::Context>,
    server: Option<foxglove::WebSocketServerHandle>,
    port: u16,
}

impl Live {
    fn start(addr: &str) -> Result<Live> {
        let err = |what: String| Error::argument("live", format!("{addr}: {what}"));
        let (host, port) = addr.rsplit_once(':').ok_or_else(|| err("expected HOST:PORT".into()))?;
        let port: u16 = port.parse().map_err(|_| err(format!("'{port}' is not a port number")))?;
        let ctx = foxglove::Context::new();
        let server = foxglove::WebSocketServer::new()
            .name("exorehab")
            .context(&ctx)
            .bind(host, port)
            .start_blocking()
            .map_err(|e| err(format!("cannot serve ({e})")))?;
        let port = server.port();
        Ok(Live { ctx, server: Some(server), port })
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        if let Some(s) = self.server.take() {
            drop(s.stop());
        }
    }
}

/// A topic: its MCAP channel id and its live channel.
struct Topic {
    id: u16,
    live: Option<Arc<foxglove::RawChannel>>,
}

const CYCLE_SCHEMA: &str = r#"{"type":"object","title":"exorehab.Cycle","properties":{
"cycle":{"type":"integer","description":"cycle index"},
"t":{"type":"number","description":"device time (s)"},
"q_meas":{"type":"array","items":{"type":"number"},"description":"measured joint positions (rad)"},
"qd_meas":{"type":"array","items":{"type":"number"},"description":"measured or estimated joint velocities (rad/s)"},
"q_des":{"type":"array","items":{"type":"number"},"description":"reference positions (rad)"},
"qd_des":{"type":"array","items":{"type":"number"},"description":"reference velocities (rad/s)"},
"qdd_des":{"type":"array","items":{"type":"number"},"description":"reference accelerations (rad/s^2)"},
"command":{"type":"array","items":{"type":["number","null"]},"description":"the controller's torque (N m; null where it failed)"},
"tau":{"type":"array","items":{"type":"number"},"description":"the supervised torque sent to the actuators (N m)"},
"wrench":{"type":["array","null"],"items":{"type":"number"},"description":"F/T reading [f; tau] in the sensor frame"},
"cuff":{"type":["array","null"],"items":{"type":"number"},"description":"the upper-arm cuff's F/T reading [f; tau] in its sensor frame"},
"seq":{"type":"integer","description":"the device's sequence number"},
"status":{"type":"integer","description":"the device's status word"},
"mode":{"type":"string","description":"supervisor mode: ramp_in, running, ramp_out, stopped, safe"},
"fault":{"type":["string","null"],"description":"the latched fault"},
"controller_failed":{"type":"boolean"},
"paused":{"type":"boolean","description":"the session is paused: the reference held still"},
"wake_jitter_ns":{"type":"integer","description":"wake-up minus deadline (ns)"},
"cycle_ns":{"type":"integer","description":"the cycle's work (ns)"},
"miss":{"type":"boolean","description":"the work ended after the next deadline"}}}"#;

const TRANSITION_SCHEMA: &str = r#"{"type":"object","title":"exorehab.Transition","properties":{
"cycle":{"type":"integer"},"t":{"type":"number","description":"device time (s)"},
"from":{"type":"string"},"to":{"type":"string"},"cause":{"type":["string","null"]}}}"#;

const TF_SCHEMA: &str = r#"{"type":"object","title":"foxglove.FrameTransforms","properties":{"transforms":{"type":"array","items":{"type":"object","properties":{
"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},
"parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},
"translation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},
"rotation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}}}}"#;

const POSE_SCHEMA: &str = r#"{"type":"object","title":"foxglove.PoseInFrame","properties":{
"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},
"frame_id":{"type":"string"},
"pose":{"type":"object","properties":{
"position":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},
"orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}}}"#;

const STRING_SCHEMA: &str = r#"{"type":"object","title":"std_msgs/String","properties":{"data":{"type":"string"}}}"#;

/// The name of a mode in records, the API and the docs.
pub fn mode_name(m: Mode) -> &'static str {
    match m {
        Mode::RampIn => "ramp_in",
        Mode::Running => "running",
        Mode::RampOut => "ramp_out",
        Mode::Stopped => "stopped",
        Mode::Safe => "safe",
    }
}

#[derive(Serialize)]
struct CycleMsg<'a> {
    cycle: u64,
    t: f64,
    q_meas: &'a [f64],
    qd_meas: &'a [f64],
    q_des: &'a [f64],
    qd_des: &'a [f64],
    qdd_des: &'a [f64],
    command: &'a [f64],
    tau: &'a [f64],
    wrench: Option<&'a [f64; 6]>,
    cuff: Option<&'a [f64; 6]>,
    seq: u64,
    status: u32,
    mode: &'static str,
    fault: Option<&'a str>,
    controller_failed: bool,
    paused: bool,
    wake_jitter_ns: u64,
    cycle_ns: u64,
    miss: bool,
}

#[derive(Serialize)]
struct TransitionMsg<'a> {
    cycle: u64,
    t: f64,
    from: &'static str,
    to: &'static str,
    cause: Option<&'a str>,
}

#[derive(Serialize, Clone, Copy)]
struct Stamp {
    sec: u64,
    nsec: u32,
}

#[derive(Serialize)]
struct Xyz {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct Quat {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize)]
struct FrameTransform<'a> {
    timestamp: Stamp,
    parent_frame_id: &'a str,
    child_frame_id: &'a str,
    translation: Xyz,
    rotation: Quat,
}

#[derive(Serialize)]
struct Pose {
    position: Xyz,
    orientation: Quat,
}

#[derive(Serialize)]
struct PoseInFrame<'a> {
    timestamp: Stamp,
    frame_id: &'a str,
    pose: Pose,
}

fn quat(r: &nalgebra::Matrix3<f64>) -> Quat {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    Quat { x: q.i, y: q.j, z: q.k, w: q.w }
}

/// The writer thread's state.
struct Writer {
    file: Option<(McapFile, File)>,
    live: Option<Live>,
    model: Model,
    data: Data,
    root: String,
    frames: Vec<FrameId>,
    cycle: Topic,
    transition: Topic,
    tf: Topic,
    handle: Topic,
    tf_every: u64,
    live_every: u64,
    start_unix_ns: u64,
    t0: Option<f64>,
    last_ns: u64,
    seq: u32,
    buf: Vec<u8>,
    fault_text: (Option<Fault>, String),
    summary: RecordSummary,
    last: Option<CycleRecord>,
    /// `/robot_description` and its message, sent again on the live stream
    /// every [`DESCRIPTION_PERIOD`] so a viewer that connects late gets the model.
    description: Option<(Topic, Vec<u8>)>,
}

/// How often the live stream repeats `/robot_description`.
const DESCRIPTION_PERIOD: Duration = Duration::from_secs(1);

fn mcap_err(e: mcap::McapError) -> Error {
    Error::argument("record", format!("cannot be written ({e})"))
}

impl Writer {
    fn new(
        model: &Model,
        rate_hz: f64,
        config: &RecordConfig,
        mut file: Option<(McapFile, File)>,
        live: Option<Live>,
    ) -> Result<Writer> {
        let mut topic = |name: &str, schema_name: &str, schema: &str| -> Result<Topic> {
            let id = match &mut file {
                Some((w, _)) => {
                    let s = w.add_schema(schema_name, "jsonschema", schema.as_bytes()).map_err(mcap_err)?;
                    w.add_channel(s, name, "json", &BTreeMap::new()).map_err(mcap_err)?
                }
                None => 0,
            };
            let live = match &live {
                Some(l) => Some(
                    foxglove::ChannelBuilder::new(name)
                        .message_encoding("json")
                        .schema(foxglove::Schema::new(schema_name, "jsonschema", schema.as_bytes().to_vec()))
                        .context(&l.ctx)
                        .build_raw()
                        .map_err(|e| Error::argument("live", format!("channel {name}: {e}")))?,
                ),
                None => None,
            };
            Ok(Topic { id, live })
        };
        let cycle = topic("/exorehab/cycle", "exorehab.Cycle", CYCLE_SCHEMA)?;
        let transition = topic("/exorehab/transition", "exorehab.Transition", TRANSITION_SCHEMA)?;
        let tf = topic("/tf", "foxglove.FrameTransforms", TF_SCHEMA)?;
        let handle = topic("/exorehab/handle", "foxglove.PoseInFrame", POSE_SCHEMA)?;
        let description = topic("/robot_description", "std_msgs/String", STRING_SCHEMA)?;
        let start_unix_ns = SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0);
        let root =
            model.frames.iter().find(|f| f.joint.is_none()).map(|f| f.name.clone()).unwrap_or_else(|| "base".into());
        let frames = (0..model.frames.len()).map(FrameId).filter(|f| model.frames[f.0].name != root).collect();
        let mut w = Writer {
            file,
            live,
            model: model.clone(),
            data: Data::new(model),
            root,
            frames,
            cycle,
            transition,
            tf,
            handle,
            tf_every: ((rate_hz / TF_RATE_HZ).round() as u64).max(1),
            live_every: ((rate_hz / LIVE_RATE_HZ).round() as u64).max(1),
            start_unix_ns,
            t0: None,
            last_ns: start_unix_ns,
            seq: 0,
            buf: Vec::with_capacity(4096),
            fault_text: (None, String::new()),
            summary: RecordSummary::default(),
            last: None,
            description: None,
        };
        if let Some((f, _)) = &mut w.file {
            let meta = mcap::records::Metadata { name: "session".into(), metadata: config.metadata.clone() };
            f.write_metadata(&meta).map_err(mcap_err)?;
            if let Some(urdf) = &config.urdf {
                let att = mcap::Attachment {
                    log_time: start_unix_ns,
                    create_time: start_unix_ns,
                    name: format!("{}.urdf", model.name),
                    media_type: "application/xml".into(),
                    data: std::borrow::Cow::Borrowed(urdf.as_bytes()),
                };
                f.attach(&att).map_err(mcap_err)?;
            }
        }
        if let Some(urdf) = &config.urdf {
            w.buf.clear();
            serde_json::to_writer(&mut w.buf, &serde_json::json!({ "data": urdf })).expect("JSON of a string");
            w.emit(description.id, description.live.as_ref(), start_unix_ns, true)?;
            w.description = Some((description, w.buf.clone()));
        }
        Ok(w)
    }

    /// Write `self.buf` as a message of `id` at `ns`, and on the live channel when `live_too`.
    fn emit(&mut self, id: u16, live: Option<&Arc<foxglove::RawChannel>>, ns: u64, live_too: bool) -> Result<()> {
        if let Some((f, _)) = &mut self.file {
            let header =
                mcap::records::MessageHeader { channel_id: id, sequence: self.seq, log_time: ns, publish_time: ns };
            f.write_to_known_channel(&header, &self.buf).map_err(mcap_err)?;
        }
        self.seq = self.seq.wrapping_add(1);
        if live_too {
            if let Some(c) = live {
                c.log_with_meta(&self.buf, foxglove::PartialMetadata { log_time: Some(ns) });
            }
        }
        Ok(())
    }

    fn time_ns(&mut self, t: f64) -> u64 {
        let t0 = *self.t0.get_or_insert(t);
        let ns = self.start_unix_ns + ((t - t0).max(0.0) * 1e9).round() as u64;
        // Log times never go back, whatever the device's clock does.
        self.last_ns = self.last_ns.max(ns);
        self.last_ns
    }

    fn write_cycle(&mut self, r: &CycleRecord) -> Result<()> {
        let ns = self.time_ns(r.t);
        if self.fault_text.0 != r.fault {
            self.fault_text = (r.fault, r.fault.map(|f| format!("{f:?}")).unwrap_or_default());
        }
        let n = r.n;
        let msg = CycleMsg {
            cycle: r.cycle,
            t: r.t,
            q_meas: &r.q_meas[..n],
            qd_meas: &r.qd_meas[..n],
            q_des: &r.q_des[..n],
            qd_des: &r.qd_des[..n],
            qdd_des: &r.qdd_des[..n],
            command: &r.command[..n],
            tau: &r.tau[..n],
            wrench: r.wrench.as_ref(),
            cuff: r.cuff.as_ref(),
            seq: r.seq,
            status: r.status,
            mode: mode_name(r.mode),
            fault: r.fault.map(|_| self.fault_text.1.as_str()),
            controller_failed: r.controller_failed,
            paused: r.paused,
            wake_jitter_ns: r.wake_jitter_ns,
            cycle_ns: r.cycle_ns,
            miss: r.miss,
        };
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, &msg).expect("JSON of numbers and strings");
        let live = self.cycle.live.clone();
        self.emit(self.cycle.id, live.as_ref(), ns, r.cycle % self.live_every == 0)?;
        if r.cycle % self.tf_every == 0 {
            self.write_pose(r, ns)?;
        }
        self.summary.cycles += 1;
        self.last = Some(*r);
        Ok(())
    }

    fn write_pose(&mut self, r: &CycleRecord, ns: u64) -> Result<()> {
        let q = &r.q_meas[..r.n];
        if q.iter().any(|v| !v.is_finite()) || forward_kinematics(&self.model, &mut self.data, q).is_err() {
            return Ok(());
        }
        let stamp = Stamp { sec: ns / 1_000_000_000, nsec: (ns % 1_000_000_000) as u32 };
        let mut transforms = Vec::with_capacity(self.frames.len());
        for &f in &self.frames {
            let Ok(x) = frame_placement(&self.model, &self.data, f) else { continue };
            transforms.push(FrameTransform {
                timestamp: stamp,
                parent_frame_id: &self.root,
                child_frame_id: &self.model.frames[f.0].name,
                translation: Xyz { x: x.trans.x, y: x.trans.y, z: x.trans.z },
                rotation: quat(&x.rot),
            });
        }
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        serde_json::to_writer(&mut buf, &serde_json::json!({ "transforms": transforms })).expect("JSON");
        drop(transforms);
        self.buf = buf;
        let live = self.tf.live.clone();
        self.emit(self.tf.id, live.as_ref(), ns, true)?;
        if let Ok(x) = frame_placement(&self.model, &self.data, self.model.end_effector) {
            let msg = PoseInFrame {
                timestamp: stamp,
                frame_id: &self.root,
                pose: Pose { position: Xyz { x: x.trans.x, y: x.trans.y, z: x.trans.z }, orientation: quat(&x.rot) },
            };
            self.buf.clear();
            serde_json::to_writer(&mut self.buf, &msg).expect("JSON");
            let live = self.handle.live.clone();
            self.emit(self.handle.id, live.as_ref(), ns, true)?;
        }
        Ok(())
    }

    fn write_transition(&mut self, tr: &Transition) -> Result<()> {
        let ns = self.time_ns(tr.t);
        let cause = tr.cause.map(|c| format!("{c:?}"));
        let msg = TransitionMsg {
            cycle: tr.cycle,
            t: tr.t,
            from: mode_name(tr.from),
            to: mode_name(tr.to),
            cause: cause.as_deref(),
        };
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, &msg).expect("JSON");
        let live = self.transition.live.clone();
        self.emit(self.transition.id, live.as_ref(), ns, true)?;
        self.summary.transitions += 1;
        Ok(())
    }

    fn flush(&mut self, sync: bool) -> Result<()> {
        if let Some((f, file)) = &mut self.file {
            f.flush().map_err(mcap_err)?;
            self.summary.flushes += 1;
            if sync {
                file.sync_data().map_err(|e| Error::argument("record", format!("cannot be synced ({e})")))?;
            }
        }
        Ok(())
    }

    fn run(
        &mut self,
        mut cycles: rtrb::Consumer<CycleRecord>,
        mut transitions: rtrb::Consumer<Transition>,
        dropped: &AtomicU64,
    ) -> Result<RecordSummary> {
        let (mut flushed, mut synced, mut described) = (Instant::now(), Instant::now(), Instant::now());
        let mut dirty = false;
        loop {
            if described.elapsed() >= DESCRIPTION_PERIOD {
                if let Some((Topic { live: Some(c), .. }, msg)) = &self.description {
                    c.log_with_meta(msg, foxglove::PartialMetadata { log_time: Some(self.last_ns) });
                }
                described = Instant::now();
            }
            // Transitions first: a cycle is written after the mode change it shows.
            let mut got = 0usize;
            while let Ok(tr) = transitions.pop() {
                self.write_transition(&tr)?;
                got += 1;
            }
            while let Ok(r) = cycles.pop() {
                self.write_cycle(&r)?;
                got += 1;
                if got % 256 == 0 {
                    while let Ok(tr) = transitions.pop() {
                        self.write_transition(&tr)?;
                    }
                }
            }
            dirty |= got > 0;
            if dirty && flushed.elapsed() >= FLUSH_PERIOD {
                let sync = synced.elapsed() >= SYNC_PERIOD;
                self.flush(sync)?;
                flushed = Instant::now();
                if sync {
                    synced = flushed;
                }
                dirty = false;
            }
            if cycles.is_abandoned() && cycles.is_empty() && transitions.is_empty() {
                break;
            }
            if got == 0 {
                std::thread::sleep(IDLE);
            }
        }
        self.summary.dropped = dropped.load(Ordering::Relaxed);
        if let Some((mut f, file)) = self.file.take() {
            let mut meta = BTreeMap::new();
            meta.insert("cycles".into(), self.summary.cycles.to_string());
            meta.insert("transitions".into(), self.summary.transitions.to_string());
            meta.insert("dropped".into(), self.summary.dropped.to_string());
            if let Some(r) = &self.last {
                meta.insert("mode".into(), mode_name(r.mode).into());
                meta.insert("fault".into(), r.fault.map(|f| format!("{f:?}")).unwrap_or_default());
                meta.insert("t_end".into(), format!("{}", r.t));
            }
            f.write_metadata(&mcap::records::Metadata { name: "summary".into(), metadata: meta }).map_err(mcap_err)?;
            f.finish().map_err(mcap_err)?;
            drop(f);
            file.sync_data().map_err(|e| Error::argument("record", format!("cannot be synced ({e})")))?;
        }
        self.live = None;
        Ok(self.summary.clone())
    }
}
