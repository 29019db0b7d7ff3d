//! The device emulator: the simulated device in real time behind the
//! protocol, the way a robot's embedded controller would run it; it is the
//! reference a firmware author copies (docs/protocol.md): its handshake,
//! one client at a time with a NAK for the others, its command watchdog,
//! and its safe state (the simulated device's firmware, `sim_device`).

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::auth::{PresharedKey, SessionKey};
use super::device::{control, CommandInterface, Device, DeviceState};
use super::protocol::{self, command, encode_with, nak, present, Hello, MessageType, Writer, MAX_FRAME};
use super::sim_device::{SimDevice, SimFaults};
use super::udp::{io, wait_readable};
use crate::error::{Error, Result};
use crate::multibody::model::Model;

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
    /// Probability of flipping a bit of a STATE on the wire (its CRC then fails).
    pub corrupt: f64,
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
    const KNOWN: &str =
        "loss, duplicate, reorder, corrupt, burst_at, burst_len, disconnect_at, latency_us, jitter_us, seed, \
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
            "corrupt" => f.corrupt = prob()?,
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
/// firmware, stops applying the last one and goes to its safe state: FAULT
/// set, the arm held by the firmware (`SimDevice::watchdog_trip`; brakes
/// engaged where it has them). 25 ms, whatever the rate: past the runtime's
/// own stale-link detection (a period plus `supervisor::STALE_S`, 10.5–20
/// ms), so the runtime sees a link fault first and the device's watchdog is
/// the backstop. docs/protocol.md requires one of every device, at most
/// [`MAX_DEVICE_WATCHDOG_S`].
pub const COMMAND_WATCHDOG_S: f64 = 0.025;

/// The longest command watchdog a device may have (s), docs/protocol.md:
/// ASSUMED 50 ms, in which a forearm falling from rest under gravity turns
/// by under 1°.
pub const MAX_DEVICE_WATCHDOG_S: f64 = 0.050;

/// Time (s) a tripped watchdog waits for its client to speak again before
/// the emulator releases it and serves the next session: a dead client
/// never blocks the device.
pub const RELEASE_S: f64 = 1.0;

/// The device's command watchdog, counted in its own cycles (never on a
/// clock): armed by the first command, it trips after
/// [`COMMAND_WATCHDOG_S`] without one and releases the client after
/// [`RELEASE_S`] more. One definition for the emulator's loop and its tests.
#[derive(Clone, Copy, Debug)]
pub struct CommandWatch {
    watchdog: u64,
    release: u64,
    silent: u64,
    commanded: bool,
    tripped: bool,
}

/// What a cycle of the [`CommandWatch`] decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Watch {
    /// Commands come in time (or none has come yet: the firmware holds).
    Commanded,
    /// No command in time: the last one holds.
    Held,
    /// The watchdog tripped this cycle: the firmware takes the arm.
    Trip,
    /// Tripped before, still silent: the firmware holds the arm.
    Tripped,
    /// Silent past the release: the client is let go.
    Release,
}

impl CommandWatch {
    /// The watchdog of a device running at `rate_hz`.
    pub fn new(rate_hz: f64) -> CommandWatch {
        let watchdog = (COMMAND_WATCHDOG_S * rate_hz).ceil().max(1.0) as u64;
        let release = (RELEASE_S * rate_hz).ceil() as u64 + watchdog;
        CommandWatch { watchdog, release, silent: 0, commanded: false, tripped: false }
    }

    /// One cycle: whether this cycle's command came in time.
    pub fn cycle(&mut self, got: bool) -> Watch {
        if got {
            self.silent = 0;
            self.commanded = true;
        } else {
            self.silent += 1;
        }
        if self.commanded && self.silent >= self.watchdog && !self.tripped {
            self.tripped = true;
            return Watch::Trip;
        }
        if self.tripped {
            return if self.silent >= self.release { Watch::Release } else { Watch::Tripped };
        }
        if got {
            Watch::Commanded
        } else {
            Watch::Held
        }
    }
}

/// What the emulator's thread returns: its counts and every round trip (ns).
pub type Served = (EmulatorStats, Vec<u64>);

/// What the emulator saw, over every session it served.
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
    /// STATE frames it corrupted on purpose.
    pub corrupted: u64,
    /// Sessions served (handshakes completed).
    pub sessions: u64,
    /// NAKs sent: a second client told the device is busy, a bad handshake told why.
    pub naks: u64,
    /// Handshakes the runtime refused with a NAK (its reason is in `last_refusal`).
    pub refused: u64,
}

