//! The device protocol over UDP: the runtime's client ([`UdpDevice`]) and
//! the device emulator ([`Emulator`]), which runs the simulated device in
//! real time behind the protocol, the way a robot's embedded controller
//! would.
//!
//! Handshake: the client sends HEARTBEAT until the device answers HELLO (its
//! declaration); the client checks it against the robot (joint names and
//! count, limits inside the robot's) and answers HELLO_ACK; from then on the
//! device sends a STATE every cycle and the client answers each with a
//! COMMAND. A frame that fails a check (docs/protocol.md) is dropped and
//! counted; duplicates and reordered frames (a sequence number not above the
//! last) are dropped and counted; lost frames are counted from the gaps. A
//! cycle with no STATE within `timeout` gives the last reading again, with
//! its sequence number, so the supervisor's stale-link watchdog trips.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::device::{
    status, status as device_status, CommandInterface, Device, DeviceInfo, DeviceState, Lifecycle, StateInterfaces,
};
use super::protocol::{self, command, decode, encode, present, Hello, MessageType, Writer, MAX_FRAME};
use super::sim_device::{SimDevice, SimFaults};
use super::supervisor::{Limits, Supervisor};
use crate::error::{Error, Result};
use crate::multibody::model::Model;

/// What the link has seen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// STATE frames accepted.
    pub states: u64,
    /// Frames dropped for failing a check.
    pub malformed: u64,
    /// Frames dropped as duplicates or out of order.
    pub duplicates: u64,
    /// Frames missing (sequence gaps).
    pub lost: u64,
    /// Cycles without a STATE in time.
    pub timeouts: u64,
    /// Older STATEs skipped because a newer one was already waiting (the
    /// loop always acts on the newest reading, never on a backlog).
    pub skipped: u64,
    /// Readings that came more than one period plus [`LATE_S`] after the one before.
    pub late: u64,
}

/// How long the first read of a session waits for its reading.
pub const FIRST_READING_TIMEOUT: Duration = Duration::from_secs(1);

/// A reading that comes more than one device period plus this long (s,
/// wall time, as read) after the one before it is late: the link or the
/// loop stalled. It carries `status::LATE`, and the supervisor faults on it.
/// The supervisor's default stale and gap bound, so a stall trips the same
/// way whether the device's frames were lost, repeated or late, at any rate.
pub const LATE_S: f64 = super::supervisor::STALE_S;

/// Wait until `socket` has a datagram or `until` passes; true if it has one.
/// `ppoll` takes a nanosecond timeout on a high-resolution timer; a socket's
/// receive timeout (`SO_RCVTIMEO`) is kept in jiffies and a sub-millisecond
/// wait becomes a whole tick, which made the emulator's cycles late by up to
/// a tick and then burst to catch up (measured: a constant backlog of ~19
/// commands).
fn wait_readable(socket: &UdpSocket, until: Instant) -> bool {
    use std::os::fd::AsRawFd;
    let mut fd = libc::pollfd { fd: socket.as_raw_fd(), events: libc::POLLIN, revents: 0 };
    loop {
        let left = until.saturating_duration_since(Instant::now());
        let ts =
            libc::timespec { tv_sec: left.as_secs() as libc::time_t, tv_nsec: left.subsec_nanos() as libc::c_long };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask.
        let r = unsafe { libc::ppoll(&mut fd, 1, &ts, std::ptr::null()) };
        if r > 0 {
            return true;
        }
        if r == 0 || std::io::Error::last_os_error().kind() != std::io::ErrorKind::Interrupted {
            return false;
        }
    }
}

fn io(what: &str, e: std::io::Error) -> Error {
    Error::argument("device", format!("{what}: {e}"))
}

/// The runtime's side of the protocol (module docs).
pub struct UdpDevice {
    addr: SocketAddr,
    socket: Option<UdpSocket>,
    info: DeviceInfo,
    lifecycle: Lifecycle,
    timeout: Duration,
    started: bool,
    last_fresh_at: Option<Instant>,
    last: DeviceState,
    last_seq: Option<u64>,
    seq: u64,
    interface: u8,
    buf: Vec<u8>,
    out: Vec<u8>,
    payload: Vec<u8>,
    stats: LinkStats,
    robot: Vec<(String, [f64; 4])>,
    /// A frame is decoded here and copied into the reading only when whole and valid.
    scratch: DeviceState,
    /// The state bits the HELLO declared: every STATE must carry exactly these.
    declared: u8,
}

