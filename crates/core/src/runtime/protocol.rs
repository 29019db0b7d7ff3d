//! The device protocol, version 2: fixed little-endian frames over UDP
//! between the runtime and a robot's I/O layer (docs/protocol.md is the
//! specification; this module is its reference implementation).
//!
//! Every frame is a 28-byte header, a payload, and a CRC-32 (IEEE 802.3,
//! the zlib polynomial) of everything before it:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `EXRH` |
//! | 4 | 2 | protocol version (2) |
//! | 6 | 1 | message type |
//! | 7 | 1 | flags (bit 0: authenticated; the others reserved, 0) |
//! | 8 | 8 | sequence number |
//! | 16 | 8 | device timestamp (ns) |
//! | 24 | 2 | payload length (bytes) |
//! | 26 | 2 | reserved (0) |
//! | 28 | n | payload |
//! | 28 + n | 16 | authenticated frames only: HMAC-SHA-256 tag, truncated |
//! | 28 + n (+16) | 4 | CRC-32 of every byte before it |
//!
//! A frame with a reserved bit or field set, or of another version, is
//! refused naming it. Version 1 (no control word in its COMMAND, so a v1
//! device cannot be told to brake or quick-stop) is refused by name.
//!
//! Encoding and decoding never allocate: frames are written into and read
//! from caller-owned buffers, and decoded values into caller-owned vectors.

use super::auth;
use crate::error::{Error, Result};

/// The bytes every frame starts with.
pub const MAGIC: [u8; 4] = *b"EXRH";
/// The protocol version this implementation speaks.
pub const VERSION: u16 = 2;
/// Header flag: the frame carries an authentication tag (`auth`).
pub const FLAG_AUTH: u8 = 1;
/// Header length (bytes).
pub const HEADER: usize = 28;
/// The largest frame (bytes): a UDP payload that fits an Ethernet MTU.
pub const MAX_FRAME: usize = 1472;
/// The most joints a frame carries.
pub const MAX_JOINTS: usize = 16;

/// What a frame is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MessageType {
    /// Device → runtime: the device's declaration (joints, rate, interfaces, limits).
    Hello = 1,
    /// Runtime → device: the declaration accepted; exchange begins.
    HelloAck = 2,
    /// Device → runtime, every cycle: the reading.
    State = 3,
    /// Runtime → device, every cycle: the command.
    Command = 4,
    /// Either way, when there is nothing else to send: the link is alive.
    Heartbeat = 5,
    /// Either way: the sender stops (the device goes to its safe state).
    Bye = 6,
    /// Either way: a refusal with its reason (`nak` codes and a text).
    Nak = 7,
}

impl MessageType {
    fn from_u8(v: u8) -> Option<MessageType> {
        Some(match v {
            1 => MessageType::Hello,
            2 => MessageType::HelloAck,
            3 => MessageType::State,
            4 => MessageType::Command,
            5 => MessageType::Heartbeat,
            6 => MessageType::Bye,
            7 => MessageType::Nak,
            _ => return None,
        })
    }
}

/// A frame's header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    /// What the frame is.
    pub kind: MessageType,
    /// The sender's sequence number: +1 per frame it sends.
    pub seq: u64,
    /// The device's clock (ns); the runtime echoes the state's in its command.
    pub timestamp_ns: u64,
    /// Payload length (bytes).
    pub payload_len: u16,
    /// Whether it carried an authentication tag (checked by [`decode_with`]).
    pub authenticated: bool,
}

fn bad(what: impl Into<String>) -> Error {
    Error::argument("frame", what.into())
}

/// Write a frame of `kind` with `payload` into `buf`; returns its length.
pub fn encode(buf: &mut [u8], kind: MessageType, seq: u64, timestamp_ns: u64, payload: &[u8]) -> Result<usize> {
    encode_with(buf, kind, seq, timestamp_ns, payload, None)
}

