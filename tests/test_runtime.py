"""Sessions from Python: a controller on the simulated device or over UDP
against the emulator, behind the supervisor; requests go in, the status and
the end come out; bad input is refused before anything runs."""

import subprocess
import sys
import time

import numpy as np
import pytest

import exorehab as ex

R = ex.robots.ets_marse()
Q0 = [0.5, 0.5, 0.0, 1.5707963267948966, 0.0, 0.0, 0.0]


def _task(duration=2.0):
    return ex.tasks.Sinusoid(R, amplitude_rad={"elbow_fe": 0.2}, frequency_hz=0.5, offset_rad=Q0, duration_s=duration)


def test_a_session_takes_an_estop_and_reports_why_it_ended():
    s = ex.runtime.Session(R, ex.controllers.CTC(), _task(), device="sim", seconds=0.5, fifo=False)
    with pytest.raises(ValueError, match="not started"):
        s.status()
    s.start()
    with pytest.raises(ValueError, match="already started"):
        s.start()
    time.sleep(0.15)
    st = s.status()
    assert st["cycle"] > 0 and st["mode"] in ("ramp_in", "running") and not st["done"]
    s.estop()
    out = s.wait()
    assert out["mode"] == "safe" and out["fault"] == "Estop"
    # Nobody waits to reset it (safe_wait_s 0): it ends in the safe state, before its 0.5 s.
    assert out["cycles"] < 900
    assert any(to == "safe" and cause == "Estop" for _, _, _, to, cause in out["transitions"])
    with pytest.raises(ValueError, match="already waited"):
        s.wait()
    with pytest.raises(RuntimeError, match="reset refused: the session has ended"):
        s.reset_fault()


def _wait_mode(s, modes, timeout=5.0):
    end = time.monotonic() + timeout
    while (st := s.status())["mode"] not in modes:
        assert time.monotonic() < end and not st["done"], st
        time.sleep(0.005)
    return st


def test_a_reset_resumes_from_the_held_posture_and_a_later_estop_stops_it_again():
    s = ex.runtime.Session(R, ex.controllers.CTC(), _task(4.0), device="sim", fifo=False, safe_wait_s=10.0)
    s.start()
    _wait_mode(s, ("running",))
    s.estop()
    _wait_mode(s, ("safe",))
    time.sleep(0.3)  # held: the session waits for a reset
    s.reset_fault()  # accepted: torque ramps in from the held posture
    _wait_mode(s, ("ramp_in", "running"))
    # (An e-stop in the same cycle as a reset wins: the Rust runtime tests, which can
    # place two requests in one cycle.)
    _wait_mode(s, ("running",))
    s.estop()
    assert _wait_mode(s, ("safe",))["mode"] == "safe"
    s.quit()
    out = s.wait()
    froms = [(frm, to, cause) for _, _, frm, to, cause in out["transitions"]]
    assert ("safe", "ramp_in", None) in froms, froms
    assert out["mode"] == "safe" and out["fault"] == "Estop"


def test_a_session_runs_over_udp_against_the_emulator():
    emu = ex.runtime.DeviceEmulator(R, "127.0.0.1", 0, q0=Q0)
    s = ex.runtime.Session(R, ex.controllers.CTC(), _task(), device=f"udp://{emu.address}", seconds=0.3, fifo=False)
    out = s.start().wait()
    served = emu.stop()
    # A timing fault is this VM stalling the 2 kHz link, not the path under test.
    assert out["fault"] in (None, "LateReading") or out["fault"].startswith(("SequenceGap", "Stale")), out["fault"]
    if out["fault"] is None:
        assert out["mode"] == "stopped" and out["cycles"] >= 500
    assert served["cycles"] >= 100 and served["commands"] > 0
    assert served["malformed"] == 0