impl UdpDevice {
    /// A client of the device at `addr` (e.g. `127.0.0.1:9870`) for the
    /// robot `model`; a cycle waits at most `timeout`, and never more than two
    /// of the device's periods, for a STATE.
    pub fn new(addr: &str, model: &Model, timeout: Duration) -> Result<UdpDevice> {
        let addr: SocketAddr =
            addr.parse().map_err(|e| Error::argument("device", format!("'{addr}' is not an address:port ({e})")))?;
        let n = model.dof();
        Ok(UdpDevice {
            addr,
            socket: None,
            info: DeviceInfo {
                name: format!("udp://{addr}"),
                joints: Vec::new(),
                rate_hz: 0.0,
                state: StateInterfaces::default(),
                command: CommandInterface::Torque,
                brakes: false,
                effort_limit: Vec::new(),
                joint_limits: Vec::new(),
            },
            lifecycle: Lifecycle::Unconfigured,
            timeout,
            started: false,
            last_fresh_at: None,
            last: DeviceState::new(n),
            last_seq: None,
            seq: 0,
            interface: command::TORQUE,
            buf: vec![0; MAX_FRAME],
            out: vec![0; MAX_FRAME],
            payload: vec![0; MAX_FRAME],
            stats: LinkStats::default(),
            scratch: DeviceState::new(n),
            declared: 0,
            robot: model
                .joints
                .iter()
                .map(|j| (j.name.clone(), [j.limits.lower, j.limits.upper, j.limits.velocity, j.limits.effort]))
                .collect(),
        })
    }

