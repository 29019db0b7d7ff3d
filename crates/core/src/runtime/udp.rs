//! The device protocol over UDP: the runtime's client ([`UdpDevice`]); the
//! device side is `emulator`.
//!
//! Handshake: the client sends HEARTBEAT (with a fresh nonce, authenticated,
//! when it has a key: `auth`) until the device answers HELLO (its
//! declaration) or a NAK (busy, a version, a key: the error says which);
//! a frame that is neither is counted and the handshake goes on. The client
//! checks the HELLO against the robot (joint names and count, limits inside
//! the robot's) and answers HELLO_ACK, or a NAK naming what it refused; from then on the
//! device sends a STATE every cycle and the client answers each with a
//! COMMAND. A frame that fails a check (docs/protocol.md) is dropped and
//! counted; duplicates and reordered frames (a sequence number not above the
//! last) are dropped and counted; lost frames are counted from the gaps. A
//! cycle with no STATE within `timeout` gives the last reading again, with
//! its sequence number, so the supervisor's stale-link watchdog trips.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use super::auth::{self, PresharedKey, SessionKey};
use super::device::{
    status as device_status, CommandInterface, Device, DeviceInfo, DeviceState, Lifecycle, StateInterfaces,
};
use super::protocol::{self, command, decode_with, encode_with, nak, present, Hello, MessageType, Writer, MAX_FRAME};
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
    /// Readings that came more than their sequence step × the period plus [`LATE_S`] after the one before.
    pub late: u64,
}

/// How long the first read of a session waits for its reading.
pub const FIRST_READING_TIMEOUT: Duration = Duration::from_secs(1);

/// A reading that comes more than its sequence step × the device period
/// plus this long (s, wall time, as read) after the one before it is late:
/// the link or the loop stalled (readings lost on the way are the gap
/// check's: one after a lost one is due two periods on). It carries `status::LATE`, and the supervisor faults on it.
/// The supervisor's default stale and gap bound, so a stall trips the same
/// way whether the device's frames were lost, repeated or late, at any rate.
pub const LATE_S: f64 = super::supervisor::STALE_S;

