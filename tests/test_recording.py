"""Recording, telemetry and the command line's stops: a session's MCAP file
reads back (with the independent `mcap` reader) as a trial's arrays, every
cycle once; a kill -9 loses at most the last flushed chunk's worth; SIGINT,
SIGTERM and the e key e-stop; the live stream carries the recorded topics;
a killed emulator is detected and recorded; a UDP session's tracking agrees
with the batch trial of the same controller, task and seed."""

import asyncio
import csv
import json
import math
import os
import pty
import re
import signal
import socket
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

import exorehab as ex
import exorehab.bench

R = ex.robots.ets_marse()
Q0 = [0.5, 0.5, 0.0, 1.5707963267948966, 0.0, 0.0, 0.0]
CLI = [sys.executable, "-m", "exorehab"]
RATE = 2000.0
# What a kill -9 may lose: the flush period (0.1 s) plus one drain of the
# ring and the status line's own lag (0.2 s), at 2 kHz.
KILL_LOSS_BOUND_CYCLES = int(0.25 * RATE)


def _task(duration=2.0, amplitude=0.2):
    return ex.tasks.Sinusoid(
        R, amplitude_rad={"elbow_fe": amplitude}, frequency_hz=0.5, offset_rad=Q0, duration_s=duration
    )


def test_a_recording_reads_back_as_a_trials_arrays_and_exports(tmp_path):
    path = tmp_path / "run.mcap"
    s = ex.runtime.Session(R, ex.controllers.CTC(), _task(1.0), record=path, limits={"ramp_out_s": 0.1}).start()
    out = s.wait()
    assert out["mode"] == "stopped" and out["record"]["dropped"] == 0
    log = ex.log.read(path)
    n = out["cycles"]
    assert log.complete and not log.problems
    assert log.q_meas.shape == (n, 7) and log.q_des.shape == (n, 7) and log.tau.shape == (n, 7)
    assert np.array_equal(log.cycle, np.arange(n)), "every cycle once, in order"
    assert np.allclose(np.diff(log.t), 1 / RATE)
    assert log.joint_names == R.joint_names and log.robot == "ets_marse"
    assert [t["to"] for t in log.transitions] == ["running", "ramp_out", "stopped"]
    assert set(log.mode) == {"ramp_in", "running", "ramp_out", "stopped"}
    # The metrics are the trial's metrics on the same arrays.
    m = log.metrics()
    ref = ex.metrics.tracking_summary(log.q_des, log.q_meas, log.tau, R.joint_names)
    assert np.allclose(m["mae_deg"], ref["mae_deg"]) and m["measure"] == "sensor"
    assert log.metrics(since_s=0.5)["mae_deg"][3] < m["mae_deg"][3], "tracking tightens once the torque is in"
    # Exports: every cycle, the same numbers.
    import pyarrow.parquet as pq

    pq_path = ex.log.export(log, tmp_path / "run.parquet")
    table = pq.read_table(pq_path)
    assert table.num_rows == n
    assert np.array_equal(table.column("q_meas.elbow_fe").to_numpy(), log.q_meas[:, 3])
    csv_path = ex.log.export(log, tmp_path / "run.csv")
    with open(csv_path) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == n and float(rows[5]["tau.elbow_fe"]) == pytest.approx(log.tau[5, 3], rel=1e-12)
    with pytest.raises(ValueError, match=r"run\.txt must end in \.csv or \.parquet"):
        ex.log.export(log, tmp_path / "run.txt")
    # The same file is never overwritten.
    with pytest.raises(ValueError, match="never overwritten"):
        ex.runtime.Session(R, ex.controllers.CTC(), _task(1.0), record=path)


def _read_until(proc, pattern: str, timeout: float) -> re.Match:
    """Read the process's output until `pattern` matches (the last match of it); fail after `timeout`."""
    buf, end, last = b"", time.monotonic() + timeout, None
    os.set_blocking(proc.stdout.fileno(), False)
    while time.monotonic() < end:
        chunk = proc.stdout.read() or b""
        buf += chunk
        found = list(re.finditer(pattern.encode(), buf))
        if found:
            last = found[-1]
            return last
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    raise AssertionError(f"{pattern!r} not seen in {timeout} s; output: {buf[-2000:]!r}")