    /// What the link has seen so far.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    fn send(&mut self, kind: MessageType, payload_len: usize, timestamp_ns: u64) -> Result<()> {
        let socket = self.socket.as_ref().ok_or_else(|| Error::argument("device", "not configured"))?;
        let len = encode(&mut self.out, kind, self.seq, timestamp_ns, &self.payload[..payload_len])?;
        self.seq += 1;
        socket.send(&self.out[..len]).map_err(|e| io(&self.info.name, e))?;
        Ok(())
    }

    fn read_on(&mut self, socket: &UdpSocket, state: &mut DeviceState) -> Result<()> {
        // The socket is non-blocking once configured: drain what waits, then
        // wait (precisely, `wait_readable`) for one more until the timeout.
        let mut wait = self.timeout;
        if !self.started {
            // The first reading is a fresh one: what queued up since the
            // handshake is thrown away (a full socket buffer keeps the oldest
            // frames and drops the newest, so the newest queued is not the
            // current one), then the next frame is waited for, up to
            // FIRST_READING_TIMEOUT: there is no earlier reading to repeat.
            self.started = true;
            while let Ok(len) = socket.recv(&mut self.buf) {
                if self.accept(len, state) {
                    self.stats.skipped += 1;
                }
            }
            wait = FIRST_READING_TIMEOUT;
            let deadline = Instant::now() + wait;
            while wait_readable(socket, deadline) {
                if self.drain(socket, state) {
                    self.stats.states += 1;
                    return Ok(());
                }
            }
            return Err(Error::argument(
                "device",
                format!("{}: no STATE within {} s of the handshake", self.info.name, wait.as_secs_f64()),
            ));
        } else if self.drain(socket, state) {
            self.stats.states += 1;
            return Ok(());
        }
        let deadline = Instant::now() + wait;
        while wait_readable(socket, deadline) {
            if self.drain(socket, state) {
                self.stats.states += 1;
                return Ok(());
            }
        }
        self.stats.timeouts += 1;
        state.copy_from(&self.last);
        Ok(())
    }

    /// Accept every frame waiting; true if one of them was a new STATE (the
    /// newest is in `state`, the older ones are counted as skipped).
    fn drain(&mut self, socket: &UdpSocket, state: &mut DeviceState) -> bool {
        let mut got = false;
        while let Ok(len) = socket.recv(&mut self.buf) {
            if self.accept(len, state) {
                if got {
                    self.stats.skipped += 1;
                }
                got = true;
            }
        }
        got
    }

    /// Take the frame in `buf[..len]` into `state` if it is a valid STATE
    /// newer than the last; count what it is otherwise.
    fn accept(&mut self, len: usize, state: &mut DeviceState) -> bool {
        let Ok((h, payload)) = decode(&self.buf[..len]) else {
            self.stats.malformed += 1;
            return false;
        };
        if h.kind != MessageType::State {
            return false;
        }
        if self.last_seq.is_some_and(|last| h.seq <= last) {
            self.stats.duplicates += 1;
            return false;
        }
        // Into scratch: a frame whose payload fails its check half way never
        // reaches the reading (the reading keeps the last whole, valid frame).
        let sc = &mut self.scratch;
        sc.copy_from(state);
        let m = &mut sc.measurement;
        let (mut wrench, mut camera, mut cuff) = ([0.0; 6], [0.0; 3], [0.0; 6]);
        let Ok((status, bits)) =
            protocol::read_state(payload, &mut m.q, &mut m.qd, &mut sc.effort, &mut wrench, &mut camera, &mut cuff)
        else {
            self.stats.malformed += 1;
            return false;
        };
        // What a STATE carries is what the HELLO declared, no more and no less.
        if bits != self.declared {
            self.stats.malformed += 1;
            return false;
        }
        state.copy_from(&self.scratch);
        let m = &mut state.measurement;
        if let Some(last) = self.last_seq {
            self.stats.lost += h.seq.wrapping_sub(last).saturating_sub(1);
        }
        self.last_seq = Some(h.seq);
        state.seq = h.seq;
        state.timestamp_s = h.timestamp_ns as f64 * 1e-9;
        // Bit 31 is the runtime's own: whatever a device puts there is cleared.
        state.status = status & !device_status::LATE;
        let now = Instant::now();
        if let Some(prev) = self.last_fresh_at {
            if now.duration_since(prev).as_secs_f64() > 1.0 / self.info.rate_hz + LATE_S {
                state.status |= device_status::LATE;
                self.stats.late += 1;
            }
        }
        self.last_fresh_at = Some(now);
        m.t = state.timestamp_s;
        m.wrench = (bits & present::WRENCH != 0).then_some(wrench);
        m.camera = (bits & present::CAMERA != 0).then_some(camera);
        m.cuff = (bits & present::CUFF != 0).then_some(cuff);
        self.last.copy_from(state);
        true
    }

    fn check_hello(&self, h: &Hello) -> Result<()> {
        let name = &self.info.name;
        let names: Vec<&str> = self.robot.iter().map(|(n, _)| n.as_str()).collect();
        if h.joints.len() != self.robot.len() || h.joints.iter().zip(&names).any(|(a, b)| a != b) {
            return Err(Error::argument(
                "device",
                format!("{name} declares joints {:?}; the robot has {names:?}", h.joints),
            ));
        }
        for ((joint, robot), dev) in self.robot.iter().zip(&h.limits) {
            if dev[0] < robot[0] - 1e-9
                || dev[1] > robot[1] + 1e-9
                || dev[2] > robot[2] + 1e-9
                || dev[3] > robot[3] + 1e-9
            {
                return Err(Error::argument(
                    "device",
                    format!("{name}: joint '{joint}' limits {dev:?} are outside the robot's {robot:?}"),
                ));
            }
        }
        Ok(())
    }
}

impl Device for UdpDevice {
    fn info(&self) -> &DeviceInfo {
        &self.info
    }

    fn lifecycle(&self) -> Lifecycle {
        self.lifecycle
    }

