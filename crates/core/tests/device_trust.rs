//! Nothing a device sends is trusted unchecked: its HELLO's fields are
//! bounded, a malformed STATE never reaches the reading, the bits a STATE
//! carries are the ones declared, the device's narrower limits are
//! enforced, its sequence numbers may wrap but not run back, and its clock
//! is checked against the runtime's (a jump is a fault; it never moves the
//! reference).

use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use exorehab_core::control::Ctc;
use exorehab_core::multibody::robots;
use exorehab_core::reference::trajectory::Task;
use exorehab_core::runtime::device::{CommandInterface, Device, DeviceInfo, DeviceState, Lifecycle, StateInterfaces};
use exorehab_core::runtime::protocol::{self, command, encode, present, Hello, MessageType, Writer, MAX_FRAME};
use exorehab_core::runtime::supervisor::Fault;
use exorehab_core::runtime::udp::UdpDevice;
use exorehab_core::runtime::{Limits, Mode, Session};
use exorehab_core::*;

fn hello_payload(h: &Hello) -> Vec<u8> {
    let mut buf = vec![0u8; MAX_FRAME];
    let mut w = Writer::new(&mut buf);
    protocol::write_hello(&mut w, h).unwrap();
    let n = w.len();
    buf.truncate(n);
    buf
}

fn hello(m: &Model, rate_hz: f64) -> Hello {
    Hello {
        joints: m.joints.iter().map(|j| j.name.clone()).collect(),
        rate_hz,
        state_bits: present::VELOCITY,
        command: command::TORQUE,
        brakes: false,
        limits: m.joints.iter().map(|j| [j.limits.lower, j.limits.upper, j.limits.velocity, j.limits.effort]).collect(),
    }
}

#[test]
fn every_hello_field_is_bounded_and_named_when_refused() {
    let m = robots::ets_marse();
    for (rate, ok) in [(1e9, false), (f64::INFINITY, false), (1.0, false), (0.0, false), (100.0, true), (2000.0, true)]
    {
        let r = protocol::read_hello(&hello_payload(&hello(&m, rate)));
        assert_eq!(r.is_ok(), ok, "rate {rate}: {r:?}");
        if let Err(e) = r {
            assert!(e.to_string().contains("rate"), "{e}");
        }
    }
    let mut h = hello(&m, 2000.0);
    h.limits[2][2] = f64::INFINITY;
    let e = protocol::read_hello(&hello_payload(&h)).unwrap_err().to_string();
    assert!(e.contains("shoulder_ie") || e.contains(&h.joints[2]), "{e}");
}

/// A fake device on loopback: answers the handshake, then sends what the test says.
struct Fake {
    socket: UdpSocket,
    client: SocketAddr,
}

fn connect(m: &Model, h: Hello) -> (UdpDevice, Fake) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = socket.local_addr().unwrap();
    let payload = hello_payload(&h);
    let server = std::thread::spawn(move || {
        let mut buf = vec![0u8; MAX_FRAME];
        let mut out = vec![0u8; MAX_FRAME];
        loop {
            let (len, from) = socket.recv_from(&mut buf).unwrap();
            let (hd, _) = protocol::decode(&buf[..len]).unwrap();
            match hd.kind {
                MessageType::Heartbeat => {
                    let n = encode(&mut out, MessageType::Hello, 0, 0, &payload).unwrap();
                    socket.send_to(&out[..n], from).unwrap();
                }
                MessageType::HelloAck => return Fake { socket, client: from },
                _ => {}
            }
        }
    });
    let mut dev = UdpDevice::new(&addr.to_string(), m, Duration::from_millis(20)).unwrap();
    dev.configure().unwrap();
    dev.activate().unwrap();
    (dev, server.join().unwrap())
}

impl Fake {
    fn send_payload(&self, seq: u64, ts_ns: u64, payload: &[u8]) {
        let mut out = vec![0u8; MAX_FRAME];
        let n = encode(&mut out, MessageType::State, seq, ts_ns, payload).unwrap();
        self.socket.send_to(&out[..n], self.client).unwrap();
    }

    fn state(q: &[f64], qd: Option<&[f64]>, wrench: Option<&[f64; 6]>) -> Vec<u8> {
        let mut buf = vec![0u8; MAX_FRAME];
        let mut w = Writer::new(&mut buf);
        protocol::write_state(&mut w, 0, q, qd, None, wrench, None, None).unwrap();
        let n = w.len();
        buf.truncate(n);
        buf
    }
}