def test_an_authenticated_device_serves_sessions_one_after_another(tmp_path):
    key = tmp_path / "device.key"
    key.write_text("5e" * 32 + "\n")
    from exorehab.robots import home

    r = ex.robots.nuaa7()
    task = ex.tasks.Sinusoid(r, amplitude_rad={"elbow_fe": 0.1}, frequency_hz=0.5, offset_rad=home(r), duration_s=1)
    emu = ex.runtime.DeviceEmulator(r, port=0, key=key, brakes=True)
    try:
        outs = []
        for _ in range(2):
            s = ex.runtime.Session(r, ex.controllers.CTC(), task, device=f"udp://{emu.address}?key={key}", seconds=0.5)
            outs.append(s.start().wait())
        keyless = ex.runtime.Session(r, ex.controllers.CTC(), task, device=f"udp://{emu.address}", seconds=0.5)
        with pytest.raises(Exception, match="requires authentication"):
            keyless.start().wait()
    finally:
        served = emu.stop()
    assert served["sessions"] == 2 and served["naks"] >= 1, served
    for out in outs:
        assert out["cycles"] > 0, out


def test_bad_sessions_are_refused_naming_the_problem(tmp_path):
    def refused(device, match):
        with pytest.raises(ValueError, match=match):
            ex.runtime.Session(R, ex.controllers.CTC(), _task(), device=device, seconds=0.1)

    refused("tcp://x", r"'tcp://x' is not a device; use 'sim' or 'udp://HOST:PORT\[\?key=FILE\]'")
    refused("udp://localhost", "has no HOST:PORT")
    refused("udp://127.0.0.1:9870?secret=1", "unknown option 'secret=1'")
    refused(f"udp://127.0.0.1:9870?key={tmp_path / 'none.hex'}", "none.hex: No such file")
    short = tmp_path / "short.hex"
    short.write_text("ab" * 8)
    refused(f"udp://127.0.0.1:9870?key={short}", "short.hex: 8 bytes; a key needs at least 32")
    with pytest.raises(ValueError, match="registered controller"):
        ex.runtime.Session(R, object(), _task(), seconds=0.1)
    with pytest.raises(ValueError, match="torque limit"):
        ex.runtime.Session(R, ex.controllers.CTC(), _task(), seconds=0.1, limits={"torque": 1e6})
    with pytest.raises(ValueError, match=r"limits\.handle_box: .* must be \[\[xmin"):
        ex.runtime.Session(R, ex.controllers.CTC(), _task(), seconds=0.1, limits={"handle_box": [[0, 0], [1, 1]]})
    with pytest.raises(ValueError, match="handle_box .* each min must be finite and below its max"):
        ex.runtime.Session(R, ex.controllers.CTC(), _task(), seconds=0.1, limits={"handle_box": [[1, 0, 0], [0, 1, 1]]})
    with pytest.raises(ValueError, match="unknown field 'speed'"):
        ex.runtime.Session(R, ex.controllers.CTC(), _task(), seconds=0.1, limits={"speed": 1.0})


def test_a_task_faster_than_the_session_allows_is_refused_before_any_motion():
    r = ex.robots.nuaa7()
    fast = ex.tasks.Sinusoid(r, amplitude_rad={"wrist_fe": 0.5}, frequency_hz=2.0, duration_s=2.0)
    refused = r"joint 'wrist_fe' needs 360°/s at its fastest, above the session's speed limit of 286°/s"
    with pytest.raises(ValueError, match=refused):
        ex.runtime.Session(r, ex.controllers.CTC(), fast, seconds=0.5, fifo=False).start().wait()
    # Just below the limit it is not refused: it starts (whether a law follows it is another check's).
    ok = ex.tasks.Sinusoid(r, amplitude_rad={"wrist_fe": 0.5}, frequency_hz=1.5, duration_s=2.0)
    assert ex.runtime.Session(r, ex.controllers.CTC(), ok, seconds=0.05, fifo=False).start().wait()["cycles"] > 0


@pytest.mark.parametrize("robot", ["ets_marse", "nuaa7", "pam4"])
def test_session_run_without_a_task_runs_one_within_the_robots_limits(robot):
    from exorehab import cli

    r = ex.robots.by_name(robot)
    spec = cli._session_task(robot, r, "")
    peak = spec.build(r).peak_speed(r)
    assert all(p <= v for p, v in zip(peak, r.velocity_limit, strict=True)), (spec.name, peak)
    # NUAA-7's suite tasks (document 000's) need 226–283°/s of the shoulder: the rehearsal runs there.
    assert (spec.name == "rehearsal") == (robot == "nuaa7")