/// [`encode`], authenticated with `key` when given (a tag after the payload).
pub fn encode_with(
    buf: &mut [u8],
    kind: MessageType,
    seq: u64,
    timestamp_ns: u64,
    payload: &[u8],
    key: Option<&auth::SessionKey>,
) -> Result<usize> {
    let tag = if key.is_some() { auth::TAG } else { 0 };
    let len = HEADER + payload.len() + tag + 4;
    if len > MAX_FRAME || len > buf.len() || payload.len() > u16::MAX as usize {
        return Err(bad(format!("a {} byte frame does not fit (at most {MAX_FRAME})", len)));
    }
    buf[0..4].copy_from_slice(&MAGIC);
    buf[4..6].copy_from_slice(&VERSION.to_le_bytes());
    buf[6] = kind as u8;
    buf[7] = if key.is_some() { FLAG_AUTH } else { 0 };
    buf[8..16].copy_from_slice(&seq.to_le_bytes());
    buf[16..24].copy_from_slice(&timestamp_ns.to_le_bytes());
    buf[24..26].copy_from_slice(&(payload.len() as u16).to_le_bytes());
    buf[26..28].copy_from_slice(&[0, 0]);
    buf[HEADER..HEADER + payload.len()].copy_from_slice(payload);
    let mut end = HEADER + payload.len();
    if let Some(k) = key {
        let t = k.tag(&buf[..end]);
        buf[end..end + auth::TAG].copy_from_slice(&t);
        end += auth::TAG;
    }
    let crc = crc32fast::hash(&buf[..end]);
    buf[end..len].copy_from_slice(&crc.to_le_bytes());
    Ok(len)
}

/// Check and read an unauthenticated frame: its header and its payload (a
/// slice of `frame`). Errors name what is wrong: length, magic, version,
/// type, flags, reserved field, payload length, CRC; an authenticated frame
/// is refused (it needs the session's key: [`decode_with`]).
pub fn decode(frame: &[u8]) -> Result<(Header, &[u8])> {
    decode_with(frame, None)
}

/// [`decode`] for a session with `key`: then every frame must carry a valid
/// tag (an unauthenticated or forged one is refused).
pub fn decode_with<'f>(frame: &'f [u8], key: Option<&auth::SessionKey>) -> Result<(Header, &'f [u8])> {
    if frame.len() < HEADER + 4 {
        return Err(bad(format!("{} bytes is shorter than a header and its CRC ({} bytes)", frame.len(), HEADER + 4)));
    }
    if frame[0..4] != MAGIC {
        return Err(bad(format!("magic {:02x?} is not {:02x?} (\"EXRH\")", &frame[0..4], MAGIC)));
    }
    let version = u16::from_le_bytes([frame[4], frame[5]]);
    if version == 1 {
        return Err(bad(format!(
            "protocol version 1 is retired (its COMMAND has no control word: a v1 device cannot be told to brake \
             or quick-stop); this runtime speaks version {VERSION} (docs/protocol.md)"
        )));
    }
    if version != VERSION {
        return Err(bad(format!("protocol version {version}; this runtime speaks version {VERSION}")));
    }
    let kind = MessageType::from_u8(frame[6]).ok_or_else(|| bad(format!("unknown message type {}", frame[6])))?;
    let flags = frame[7];
    if flags & !FLAG_AUTH != 0 {
        return Err(bad(format!("flags 0x{flags:02x} set reserved bits (only bit 0, authenticated, is defined)")));
    }
    let reserved = u16::from_le_bytes([frame[26], frame[27]]);
    if reserved != 0 {
        return Err(bad(format!("reserved header field is {reserved}, must be 0")));
    }
    let authenticated = flags & FLAG_AUTH != 0;
    let tag = if authenticated { auth::TAG } else { 0 };
    let payload_len = u16::from_le_bytes([frame[24], frame[25]]);
    let end = HEADER + payload_len as usize;
    if frame.len() != end + tag + 4 {
        return Err(bad(format!(
            "payload length {payload_len} gives a {} byte frame, {} bytes arrived",
            end + tag + 4,
            frame.len()
        )));
    }
    let c = end + tag;
    let crc = u32::from_le_bytes([frame[c], frame[c + 1], frame[c + 2], frame[c + 3]]);
    let actual = crc32fast::hash(&frame[..c]);
    if crc != actual {
        return Err(bad(format!("CRC-32 {crc:08x} does not match the content's {actual:08x}")));
    }
    match (key, authenticated) {
        (Some(k), true) => {
            if !k.verify(&frame[..end], &frame[end..c]) {
                return Err(bad("authentication tag does not match (a forged or corrupted frame, or another key)"));
            }
        }
        (Some(_), false) => return Err(bad("frame is not authenticated; this session requires it")),
        (None, true) => return Err(bad("frame is authenticated; this session has no key")),
        (None, false) => {}
    }
    let seq = u64::from_le_bytes(frame[8..16].try_into().expect("8 bytes"));
    let timestamp_ns = u64::from_le_bytes(frame[16..24].try_into().expect("8 bytes"));
    Ok((Header { kind, seq, timestamp_ns, payload_len, authenticated }, &frame[HEADER..end]))
}

