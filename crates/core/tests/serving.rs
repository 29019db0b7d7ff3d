//! The device side of protocol v2 over loopback: the emulator serves
//! sessions one after another and tells a second client it is busy, releases
//! a client that died, survives garbage, names a retired version
//! (`runtime.rs` has it hear why a runtime refused it); authenticated sessions refuse a forged frame
//! without losing the link. (Real sockets, real time: only what cannot
//! depend on the machine's load is asserted.)

mod common;

use std::net::UdpSocket;
use std::time::Duration;

use common::*;
use exorehab_core::multibody::robots;
use exorehab_core::runtime::auth::{self, PresharedKey};
use exorehab_core::runtime::device::control;
use exorehab_core::runtime::emulator::{Emulator, Serving, RELEASE_S};
use exorehab_core::runtime::protocol::{
    self, command, decode, decode_with, encode, encode_with, nak, present, Hello, MessageType, Writer, MAX_FRAME,
};
use exorehab_core::runtime::udp::UdpDevice;
use exorehab_core::runtime::{Device, DeviceState, Lifecycle, SimDevice};
use exorehab_core::world::scenario::Scenario;
use exorehab_core::*;

/// Real-time tests one at a time: two emulators on two cores starve each other.
fn realtime_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|p| p.into_inner())
}

fn emulator(m: &Model, serving: Serving) -> Emulator {
    let sim = SimDevice::new(m, &Scenario::default(), None, &home(m), 7).unwrap();
    Emulator::serve("127.0.0.1:0", m, sim, serving).unwrap()
}

fn client(emu: &Emulator, m: &Model) -> UdpDevice {
    UdpDevice::new(&emu.addr().to_string(), m, Duration::from_millis(20)).unwrap()
}

/// `cycles` of reading and answering with the hold's word (torque zero is fine: the emulated arm is
/// unloaded and nothing is asserted about where it goes).
fn exchange(dev: &mut UdpDevice, m: &Model, cycles: usize) {
    let mut s = DeviceState::new(m.dof());
    for _ in 0..cycles {
        dev.read(&mut s).unwrap();
        dev.write(&vec![0.0; m.dof()], control::QUICK_STOP).unwrap();
    }
}

/// A client of `emu` that did its handshake and `cycles` of exchange.
fn connect(emu: &Emulator, m: &Model, cycles: usize) -> UdpDevice {
    let mut c = client(emu, m);
    c.configure().unwrap();
    c.activate().unwrap();
    exchange(&mut c, m, cycles);
    c
}

#[test]
fn sessions_one_after_another_and_a_second_client_is_told_busy() {
    let _rt = realtime_lock();
    let m = robots::nuaa7();
    let emu = emulator(&m, Serving::default());
    let mut a = connect(&emu, &m, 20);
    let mut b = client(&emu, &m);
    let e = b.configure().unwrap_err().to_string();
    assert!(e.contains("refused the session (busy)") && e.contains("one client at a time"), "{e}");
    assert_eq!(b.lifecycle(), Lifecycle::Error);
    a.deactivate().unwrap(); // BYE: the device is free at once
    connect(&emu, &m, 20).deactivate().unwrap();
    let st = emu.stop().unwrap();
    assert_eq!(st.sessions, 2, "{st:?}");
    assert!(st.naks >= 1, "{st:?}");
}

#[test]
fn a_client_that_dies_is_released_after_the_watchdog_and_its_release_time() {
    let _rt = realtime_lock();
    let m = robots::nuaa7();
    let emu = emulator(&m, Serving::default());
    drop(connect(&emu, &m, 20)); // no BYE: the process died
                                 // Busy until released: a second client is told so at once.
    let e = client(&emu, &m).configure().unwrap_err().to_string();
    assert!(e.contains("busy"), "{e}");
    // The release is an event of the device's own cycles (`CommandWatch`, tested on its own
    // clock); the wait's bound only turns a hang into a failure.
    assert!(emu.wait_sessions_ended(1, Duration::from_secs(30)), "the dead client was never released");
    // Released: the next client's first handshake is served.
    client(&emu, &m).configure().unwrap();
    let st = emu.stop().unwrap();
    // Released only after its watchdog tripped and RELEASE_S of its own cycles (100 Hz) passed silent.
    let release_cycles = (RELEASE_S * rate(&m)) as u64;
    assert!(st.watchdog >= release_cycles && st.sessions == 2, "{st:?} (release after {release_cycles} cycles)");
}

#[test]
fn garbage_and_a_retired_version_never_stop_the_device_serving() {
    let _rt = realtime_lock();
    let m = robots::nuaa7();
    let emu = emulator(&m, Serving::default());
    let raw = UdpSocket::bind("127.0.0.1:0").unwrap();
    raw.set_read_timeout(Some(Duration::from_millis(500))).unwrap();
    raw.send_to(b"not a frame at all", emu.addr()).unwrap();
    // A version 1 HEARTBEAT: told why, by name.
    let mut buf = vec![0u8; MAX_FRAME];
    let len = encode(&mut buf, MessageType::Heartbeat, 0, 0, &[]).unwrap();
    buf[4] = 1;
    let c = len - 4;
    let crc = crc32fast_hash(&buf[..c]);
    buf[c..len].copy_from_slice(&crc.to_le_bytes());
    raw.send_to(&buf[..len], emu.addr()).unwrap();
    let mut got = vec![0u8; MAX_FRAME];
    let n = raw.recv(&mut got).expect("a NAK");
    let (h, p) = decode(&got[..n]).unwrap();
    assert_eq!(h.kind, MessageType::Nak);
    let (code, why) = protocol::read_nak(p).unwrap();
    assert_eq!(code, nak::VERSION, "{why}");
    assert!(why.contains("version 1 is retired"), "{why}");
    // And a real session still starts.
    connect(&emu, &m, 10).deactivate().unwrap();
    let st = emu.stop().unwrap();
    assert!(st.malformed >= 2 && st.sessions == 1, "{st:?}");
}