@pytest.mark.parametrize("robot", ["ets_marse", "nuaa7", "pam4"])
def test_session_run_exits_with_a_status_naming_its_outcome(robot):
    done = subprocess.run(
        [sys.executable, "-m", "exorehab", "session", "run", "--robot", robot, "--seconds", "0.6", "--no-fifo"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    ended = next(line for line in done.stdout.splitlines() if line.startswith("ended"))
    if "fault Estop" in ended:
        assert done.returncode == 3, ended
    elif "fault" in ended:
        assert done.returncode == 4, ended  # e.g. NUAA-7's default law at its default gains
    else:
        assert ended.startswith("ended stopped") and done.returncode == 0, (ended, done.stderr)


def test_a_signal_estops_session_run_and_its_status_says_so():
    import signal

    p = subprocess.Popen(
        [sys.executable, "-m", "exorehab", "session", "run", "--seconds", "60", "--no-fifo"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # Signalled once the loop runs (its status line is printed).
        assert p.stdout is not None
        while "cycle" not in p.stdout.read(64):
            assert p.poll() is None
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 5, (out[-500:], err[-500:])
    assert "fault Estop" in out


def test_session_exit_codes_are_distinct_per_outcome():
    from exorehab.cli import SESSION_EXIT, session_exit_code

    assert len(set(SESSION_EXIT.values())) == len(SESSION_EXIT)
    assert session_exit_code({"fault": None}) == 0
    assert session_exit_code({"fault": None}, quit_early=True) == 6
    assert session_exit_code({"fault": "Estop"}) == 3
    assert session_exit_code({"fault": "Estop", "signal": True}) == 5
    assert session_exit_code({"fault": "VelocityLimit { joint: 3, qd: 3.1 }"}) == 4


def test_the_command_line_runs_a_session_and_serves_a_device():
    run = [sys.executable, "-m", "exorehab"]
    done = subprocess.run(
        [*run, "session", "run", "--seconds", "0.3", "--no-fifo"], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert "ended" in done.stdout
    done = subprocess.run(
        [*run, "device", "serve", "--port", "0", "--seconds", "0.3"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert "served" in done.stdout


def test_a_session_runs_an_active_mode_as_the_batch_trial_does(tmp_path):
    """A compliance-mode session on the simulated device: the reference comes
    from the F/T reading, through the same loop as a trial's, so with no ramp
    it is the batch trial's reference, cycle for cycle."""
    mode = ex.active.Compliance(kf=0.002)
    task = ex.tasks.Sinusoid(R, amplitude_rad=0.0, frequency_hz=0.0, offset_rad=Q0, duration_s=1.0)
    path = tmp_path / "active.mcap"
    s = ex.runtime.Session(R, ex.controllers.CTC(), task, mode=mode, limits={"ramp_in_s": 0.0}, record=path, seed=4)
    out = s.start().wait()
    assert out["fault"] is None, out
    log = ex.log.read(path)
    trial = ex.simulate(R, ex.controllers.CTC(), task, mode=mode, seed=4)
    k = int(1.0 * 2000)
    assert np.array_equal(log.q_des[:k], trial.q_des[:k]), "the active reference is the trial's"
    assert np.array_equal(log.q_meas[:k], trial.q_meas[:k])
    assert log.metadata["mode"] and '"compliance"' in log.metadata["mode"]


def test_estop_from_another_thread_while_one_waits():
    """A console thread must be able to e-stop while the main thread is in
    wait() (the binding used to raise "Already borrowed" here)."""
    import threading

    s = ex.runtime.Session(R, ex.controllers.CTC(), _task(5.0), device="sim", seconds=5.0, fifo=False).start()
    out = {}
    waiter = threading.Thread(target=lambda: out.update(s.wait()))
    waiter.start()
    time.sleep(0.2)
    assert s.status()["cycle"] > 0  # readable while another thread waits
    s.estop()
    time.sleep(0.05)
    s.quit()  # the safe state holds until quit (or the session's end)
    waiter.join(timeout=10)
    assert not waiter.is_alive()
    assert out["mode"] == "safe" and out["fault"] == "Estop" and out["cycles"] < 5 * 2000
    assert s.status()["done"]  # the status stays readable after the end


def test_emulator_address_is_readable_while_another_thread_stops_it():
    import threading

    emu = ex.runtime.DeviceEmulator(R, "127.0.0.1", 0)
    addr = emu.address
    t = threading.Thread(target=emu.stop)
    t.start()
    t.join(timeout=10)
    assert addr.startswith("127.0.0.1:")
    with pytest.raises(ValueError, match="stopped"):
        _ = emu.address


def test_a_session_worn_by_a_subject_pushed_by_a_patient_is_the_batch_trial(tmp_path):
    """The simulated device worn by a virtual subject (their arm's dynamics)
    and pushed by a virtual patient: the same plant, forces and reference as
    the batch trial with that subject and patient, cycle for cycle."""
    subject = ex.Subject(height_m=1.62, mass_kg=58.0, sex="female")
    mode = ex.active.Intention()
    task = ex.tasks.Sinusoid(R, amplitude_rad=0.0, frequency_hz=0.0, offset_rad=Q0, duration_s=1.0)
    patient = ex.active.VirtualPatient.healthy([(0.0, 0.05, 0.0)])
    path = tmp_path / "worn.mcap"
    # The batch trial's laws carry the wearer alone: so does the session with carry_wearer off.
    s = ex.runtime.Session(
        R, ex.controllers.CTC(), task, mode=mode, subject=subject, patient=patient,
        limits={"ramp_in_s": 0.0, "carry_wearer": False}, record=path, seed=2,
    )  # fmt: skip
    out = s.start().wait()
    assert out["fault"] is None, out
    log = ex.log.read(path)
    trial = ex.simulate(R, ex.controllers.CTC(), task, subject=subject, mode=mode, patient=patient, seed=2)
    k = 2000
    assert np.array_equal(log.q_meas[:k], trial.q_meas[:k]), "the worn plant is the trial's"
    assert np.array_equal(log.q_des[:k], trial.q_des[:k])
    assert np.abs(log.q_des[k - 1] - log.q_des[0]).max() > 1e-3, "the patient's push moved the reference"
    assert '"height_m": 1.62' in log.metadata["subject"] and log.metadata["patient"]
    with pytest.raises(ValueError, match="simulated wearer is for device 'sim'"):
        ex.runtime.Session(R, ex.controllers.CTC(), task, device="udp://127.0.0.1:9", subject=subject)
    with pytest.raises(ValueError, match=r"limits.carry_wearer: 1 must be True or False"):
        ex.runtime.Session(R, ex.controllers.CTC(), task, subject=subject, limits={"carry_wearer": 1})


def test_pause_holds_the_arm_and_the_session_runs_its_length_unpaused(tmp_path):
    """Paused, the reference holds still and the status says so; resumed, the
    session still runs its whole planned length: time paused does not count."""
    path = tmp_path / "pause.mcap"
    s = ex.runtime.Session(R, ex.controllers.CTC(), _task(), seconds=1.0, record=path)
    s.start()
    while s.status()["cycle"] < 1200:
        time.sleep(0.005)
    s.pause()
    time.sleep(0.4)
    assert s.status()["paused"]
    s.resume()
    out = s.wait()
    assert out["mode"] == "stopped" and out["fault"] is None
    log = ex.log.read(path)
    paused = log.paused
    assert 0.3 * 2000 < paused.sum() < 0.6 * 2000
    held = log.q_des[paused]
    assert np.ptp(held, axis=0).max() == 0.0, "the reference held still"
    assert (~paused).sum() >= 2000, "the planned second ran unpaused"


def test_a_refused_handshake_leaves_no_recording_behind(tmp_path):
    r = ex.robots.nuaa7()
    emu = ex.runtime.DeviceEmulator(ex.robots.pam4(), port=0)  # another robot: refused at the handshake
    rec = tmp_path / "s.mcap"
    try:
        for _ in range(2):  # the name stays free for the next try
            s = ex.runtime.Session(r, ex.controllers.CTC(), _nuaa7_task(r), device=f"udp://{emu.address}", record=rec)
            with pytest.raises(Exception, match="declares joints"):
                s.start().wait()
            assert not rec.exists()
        assert "declares joints" in (emu.last_refusal or "")  # the device heard why
    finally:
        emu.stop()


def _nuaa7_task(r):
    from exorehab.robots import home

    return ex.tasks.Sinusoid(r, amplitude_rad={"elbow_fe": 0.1}, frequency_hz=0.5, offset_rad=home(r), duration_s=1)