/// The nonce an authenticated handshake HEARTBEAT carries, if `frame` is one
/// (not yet verified: the session key it gives verifies the frame).
pub fn handshake_nonce(frame: &[u8]) -> Option<[u8; auth::NONCE]> {
    let is = frame.len() == HEADER + auth::NONCE + auth::TAG + 4
        && frame[0..4] == MAGIC
        && frame[6] == MessageType::Heartbeat as u8
        && frame[7] & FLAG_AUTH != 0;
    if !is {
        return None;
    }
    frame[HEADER..HEADER + auth::NONCE].try_into().ok()
}

/// A little-endian writer over a caller's buffer.
pub struct Writer<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl<'a> Writer<'a> {
    /// Write into `buf` from its start.
    pub fn new(buf: &'a mut [u8]) -> Writer<'a> {
        Writer { buf, at: 0 }
    }

    /// Raw bytes.
    pub fn put(&mut self, bytes: &[u8]) -> Result<()> {
        let end = self.at + bytes.len();
        if end > self.buf.len() {
            return Err(bad("payload does not fit its buffer"));
        }
        self.buf[self.at..end].copy_from_slice(bytes);
        self.at = end;
        Ok(())
    }

    /// One byte.
    pub fn u8(&mut self, v: u8) -> Result<()> {
        self.put(&[v])
    }

    /// A u32.
    pub fn u32(&mut self, v: u32) -> Result<()> {
        self.put(&v.to_le_bytes())
    }

    /// A u64.
    pub fn u64(&mut self, v: u64) -> Result<()> {
        self.put(&v.to_le_bytes())
    }

    /// An f64 per value.
    pub fn f64s(&mut self, v: &[f64]) -> Result<()> {
        for x in v {
            self.put(&x.to_le_bytes())?;
        }
        Ok(())
    }

    /// Bytes written so far.
    pub fn len(&self) -> usize {
        self.at
    }

    /// Whether nothing was written.
    pub fn is_empty(&self) -> bool {
        self.at == 0
    }
}

/// A little-endian reader over a payload.
pub struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    /// Read `buf` from its start.
    pub fn new(buf: &'a [u8]) -> Reader<'a> {
        Reader { buf, at: 0 }
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8]> {
        let end = self.at + n;
        if end > self.buf.len() {
            return Err(bad(format!("payload ends inside {what} (byte {}, length {})", self.at, self.buf.len())));
        }
        let s = &self.buf[self.at..end];
        self.at = end;
        Ok(s)
    }

    /// One byte.
    pub fn u8(&mut self, what: &str) -> Result<u8> {
        Ok(self.take(1, what)?[0])
    }

    /// A u32.
    pub fn u32(&mut self, what: &str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4, what)?.try_into().expect("4 bytes")))
    }

    /// A u64.
    pub fn u64(&mut self, what: &str) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8, what)?.try_into().expect("8 bytes")))
    }

    /// `out.len()` f64 values into `out`.
    pub fn f64s(&mut self, what: &str, out: &mut [f64]) -> Result<()> {
        for x in out.iter_mut() {
            *x = f64::from_le_bytes(self.take(8, what)?.try_into().expect("8 bytes"));
        }
        Ok(())
    }

    /// An error unless every byte was read.
    pub fn finish(&self, what: &str) -> Result<()> {
        if self.at != self.buf.len() {
            return Err(bad(format!("{what}: {} bytes left over", self.buf.len() - self.at)));
        }
        Ok(())
    }
}