/// Wait until `socket` has a datagram or `until` passes; true if it has one.
/// `ppoll` takes a nanosecond timeout on a high-resolution timer; a socket's
/// receive timeout (`SO_RCVTIMEO`) is kept in jiffies and a sub-millisecond
/// wait becomes a whole tick, which made the emulator's cycles late by up to
/// a tick and then burst to catch up (measured: a constant backlog of ~19
/// commands).
pub(crate) fn wait_readable(socket: &UdpSocket, until: Instant) -> bool {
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

pub(crate) fn io(what: &str, e: std::io::Error) -> Error {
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
    psk: Option<PresharedKey>,
    /// The session's key, derived at the handshake from `psk` and a fresh nonce.
    key: Option<SessionKey>,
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
            psk: None,
            key: None,
            robot: model
                .joints
                .iter()
                .map(|j| (j.name.clone(), [j.limits.lower, j.limits.upper, j.limits.velocity, j.limits.effort]))
                .collect(),
        })
    }

    /// Authenticate every frame of the session with a key derived from
    /// `psk` (module `auth`); the device must hold the same key.
    pub fn with_key(mut self, psk: PresharedKey) -> UdpDevice {
        self.psk = Some(psk);
        self
    }

    /// What the link has seen so far.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    fn send(&mut self, kind: MessageType, payload_len: usize, timestamp_ns: u64) -> Result<()> {
        let socket = self.socket.as_ref().ok_or_else(|| Error::argument("device", "not configured"))?;
        let len =
            encode_with(&mut self.out, kind, self.seq, timestamp_ns, &self.payload[..payload_len], self.key.as_ref())?;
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
        let Ok((h, payload)) = decode_with(&self.buf[..len], self.key.as_ref()) else {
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
        // Late against what its sequence number says: after k − 1 lost readings (the gap
        // check's business) it is due k periods after the last one.
        let steps = self.last_seq.map_or(1, |last| h.seq.wrapping_sub(last)).clamp(1, 1 << 20) as f64;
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
            if now.duration_since(prev).as_secs_f64() > steps / self.info.rate_hz + LATE_S {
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

    /// Tell the device why its declaration is refused (a NAK).
    fn refuse(&mut self, code: u8, why: &str) -> Result<()> {
        let n = {
            let mut w = Writer::new(&mut self.payload);
            protocol::write_nak(&mut w, code, why)?;
            w.len()
        };
        self.send(MessageType::Nak, n, 0)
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
    /// declaration checked against the robot, then HELLO_ACK (or a NAK
    /// naming what was refused). A device's NAK ends it with the device's
    /// reason; other frames are counted and ignored.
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
        // A fresh session key per handshake; the HEARTBEAT carries its nonce.
        let nonce = match &self.psk {
            Some(psk) => {
                let n = auth::nonce()?;
                self.key = Some(psk.session(&n));
                Some(n)
            }
            None => {
                self.key = None;
                None
            }
        };
        let start = Instant::now();
        let mut last_refused: Option<String> = None;
        let hello = loop {
            if start.elapsed() > Duration::from_secs(2) {
                self.lifecycle = Lifecycle::Error;
                let why = last_refused.map_or(String::new(), |e| format!(" (the last frame was refused: {e})"));
                return Err(Error::argument(
                    "device",
                    format!("{name}: no HELLO within 2 s — is a device serving there?{why}"),
                ));
            }
            let plen = nonce.map_or(0, |n| {
                self.payload[..auth::NONCE].copy_from_slice(&n);
                auth::NONCE
            });
            self.send(MessageType::Heartbeat, plen, 0)?;
            let socket = self.socket.as_ref().expect("bound above");
            let Ok(len) = socket.recv(&mut self.buf) else { continue };
            // A device without our key answers a NAK it cannot authenticate: read it plainly.
            let decoded = decode_with(&self.buf[..len], self.key.as_ref())
                .or_else(|e| protocol::decode(&self.buf[..len]).map_err(|_| e));
            match decoded {
                Ok((h, payload)) if h.kind == MessageType::Hello => match protocol::read_hello(payload) {
                    Ok(hello) => break hello,
                    Err(e) => {
                        let _ = self.refuse(nak::REFUSED, &e.to_string());
                        self.lifecycle = Lifecycle::Error;
                        return Err(Error::argument("device", format!("{name}: {e}")));
                    }
                },
                Ok((h, payload)) if h.kind == MessageType::Nak => {
                    self.lifecycle = Lifecycle::Error;
                    let (code, why) = protocol::read_nak(payload).unwrap_or((0, "(an unreadable reason)".into()));
                    return Err(Error::argument(
                        "device",
                        format!("{name} refused the session ({}): {why}", nak::name(code)),
                    ));
                }
                Ok(_) => {}
                Err(e) => {
                    self.stats.malformed += 1;
                    last_refused = Some(e.to_string());
                }
            }
        };
        if let Err(e) = self.check_hello(&hello) {
            let _ = self.refuse(nak::REFUSED, &e.to_string());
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
                    let why = format!("command interface {} is not supported over UDP yet", hello.command);
                    let _ = self.refuse(nak::REFUSED, &why);
                    self.lifecycle = Lifecycle::Error;
                    return Err(Error::argument("device", format!("{}: {why}", self.info.name)));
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

    fn write(&mut self, values: &[f64], control: u16) -> Result<()> {
        let (answers, ts) = (self.last.seq, (self.last.timestamp_s * 1e9) as u64);
        let n = {
            let mut w = Writer::new(&mut self.payload);
            protocol::write_command(&mut w, self.interface, control, answers, values)?;
            w.len()
        };
        self.send(MessageType::Command, n, ts)
    }
}
