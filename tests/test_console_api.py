"""The console's JSON API on a real database (SQLite and PostgreSQL): signing
in, patients, the exercise library's checks, prescriptions, sessions
prepared and run on the simulated device, reports and exports."""

import json
import time

import numpy as np
import pytest
from console_services import PATIENT


def test_sign_in_me_and_sign_out(clinic):
    c = clinic.client("ana")
    me = c.get("/api/me").json()
    assert me["user"]["username"] == "ana" and me["user"]["role"] == "therapist" and me["csrf"] == c.csrf
    assert c.post("/api/logout").status_code == 200
    assert c.get("/api/me").status_code == 401
    assert clinic.client().get("/api/patients").status_code == 401


def test_a_patient_is_created_read_edited_and_listed(clinic):
    c = clinic.client("ana")
    r = c.post("/api/patients", json=PATIENT)
    assert r.status_code == 201, r.text
    p = r.json()
    assert p["pseudonym"] == "P-100" and p["range_of_motion"] == {"elbow_fe": [0.3, 1.9]}
    assert p["ashworth"] == {"elbow_fe": "1+"} and p["robot"] == "ets_marse"
    r = c.patch(f"/api/patients/{p['id']}", json={"notes": "better grip", "mass_kg": 78.5})
    assert r.status_code == 200 and r.json()["notes"] == "better grip" and r.json()["mass_kg"] == 78.5
    listed = c.get("/api/patients").json()
    assert listed["total"] == 1 and listed["patients"][0]["id"] == p["id"]
    assert c.get(f"/api/patients/{p['id']}").json()["notes"] == "better grip"


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("birth_year", 1800, "between 1900"),
        ("height_m", 9.0, "height"),
        ("sex", "x", "sex"),
        ("pseudonym", "", "at least 1 character"),
        ("ashworth", {"elbow_fe": "5"}, "must be one of"),
        ("ashworth", {"knee": "1"}, "not a joint of ets_marse"),
        ("range_of_motion", {"elbow_fe": [1.0, 0.5]}, "lower end must be below"),
        ("range_of_motion", {"elbow_fe": [0.0, 3.0]}, "outside the robot's range"),
    ],
)
def test_bad_patient_fields_are_refused_naming_the_field(sqlite_clinic, field, value, message):
    c = sqlite_clinic.client("ana")
    r = c.post("/api/patients", json=PATIENT | {field: value})
    assert r.status_code == 422, r.text
    fields = r.json()["fields"]
    assert any(k.startswith(field) for k in fields), fields
    assert message in json.dumps(fields)
    assert c.get("/api/patients").json()["total"] == 0, "nothing is stored"


def test_the_exercise_library_checks_parameters_against_the_range_and_the_robot(clinic):
    c = clinic.client("ana")
    pid = c.post("/api/patients", json=PATIENT).json()["id"]
    lib = {e["name"]: e for e in c.get("/api/exercises").json()["exercises"]}
    assert {"elbow_flexion", "forearm_ps", "reach_to_eat", "triangle", "active_compliance", "active_intention",
            "measure_range"} <= set(lib)  # fmt: skip
    # The patient's elbow range is 0.3–1.9 rad = 17.2°–108.9°; 5° is kept inside.
    r = c.post(f"/api/patients/{pid}/prescriptions", json={"exercise": "elbow_flexion",
               "params": {"low_deg": 20, "high_deg": 110}})  # fmt: skip
    assert r.status_code == 422 and "outside the patient's range of elbow_fe" in r.json()["fields"]["high_deg"]
    r = c.post(f"/api/patients/{pid}/prescriptions", json={"exercise": "elbow_flexion",
               "params": {"low_deg": 20, "high_deg": 60, "speed_deg_s": 500}})  # fmt: skip
    assert r.status_code == 422 and "above the most allowed" in r.json()["fields"]["speed_deg_s"]
    r = c.post(f"/api/patients/{pid}/prescriptions", json={"exercise": "elbow_flexion", "params": {"speed": 1}})
    assert r.status_code == 422 and "not a parameter" in r.json()["fields"]["speed"]
    r = c.post(f"/api/patients/{pid}/prescriptions", json={"exercise": "juggling", "params": {}})
    assert r.status_code == 422 and "not in the library" in r.json()["fields"]["exercise"]
    r = c.post(f"/api/patients/{pid}/prescriptions", json={"exercise": "elbow_flexion",
               "params": {"low_deg": 30, "high_deg": 90, "repetitions": 3}})  # fmt: skip
    assert r.status_code == 201, r.text
    assert r.json()["params"]["repetitions"] == 3 and r.json()["params"]["controller"] == "BITDE-R"
    # A narrower range afterwards: a path needing more of the elbow than the patient has is refused.
    c.patch(f"/api/patients/{pid}", json={"range_of_motion": {"elbow_fe": [1.5, 1.7]}})
    r = c.post(f"/api/patients/{pid}/prescriptions", json={"exercise": "reach_to_eat", "params": {}})
    assert r.status_code == 422 and "the path needs elbow_fe" in json.dumps(r.json()["fields"])