/// The STATE payload's optional parts (`present` byte).
pub mod present {
    /// Measured joint velocities follow the positions.
    pub const VELOCITY: u8 = 1;
    /// Measured joint efforts follow.
    pub const EFFORT: u8 = 1 << 1;
    /// An F/T reading `[f; τ]` (6 values) follows.
    pub const WRENCH: u8 = 1 << 2;
    /// A camera reading (3 values) follows.
    pub const CAMERA: u8 = 1 << 3;
    /// The upper-arm cuff's F/T reading `[f; τ]` (6 values) follows.
    pub const CUFF: u8 = 1 << 4;
}

/// Write a STATE payload: joint count, status word, present bits, positions,
/// then velocities, efforts, wrench, camera and cuff as present.
#[allow(clippy::too_many_arguments)] // one argument per optional part of the payload, in its order
pub fn write_state(
    w: &mut Writer<'_>,
    status: u32,
    q: &[f64],
    qd: Option<&[f64]>,
    effort: Option<&[f64]>,
    wrench: Option<&[f64; 6]>,
    camera: Option<&[f64; 3]>,
    cuff: Option<&[f64; 6]>,
) -> Result<()> {
    if q.len() > MAX_JOINTS {
        return Err(bad(format!("{} joints (at most {MAX_JOINTS})", q.len())));
    }
    let bits = qd.map_or(0, |_| present::VELOCITY)
        | effort.map_or(0, |_| present::EFFORT)
        | wrench.map_or(0, |_| present::WRENCH)
        | camera.map_or(0, |_| present::CAMERA)
        | cuff.map_or(0, |_| present::CUFF);
    w.u8(q.len() as u8)?;
    w.u32(status)?;
    w.u8(bits)?;
    w.f64s(q)?;
    for v in [qd, effort].into_iter().flatten() {
        if v.len() != q.len() {
            return Err(bad("velocities and efforts need one value per joint"));
        }
        w.f64s(v)?;
    }
    if let Some(f) = wrench {
        w.f64s(f)?;
    }
    if let Some(c) = camera {
        w.f64s(c)?;
    }
    if let Some(c) = cuff {
        w.f64s(c)?;
    }
    Ok(())
}

/// A decoded STATE into caller-owned buffers; returns (status, present bits).
#[allow(clippy::too_many_arguments)] // one buffer per optional part of the payload, in its order
/// An error names a joint count other than `q.len()` (the hello's).
pub fn read_state(
    payload: &[u8],
    q: &mut [f64],
    qd: &mut [f64],
    effort: &mut [f64],
    wrench: &mut [f64; 6],
    camera: &mut [f64; 3],
    cuff: &mut [f64; 6],
) -> Result<(u32, u8)> {
    let mut r = Reader::new(payload);
    let n = r.u8("the joint count")? as usize;
    if n != q.len() {
        return Err(bad(format!("state for {n} joints; the device declared {}", q.len())));
    }
    let status = r.u32("the status word")?;
    let bits = r.u8("the present bits")?;
    r.f64s("the positions", q)?;
    if bits & present::VELOCITY != 0 {
        r.f64s("the velocities", qd)?;
    }
    if bits & present::EFFORT != 0 {
        r.f64s("the efforts", effort)?;
    }
    if bits & present::WRENCH != 0 {
        r.f64s("the wrench", wrench)?;
    }
    if bits & present::CAMERA != 0 {
        r.f64s("the camera", camera)?;
    }
    if bits & present::CUFF != 0 {
        r.f64s("the cuff's wrench", cuff)?;
    }
    r.finish("state")?;
    Ok((status, bits))
}

/// The command interface codes of a COMMAND and a HELLO.
pub mod command {
    /// Joint torque (N·m).
    pub const TORQUE: u8 = 1;
    /// Joint position (rad).
    pub const POSITION: u8 = 2;
    /// Actuator input (e.g. muscle pressure, bar).
    pub const ACTUATOR: u8 = 3;
}