#[test]
fn a_malformed_state_after_a_good_one_never_reaches_the_reading() {
    let m = robots::ets_marse();
    let n = m.dof();
    let (mut dev, fake) = connect(&m, hello(&m, 500.0));
    let good = vec![0.1; n];
    let bad = vec![9.0; n];
    let good_frame = Fake::state(&good, Some(&vec![0.0; n]), None);
    // Every way a STATE can pass its CRC and still be wrong.
    let mut malformed: Vec<(&str, Vec<u8>)> = Vec::new();
    let full = Fake::state(&bad, Some(&vec![0.0; n]), None);
    malformed.push(("velocities missing", full[..full.len() - 8 * n].to_vec()));
    malformed.push(("one value short", full[..full.len() - 8].to_vec()));
    malformed.push(("trailing bytes", [full.clone(), vec![0u8; 8]].concat()));
    malformed.push(("a wrench not declared", Fake::state(&bad, Some(&vec![0.0; n]), Some(&[0.0; 6]))));
    malformed.push(("velocities not sent", Fake::state(&bad, None, None)));
    malformed.push(("six joints", Fake::state(&bad[..n - 1], Some(&vec![0.0; n - 1]), None)));
    let mut unknown = full.clone();
    unknown[5] |= 0x80;
    malformed.push(("an unknown bit", unknown));
    let mut state = DeviceState::new(n);
    // The first read of a session waits for a fresh frame (what queued before it is dropped).
    let primer = fake.socket.try_clone().unwrap();
    let (client, first) = (fake.client, good_frame.clone());
    let t = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(50));
        let mut out = vec![0u8; MAX_FRAME];
        let n = encode(&mut out, MessageType::State, 0, 0, &first).unwrap();
        primer.send_to(&out[..n], client).unwrap();
    });
    dev.read(&mut state).unwrap();
    t.join().unwrap();
    let mut seq = 1u64;
    for (what, frame) in &malformed {
        fake.send_payload(seq, seq * 2_000_000, &good_frame);
        fake.send_payload(seq + 1, (seq + 1) * 2_000_000, frame);
        seq += 2;
        std::thread::sleep(Duration::from_millis(5));
        dev.read(&mut state).unwrap();
        assert_eq!(state.measurement.q, good, "{what}: the malformed frame reached the reading");
        assert_eq!(state.seq, seq - 2, "{what}");
    }
    assert_eq!(dev.stats().malformed, malformed.len() as u64);
}

/// A device whose readings are scripted: positions at rest, sequence and
/// timestamps as the test says, limits as declared.
struct Scripted {
    info: DeviceInfo,
    lifecycle: Lifecycle,
    q: Vec<f64>,
    k: u64,
    seq: Box<dyn FnMut(u64) -> u64 + Send>,
    ts: Box<dyn FnMut(u64) -> f64 + Send>,
}

impl Scripted {
    fn new(m: &Model, q: &[f64], joint_limits: Vec<[f64; 4]>) -> Scripted {
        Scripted {
            info: DeviceInfo {
                name: "scripted".into(),
                joints: m.joints.iter().map(|j| j.name.clone()).collect(),
                rate_hz: 500.0,
                state: StateInterfaces { velocity: true, ..StateInterfaces::default() },
                command: CommandInterface::Torque,
                brakes: false,
                effort_limit: m.joints.iter().map(|j| j.limits.effort).collect(),
                joint_limits,
            },
            lifecycle: Lifecycle::Unconfigured,
            q: q.to_vec(),
            k: 0,
            seq: Box::new(|k| k),
            ts: Box::new(|k| k as f64 / 500.0),
        }
    }
}

impl Device for Scripted {
    fn info(&self) -> &DeviceInfo {
        &self.info
    }
    fn lifecycle(&self) -> Lifecycle {
        self.lifecycle
    }
    fn configure(&mut self) -> Result<()> {
        self.lifecycle = Lifecycle::Inactive;
        Ok(())
    }
    fn activate(&mut self) -> Result<()> {
        self.lifecycle = Lifecycle::Active;
        Ok(())
    }
    fn deactivate(&mut self) -> Result<()> {
        self.lifecycle = Lifecycle::Inactive;
        Ok(())
    }
    fn read(&mut self, s: &mut DeviceState) -> Result<()> {
        s.measurement.q.copy_from_slice(&self.q);
        s.measurement.qd.fill(0.0);
        s.seq = (self.seq)(self.k);
        s.timestamp_s = (self.ts)(self.k);
        s.status = 0;
        Ok(())
    }
    fn write(&mut self, _: &[f64], _: u16) -> Result<()> {
        self.k += 1;
        Ok(())
    }
}

fn still(m: &Model, q0: &[f64], duration: f64, elbow: f64) -> Task {
    let n = m.dof();
    let mut amplitude = vec![0.0; n];
    amplitude[3] = elbow;
    Task::Sinusoid { amplitude, frequency: vec![0.5; n], phase: vec![0.0; n], offset: q0.to_vec(), duration }
}