def _session(c, pid, **extra):
    presc = c.post(f"/api/patients/{pid}/prescriptions", json={"exercise": "elbow_flexion",
                   "params": {"low_deg": 40, "high_deg": 70, "speed_deg_s": 40, "repetitions": 1}}).json()  # fmt: skip
    r = c.post(f"/api/patients/{pid}/sessions", json={"prescription_id": presc["id"], **extra})
    assert r.status_code == 201, r.text
    return r.json()


def _wait_end(c, sid, timeout=30):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        s = c.get(f"/api/sessions/{sid}").json()
        if s["status"] not in ("starting", "running", "paused"):
            return s
        time.sleep(0.1)
    raise AssertionError(f"session {sid} still {s['status']}")


def test_a_session_runs_on_the_simulated_device_and_leaves_its_recording_and_metrics(clinic):
    with clinic.client("ana") as c:
        pid = c.post("/api/patients", json=PATIENT).json()["id"]
        s = _session(c, pid)
        assert s["status"] == "prepared" and s["limits"]["lower"][3] == pytest.approx(0.3)
        r = c.post(f"/api/sessions/{s['id']}/start")
        assert r.status_code == 200, r.text
        end = _wait_end(c, s["id"])
        assert end["status"] == "completed", {k: end.get(k) for k in ("status", "fault", "reason", "error", "metrics")}
        m = end["metrics"]
        assert m["repetitions_done"] == 1 and m["complete"]
        lo, hi = m["range_deg"]["elbow_fe"]
        assert 38 < lo < 42 and 68 < hi < 72, "the range reached is the prescribed one"
        assert m["error_rms_all_deg"] < 2.0 and m["score"] > 80
        rec = clinic.data_dir / "recordings" / end["recording"]
        assert rec.exists()
        from exorehab import log

        assert log.read(rec).metadata["subject"], "the virtual subject of the patient wore the simulated robot"
        # The report and its PDF, the export.
        assert c.get(f"/sessions/{s['id']}/report").status_code == 200
        pdf = c.get(f"/sessions/{s['id']}/report.pdf")
        assert pdf.status_code == 200 and pdf.content.startswith(b"%PDF")
        png = c.get(f"/sessions/{s['id']}/plot.png")
        assert png.status_code == 200 and png.content.startswith(b"\x89PNG")
        doc = c.get(f"/api/patients/{pid}/export?format=json").json()
        assert doc["patient"]["pseudonym"] == "P-100" and doc["sessions"][0]["metrics"]["repetitions_done"] == 1
        csv = c.get(f"/api/patients/{pid}/export?format=csv").text.splitlines()
        assert csv[0].startswith("pseudonym,session") and csv[1].startswith("P-100,")


def _wait_mode(c, sid, modes, timeout=10.0):
    modes = (modes,) if isinstance(modes, str) else modes
    end = time.monotonic() + timeout
    while True:
        live = c.get(f"/api/sessions/{sid}").json().get("live", {})
        if live.get("runtime", {}).get("mode") in modes:
            return live
        assert time.monotonic() < end, live
        time.sleep(0.02)


def test_pause_resume_estop_and_reset_through_the_api(sqlite_clinic):
    with sqlite_clinic.client("ana") as c:
        pid = c.post("/api/patients", json=PATIENT).json()["id"]
        s = _session(c, pid)
        assert c.post(f"/api/sessions/{s['id']}/start").status_code == 200
        assert c.post(f"/api/sessions/{s['id']}/pause").json()["command"] == "pause"
        time.sleep(0.3)
        assert c.get(f"/api/sessions/{s['id']}").json()["live"]["runtime"]["paused"]
        c.post(f"/api/sessions/{s['id']}/resume")
        r = c.post(f"/api/sessions/{s['id']}/estop")
        assert r.status_code == 200 and r.json()["server_us"] > 0
        # Held safe, the session waits for the therapist: a reset resumes it from the held posture.
        _wait_mode(c, s["id"], "safe")
        r = c.post(f"/api/sessions/{s['id']}/reset")
        assert r.status_code == 200, r.text
        _wait_mode(c, s["id"], ("ramp_in", "running"))
        r = c.post(f"/api/sessions/{s['id']}/estop")
        assert r.status_code == 200
        _wait_mode(c, s["id"], "safe")
        # Stop ends a session held safe.
        assert c.post(f"/api/sessions/{s['id']}/stop").status_code == 200
        end = _wait_end(c, s["id"])
        assert end["status"] == "estopped" and end["fault"] == "Estop"
        # Counted in cycles, not timed: the loop takes the e-stop at its next cycle (the one running
        # when the flag was set may finish first), whatever the machine's load.
        assert 0 <= end["metrics"]["estop_cycles_after_receipt"] <= 2, end["metrics"]
        assert end["metrics"]["paused_s"] > 0.2
        actions = [e["action"] for e in sqlite_clinic.client("admin").get("/api/audit").json()["entries"]]
        for a in (
            "session.start",
            "session.pause",
            "session.resume",
            "session.estop",
            "session.reset_fault",
            "session.end",
        ):
            assert a in actions