def _session_cli(path, *extra, seconds=30, **kw):
    return subprocess.Popen(
        [*CLI, "session", "run", "--no-fifo", "--seconds", str(seconds), "--record", str(path), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        **kw,
    )


def test_kill_9_of_a_running_session_leaves_every_flushed_cycle_readable(tmp_path):
    path = tmp_path / "killed.mcap"
    proc = _session_cli(path)
    try:
        m = _read_until(proc, r"cycle\s+([3-9]\d{3}|\d{5,})\s", timeout=60)
        seen = int(m.group(1))
        proc.kill()  # SIGKILL: no handler, no flush, no footer
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    log = ex.log.read(path)
    assert not log.complete and log.problems, "a killed session's file has no summary"
    n = len(log.t)
    print(f"kill -9: the status line showed cycle {seen}; the file holds {n} whole cycles ({log.problems[0]})")
    assert n >= seen - KILL_LOSS_BOUND_CYCLES, f"status showed cycle {seen}, the file holds {n}"
    assert np.array_equal(log.cycle, np.arange(n)), "no cycle lost inside the file, none twice"
    assert np.all(np.isfinite(log.q_meas)) and np.all(np.isfinite(log.tau)), "nothing corrupt"
    # The independent reader agrees message by message.
    from mcap.stream_reader import StreamReader

    count = 0
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, validate_crcs=True).records:
                count += type(rec).__name__ == "Message" and b'"q_meas"' in rec.data
        except Exception:
            pass  # the chunk being written when the process died
    assert count == n


@pytest.mark.parametrize("how", ["SIGTERM", "SIGINT", "key"])
def test_the_command_line_estops_on_sigterm_sigint_and_the_e_key(tmp_path, how):
    path = tmp_path / f"{how}.mcap"
    if how == "key":
        leader, follower = pty.openpty()
        proc = _session_cli(path, stdin=follower)
    else:
        proc = _session_cli(path)
    try:
        _read_until(proc, r"cycle\s+(\d{4,})\s", timeout=60)
        sent = time.monotonic()
        if how == "key":
            os.write(leader, b"e")
            time.sleep(0.3)
            os.write(leader, b"q")
        else:
            proc.send_signal(getattr(signal, how))
        rc = proc.wait(timeout=20)
        ended = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
    out = proc.stdout.read().decode(errors="replace")
    # The exit status names the outcome: e-stopped by a signal (5), or by the operator's key (3).
    assert rc == (3 if how == "key" else 5), out
    assert ended < 5.0, f"the command took {ended:.1f} s to end after the {how}"
    print(f"{how}: the command ended {ended:.2f} s after it")
    log = ex.log.read(path)
    assert log.complete, log.problems
    safe = [t for t in log.transitions if t["to"] == "safe"]
    assert safe and safe[0]["cause"] == "Estop", log.transitions
    assert log.mode[-1] == "safe"
    # After the e-stop, the torque is the supervisor's hold, within the limits.
    after = log.cycle >= safe[0]["cycle"]
    assert np.all(np.abs(log.tau[after]) <= np.asarray(R.effort_limit) + 1e-9)