    /// The handshake: HEARTBEAT until a HELLO arrives (at most 2 s), its
    /// declaration checked against the robot, then HELLO_ACK.
    fn configure(&mut self) -> Result<()> {
        let name = self.info.name.clone();
        // Bound to the wildcard of the device's address family: connecting then
        // picks the interface the kernel routes to the device (loopback for a
        // local one), so a device on another host is reached.
        let any = if self.addr.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" };
        let socket = UdpSocket::bind(any).map_err(|e| io(&name, e))?;
        socket.connect(self.addr).map_err(|e| io(&name, e))?;
        socket.set_read_timeout(Some(Duration::from_millis(50))).map_err(|e| io(&name, e))?;
        self.socket = Some(socket);
        let start = Instant::now();
        let hello = loop {
            if start.elapsed() > Duration::from_secs(2) {
                self.lifecycle = Lifecycle::Error;
                return Err(Error::argument("device", format!("{name}: no HELLO within 2 s")));
            }
            self.send(MessageType::Heartbeat, 0, 0)?;
            let socket = self.socket.as_ref().expect("bound above");
            let Ok(len) = socket.recv(&mut self.buf) else { continue };
            match decode(&self.buf[..len]) {
                Ok((h, payload)) if h.kind == MessageType::Hello => break protocol::read_hello(payload)?,
                Ok(_) => {}
                Err(e) => {
                    self.lifecycle = Lifecycle::Error;
                    return Err(Error::argument("device", format!("{name}: {e}")));
                }
            }
        };
        if let Err(e) = self.check_hello(&hello) {
            self.lifecycle = Lifecycle::Error;
            return Err(e);
        }
        let b = hello.state_bits;
        self.declared = b;
        self.info = DeviceInfo {
            name,
            joints: hello.joints.clone(),
            rate_hz: hello.rate_hz,
            state: StateInterfaces {
                velocity: b & present::VELOCITY != 0,
                effort: b & present::EFFORT != 0,
                wrench: b & present::WRENCH != 0,
                camera: b & present::CAMERA != 0,
                cuff: b & present::CUFF != 0,
            },
            command: match hello.command {
                command::TORQUE => CommandInterface::Torque,
                command::POSITION => CommandInterface::Position,
                _ => {
                    self.lifecycle = Lifecycle::Error;
                    return Err(Error::argument(
                        "device",
                        format!(
                            "{}: command interface {} is not supported over UDP yet",
                            self.info.name, hello.command
                        ),
                    ));
                }
            },
            brakes: hello.brakes,
            effort_limit: hello.limits.iter().map(|l| l[3]).collect(),
            joint_limits: hello.limits.clone(),
        };
        self.interface = hello.command;
        // A cycle waits at most two of the device's periods for its reading:
        // longer would stretch the stale-link detection in time.
        self.timeout = self.timeout.min(Duration::from_secs_f64(2.0 / hello.rate_hz));
        let socket = self.socket.as_ref().expect("bound above");
        socket.set_nonblocking(true).map_err(|e| io(&self.info.name, e))?;
        self.started = false;
        self.send(MessageType::HelloAck, 0, 0)?;
        self.lifecycle = Lifecycle::Inactive;
        Ok(())
    }

    fn activate(&mut self) -> Result<()> {
        self.lifecycle.activate(&self.info.name)
    }

    fn deactivate(&mut self) -> Result<()> {
        if self.socket.is_some() {
            let _ = self.send(MessageType::Bye, 0, 0);
        }
        self.lifecycle = Lifecycle::Inactive;
        Ok(())
    }

    /// The newest STATE: whatever is already waiting is drained first (a
    /// backlog would delay every command by its length; the older readings
    /// are counted as skipped); if nothing is waiting, block for one until
    /// the timeout.
    fn read(&mut self, state: &mut DeviceState) -> Result<()> {
        let socket = self.socket.take().ok_or_else(|| Error::argument("device", "not configured"))?;
        let result = self.read_on(&socket, state);
        self.socket = Some(socket);
        result
    }

    fn write(&mut self, values: &[f64]) -> Result<()> {
        let (answers, ts) = (self.last.seq, (self.last.timestamp_s * 1e9) as u64);
        let n = {
            let mut w = Writer::new(&mut self.payload);
            protocol::write_command(&mut w, self.interface, answers, values)?;
            w.len()
        };
        self.send(MessageType::Command, n, ts)
    }
}

/// The device emulator: the simulated device in real time behind the
/// protocol (module docs). It serves one client at a time.
pub struct Emulator {
    stop: Arc<AtomicBool>,
    addr: SocketAddr,
    thread: Option<std::thread::JoinHandle<Result<Served>>>,
}