/// How the emulator serves: faults, an optional key, and whether each
/// session gets a fresh arm.
#[derive(Default)]
pub struct Serving {
    /// Network faults injected into every session's STATE stream.
    pub faults: NetFaults,
    /// The pre-shared key: every session must be authenticated with it.
    pub key: Option<PresharedKey>,
    /// A fresh simulated arm for each session after the first (at rest at
    /// its start, as on a bench); without it the next session finds the arm
    /// where the last one left it, held by the firmware.
    pub fresh: Option<Box<dyn FnMut() -> Result<SimDevice> + Send>>,
}

/// The device emulator: the simulated device in real time behind the
/// protocol. It serves sessions one after another, one client at a time:
/// another client's handshake gets a NAK (busy), a client that goes silent
/// is released after its watchdog trips and [`RELEASE_S`] pass.
pub struct Emulator {
    stop: Arc<AtomicBool>,
    addr: SocketAddr,
    thread: Option<std::thread::JoinHandle<Result<Served>>>,
    refusal: Arc<std::sync::Mutex<Option<String>>>,
    ended: Arc<SessionsEnded>,
}

/// Sessions ended so far, and a condition signalled at each end.
#[derive(Default)]
struct SessionsEnded {
    count: std::sync::Mutex<u64>,
    signal: std::sync::Condvar,
}

impl Emulator {
    /// Serve `device` — the simulated `model` — on `bind` (e.g. `127.0.0.1:0`
    /// for any free port) at its rate.
    pub fn start(bind: &str, model: &Model, device: SimDevice) -> Result<Emulator> {
        Emulator::serve(bind, model, device, Serving::default())
    }

    /// [`Emulator::start`] with network faults injected.
    pub fn start_with_faults(bind: &str, model: &Model, device: SimDevice, faults: NetFaults) -> Result<Emulator> {
        Emulator::serve(bind, model, device, Serving { faults, ..Serving::default() })
    }

    /// [`Emulator::start`] as `serving` says.
    pub fn serve(bind: &str, model: &Model, device: SimDevice, serving: Serving) -> Result<Emulator> {
        device.faults.check(&model.name, model.dof())?;
        let socket = UdpSocket::bind(bind).map_err(|e| io(&format!("bind {bind}"), e))?;
        let limits: Vec<[f64; 4]> =
            model.joints.iter().map(|j| [j.limits.lower, j.limits.upper, j.limits.velocity, j.limits.effort]).collect();
        let addr = socket.local_addr().map_err(|e| io("local address", e))?;
        let stop = Arc::new(AtomicBool::new(false));
        let refusal = Arc::new(std::sync::Mutex::new(None));
        let ended = Arc::new(SessionsEnded::default());
        let (flag, said, told) = (stop.clone(), refusal.clone(), ended.clone());
        let thread = std::thread::spawn(move || {
            let mut e = Server { socket, device, limits, serving, stop: flag, refusal: said, ended: told };
            e.run()
        });
        Ok(Emulator { stop, addr, thread: Some(thread), refusal, ended })
    }

    /// Wait until `n` sessions have ended (a BYE, or a dead client released
    /// after its watchdog and [`RELEASE_S`]); false if `timeout` passed first.
    /// The device then takes the next handshake: one already sent waits in
    /// its socket.
    pub fn wait_sessions_ended(&self, n: u64, timeout: Duration) -> bool {
        let count = self.ended.count.lock().unwrap_or_else(|p| p.into_inner());
        let (count, _) =
            self.ended.signal.wait_timeout_while(count, timeout, |c| *c < n).unwrap_or_else(|p| p.into_inner());
        *count >= n
    }

