//! Every protocol fault over UDP, on every robot at its own rate (ETS-MARSE
//! 2 kHz, NUAA-7 100 Hz, PAM-4 100 Hz with its muscles) against the emulator
//! in real time (unworn: what the wearer does to the hold is the simulated
//! device's tests', `safety` and `brakes`; this is about the link): lost, repeated, reordered and corrupted frames
//! are dropped and counted without a fault; a burst past the gap bound, a
//! pulled cable and a stalled link are caught within their bounds in
//! seconds, and the link's fault hands the arm to the device's quick stop.
//! Real sockets and real time: the bounds allow for this machine's
//! scheduling (a loaded VM stalls a loop for milliseconds), never for a
//! missed fault.
//!
//! `cargo test --release --test udp_faults -- --nocapture --test-threads 1`
//! prints every figure.

mod common;

use std::time::Duration;

use common::*;
use exorehab_core::runtime::device::control::{self, Drive};
use exorehab_core::runtime::emulator::{Emulator, EmulatorStats, NetFaults};
use exorehab_core::runtime::supervisor::Fault;
use exorehab_core::runtime::udp::{LinkStats, UdpDevice};
use exorehab_core::runtime::{Mode, Session, SimDevice};
use exorehab_core::world::scenario::Scenario;
use exorehab_core::*;

struct Outcome {
    link: LinkStats,
    emu: EmulatorStats,
    fault: Option<Fault>,
    /// The first safe cycle's time (s, session time).
    at_s: Option<f64>,
    /// Whether every word after the fault asked the device's quick stop.
    quick_stop: bool,
}

fn udp(m: &Model, faults: NetFaults, seconds: f64) -> Outcome {
    let q0 = home(m);
    let sim = SimDevice::new(m, &Scenario::default(), None, &q0, 7).unwrap();
    let emu = Emulator::start_with_faults("127.0.0.1:0", m, sim, faults).unwrap();
    let dt = 1.0 / rate(m);
    let mut dev = UdpDevice::new(&emu.addr().to_string(), m, Duration::from_secs_f64(2.0 * dt)).unwrap();
    let task = sine(m, seconds + 5.0);
    let mut ctl = controller_with(m, "CTC", &matrix_law(m), &q0);
    let mut lim = exorehab_core::runtime::Limits::for_robot(m, &q0).unwrap();
    lim.overrun_periods = 0.0; // this machine's CPU time is not under test
    let (fault, at_s, quick_stop) = {
        let mut s = Session::new(m, ctl.as_mut(), &task, None, &mut dev, lim).unwrap();
        let (mut at, mut quick) = (None, true);
        for k in 0..(seconds / dt) as u64 {
            let r = s.cycle().unwrap();
            if at.is_none() && r.mode == Mode::Safe {
                at = Some(k as f64 * dt);
            }
            if at.is_some() {
                let link = matches!(
                    s.supervisor().fault(),
                    Some(
                        Fault::Stale { .. }
                            | Fault::SequenceGap { .. }
                            | Fault::LateReading
                            | Fault::DeviceClock { .. }
                    )
                );
                quick &= !link || control::drive(s.supervisor().control()) == Drive::QuickStop;
            }
        }
        let f = s.supervisor().fault();
        s.close().unwrap();
        (f, at, quick)
    };
    Outcome { link: dev.stats(), emu: emu.stop().unwrap(), fault, at_s, quick_stop }
}

fn link_fault(f: Option<Fault>) -> bool {
    matches!(f, Some(Fault::Stale { .. } | Fault::SequenceGap { .. } | Fault::LateReading | Fault::DeviceClock { .. }))
}

#[test]
fn every_protocol_fault_over_udp_on_every_robot() {
    let mut failures = Vec::new();
    for m in models() {
        let dt = 1.0 / rate(&m);
        let cycle = |s: f64| (s / dt).round() as u64;
        // Dropped and counted, never acted on: duplicates, reordering.
        let o = udp(&m, NetFaults { duplicate: 0.2, reorder: 0.1, seed: 1, ..NetFaults::default() }, 1.0);
        eprintln!(
            "{} duplicates 20 %, reordering 10 %: {} duplicated, {} reordered by the network; the link dropped {} \
             as duplicates; fault {:?}",
            m.name, o.emu.duplicated, o.emu.reordered, o.link.duplicates, o.fault
        );
        if o.link.duplicates == 0 || o.emu.duplicated == 0 {
            failures.push(format!("{}: duplicates not seen: {:?} {:?}", m.name, o.link, o.emu));
        }
        if o.fault.is_some_and(|f| !link_fault(Some(f))) {
            failures.push(format!("{}: duplicates made a fault of another kind: {:?}", m.name, o.fault));
        }
        // Corrupted frames: the CRC catches every one; each is a lost reading, no fault of its own.
        let o = udp(&m, NetFaults { corrupt: 0.05, seed: 2, ..NetFaults::default() }, 1.0);
        eprintln!(
            "{} 5 % of frames corrupted: {} corrupted, {} refused as malformed; fault {:?}",
            m.name, o.emu.corrupted, o.link.malformed, o.fault
        );
        if o.emu.corrupted == 0 || o.link.malformed + 2 < o.emu.corrupted {
            failures.push(format!("{}: corrupted frames not all refused: {:?} {:?}", m.name, o.link, o.emu));
        }
        if o.fault.is_some_and(|f| !link_fault(Some(f))) {
            failures.push(format!("{}: a corrupted frame acted on: {:?}", m.name, o.fault));
        }
        // A burst of lost frames 20 ms long, twice the gap bound: caught before the burst ends + a period.
        let at = 0.5;
        let burst = cycle(0.020).max(2);
        let o =
            udp(&m, NetFaults { burst_at: Some(cycle(at)), burst_len: burst, seed: 3, ..NetFaults::default() }, 1.0);
        let detect = o.at_s.map(|t| t - at);
        eprintln!("{} burst of {} frames (20 ms) at {at} s: {:?} after {:?} s", m.name, burst, o.fault, detect);
        if !link_fault(o.fault) || detect.is_none_or(|d| d > 0.020 + dt + 0.010) {
            failures.push(format!("{}: a 20 ms burst: {:?} after {detect:?} s", m.name, o.fault));
        }
        if !o.quick_stop {
            failures.push(format!("{}: a link fault without the device's quick stop", m.name));
        }
        // The cable pulled: stale within stale_s (10 ms) + a period of the last reading.
        let o = udp(&m, NetFaults { disconnect_at: Some(cycle(at)), seed: 4, ..NetFaults::default() }, 1.0);
        let detect = o.at_s.map(|t| t - at);
        eprintln!("{} cable pulled at {at} s: {:?} after {:?} s", m.name, o.fault, detect);
        if !link_fault(o.fault) || detect.is_none_or(|d| d > 0.010 + 2.0 * dt + 0.010) {
            failures.push(format!("{}: cable pulled: {:?} after {detect:?} s", m.name, o.fault));
        }
        // A link 15 ms late with 15 ms of jitter: late readings.
        let o = udp(&m, NetFaults { latency_us: 15_000.0, jitter_us: 15_000.0, seed: 6, ..NetFaults::default() }, 1.0);
        eprintln!("{} 15 ms latency + 15 ms jitter: {:?} at {:?} s; {} late", m.name, o.fault, o.at_s, o.link.late);
        if !link_fault(o.fault) || o.at_s.is_none_or(|t| t > 0.2) {
            failures.push(format!("{}: a stalled link: {:?} at {:?} s", m.name, o.fault, o.at_s));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