/// Network faults the emulator injects into its STATE stream, seeded: a
/// bad link without a bad network.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NetFaults {
    /// Probability of dropping each STATE.
    pub loss: f64,
    /// From this cycle, drop `burst_len` STATEs in a row.
    pub burst_at: Option<u64>,
    /// Length of the burst.
    pub burst_len: u64,
    /// Probability of sending a STATE twice.
    pub duplicate: f64,
    /// Probability of holding a STATE back and sending it after the next one.
    pub reorder: f64,
    /// From this cycle on, send nothing (the cable is pulled).
    pub disconnect_at: Option<u64>,
    /// Added latency of every STATE (µs): the frame leaves this long after
    /// its reading, as behind a slow switch or a busy gateway.
    pub latency_us: f64,
    /// Added jitter (µs): a uniform draw in [0, jitter] on top of the latency.
    pub jitter_us: f64,
    /// Seed of the fault draws.
    pub seed: u64,
}

/// Parse `KEY=VALUE,…`, the `--faults` of `exorehab device serve`, into
/// network faults and the simulated device's sensor faults:
/// `loss`, `duplicate`, `reorder` (probabilities), `burst_at`, `burst_len`,
/// `disconnect_at` (cycles), `latency_us`, `jitter_us`, `seed`; and
/// `nan_at`, `frozen_from`, `spike_at`, `device_fault_at` (cycles) with
/// `joint` (the joint they hit, default 0) and `spike_rad`. An unknown key
/// or a bad value is an error naming it.
pub fn parse_faults(text: &str) -> Result<(NetFaults, SimFaults)> {
    const KNOWN: &str = "loss, duplicate, reorder, burst_at, burst_len, disconnect_at, latency_us, jitter_us, seed, \
                         nan_at, frozen_from, spike_at, spike_rad, device_fault_at, joint";
    let (mut f, mut s) = (NetFaults::default(), SimFaults::default());
    let mut joint = 0usize;
    for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (k, v) =
            item.split_once('=').ok_or_else(|| Error::argument("faults", format!("'{item}' is not KEY=VALUE")))?;
        let (k, v) = (k.trim(), v.trim());
        let bad = || Error::argument("faults", format!("{k}: '{v}' is not a valid value"));
        let number = || -> Result<f64> { v.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(bad) };
        let within = |lo: f64, hi: f64, what: &str| -> Result<f64> {
            let x = number()?;
            if (lo..=hi).contains(&x) {
                Ok(x)
            } else {
                Err(Error::argument("faults", format!("{k}: {x} {what}")))
            }
        };
        let prob = || within(0.0, 1.0, "must be a probability in [0, 1]");
        let count = || -> Result<u64> { v.parse().map_err(|_| bad()) };
        let micros = || within(0.0, 1e6, "µs must be in [0, 1e6]");
        match k {
            "loss" => f.loss = prob()?,
            "duplicate" => f.duplicate = prob()?,
            "reorder" => f.reorder = prob()?,
            "burst_at" => f.burst_at = Some(count()?),
            "burst_len" => f.burst_len = count()?,
            "disconnect_at" => f.disconnect_at = Some(count()?),
            "latency_us" => f.latency_us = micros()?,
            "jitter_us" => f.jitter_us = micros()?,
            "seed" => f.seed = count()?,
            "nan_at" => s.nan_at = Some(count()?),
            "frozen_from" => s.frozen_from = Some(count()?),
            "spike_at" => s.spike_at = Some(count()?),
            "spike_rad" => s.spike_rad = number()?,
            "device_fault_at" => s.device_fault_at = Some(count()?),
            "joint" => joint = count()? as usize,
            _ => return Err(Error::argument("faults", format!("unknown fault '{k}'; known: {KNOWN}"))),
        }
    }
    if f.burst_at.is_some() && f.burst_len == 0 {
        return Err(Error::argument("faults", "burst_at needs burst_len > 0"));
    }
    if s.spike_at.is_some() && s.spike_rad == 0.0 {
        return Err(Error::argument("faults", "spike_at needs spike_rad ≠ 0"));
    }
    (s.nan_joint, s.frozen_joint, s.spike_joint) = (joint, joint, joint);
    Ok((f, s))
}

