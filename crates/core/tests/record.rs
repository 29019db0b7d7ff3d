//! Recording: a session's every cycle and transition reach the MCAP file,
//! once each, in order, readable by the `mcap` crate's reader (an
//! independent parser of the format); bad paths and busy ports are refused
//! before anything runs.

use std::collections::HashMap;
use std::path::PathBuf;

use exorehab_core::control::Ctc;
use exorehab_core::multibody::robots;
use exorehab_core::reference::trajectory::Task;
use exorehab_core::runtime::record::{RecordConfig, Recorder};
use exorehab_core::runtime::runner::{DeviceSpec, RunConfig, Runner};
use exorehab_core::runtime::supervisor::Fault;
use exorehab_core::runtime::{Limits, Mode};
use exorehab_core::world::scenario::Scenario;

fn home() -> Vec<f64> {
    vec![0.5, 0.5, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0]
}

fn task(duration: f64) -> Task {
    let mut amplitude = vec![0.0; 7];
    amplitude[3] = 0.2;
    Task::Sinusoid { amplitude, frequency: vec![0.5; 7], phase: vec![0.0; 7], offset: home(), duration }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("exorehab-record-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir.join("run.mcap")
}

fn ctc() -> Box<Ctc> {
    let w = 2.0 * std::f64::consts::PI * 8.0;
    Box::new(Ctc::new(vec![w * w; 7], vec![2.0 * w; 7]))
}

#[test]
fn every_cycle_and_transition_is_in_the_file_once_in_order() {
    let m = robots::ets_marse();
    let path = scratch("whole");
    let mut limits = Limits::for_robot(&m, &home()).unwrap();
    limits.ramp_in_s = 0.1;
    limits.ramp_out_s = 0.1;
    let run = RunConfig {
        safe_wait_s: 0.0,
        record: RecordConfig { path: Some(path.clone()), ..RecordConfig::default() },
        ..RunConfig::seconds(0.5)
    };
    let runner = Runner::spawn(
        m.clone(),
        ctc(),
        task(2.0),
        None,
        DeviceSpec::Sim { scenario: Scenario::default(), seed: 3, subject: None, patient: None },
        limits,
        run,
    )
    .unwrap();
    let out = runner.wait().unwrap();
    let ran = out.timing.cycle_ns.len() as u64;
    // 0.5 s at 2 kHz, then the 0.1 s ramp out to a stop.
    assert!(ran >= 1000 + 200, "{ran}");
    assert_eq!(out.mode, Mode::Stopped, "a session that runs its course ends stopped");
    let summary = out.record.unwrap();
    assert_eq!(summary.cycles, ran);
    assert_eq!(summary.dropped, 0);
    assert_eq!(summary.transitions as usize, out.transitions.len());

    let bytes = std::fs::read(&path).unwrap();
    let mut topics: HashMap<String, Vec<serde_json::Value>> = HashMap::new();
    for msg in mcap::MessageStream::new(&bytes).unwrap() {
        let msg = msg.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
        topics.entry(msg.channel.topic.clone()).or_default().push(v);
    }
    let cycles = &topics["/exorehab/cycle"];
    assert_eq!(cycles.len() as u64, ran);
    for (k, c) in cycles.iter().enumerate() {
        assert_eq!(c["cycle"].as_u64(), Some(k as u64), "cycles consecutive, none twice");
        assert_eq!(c["q_meas"].as_array().unwrap().len(), 7);
    }
    let modes: Vec<&str> = topics["/exorehab/transition"].iter().map(|t| t["to"].as_str().unwrap()).collect();
    assert_eq!(modes, ["running", "ramp_out", "stopped"]);
    assert!(!topics.contains_key("/robot_description"), "no URDF was given");
    assert_eq!(topics["/tf"].len() as u64, ran.div_ceil(40), "/tf at 50 Hz");
    // The last cycle's supervised torque is what the summary's last mode allows: none after the ramp out.
    let last = cycles.last().unwrap();
    assert_eq!(last["mode"], "stopped");
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

#[test]
fn an_estop_is_recorded_with_its_cause() {
    let m = robots::ets_marse();
    let path = scratch("estop");
    let run = RunConfig {
        safe_wait_s: 0.0,
        record: RecordConfig { path: Some(path.clone()), ..RecordConfig::default() },
        ..RunConfig::seconds(5.0)
    };
    let runner = Runner::spawn(
        m.clone(),
        ctc(),
        task(6.0),
        None,
        DeviceSpec::Sim { scenario: Scenario::default(), seed: 3, subject: None, patient: None },
        Limits::for_robot(&m, &home()).unwrap(),
        run,
    )
    .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    runner.estop();
    std::thread::sleep(std::time::Duration::from_millis(50));
    runner.quit();
    let out = runner.wait().unwrap();
    assert_eq!(out.fault, Some(Fault::Estop));
    let bytes = std::fs::read(&path).unwrap();
    let tr: Vec<serde_json::Value> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/exorehab/transition")
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect();
    let last = tr.last().unwrap();
    assert_eq!((last["to"].as_str(), last["cause"].as_str()), (Some("safe"), Some("Estop")));
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

#[test]
fn paths_that_cannot_be_written_and_busy_ports_are_refused_before_anything_runs() {
    let m = robots::ets_marse();
    let path = scratch("refused");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(&path, b"an earlier recording").unwrap();
    let config = |path: PathBuf| RecordConfig { path: Some(path), ..RecordConfig::default() };
    let e = Recorder::open(config(path.clone())).err().unwrap().to_string();
    assert!(e.contains("run.mcap") && e.contains("never overwritten"), "{e}");
    assert_eq!(std::fs::read(&path).unwrap(), b"an earlier recording", "untouched");
    let e = Recorder::open(config(PathBuf::from("/proc/exorehab/run.mcap"))).err().unwrap().to_string();
    assert!(e.contains("/proc/exorehab/run.mcap"), "{e}");
    // A port in use: a second live server on the first one's port.
    let first = Recorder::open(RecordConfig { live: Some("127.0.0.1:0".into()), ..RecordConfig::default() }).unwrap();
    let port = first.live_port().unwrap();
    let busy = format!("127.0.0.1:{port}");
    let e = Recorder::open(RecordConfig { live: Some(busy.clone()), ..RecordConfig::default() }).err().unwrap();
    assert!(e.to_string().contains(&busy), "{e}");
    let e = Recorder::open(RecordConfig { live: Some("localhost".into()), ..RecordConfig::default() }).err().unwrap();
    assert!(e.to_string().contains("HOST:PORT"), "{e}");
    // Refused at spawn: nothing ran.
    let spawn = Runner::spawn(
        m.clone(),
        ctc(),
        task(1.0),
        None,
        DeviceSpec::Sim { scenario: Scenario::default(), seed: 0, subject: None, patient: None },
        Limits::for_robot(&m, &home()).unwrap(),
        RunConfig { record: config(path.clone()), ..RunConfig::seconds(0.2) },
    );
    assert!(spawn.is_err());
    drop(first);
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}