def test_a_udp_device_that_does_not_answer_leaves_no_half_started_session(sqlite_clinic):
    with sqlite_clinic.client("ana") as c:
        pid = c.post("/api/patients", json=PATIENT).json()["id"]
        s = _session(c, pid, device="udp://127.0.0.1:9")
        r = c.post(f"/api/sessions/{s['id']}/start")
        assert r.status_code == 422 and "udp://127.0.0.1:9" in r.json()["fields"]["device"]
        after = c.get(f"/api/sessions/{s['id']}").json()
        assert after["status"] == "prepared" and after["recording"] is None and "live" not in after
        assert not list((sqlite_clinic.data_dir / "recordings").glob("*.mcap"))
        r = c.post(f"/api/patients/{pid}/sessions", json={"exercise": "measure_range", "device": "tcp://x"})
        assert r.status_code == 422 and "udp://HOST:PORT" in r.json()["fields"]["device"]


def test_a_session_on_the_udp_emulator(sqlite_clinic):
    import exorehab as ex
    from exorehab.console import exercises

    robot = ex.robots.ets_marse()
    with sqlite_clinic.client("ana") as c:
        pid = c.post("/api/patients", json=PATIENT).json()["id"]
        rom = {"elbow_fe": PATIENT["range_of_motion"]["elbow_fe"]}
        q0 = exercises.start_posture(robot, rom)
        q0[3] = 40 * 3.141592653589793 / 180  # the exercise starts at its low end
        # The emulated device declares 500 Hz (a device's HELLO gives its rate; the session follows it).
        # A stall of the loop or of the emulator's thread by more than a period plus 10 ms is a
        # supervisor fault, as it must be: LateReading (the reading came late), SequenceGap (readings
        # were skipped while the loop stalled) or Stale (the emulator stalled); this shared 2-core VM
        # stalls that long in its slow windows. This test is about the console's path to a UDP device,
        # not about this VM's timing (the runtime's own tests and `exorehab perf rt` are): a session that
        # still ends on one of these timing faults, and only on them, is run again (at most four in
        # all); any other end fails at once.
        timing = ("LateReading", "SequenceGap", "Stale")
        attempts = []
        for _attempt in range(4):
            emu = ex.runtime.DeviceEmulator(robot, "127.0.0.1", 0, q0=q0, scenario={"control_rate_hz": 500.0})
            try:
                s = _session(c, pid, device=f"udp://{emu.address}")
                assert c.post(f"/api/sessions/{s['id']}/start").status_code == 200
                end = _wait_end(c, s["id"])
            finally:
                served = emu.stop()
            attempts.append({"fault": end.get("fault"), "metrics": end.get("metrics"), "served": served})
            if not (end["status"] == "failed" and str(end.get("fault")).startswith(timing)):
                break
        assert end["status"] == "completed", ({k: end.get(k) for k in ("status", "reason", "error")}, attempts)
        m = end["metrics"]
        assert served["commands"] > 1000 and m["repetitions_done"] == 1
        # The session followed the device's declared rate: its recording's device timestamps (the
        # emulator's own clock, not wall time) are 2 ms apart, a repeated reading aside.
        t = ex.log.read(sqlite_clinic.data_dir / "recordings" / end["recording"]).t
        assert abs(float(np.median(np.diff(t))) - 1 / 500.0) < 1e-9


def test_a_restart_mid_session_marks_it_interrupted_and_keeps_its_recording(tmp_path):
    from console_services import Clinic

    from exorehab.console.app import Config, create_app

    clinic = Clinic(tmp_path / "data", None)
    with clinic.client("ana") as c:
        pid = c.post("/api/patients", json=PATIENT).json()["id"]
        s = _session(c, pid)
        c.post(f"/api/sessions/{s['id']}/start")
        time.sleep(1.0)
        # The server dies: its loop thread with it (what a kill -9 leaves: a session marked running).
        lv = clinic.console.live.get(s["id"])
        lv.runtime.estop()
        time.sleep(0.05)
        lv.runtime.quit()
        from exorehab.console.db import SessionStatus, TherapySession

        with clinic.console.db() as db:
            db.get(TherapySession, s["id"]).status = SessionStatus.running
            db.commit()
        clinic.console.live.sessions.clear()
    again = create_app(Config(data_dir=tmp_path / "data"))
    assert again.state.console.recovered == [s["id"]]
    with again.state.console.db() as db:
        ts = db.get(TherapySession, s["id"])
        assert ts.status == SessionStatus.interrupted and "recording up to then is kept" in ts.message
        assert ts.metrics["cycles"] > 1000 and (tmp_path / "data" / "recordings" / ts.recording).exists()