/// Time without a COMMAND (s) after which the emulator, like a device's own
/// firmware, stops holding the last one and goes to its safe state: FAULT
/// and BRAKES_ON set, the joints held where they are (docs/protocol.md).
/// 25 ms, whatever the rate: past the runtime's own stale-link detection
/// (a period plus `supervisor::STALE_S`, 10.5–20 ms), so the runtime sees a
/// link fault first and the device's watchdog is the backstop.
pub const COMMAND_WATCHDOG_S: f64 = 0.025;

/// The emulator's safe hold: the supervisor's own, e-stopped at the posture
/// where it begins (the gains of `Limits::for_robot`, designed from the
/// robot's rate, sensors and actuator), so a firmware author copies the
/// hold the runtime uses.
struct EmulatorHold {
    sup: Supervisor,
    zeros: Vec<f64>,
    tau: Vec<f64>,
    k: u64,
}

impl EmulatorHold {
    fn new(model: &Model, q: &[f64], dt: f64) -> Result<EmulatorHold> {
        let mut sup = Supervisor::new(model, Limits::for_robot(model, q)?, dt, false)?;
        sup.estop();
        let n = model.dof();
        Ok(EmulatorHold { sup, zeros: vec![0.0; n], tau: vec![0.0; n], k: 0 })
    }

    /// This cycle's hold, in the device's own units (N·m, or a muscle's bar).
    fn command(&mut self, model: &Model, state: &DeviceState, actuation: &CommandInterface, out: &mut [f64]) {
        let q = &state.measurement.q;
        self.sup.supervise(model, self.k, state, q, Some(&self.zeros), &mut self.tau);
        self.k += 1;
        match actuation {
            CommandInterface::MusclePressure(m) => {
                for i in 0..out.len() {
                    out[i] = m[i].saturate(m[i].pressure_for(q[i], self.tau[i]));
                }
            }
            _ => out.copy_from_slice(&self.tau),
        }
    }
}

/// What the emulator's thread returns: its counts and every round trip (ns).
pub type Served = (EmulatorStats, Vec<u64>);

/// What the emulator saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EmulatorStats {
    /// STATE frames it dropped on purpose (`NetFaults`).
    pub dropped: u64,
    /// STATE frames it sent twice on purpose.
    pub duplicated: u64,
    /// STATE frames it held back and sent late on purpose.
    pub reordered: u64,
    /// Cycles run (STATE frames sent).
    pub cycles: u64,
    /// COMMAND frames applied.
    pub commands: u64,
    /// Cycles the emulator spent in its own safe state (its command watchdog tripped).
    pub watchdog: u64,
    /// Times the emulator fell more than a period behind and skipped ahead.
    pub overruns: u64,
    /// Cycles with no command in time (the last one held).
    pub held: u64,
    /// Frames dropped for failing a check.
    pub malformed: u64,
}

impl Emulator {
    /// Serve `device` — the simulated `model` — on `bind` (e.g. `127.0.0.1:0`
    /// for any free port) at its rate.
    pub fn start(bind: &str, model: &Model, device: SimDevice) -> Result<Emulator> {
        Emulator::start_with_faults(bind, model, device, NetFaults::default())
    }

    /// [`Emulator::start`] with network faults injected.
    pub fn start_with_faults(bind: &str, model: &Model, mut device: SimDevice, faults: NetFaults) -> Result<Emulator> {
        device.faults.check(&model.name, model.dof())?;
        let socket = UdpSocket::bind(bind).map_err(|e| io(&format!("bind {bind}"), e))?;
        let limits: Vec<[f64; 4]> =
            model.joints.iter().map(|j| [j.limits.lower, j.limits.upper, j.limits.velocity, j.limits.effort]).collect();
        let addr = socket.local_addr().map_err(|e| io("local address", e))?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let model = model.clone();
        let thread = std::thread::spawn(move || serve(&socket, &model, &mut device, &limits, &faults, &flag));
        Ok(Emulator { stop, addr, thread: Some(thread) })
    }

    /// The address it serves on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stop serving and return what it saw.
    pub fn stop(self) -> Result<EmulatorStats> {
        self.stop_timed().map(|(s, _)| s)
    }