fn home(m: &Model) -> Vec<f64> {
    let mut q = vec![0.0; m.dof()];
    q[0] = 0.5;
    q[1] = 0.5;
    q[3] = std::f64::consts::FRAC_PI_2;
    q
}

/// Run `cycles` cycles on a scripted device; the fault, its cycle, and the largest reference step.
fn scripted_run(dev: &mut Scripted, cycles: u64, elbow: f64) -> (Option<Fault>, Option<u64>, f64, Limits) {
    let m = robots::ets_marse();
    let q0 = home(&m);
    let task = still(&m, &q0, 10.0, elbow);
    let mut ctl = Ctc::new(vec![100.0; 7], vec![20.0; 7]);
    let mut s = Session::new(&m, &mut ctl, &task, None, dev, Limits::for_robot(&m, &q0).unwrap()).unwrap();
    let (mut at, mut step, mut last) = (None, 0.0f64, None::<Vec<f64>>);
    for k in 0..cycles {
        let r = s.cycle().unwrap();
        if at.is_none() && r.mode == Mode::Safe {
            at = Some(k);
        }
        let q_des = s.desired().0.to_vec();
        if let Some(l) = &last {
            step = step.max(q_des.iter().zip(l).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max));
        }
        last = Some(q_des);
    }
    (s.supervisor().fault(), at, step, s.supervisor().limits().clone())
}

#[test]
fn a_device_clock_that_jumps_either_way_is_a_fault_and_never_steps_the_reference() {
    let m = robots::ets_marse();
    for jump in [5.0, -5.0, 0.02] {
        let mut dev = Scripted::new(&m, &home(&m), Vec::new());
        dev.ts = Box::new(move |k| k as f64 / 500.0 + if k >= 200 { jump } else { 0.0 });
        let (fault, at, step, _) = scripted_run(&mut dev, 400, 0.1);
        assert!(matches!(fault, Some(Fault::DeviceClock { .. })), "jump {jump}: {fault:?}");
        assert_eq!(at, Some(200), "jump {jump}: caught at the reading that jumped");
        // The task's fastest joint moves 0.1 rad × π rad/s: 0.63 mrad per 2 ms period.
        assert!(step < 0.1 * std::f64::consts::PI / 500.0 * 1.01, "jump {jump}: the reference stepped {step} rad");
    }
    // A device running at another rate than it declared (its clock says 250 Hz, it declared 500 Hz).
    let mut dev = Scripted::new(&m, &home(&m), Vec::new());
    dev.ts = Box::new(|k| k as f64 / 250.0);
    let (fault, at, _, _) = scripted_run(&mut dev, 50, 0.1);
    assert!(matches!(fault, Some(Fault::DeviceClock { .. })) && at == Some(1), "{fault:?} at {at:?}");
}

#[test]
fn sequence_numbers_may_wrap_but_not_run_back() {
    let m = robots::ets_marse();
    let mut dev = Scripted::new(&m, &home(&m), Vec::new());
    dev.seq = Box::new(|k| (u64::MAX - 100).wrapping_add(k));
    let (fault, _, _, _) = scripted_run(&mut dev, 400, 0.0);
    assert_eq!(fault, None, "a wrap past 2^64 is the next number");
    let mut dev = Scripted::new(&m, &home(&m), Vec::new());
    dev.seq = Box::new(|k| (1u64 << 63) - 100 + k);
    let (fault, _, _, _) = scripted_run(&mut dev, 400, 0.0);
    assert_eq!(fault, None, "past 2^63 (legal)");
    let mut dev = Scripted::new(&m, &home(&m), Vec::new());
    dev.seq = Box::new(|k| if k < 200 { 1000 + k } else { k - 200 });
    dev.ts = Box::new(|k| if k < 200 { k as f64 / 500.0 } else { (k - 200) as f64 / 500.0 });
    let (fault, at, _, _) = scripted_run(&mut dev, 400, 0.0);
    assert_eq!((fault, at), (Some(Fault::SequenceRestart), Some(200)), "a device that restarted");
}

#[test]
fn a_device_declaring_narrower_limits_gets_them_enforced() {
    let m = robots::ets_marse();
    let q0 = home(&m);
    let mut declared: Vec<[f64; 4]> =
        m.joints.iter().map(|j| [j.limits.lower, j.limits.upper, j.limits.velocity, j.limits.effort]).collect();
    declared[3] = [q0[3] - 0.3, q0[3] + 0.05, 1.0, 5.0];
    let mut dev = Scripted::new(&m, &q0, declared);
    let (_, _, _, lim) = scripted_run(&mut dev, 10, 0.0);
    assert_eq!((lim.lower[3], lim.upper[3], lim.torque[3]), (q0[3] - 0.3, q0[3] + 0.05, 5.0));
    assert!(lim.velocity[3] <= 1.0);
}