/// Write a COMMAND payload: joint count, interface code, the control word
/// (`device::control`), the sequence number of the state it answers, one
/// value per joint.
pub fn write_command(w: &mut Writer<'_>, interface: u8, control: u16, answers: u64, values: &[f64]) -> Result<()> {
    if values.len() > MAX_JOINTS {
        return Err(bad(format!("{} joints (at most {MAX_JOINTS})", values.len())));
    }
    w.u8(values.len() as u8)?;
    w.u8(interface)?;
    w.put(&control.to_le_bytes())?;
    w.u64(answers)?;
    w.f64s(values)
}

/// A decoded COMMAND into `values`; returns (interface code, control word,
/// the state's sequence number it answers). Non-finite values and reserved
/// control bits are an error.
pub fn read_command(payload: &[u8], values: &mut [f64]) -> Result<(u8, u16, u64)> {
    let mut r = Reader::new(payload);
    let n = r.u8("the joint count")? as usize;
    if n != values.len() {
        return Err(bad(format!("command for {n} joints; the device has {}", values.len())));
    }
    let interface = r.u8("the interface")?;
    let word = r.take(2, "the control word")?;
    let control = u16::from_le_bytes([word[0], word[1]]);
    if control & super::device::control::RESERVED != 0 {
        return Err(bad(format!("control word 0x{control:04x} sets reserved bits")));
    }
    let answers = r.u64("the answered sequence number")?;
    r.f64s("the values", values)?;
    r.finish("command")?;
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(bad(format!("command value {i} is {}", values[i])));
    }
    Ok((interface, control, answers))
}

/// NAK reason codes: why a frame or a session was refused.
pub mod nak {
    /// The device serves another session (one client at a time).
    pub const BUSY: u8 = 1;
    /// The frame's protocol version is not spoken here.
    pub const VERSION: u8 = 2;
    /// The declaration (HELLO) was refused: joints, rate, limits (the text says which).
    pub const REFUSED: u8 = 3;
    /// A frame failed its checks (the text names the check).
    pub const MALFORMED: u8 = 4;
    /// Authentication: a key is required, missing, or does not match.
    pub const AUTH: u8 = 5;
    /// A frame that belongs to a session, with none under way.
    pub const NO_SESSION: u8 = 6;

    /// The code's name.
    pub fn name(code: u8) -> &'static str {
        match code {
            BUSY => "busy",
            VERSION => "version",
            REFUSED => "refused",
            MALFORMED => "malformed",
            AUTH => "authentication",
            NO_SESSION => "no session",
            _ => "unknown",
        }
    }
}

/// The longest reason a NAK carries (bytes of UTF-8).
pub const MAX_REASON: usize = 240;

/// Write a NAK payload: its code, the reason's length, the reason (UTF-8,
/// cut to [`MAX_REASON`] bytes at a character boundary).
pub fn write_nak(w: &mut Writer<'_>, code: u8, reason: &str) -> Result<()> {
    let mut end = reason.len().min(MAX_REASON);
    while !reason.is_char_boundary(end) {
        end -= 1;
    }
    w.u8(code)?;
    w.u8(end as u8)?;
    w.put(&reason.as_bytes()[..end])
}

/// Read a NAK payload: (code, reason).
pub fn read_nak(payload: &[u8]) -> Result<(u8, String)> {
    let mut r = Reader::new(payload);
    let code = r.u8("the NAK code")?;
    let len = r.u8("the reason's length")? as usize;
    let text = String::from_utf8_lossy(r.take(len, "the reason")?).into_owned();
    r.finish("nak")?;
    Ok((code, text))
}

/// The HELLO payload: the device's declaration. Joint names are UTF-8,
/// at most 63 bytes each.
#[derive(Clone, Debug, PartialEq)]
pub struct Hello {
    /// Joint names, in order.
    pub joints: Vec<String>,
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// State interfaces (`present` bits: velocity, effort, wrench, camera, cuff).
    pub state_bits: u8,
    /// Command interface (`command` code).
    pub command: u8,
    /// Whether the device has brakes.
    pub brakes: bool,
    /// Lower, upper position limits (rad), velocity (rad/s) and effort (N·m) limits, per joint.
    pub limits: Vec<[f64; 4]>,
}