    /// Stop serving; also return every cycle's round trip, STATE sent to its
    /// COMMAND received (ns; cycles whose command came late are not in it).
    pub fn stop_timed(mut self) -> Result<Served> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .take()
            .expect("joined once")
            .join()
            .unwrap_or_else(|_| Err(Error::argument("emulator", "the emulator thread panicked")))
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The emulator thread's SCHED_FIFO priority: below a session loop's (80), so on one machine the
/// controller is never preempted by its device.
pub const EMULATOR_PRIORITY: i32 = 70;

fn serve(
    socket: &UdpSocket,
    model: &Model,
    device: &mut SimDevice,
    limits: &[[f64; 4]],
    faults: &NetFaults,
    stop: &AtomicBool,
) -> Result<Served> {
    use rand::{Rng, SeedableRng};
    // A device's firmware runs in real time: the emulator's thread asks for SCHED_FIFO at a priority
    // below a session loop's (80), and the least timer slack. Refused (no privilege), it runs under the
    // default scheduler; then a busy machine can make its readings late (the supervisor's LateReading).
    // SAFETY: plain syscalls on this thread.
    unsafe {
        let param = libc::sched_param { sched_priority: EMULATOR_PRIORITY };
        libc::sched_setscheduler(0, libc::SCHED_FIFO, &param);
        libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0);
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(faults.seed);
    let mut held_back = vec![0u8; MAX_FRAME];
    let mut held_len: Option<usize> = None;
    let info = device.info().clone();
    let n = info.joints.len();
    let period = Duration::from_secs_f64(1.0 / info.rate_hz);
    let (mut buf, mut out, mut payload) = (vec![0u8; MAX_FRAME], vec![0u8; MAX_FRAME], vec![0u8; MAX_FRAME]);
    let mut stats = EmulatorStats::default();
    socket.set_read_timeout(Some(Duration::from_millis(20))).map_err(|e| io("emulator", e))?;
    // Wait for a client's HEARTBEAT, answer HELLO until it acknowledges.
    let hello = Hello {
        joints: info.joints.clone(),
        rate_hz: info.rate_hz,
        state_bits: present::VELOCITY
            | present::EFFORT
            | if info.state.wrench { present::WRENCH } else { 0 }
            | if info.state.cuff { present::CUFF } else { 0 },
        command: command::TORQUE,
        brakes: info.brakes,
        limits: limits.to_vec(),
    };
    let client = loop {
        if stop.load(Ordering::Relaxed) {
            return Ok((stats, Vec::new()));
        }
        let Ok((len, from)) = socket.recv_from(&mut buf) else { continue };
        match decode(&buf[..len]) {
            Ok((h, _)) if h.kind == MessageType::HelloAck => break from,
            Ok((h, _)) if h.kind == MessageType::Heartbeat => {
                let mut w = Writer::new(&mut payload);
                protocol::write_hello(&mut w, &hello)?;
                let plen = w.len();
                let len = encode(&mut out, MessageType::Hello, 0, 0, &payload[..plen])?;
                let _ = socket.send_to(&out[..len], from);
            }
            Ok(_) => {}
            Err(_) => stats.malformed += 1,
        }
    };
    socket.set_nonblocking(true).map_err(|e| io("emulator", e))?;
    device.configure()?;
    device.activate()?;
    let mut state = DeviceState::new(n);
    let mut command = vec![0.0; n];
    let mut next = Instant::now();
    let mut seq = 0u64;
    let mut round_trips: Vec<u64> = Vec::with_capacity(1 << 18); // 131 s at 2 kHz
    let mut incoming = vec![0.0; n];
    let mut newest: Option<u64> = None;
    let mut sent_at = Instant::now();
    let mut silent = 0u64;
    let watchdog = (COMMAND_WATCHDOG_S * info.rate_hz).ceil().max(1.0) as u64;
    let dt = 1.0 / info.rate_hz;
    let (mut commanded, mut tripped) = (false, false);
    let mut hold: Option<EmulatorHold> = None;
    while !stop.load(Ordering::Relaxed) {
        device.read(&mut state)?;
        let m = &state.measurement;
        let plen = {
            let mut w = Writer::new(&mut payload);
            protocol::write_state(
                &mut w,
                state.status,
                &m.q,
                Some(&m.qd),
                Some(&state.effort),
                m.wrench.as_ref(),
                None,
                m.cuff.as_ref(),
            )?;
            w.len()
        };
        let ts = (state.timestamp_s * 1e9) as u64;
        let len = encode(&mut out, MessageType::State, seq, ts, &payload[..plen])?;
        seq += 1;
        if faults.latency_us > 0.0 || faults.jitter_us > 0.0 {
            let extra = faults.latency_us + faults.jitter_us * rng.gen::<f64>();
            let until = Instant::now() + Duration::from_secs_f64(extra * 1e-6);
            while Instant::now() < until {
                std::hint::spin_loop();
            }
        }
        let k = stats.cycles;
        let burst = faults.burst_at.is_some_and(|b| k >= b && k < b + faults.burst_len);
        let cut = faults.disconnect_at.is_some_and(|d| k >= d);
        if cut || burst || rng.gen::<f64>() < faults.loss {
            stats.dropped += 1;
        } else if rng.gen::<f64>() < faults.reorder && held_len.is_none() {
            held_back[..len].copy_from_slice(&out[..len]);
            held_len = Some(len);
            stats.reordered += 1;
        } else {
            let _ = socket.send_to(&out[..len], client);
            sent_at = Instant::now();
            if let Some(n) = held_len.take() {
                let _ = socket.send_to(&held_back[..n], client);
            }
            if rng.gen::<f64>() < faults.duplicate {
                let _ = socket.send_to(&out[..len], client);
                stats.duplicated += 1;
            }
        }
        stats.cycles += 1;
        // The command for this cycle, until the period ends; else the last
        // one holds. Every command waiting is taken, the newest wins: a
        // backlog of commands never builds up.
        next += period;
        let now = Instant::now();
        if now > next + period {
            // More than a period behind (this process was not scheduled):
            // start again from now rather than run the lost cycles back to back.
            stats.overruns += 1;
            next = now + period;
        }
        let mut got = false;
        loop {
            while let Ok((len, from)) = socket.recv_from(&mut buf) {
                if from != client {
                    continue;
                }
                match decode(&buf[..len]) {
                    Ok((h, p)) if h.kind == MessageType::Command => {
                        let Ok((_, answers)) = protocol::read_command(p, &mut incoming) else {
                            stats.malformed += 1;
                            continue;
                        };
                        stats.commands += 1;
                        if newest.is_some_and(|a| answers <= a) {
                            continue; // an older answer than one applied: dropped
                        }
                        newest = Some(answers);
                        command.copy_from_slice(&incoming);
                        // A round trip is the answer to this cycle's STATE; an
                        // answer to an earlier one is a late command, not a fast one.
                        if answers + 1 == seq {
                            got = true;
                            if round_trips.len() < round_trips.capacity() {
                                round_trips.push(sent_at.elapsed().as_nanos() as u64);
                            }
                        }
                    }
                    Ok((h, _)) if h.kind == MessageType::Bye => return Ok((stats, round_trips)),
                    Ok(_) => {}
                    Err(_) => stats.malformed += 1,
                }
            }
            if got || !wait_readable(socket, next) {
                break;
            }
        }
        if got {
            silent = 0;
            commanded = true;
            if !tripped {
                hold = None; // the brakes release on the first command
            }
        } else {
            stats.held += 1;
            silent += 1;
        }
        if !commanded && hold.is_none() {
            // Until the first command the brakes hold the arm where it rests (no fault).
            hold = Some(EmulatorHold::new(model, &state.measurement.q, dt)?);
        }
        if commanded && silent >= watchdog && !tripped {
            tripped = true;
            hold = Some(EmulatorHold::new(model, &state.measurement.q, dt)?);
            device.set_status(status::FAULT | status::BRAKES_ON);
        }
        if let Some(h) = hold.as_mut() {
            // Brakes, emulated as the firmware's hold where they engaged.
            h.command(model, &state, &info.command, &mut command);
            for j in 0..n {
                if matches!(info.command, CommandInterface::Torque) {
                    command[j] = command[j].clamp(-limits[j][3], limits[j][3]);
                }
            }
            if tripped {
                stats.watchdog += 1;
            }
        }
        device.write(&command)?;
        let left = next.saturating_duration_since(Instant::now());
        if !left.is_zero() {
            std::thread::sleep(left);
        }
    }
    Ok((stats, round_trips))
}