def test_deleting_a_patient_deletes_their_sessions_and_recordings(sqlite_clinic):
    with sqlite_clinic.client("ana") as c:
        pid = c.post("/api/patients", json=PATIENT).json()["id"]
        s = _session(c, pid)
        c.post(f"/api/sessions/{s['id']}/start")
        _wait_end(c, s["id"])
        assert list((sqlite_clinic.data_dir / "recordings").glob("*.mcap"))
        r = c.delete(f"/api/patients/{pid}")
        assert r.status_code == 200 and r.json()["recordings_removed"] == 1
        assert c.get(f"/api/patients/{pid}").status_code == 404
        assert c.get(f"/api/sessions/{s['id']}").status_code == 404
        assert not list((sqlite_clinic.data_dir / "recordings").glob("*.mcap"))


def test_a_database_that_cannot_be_opened_stops_the_console_with_the_reason(tmp_path):
    from exorehab.console.app import Config, create_app

    bad = tmp_path / "data"
    bad.mkdir()
    (bad / "console.sqlite").write_bytes(b"this is not a database" * 100)
    with pytest.raises(ValueError, match="cannot be opened or migrated"):
        create_app(Config(data_dir=bad))
    with pytest.raises(ValueError, match="cannot be opened or migrated"):
        create_app(Config(data_dir=tmp_path / "d2", database_url="postgresql+psycopg://u:secret@127.0.0.1:9/x"))


def test_a_live_page_can_estop_after_its_sign_in_is_gone(sqlite_clinic):
    """A page showing a live session holds the session's e-stop key (the socket's hello, signed-in
    viewers only): an e-stop sent with it stops the arm with no sign-in and no database on its path,
    so a page watched past the sign-in's idle timeout, or after signing out, can always e-stop."""
    with sqlite_clinic.client("ana") as c:
        pid = c.post("/api/patients", json=PATIENT).json()["id"]
        params = {"low_deg": 40, "high_deg": 70, "speed_deg_s": 20, "repetitions": 10}
        presc = c.post(f"/api/patients/{pid}/prescriptions", json={"exercise": "elbow_flexion", "params": params})
        presc = presc.json()
        sid = c.post(f"/api/patients/{pid}/sessions", json={"prescription_id": presc["id"]}).json()["id"]
        assert c.post(f"/api/sessions/{sid}/start").status_code == 200
        _wait_mode(c, sid, ("ramp_in", "running"))
        with c.websocket_connect(f"/api/sessions/{sid}/live", headers={"origin": "http://testserver"}) as ws:
            hello = ws.receive_json()
        key = hello["estop_key"]
        assert len(key) >= 32
        # The patient's screen (its view key) gets no e-stop key.
        view_key = c.get(f"/api/sessions/{sid}").json().get("view_key")
        if view_key:
            url, origin = f"/api/sessions/{sid}/live?key={view_key}", {"origin": "http://testserver"}
            with c.websocket_connect(url, headers=origin) as ws:
                assert "estop_key" not in ws.receive_json()
        # The sign-in is gone (signed out: the same as timed out for the server).
        assert c.post("/api/logout").status_code == 200
        c.headers.pop("X-CSRF-Token", None)
        assert c.post(f"/api/sessions/{sid}/estop").status_code in (401, 403), "no key, no sign-in: refused"
        r = c.post(f"/api/sessions/{sid}/estop", headers={"X-Estop-Key": "x" * 43})
        assert r.status_code in (401, 403), "a wrong key is no key"
        r = c.post(f"/api/sessions/{sid}/estop", headers={"X-Estop-Key": key})
        assert r.status_code == 200, r.text
        assert r.json()["server_us"] > 0
        # Signed in again (the same app: leaving the client would shut the console down).
        from console_services import PASSWORDS

        r = c.post("/api/login", json={"username": "ana", "password": PASSWORDS["ana"]})
        c.headers["X-CSRF-Token"] = r.json()["csrf"]
        live = _wait_mode(c, sid, "safe")
        assert live["runtime"]["mode"] == "safe"
        c.post(f"/api/sessions/{sid}/stop")
        assert _wait_end(c, sid)["fault"] == "Estop"
        entries = sqlite_clinic.client("admin").get("/api/audit").json()["entries"]
        assert any(e["action"] == "session.estop" and e["target"] == f"session:{sid}" for e in entries)