def test_the_live_stream_carries_the_recorded_topics():
    websockets = pytest.importorskip("websockets")
    s = ex.runtime.Session(R, ex.controllers.CTC(), _task(3.0), live="127.0.0.1:0").start()
    got: dict[str, list[bytes]] = {}

    async def watch():
        url = f"ws://127.0.0.1:{s.live_port}"
        async with websockets.connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]) as ws:
            subscribed: dict[int, str] = {}
            end = time.monotonic() + 1.5
            while time.monotonic() < end:
                m = await asyncio.wait_for(ws.recv(), 2)
                if isinstance(m, str):
                    d = json.loads(m)
                    if d["op"] == "advertise":
                        # Channels may come in several advertisements: subscription ids are
                        # the client's, unique over the connection (a per-message count reused
                        # ids 0, 1, … and mapped every later topic's messages to the wrong one).
                        subs = []
                        for c in d["channels"]:
                            sub_id = len(subscribed)
                            subscribed[sub_id] = c["topic"]
                            subs.append({"id": sub_id, "channelId": c["id"]})
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                else:
                    _, sub, _ = struct.unpack_from("<BIQ", m)
                    got.setdefault(subscribed[sub], []).append(m[13:])

    asyncio.run(watch())
    s.quit()
    s.wait()
    assert {"/exorehab/cycle", "/tf", "/exorehab/handle", "/robot_description"} <= set(got)
    # 1.5 s at the live rate of 100 Hz (the file has every cycle); /tf at 50 Hz.
    assert 100 <= len(got["/exorehab/cycle"]) <= 200, len(got["/exorehab/cycle"])
    assert 50 <= len(got["/tf"]) <= 100
    cycle = json.loads(got["/exorehab/cycle"][-1])
    assert len(cycle["q_meas"]) == 7 and cycle["mode"] in ("ramp_in", "running")
    frames = {t["child_frame_id"] for t in json.loads(got["/tf"][-1])["transforms"]}
    assert {"upper_arm", "forearm"} <= frames or len(frames) >= 7, frames
    assert "<robot" in json.loads(got["/robot_description"][0])["data"]


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_a_killed_emulator_is_detected_within_its_bound_and_recorded(tmp_path):
    # NUAA-7 at its 100 Hz: this machine's scheduling hiccups (a few ms) stay
    # inside a period, so the one fault is the one injected.
    r = ex.robots.nuaa7()
    port = _free_udp_port()
    # The emulator rests at the robot's home posture, where this task starts.
    task = ex.tasks.Sinusoid(r, amplitude_rad={"elbow_fe": 0.3}, frequency_hz=0.25, duration_s=10.0)
    emu = subprocess.Popen(
        [*CLI, "device", "serve", "--robot", "nuaa7", "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    path = tmp_path / "emu_killed.mcap"
    try:
        _read_until(emu, r"serving nuaa7", timeout=60)
        s = ex.runtime.Session(
            r, ex.controllers.PDGravity(), task, device=f"udp://127.0.0.1:{port}", record=path
        ).start()
        end = time.monotonic() + 20
        while s.status()["cycle"] < 100 and time.monotonic() < end:
            time.sleep(0.05)
        emu.kill()  # the robot's controller dies: no BYE, no more frames
        end = time.monotonic() + 10
        while s.status()["mode"] != "safe" and time.monotonic() < end:
            time.sleep(0.01)
        s.quit()
        out = s.wait()
    finally:
        if emu.poll() is None:
            emu.kill()
    assert out["mode"] == "safe" and out["fault"].startswith("Stale"), out["fault"]
    log = ex.log.read(path)
    assert log.complete
    safe = next(t for t in log.transitions if t["to"] == "safe")
    last_fresh = int(np.nonzero(np.diff(log.seq) != 0)[0][-1]) + 1  # the last cycle with a new reading
    # docs/runtime.md: a stale link is a fault after 3 cycles without a new reading.
    print(f"emulator killed: safe {safe['cycle'] - last_fresh} cycle(s) after the last fresh reading ({safe['cause']})")
    assert safe["cycle"] - last_fresh <= 4, (safe, last_fresh)


def test_a_udp_session_tracks_as_the_batch_trial_of_the_same_controller_task_and_seed(tmp_path):
    """Timing differs (a real-time link), physics does not: with the emulator
    at real-time pace and no faults, the session's tracking metrics agree with
    the batch trial's within 1 % (or 0.01°), joint by joint. NUAA-7 at its
    100 Hz: this machine's scheduling hiccups (a few ms) stay inside one
    period; at ETS-MARSE's 2 kHz they hold commands over (docs/runtime.md
    gives that comparison, measured)."""
    r = ex.robots.nuaa7()
    j = r.joint_names[3]
    task = ex.tasks.Sinusoid(r, amplitude_rad={j: 0.3}, frequency_hz=0.25, phase_rad={j: np.pi / 2}, duration_s=4.0)
    start = task.sample(r, [0.0])["q"][0]  # at rest, as the batch trial starts
    ctl = ex.controllers.PDGravity()
    trial = ex.simulate(r, ctl, task, seed=11)
    emu = ex.runtime.DeviceEmulator(r, "127.0.0.1", 0, q0=start, seed=11)
    path = tmp_path / "udp.mcap"
    # Physics, not safety, is compared: the following-error check (a session's, not a batch trial's)
    # would stop PDGravity at its NUAA-7 defaults, 21° behind this task (docs/runtime.md).
    limits = {"ramp_in_s": 0.0, "following_error_rad": math.inf}
    s = ex.runtime.Session(r, ctl, task, device=f"udp://{emu.address}", limits=limits, record=path)
    out = s.start().wait()
    served = emu.stop()
    assert out["fault"] is None, out
    log = ex.log.read(path)
    w, wb = log.t < 4.0 - 1e-9, trial.t < 4.0 - 1e-9  # the task's 4 s; the ramp out follows
    assert w.sum() == wb.sum() == 400
    # NUAA-7's upper-arm cuff sensor crosses the link (STATE bit 4) into the recording: nobody
    # wears the robot, so both read the sensor's own bias (the same seed's) under its noise.
    assert log.cuff is not None and log.cuff.shape == (len(log.t), 6)
    assert trial.cuff is not None and trial.cuff.shape == (len(trial.t), 6)
    assert np.allclose(log.cuff[w].mean(axis=0), trial.cuff[wb].mean(axis=0), atol=0.01)
    assert np.abs(log.cuff[w].mean(axis=0)).max() > 0, "the bias is there"
    session = ex.metrics.tracking_summary(log.q_des[w], log.q_meas[w], log.tau[w], r.joint_names)
    batch = ex.metrics.tracking_summary(trial.q_des[wb], trial.q_meas[wb], trial.tau[wb], r.joint_names)
    for k, name in enumerate(r.joint_names):
        a, b = session["mae_deg"][k], batch["mae_deg"][k]
        assert abs(a - b) <= max(0.01 * b, 0.01), f"{name}: session {a:.4f}°, batch {b:.4f}° ({served})"


def test_an_experiment_file_runs_on_a_device_and_log_show_summarises_its_sessions(tmp_path):
    out = tmp_path / "dev"
    done = subprocess.run(
        [*CLI, "run", "experiments/brahmi2019_ch3.toml", "--device", "sim", "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    with open(out / "sessions.csv") as f:
        sessions = list(csv.DictReader(f))
    assert [s["controller"] for s in sessions] == ["AGSOSMC-TDE", "SOSMC"]
    assert all(s["mode"] == "stopped" and not s["fault"] and s["dropped"] == "0" for s in sessions), sessions
    # The simulated device's link is perfect: nothing late, repeated, lost or unrecorded.
    assert all(s[k] == "0" for s in sessions for k in ("late", "repeated", "lost", "unrecorded")), sessions
    with open(out / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    mae = {r["controller"]: float(r["value"]) for r in rows if r["metric"] == "mae_deg"}
    assert set(mae) == {"AGSOSMC-TDE", "SOSMC"} and all(0 < v < 10 for v in mae.values()), mae
    # The metrics are the recording's over the task's 2 s.
    log = ex.log.read(out / sessions[0]["record"])
    keep = log.t < 2.0 - 1e-9
    j = log.joint_names.index("forearm_ps")
    expected = ex.metrics.mae_deg(log.q_des[keep, j], log.q_meas[keep, j])
    assert mae["AGSOSMC-TDE"] == pytest.approx(expected, rel=1e-9)
    shown = subprocess.run(
        [*CLI, "log", "show", str(out / sessions[0]["record"]), "--csv", str(tmp_path / "s.csv")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert shown.returncode == 0, shown.stderr
    assert "AGSOSMC-TDE" in shown.stdout and "complete" in shown.stdout and "ramp_in → running" in shown.stdout
    assert (tmp_path / "s.csv").stat().st_size > 0
    # Bad input: one line naming it.
    bad = subprocess.run([*CLI, "log", "show", str(tmp_path / "nope.mcap")], capture_output=True, text=True)
    assert bad.returncode == 2 and "nope.mcap: no such recording" in bad.stderr
    active = subprocess.run(
        [*CLI, "run", "experiments/brahmi2019_ch3_active.toml", "--device", "sim", "--out", str(tmp_path / "a")],
        capture_output=True,
        text=True,
    )
    assert active.returncode == 2 and "a device cannot run it" in active.stderr, active.stderr


def test_bad_faults_and_task_files_are_refused_naming_the_problem(tmp_path):
    with pytest.raises(ValueError, match="unknown fault 'lossy'"):
        ex.runtime.DeviceEmulator(R, "127.0.0.1", 0, faults="lossy=0.1")
    with pytest.raises(ValueError, match="loss: 2 must be a probability"):
        ex.runtime.DeviceEmulator(R, "127.0.0.1", 0, faults="loss=2")
    with pytest.raises(ValueError, match="nan_joint = 9"):
        ex.runtime.DeviceEmulator(R, "127.0.0.1", 0, faults="nan_at=10,joint=9")
    bad = tmp_path / "task.toml"
    bad.write_text('name = "x"\nkind = "Sinusoid"\njoints = ["elbow_fe"]\namplitude = 3\n')
    done = subprocess.run(
        [*CLI, "session", "run", "--task", str(bad), "--seconds", "0.1", "--no-fifo"], capture_output=True, text=True
    )
    assert done.returncode == 2 and "task.toml" in done.stderr, done.stderr


def test_a_recording_with_sequence_numbers_past_2_63_reads_and_shows(tmp_path):
    """A device's sequence number is a u64: every legal value reads back (a
    device may start anywhere and run past 2^63)."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    path = tmp_path / "run.mcap"
    s = ex.runtime.Session(R, ex.controllers.CTC(), _task(0.3), record=path, limits={"ramp_out_s": 0.1}).start()
    s.wait()
    high = tmp_path / "high.mcap"
    base = 2**64 - 200  # the sequence wraps inside the recording too
    with open(path, "rb") as f, open(high, "wb") as g:
        reader, w = make_reader(f), Writer(g)
        w.start()
        schemas, channels = {}, {}
        for schema, channel, msg in reader.iter_messages():
            if schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id], dict(channel.metadata)
                )
            data = msg.data
            if channel.topic == ex.log.CYCLE_TOPIC:
                c = json.loads(data)
                c["seq"] = (base + c["seq"]) % 2**64
                data = json.dumps(c).encode()
            w.add_message(channels[channel.id], msg.log_time, data, msg.publish_time, msg.sequence)
        for m in reader.iter_metadata():
            w.add_metadata(m.name, dict(m.metadata))
        w.finish()
    log = ex.log.read(high)
    assert log.seq.dtype == np.uint64 and int(log.seq[0]) == base and int(log.seq.max()) == 2**64 - 1
    done = subprocess.run(
        [sys.executable, "-m", "exorehab", "log", "show", str(high)], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr


def test_a_recording_carries_the_gains_the_law_ran_with(tmp_path):
    path = tmp_path / "run.mcap"
    ctl = ex.controllers.CTC(kp=[400.0] * 7)
    ex.runtime.Session(R, ctl, _task(0.2), record=path, limits={"ramp_out_s": 0.05}).start().wait()
    params = json.loads(ex.log.read(path).metadata["controller_params"])
    assert params["kp"] == [400.0] * 7, "as given"
    assert len(params["kd"]) == 7 and all(v > 0 for v in params["kd"]), "the default resolved"


def test_device_metrics_hold_on_a_recording_with_cycles_missing_and_a_link_that_stalled(tmp_path):
    """Metrics of a device run are computed on what was recorded, whatever its
    timing: cycles a recording lacks are filled on the cycle grid, so even the
    spectrum's metrics (uniform sampling) run, and they agree with the whole
    recording's; the link's late, repeated and lost readings are counted."""
    import dataclasses

    from exorehab.experiments.device import LATE_BIT, _trial, link_counts, on_cycle_grid

    r = ex.robots.nuaa7()
    q0 = ex.robots.home(r)
    task = ex.tasks.Sinusoid(r, amplitude_rad={"elbow_fe": 0.2}, frequency_hz=0.5, offset_rad=q0, duration_s=3)
    path = tmp_path / "s.mcap"
    ex.runtime.Session(r, ex.controllers.CTC(), task, device="sim", record=path).start().wait()
    full = ex.log.read(path)
    n = len(full.t)
    keep = np.ones(n, bool)
    keep[[40, 41, 42, 150, 151, 220]] = False  # the writer dropped these
    arrays = {
        f.name: getattr(full, f.name)[keep]
        for f in dataclasses.fields(full)
        if isinstance(getattr(full, f.name), np.ndarray) and len(getattr(full, f.name)) == n
    }
    gappy = dataclasses.replace(full, **arrays)
    with pytest.raises(ValueError, match="uniformly sampled"):
        ex.metrics.hf_rms(gappy.t, gappy.tau)  # what a device run failed on
    filled = on_cycle_grid(gappy)
    assert np.array_equal(filled.cycle, full.cycle) and np.allclose(filled.t, full.t)
    a, b = _trial(r, gappy, 3.0), _trial(r, full, 3.0)
    j = r.joint_names.index("elbow_fe")
    assert ex.metrics.mae_deg(a.q_des[:, j], a.q_meas[:, j]) == pytest.approx(
        ex.metrics.mae_deg(b.q_des[:, j], b.q_meas[:, j]), rel=0.01
    )
    assert ex.metrics.hf_rms(a.t, a.tau)[j] == pytest.approx(ex.metrics.hf_rms(b.t, b.tau)[j], rel=0.05, abs=1e-3)
    assert link_counts(gappy)["unrecorded"] == 6
    # A stalled link: a reading repeated twice, three lost, one late; a sequence past 2^63.
    seq = np.arange(n, dtype=np.uint64) + np.uint64(2**63)
    seq[10:12] = seq[9]
    seq[30:] += np.uint64(3)
    status = full.status.astype(np.uint64).copy()
    status[31] |= np.uint64(LATE_BIT)
    stalled = dataclasses.replace(full, seq=seq, status=status)
    assert link_counts(stalled) == {"late": 1, "repeated": 2, "lost": 5, "unrecorded": 0}