/// Write a HELLO payload (layout in docs/protocol.md).
pub fn write_hello(w: &mut Writer<'_>, h: &Hello) -> Result<()> {
    if h.joints.len() > MAX_JOINTS || h.limits.len() != h.joints.len() {
        return Err(bad(format!(
            "hello: {} joints, {} limit rows (at most {MAX_JOINTS}, one each)",
            h.joints.len(),
            h.limits.len()
        )));
    }
    w.u8(h.joints.len() as u8)?;
    w.f64s(&[h.rate_hz])?;
    w.u8(h.state_bits)?;
    w.u8(h.command)?;
    w.u8(h.brakes as u8)?;
    for (name, lim) in h.joints.iter().zip(&h.limits) {
        if name.len() > 63 {
            return Err(bad(format!("hello: joint name '{name}' is longer than 63 bytes")));
        }
        w.u8(name.len() as u8)?;
        w.put(name.as_bytes())?;
        w.f64s(lim)?;
    }
    Ok(())
}

/// The slowest and fastest control rates a device may declare (Hz): below
/// 10 Hz no supervisor bound in seconds holds; above 20 kHz the runtime's
/// buffers, sized by the rate, would grow past what a session needs.
pub const MIN_RATE_HZ: f64 = 10.0;
/// See [`MIN_RATE_HZ`].
pub const MAX_RATE_HZ: f64 = 20_000.0;