/// The CRC the protocol uses (the zlib polynomial), for a hand-made frame.
fn crc32fast_hash(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for b in bytes {
        crc ^= *b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    !crc
}

fn key(byte: &str) -> PresharedKey {
    PresharedKey::from_hex(&byte.repeat(32), "test key").unwrap()
}

#[test]
fn an_authenticated_session_needs_the_same_key_on_both_ends() {
    let _rt = realtime_lock();
    let m = robots::nuaa7();
    let emu = emulator(&m, Serving { key: Some(key("a1")), ..Serving::default() });
    let e = client(&emu, &m).configure().unwrap_err().to_string();
    assert!(e.contains("(authentication)") && e.contains("requires authentication"), "{e}");
    let e = client(&emu, &m).with_key(key("b2")).configure().unwrap_err().to_string();
    assert!(e.contains("(authentication)") && e.contains("tag does not match"), "{e}");
    let mut a = client(&emu, &m).with_key(key("a1"));
    a.configure().unwrap();
    a.activate().unwrap();
    exchange(&mut a, &m, 30);
    a.deactivate().unwrap();
    assert_eq!(a.stats().malformed, 0);
    let st = emu.stop().unwrap();
    assert_eq!(st.sessions, 1, "{st:?}");
    assert!(st.commands > 0 && st.malformed >= 2, "{st:?}");
}

/// A device (a socket here, the test's hands) that speaks v2 with a key:
/// the handshake, then STATEs; with one forged STATE of a far sequence
/// number in between, from the device's own address.
#[test]
fn a_forged_frame_in_an_authenticated_session_is_dropped_and_the_link_goes_on() {
    let m = robots::nuaa7();
    let n = m.dof();
    let dev_sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = dev_sock.local_addr().unwrap();
    let psk = key("c3");
    let psk2 = psk.clone();
    let lim: Vec<[f64; 4]> =
        m.joints.iter().map(|j| [j.limits.lower, j.limits.upper, j.limits.velocity, j.limits.effort]).collect();
    let names: Vec<String> = m.joints.iter().map(|j| j.name.clone()).collect();
    let q = home(&m);
    let device = std::thread::spawn(move || {
        dev_sock.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
        let (mut buf, mut out, mut payload) = (vec![0u8; MAX_FRAME], vec![0u8; MAX_FRAME], vec![0u8; MAX_FRAME]);
        let (len, from) = dev_sock.recv_from(&mut buf).unwrap();
        let nonce = protocol::handshake_nonce(&buf[..len]).expect("an authenticated HEARTBEAT");
        let k = psk2.session(&nonce);
        decode_with(&buf[..len], Some(&k)).unwrap();
        let hello = Hello {
            joints: names,
            rate_hz: 100.0,
            state_bits: present::VELOCITY,
            command: command::TORQUE,
            brakes: false,
            limits: lim,
        };
        let mut w = Writer::new(&mut payload);
        protocol::write_hello(&mut w, &hello).unwrap();
        let pl = w.len();
        let l = encode_with(&mut out, MessageType::Hello, 0, 0, &payload[..pl], Some(&k)).unwrap();
        dev_sock.send_to(&out[..l], from).unwrap();
        loop {
            let (len, _) = dev_sock.recv_from(&mut buf).unwrap();
            if decode_with(&buf[..len], Some(&k)).unwrap().0.kind == MessageType::HelloAck {
                break;
            }
        }
        let state = |seq: u64, out: &mut [u8], payload: &mut [u8], key: Option<&auth::SessionKey>| {
            let mut w = Writer::new(payload);
            protocol::write_state(&mut w, 0, &q, Some(&vec![0.0; n]), None, None, None, None).unwrap();
            let pl = w.len();
            encode_with(out, MessageType::State, seq, seq * 10_000_000, &payload[..pl], key).unwrap()
        };
        for seq in 0..20u64 {
            if seq == 10 {
                // Forged: a far sequence number, no tag (or another key's).
                let other = PresharedKey::from_hex(&"dd".repeat(32), "x").unwrap().session(&[0; auth::NONCE]);
                let l = state(1 << 40, &mut out, &mut payload, Some(&other));
                dev_sock.send_to(&out[..l], from).unwrap();
                let l = state(1 << 41, &mut out, &mut payload, None);
                dev_sock.send_to(&out[..l], from).unwrap();
            }
            let l = state(seq, &mut out, &mut payload, Some(&k));
            dev_sock.send_to(&out[..l], from).unwrap();
            std::thread::sleep(Duration::from_millis(10));
        }
    });
    let mut c = UdpDevice::new(&addr.to_string(), &m, Duration::from_millis(50)).unwrap().with_key(psk);
    c.configure().unwrap();
    c.activate().unwrap();
    let mut s = DeviceState::new(n);
    let mut seqs = Vec::new();
    for _ in 0..20 {
        c.read(&mut s).unwrap();
        seqs.push(s.seq);
    }
    device.join().unwrap();
    let st = c.stats();
    assert_eq!(st.malformed, 2, "both forgeries dropped: {st:?}");
    assert!(seqs.iter().all(|q| *q < 20), "a forged sequence number reached the reading: {seqs:?}");
    assert!(seqs.last() >= Some(&15), "the link went on after the forgeries: {seqs:?}");
}