    /// The address it serves on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The reason of the last handshake a runtime refused (its NAK), if any.
    pub fn last_refusal(&self) -> Option<String> {
        self.refusal.lock().unwrap_or_else(|p| p.into_inner()).clone()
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

/// How a session ended.
enum Ended {
    /// The client said BYE, or went silent past its release.
    Client,
    /// The emulator was asked to stop.
    Stop,
}

/// The emulator's thread: its socket, its device and how it serves.
struct Server {
    socket: UdpSocket,
    device: SimDevice,
    limits: Vec<[f64; 4]>,
    serving: Serving,
    stop: Arc<AtomicBool>,
    refusal: Arc<std::sync::Mutex<Option<String>>>,
    ended: Arc<SessionsEnded>,
}

/// The frame buffers of one side of the link.
struct Buffers {
    buf: Vec<u8>,
    out: Vec<u8>,
    payload: Vec<u8>,
}

impl Server {
    fn run(&mut self) -> Result<Served> {
        // A device's firmware runs in real time: the emulator's thread asks for SCHED_FIFO at a priority
        // below a session loop's (80), and the least timer slack. Refused (no privilege), it runs under the
        // default scheduler; then a busy machine can make its readings late (the supervisor's LateReading).
        // SAFETY: plain syscalls on this thread.
        unsafe {
            let param = libc::sched_param { sched_priority: EMULATOR_PRIORITY };
            libc::sched_setscheduler(0, libc::SCHED_FIFO, &param);
            libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0);
        }
        let mut stats = EmulatorStats::default();
        let mut round_trips: Vec<u64> = Vec::with_capacity(1 << 18); // 131 s at 2 kHz
        let mut b = Buffers { buf: vec![0u8; MAX_FRAME], out: vec![0u8; MAX_FRAME], payload: vec![0u8; MAX_FRAME] };
        self.device.configure()?;
        self.device.activate()?;
        while let Some((client, key)) = self.handshake(&mut b, &mut stats)? {
            stats.sessions += 1;
            if stats.sessions > 1 {
                if let Some(make) = self.serving.fresh.as_mut() {
                    self.device = make()?;
                    self.device.configure()?;
                    self.device.activate()?;
                }
            }
            self.device.new_session();
            match self.session(client, key.as_ref(), &mut b, &mut stats, &mut round_trips)? {
                Ended::Stop => break,
                Ended::Client => {
                    *self.ended.count.lock().unwrap_or_else(|p| p.into_inner()) += 1;
                    self.ended.signal.notify_all();
                }
            }
        }
        Ok((stats, round_trips))
    }

    fn hello(&self) -> Hello {
        let info = self.device.info();
        Hello {
            joints: info.joints.clone(),
            rate_hz: info.rate_hz,
            state_bits: present::VELOCITY
                | present::EFFORT
                | if info.state.wrench { present::WRENCH } else { 0 }
                | if info.state.cuff { present::CUFF } else { 0 },
            command: command::TORQUE,
            brakes: info.brakes,
            limits: self.limits.clone(),
        }
    }

    fn nak(&self, b: &mut Buffers, to: SocketAddr, code: u8, why: &str, key: Option<&SessionKey>) -> Result<()> {
        let mut w = Writer::new(&mut b.payload);
        protocol::write_nak(&mut w, code, why)?;
        let plen = w.len();
        let len = encode_with(&mut b.out, MessageType::Nak, 0, 0, &b.payload[..plen], key)?;
        let _ = self.socket.send_to(&b.out[..len], to);
        Ok(())
    }

    /// Wait for a client's HEARTBEAT (authenticated with a fresh nonce when the
    /// device has a key), answer HELLO until it acknowledges; refuse with a
    /// NAK naming why whatever cannot start a session. None: asked to stop.
    fn handshake(
        &mut self,
        b: &mut Buffers,
        stats: &mut EmulatorStats,
    ) -> Result<Option<(SocketAddr, Option<SessionKey>)>> {
        self.socket.set_nonblocking(false).map_err(|e| io("emulator", e))?;
        self.socket.set_read_timeout(Some(Duration::from_millis(20))).map_err(|e| io("emulator", e))?;
        let hello = self.hello();
        // The client being answered, and its session key.
        let mut pending: Option<(SocketAddr, Option<SessionKey>)> = None;
        loop {
            if self.stop.load(Ordering::Relaxed) {
                return Ok(None);
            }
            let Ok((len, from)) = self.socket.recv_from(&mut b.buf) else { continue };
            let frame = &b.buf[..len];
            let key = match (&self.serving.key, protocol::handshake_nonce(frame)) {
                (Some(psk), Some(nonce)) => Some(psk.session(&nonce)),
                (Some(_), None) if pending.as_ref().is_some_and(|p| p.0 == from) => pending.as_ref().unwrap().1.clone(),
                _ => None,
            };
            if self.serving.key.is_some() && key.is_none() {
                if frame.len() >= 4 && frame[..4] == protocol::MAGIC {
                    let why = "this device requires authentication: run the session with its key";
                    self.nak(b, from, nak::AUTH, why, None)?;
                    stats.naks += 1;
                }
                stats.malformed += 1;
                continue;
            }
            match protocol::decode_with(frame, key.as_ref()) {
                Ok((h, _)) if h.kind == MessageType::HelloAck => {
                    if pending.as_ref().is_some_and(|p| p.0 == from) {
                        return Ok(pending.take());
                    }
                }
                Ok((h, _)) if h.kind == MessageType::Heartbeat => {
                    let mut w = Writer::new(&mut b.payload);
                    protocol::write_hello(&mut w, &hello)?;
                    let plen = w.len();
                    let len = encode_with(&mut b.out, MessageType::Hello, 0, 0, &b.payload[..plen], key.as_ref())?;
                    let _ = self.socket.send_to(&b.out[..len], from);
                    pending = Some((from, key));
                }
                Ok((h, p)) if h.kind == MessageType::Nak => {
                    let why = protocol::read_nak(p).map(|(c, t)| format!("{}: {t}", nak::name(c)));
                    let why = why.unwrap_or_else(|e| e.to_string());
                    *self.refusal.lock().unwrap_or_else(|p| p.into_inner()) = Some(why);
                    stats.refused += 1;
                    pending = None;
                }
                Ok(_) => {}
                Err(e) => {
                    // A garbage datagram never aborts a handshake; a peer that speaks the protocol
                    // wrongly is told why (a version, a key), once per frame.
                    stats.malformed += 1;
                    let text = e.to_string();
                    let code = if text.contains("version") {
                        nak::VERSION
                    } else if text.contains("authenticat") {
                        nak::AUTH
                    } else {
                        nak::MALFORMED
                    };
                    if frame.len() >= 4 && frame[..4] == protocol::MAGIC {
                        self.nak(b, from, code, &text, None)?;
                        stats.naks += 1;
                    }
                }
            }
        }
    }

    fn session(
        &mut self,
        client: SocketAddr,
        key: Option<&SessionKey>,
        b: &mut Buffers,
        stats: &mut EmulatorStats,
        round_trips: &mut Vec<u64>,
    ) -> Result<Ended> {
        use rand::{Rng, SeedableRng};
        let faults = self.serving.faults;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(faults.seed.wrapping_add(stats.sessions - 1));
        let mut held_back = vec![0u8; MAX_FRAME];
        let mut held_len: Option<usize> = None;
        let info = self.device.info().clone();
        let n = info.joints.len();
        let period = Duration::from_secs_f64(1.0 / info.rate_hz);
        self.socket.set_nonblocking(true).map_err(|e| io("emulator", e))?;
        let mut state = DeviceState::new(n);
        let mut command = vec![0.0; n];
        let mut next = Instant::now();
        let mut seq = 0u64;
        let mut incoming = vec![0.0; n];
        // A muscle device declares joint torque and maps it to its muscles' pressure itself
        // (eq. 30's static inverse at the measured angle), as its firmware would.
        let mut actuator = vec![0.0; n];
        let mut newest: Option<u64> = None;
        let mut sent_at = Instant::now();
        let mut watch = CommandWatch::new(info.rate_hz);
        // Until the first command the firmware holds the arm (its quick stop, no fault).
        let mut word = control::QUICK_STOP;
        let mut k = 0u64;
        let busy = format!("busy: serving a session for {client}; one client at a time");
        while !self.stop.load(Ordering::Relaxed) {
            self.device.read(&mut state)?;
            let m = &state.measurement;
            let plen = {
                let mut w = Writer::new(&mut b.payload);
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
            let len = encode_with(&mut b.out, MessageType::State, seq, ts, &b.payload[..plen], key)?;
            seq += 1;
            if faults.corrupt > 0.0 && rng.gen::<f64>() < faults.corrupt {
                let at = protocol::HEADER + (rng.gen::<u64>() as usize) % plen.max(1);
                b.out[at.min(len - 5)] ^= 1 << (rng.gen::<u32>() % 8);
                stats.corrupted += 1;
            }
            if faults.latency_us > 0.0 || faults.jitter_us > 0.0 {
                let extra = faults.latency_us + faults.jitter_us * rng.gen::<f64>();
                let until = Instant::now() + Duration::from_secs_f64(extra * 1e-6);
                while Instant::now() < until {
                    std::hint::spin_loop();
                }
            }
            let burst = faults.burst_at.is_some_and(|s| k >= s && k < s + faults.burst_len);
            let cut = faults.disconnect_at.is_some_and(|d| k >= d);
            if cut || burst || rng.gen::<f64>() < faults.loss {
                stats.dropped += 1;
            } else if rng.gen::<f64>() < faults.reorder && held_len.is_none() {
                held_back[..len].copy_from_slice(&b.out[..len]);
                held_len = Some(len);
                stats.reordered += 1;
            } else {
                let _ = self.socket.send_to(&b.out[..len], client);
                sent_at = Instant::now();
                if let Some(n) = held_len.take() {
                    let _ = self.socket.send_to(&held_back[..n], client);
                }
                if rng.gen::<f64>() < faults.duplicate {
                    let _ = self.socket.send_to(&b.out[..len], client);
                    stats.duplicated += 1;
                }
            }
            stats.cycles += 1;
            k += 1;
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
                while let Ok((len, from)) = self.socket.recv_from(&mut b.buf) {
                    if from != client {
                        // One client at a time: another one is told the device is busy.
                        self.nak(b, from, nak::BUSY, &busy, None)?;
                        stats.naks += 1;
                        continue;
                    }
                    match protocol::decode_with(&b.buf[..len], key) {
                        Ok((h, p)) if h.kind == MessageType::Command => {
                            let Ok((_, control, answers)) = protocol::read_command(p, &mut incoming) else {
                                stats.malformed += 1;
                                continue;
                            };
                            stats.commands += 1;
                            if newest.is_some_and(|a| answers <= a) {
                                continue; // an older answer than one applied: dropped
                            }
                            newest = Some(answers);
                            command.copy_from_slice(&incoming);
                            word = control;
                            // A round trip is the answer to this cycle's STATE; an
                            // answer to an earlier one is a late command, not a fast one.
                            if answers + 1 == seq {
                                got = true;
                                if round_trips.len() < round_trips.capacity() {
                                    round_trips.push(sent_at.elapsed().as_nanos() as u64);
                                }
                            }
                        }
                        Ok((h, _)) if h.kind == MessageType::Bye => return Ok(Ended::Client),
                        Ok(_) => {}
                        Err(_) => stats.malformed += 1,
                    }
                }
                if got || !wait_readable(&self.socket, next) {
                    break;
                }
            }
            if !got {
                stats.held += 1;
            }
            match watch.cycle(got) {
                Watch::Commanded | Watch::Held => {}
                Watch::Trip => {
                    self.device.watchdog_trip();
                    stats.watchdog += 1;
                }
                Watch::Tripped => stats.watchdog += 1,
                Watch::Release => {
                    stats.watchdog += 1;
                    return Ok(Ended::Client);
                }
            }
            let out = match &info.command {
                CommandInterface::MusclePressure(muscles) => {
                    for i in 0..n {
                        let q = state.measurement.q[i];
                        actuator[i] = muscles[i].saturate(muscles[i].pressure_for(q, command[i]));
                    }
                    &actuator
                }
                _ => &command,
            };
            self.device.write(out, word)?;
            let left = next.saturating_duration_since(Instant::now());
            if !left.is_zero() {
                std::thread::sleep(left);
            }
        }
        Ok(Ended::Stop)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The watchdog trips after `COMMAND_WATCHDOG_S` of silence and releases
    /// `RELEASE_S` later, in the device's own cycles, at every rate; never
    /// before the first command; a command in time re-arms it.
    #[test]
    fn the_command_watchdog_trips_and_releases_in_seconds_at_every_rate() {
        for rate in [100.0, 500.0, 2000.0] {
            let mut w = CommandWatch::new(rate);
            // Before any command: held, never tripped, however long.
            assert!((0..10_000).all(|_| w.cycle(false) == Watch::Held), "{rate} Hz");
            for _ in 0..50 {
                assert_eq!(w.cycle(true), Watch::Commanded);
            }
            // A short silence then a command: re-armed, no trip.
            let short = (COMMAND_WATCHDOG_S * rate).ceil() as u64 - 1;
            assert!((0..short).all(|_| w.cycle(false) == Watch::Held), "{rate} Hz");
            assert_eq!(w.cycle(true), Watch::Commanded);
            // Silence for good: trip, hold, release, each at its cycle.
            let events: Vec<Watch> = (0..(3.0 * rate) as u64).map(|_| w.cycle(false)).collect();
            let trip = events.iter().position(|e| *e == Watch::Trip).unwrap() as f64 + 1.0;
            let release = events.iter().position(|e| *e == Watch::Release).unwrap() as f64 + 1.0;
            assert_eq!(trip, (COMMAND_WATCHDOG_S * rate).ceil(), "{rate} Hz");
            assert_eq!(release, (COMMAND_WATCHDOG_S * rate).ceil() + (RELEASE_S * rate).ceil(), "{rate} Hz");
            assert!(events[trip as usize..release as usize - 1].iter().all(|e| *e == Watch::Tripped));
        }
    }
}