/// Read a HELLO payload (this one allocates: it happens once, before the
/// loop). Every field is bounded; an error names the one out of bounds.
pub fn read_hello(payload: &[u8]) -> Result<Hello> {
    let mut r = Reader::new(payload);
    let n = r.u8("the joint count")? as usize;
    if n == 0 || n > MAX_JOINTS {
        return Err(bad(format!("hello: {n} joints (1 to {MAX_JOINTS})")));
    }
    let mut rate = [0.0];
    r.f64s("the rate", &mut rate)?;
    if !(MIN_RATE_HZ..=MAX_RATE_HZ).contains(&rate[0]) {
        return Err(bad(format!("hello: rate {} Hz is outside {MIN_RATE_HZ}–{MAX_RATE_HZ} Hz", rate[0])));
    }
    let state_bits = r.u8("the state interfaces")?;
    let command = r.u8("the command interface")?;
    let brakes = r.u8("the brakes flag")? != 0;
    let (mut joints, mut limits) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..n {
        let len = r.u8("a joint name's length")? as usize;
        let name = std::str::from_utf8(r.take(len, "a joint name")?)
            .map_err(|_| bad(format!("hello: joint {i}'s name is not UTF-8")))?;
        joints.push(name.to_string());
        let mut lim = [0.0; 4];
        r.f64s("a joint's limits", &mut lim)?;
        if lim.iter().any(|v| !v.is_finite()) || lim[0] >= lim[1] || lim[2] <= 0.0 || lim[3] <= 0.0 {
            return Err(bad(format!(
                "hello: joint '{name}' limits {lim:?} (finite; lower < upper, velocity and effort > 0)"
            )));
        }
        limits.push(lim);
    }
    r.finish("hello")?;
    Ok(Hello { joints, rate_hz: rate[0], state_bits, command, brakes, limits })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state_frame(buf: &mut [u8]) -> usize {
        let mut payload = [0u8; 512];
        let mut w = Writer::new(&mut payload);
        let q = [0.1, 0.2, 0.3, 0.4];
        write_state(&mut w, 5, &q, Some(&[1.0; 4]), None, Some(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]), None, None).unwrap();
        let n = w.len();
        encode(buf, MessageType::State, 42, 1_000_000, &payload[..n]).unwrap()
    }

    #[test]
    fn a_state_frame_round_trips() {
        let mut buf = [0u8; MAX_FRAME];
        let len = state_frame(&mut buf);
        let (h, payload) = decode(&buf[..len]).unwrap();
        assert_eq!((h.kind, h.seq, h.timestamp_ns), (MessageType::State, 42, 1_000_000));
        let (mut q, mut qd, mut e, mut w, mut c) = ([0.0; 4], [0.0; 4], [9.0; 4], [0.0; 6], [0.0; 3]);
        let (status, bits) = read_state(payload, &mut q, &mut qd, &mut e, &mut w, &mut c, &mut [0.0; 6]).unwrap();
        assert_eq!((status, bits), (5, present::VELOCITY | present::WRENCH));
        assert_eq!(q, [0.1, 0.2, 0.3, 0.4]);
        assert_eq!(qd, [1.0; 4]);
        assert_eq!(e, [9.0; 4], "absent efforts are left alone");
        assert_eq!(w, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    }

    #[test]
    fn a_command_frame_round_trips_and_refuses_non_finite_values() {
        let mut payload = [0u8; 256];
        let mut w = Writer::new(&mut payload);
        use crate::runtime::device::control;
        let word = control::OPERATE | control::RELEASE_BRAKES;
        write_command(&mut w, command::TORQUE, word, 41, &[1.5, -2.0, 0.0]).unwrap();
        let n = w.len();
        let mut values = [0.0; 3];
        assert_eq!(read_command(&payload[..n], &mut values).unwrap(), (command::TORQUE, word, 41));
        let mut w = Writer::new(&mut payload);
        write_command(&mut w, command::TORQUE, 1 << 5, 41, &[1.5, -2.0, 0.0]).unwrap();
        let n = w.len();
        assert!(read_command(&payload[..n], &mut values).unwrap_err().to_string().contains("reserved bits"));
        assert_eq!(values, [1.5, -2.0, 0.0]);
        let mut w = Writer::new(&mut payload);
        write_command(&mut w, command::TORQUE, control::OPERATE, 41, &[1.5, f64::NAN, 0.0]).unwrap();
        let n = w.len();
        assert!(read_command(&payload[..n], &mut values).unwrap_err().to_string().contains("value 1 is NaN"));
        assert!(read_command(&payload[..n], &mut [0.0; 4]).unwrap_err().to_string().contains("3 joints"));
    }

    #[test]
    fn every_malformed_frame_is_refused_naming_what_is_wrong() {
        let mut buf = [0u8; MAX_FRAME];
        let len = state_frame(&mut buf);
        let msg = |f: &[u8]| decode(f).unwrap_err().to_string();
        assert!(msg(&buf[..10]).contains("shorter than a header"));
        let mut b = buf;
        b[0] = b'X';
        assert!(msg(&b[..len]).contains("magic"));
        let mut b = buf;
        b[4] = 3;
        assert!(msg(&b[..len]).contains("protocol version 3"));
        let mut b = buf;
        b[4] = 1;
        assert!(msg(&b[..len]).contains("protocol version 1 is retired"));
        let mut b = buf;
        b[7] = 0x02;
        assert!(msg(&b[..len]).contains("reserved bits"));
        let mut b = buf;
        b[26] = 1;
        assert!(msg(&b[..len]).contains("reserved header field"));
        let mut b = buf;
        b[6] = 99;
        assert!(msg(&b[..len]).contains("unknown message type 99"));
        assert!(msg(&buf[..len - 1]).contains("bytes arrived"));
        let mut b = buf;
        b[HEADER + 3] ^= 0x40; // a flipped bit in the payload
        assert!(msg(&b[..len]).contains("CRC-32"));
        let (_, payload) = decode(&buf[..len]).unwrap();
        let (mut q, mut qd, mut e, mut w, mut c) = ([0.0; 7], [0.0; 7], [0.0; 7], [0.0; 6], [0.0; 3]);
        let e7 = read_state(payload, &mut q, &mut qd, &mut e, &mut w, &mut c, &mut [0.0; 6]).unwrap_err().to_string();
        assert!(e7.contains("state for 4 joints; the device declared 7"), "{e7}");
        assert!(read_state(
            &payload[..payload.len() - 8],
            &mut [0.0; 4],
            &mut [0.0; 4],
            &mut [0.0; 4],
            &mut w,
            &mut c,
            &mut [0.0; 6]
        )
        .unwrap_err()
        .to_string()
        .contains("payload ends inside"));
    }

    #[test]
    fn a_hello_round_trips_and_bad_declarations_are_refused() {
        let h = Hello {
            joints: vec!["shoulder".into(), "elbow".into()],
            rate_hz: 2000.0,
            state_bits: present::VELOCITY | present::WRENCH,
            command: command::TORQUE,
            brakes: false,
            limits: vec![[-1.0, 1.0, 3.0, 40.0], [0.0, 2.0, 3.0, 20.0]],
        };
        let mut payload = [0u8; 512];
        let mut w = Writer::new(&mut payload);
        write_hello(&mut w, &h).unwrap();
        let n = w.len();
        assert_eq!(read_hello(&payload[..n]).unwrap(), h);
        let mut bad_h = h.clone();
        bad_h.limits[1] = [2.0, 0.0, 3.0, 20.0];
        let mut w = Writer::new(&mut payload);
        write_hello(&mut w, &bad_h).unwrap();
        let n = w.len();
        assert!(read_hello(&payload[..n]).unwrap_err().to_string().contains("joint 'elbow' limits"));
        assert!(read_hello(&payload[..n - 3]).unwrap_err().to_string().contains("payload ends inside"));
    }

    #[test]
    fn a_nak_round_trips_and_cuts_its_reason_at_a_character() {
        let mut payload = [0u8; 512];
        let mut w = Writer::new(&mut payload);
        write_nak(&mut w, nak::BUSY, "busy").unwrap();
        let n = w.len();
        assert_eq!(read_nak(&payload[..n]).unwrap(), (nak::BUSY, "busy".to_string()));
        let long = "é".repeat(200); // 400 bytes
        let mut w = Writer::new(&mut payload);
        write_nak(&mut w, nak::REFUSED, &long).unwrap();
        let n = w.len();
        let (_, text) = read_nak(&payload[..n]).unwrap();
        assert!(text.len() <= MAX_REASON && text.chars().all(|c| c == 'é'), "{}", text.len());
    }

    #[test]
    fn an_authenticated_frame_needs_the_sessions_key() {
        let psk = auth::PresharedKey::from_hex(&"5a".repeat(32), "test").unwrap();
        let (k, other) = (psk.session(&[7; auth::NONCE]), psk.session(&[8; auth::NONCE]));
        let mut buf = [0u8; MAX_FRAME];
        let len = encode_with(&mut buf, MessageType::Heartbeat, 3, 0, &[7; auth::NONCE], Some(&k)).unwrap();
        assert_eq!(handshake_nonce(&buf[..len]), Some([7; auth::NONCE]));
        let (h, p) = decode_with(&buf[..len], Some(&k)).unwrap();
        assert!(h.authenticated && p == [7; auth::NONCE]);
        let refused = |f: &[u8], key: Option<&auth::SessionKey>| decode_with(f, key).unwrap_err().to_string();
        assert!(refused(&buf[..len], Some(&other)).contains("authentication tag does not match"));
        assert!(refused(&buf[..len], None).contains("this session has no key"));
        // A forger who fixes the CRC still lacks the tag.
        let mut b = buf;
        b[HEADER] ^= 1;
        let c = len - 4;
        let crc = crc32fast::hash(&b[..c]);
        b[c..len].copy_from_slice(&crc.to_le_bytes());
        assert!(refused(&b[..len], Some(&k)).contains("authentication tag"));
        let plain = encode(&mut b, MessageType::Heartbeat, 3, 0, &[]).unwrap();
        assert!(refused(&b[..plain], Some(&k)).contains("not authenticated"));
    }

    #[test]
    fn the_crc_is_the_ieee_polynomial() {
        // The standard check value of CRC-32/ISO-HDLC (zlib's crc32).
        assert_eq!(crc32fast::hash(b"123456789"), 0xCBF4_3926);
    }
}
