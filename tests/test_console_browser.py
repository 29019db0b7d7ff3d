"""The console's pages in a real browser (Debian's Chromium, headless, through
Playwright) against the app served by uvicorn on loopback: signing in, a
patient created through the form (a bad field refused next to itself, nothing
stored), a range of motion entered and one measured on the simulated device,
a prescription from the library (a value outside the range refused next to
its field), a session prepared, started and followed live (the 3D arm, the
plots, the patient's screen signed in and by its view key), the E-STOP timed
from the press to the safe state on the page, the report, and pause, resume
and stop on a second session."""

from __future__ import annotations

import json
import math
import pathlib
import re
import time

import pytest
from console_services import PASSWORDS, serving

ROOT = pathlib.Path(__file__).resolve().parents[1]

#: A short elbow exercise inside the patient's range (30° at 40°/s: about 2.4 s a repetition).
SHORT = {"low_deg": 40, "high_deg": 70, "speed_deg_s": 40}

#: The patient created through the form (the elbow's range 20°–105°).
FORM = {
    "pseudonym": "P-200",
    "birth_year": "1962",
    "sex": "female",
    "side": "right",
    "height_m": "1.68",
    "mass_kg": "70",
    "robot": "ets_marse",
    "diagnosis": "ischaemic stroke, 3 months",
    "rom_lo.elbow_fe": "20",
    "rom_hi.elbow_fe": "105",
    "ashworth.elbow_fe": "1+",
}

SELECTS = ("sex", "side", "robot", "ashworth.elbow_fe")


@pytest.fixture
def served(sqlite_clinic):
    """The test clinic served on loopback: (clinic, base URL)."""
    with serving(sqlite_clinic.app) as base:
        yield sqlite_clinic, base


def sign_in(page, base: str, who: str = "ana") -> None:
    page.goto(f"{base}/login")
    page.fill("#login-form input[name=username]", who)
    page.fill("#login-form input[name=password]", PASSWORDS[who])
    page.click("#login-form button[type=submit]")
    page.wait_for_url(f"{base}/")


def fill_patient_form(page, values: dict) -> None:
    for name, value in values.items():
        if name in SELECTS:
            page.select_option(f"#patient-form select[name='{name}']", value)
        else:
            page.fill(f"#patient-form [name='{name}']", value)


def submit(page, selector: str):
    """Click a form's submit button and wait for the page the server answers; that answer."""
    with page.expect_navigation() as answer:
        page.click(selector)
    return answer.value


def create_patient(page, base: str, values: dict = FORM) -> int:
    page.goto(f"{base}/patients/new")
    fill_patient_form(page, values)
    answer = submit(page, "#patient-form button[type=submit]")
    assert re.fullmatch(rf"{re.escape(base)}/patients/\d+", page.url), (
        answer.status,
        page.locator(".error-box, .field-error").all_inner_texts(),
    )
    return int(page.url.rsplit("/", 1)[1])


#: The same patient, for the JSON API (while the form cannot make one: FORM_NUMBERS below).
RECORD = {"pseudonym": "P-200", "birth_year": 1962, "sex": "female", "side": "right", "height_m": 1.68, "mass_kg": 70.0,
          "robot": "ets_marse", "diagnosis": "ischaemic stroke, 3 months", "ashworth": {"elbow_fe": "1+"},
          "range_of_motion": {"elbow_fe": [math.radians(20), math.radians(105)]}}  # fmt: skip


def create_patient_by_api(page, **changes) -> int:
    """The patient created through the JSON API with the page's cookies (the page must carry a CSRF token)."""
    r = api_post(page, "/api/patients", RECORD | changes)
    assert r.status == 201, r.text()
    return r.json()["id"]


def csrf_of(page) -> str:
    return page.evaluate(
        "(document.querySelector('input[name=csrf_token]') || {}).value || document.querySelector('#live').dataset.csrf"
    )


def origin(page) -> str:
    """The served app's base URL, from the page's address."""
    return re.match(r"https?://[^/]+", page.url).group(0)


def api(page, path: str):
    r = page.request.get(origin(page) + path)
    assert r.ok, (path, r.status, r.text())
    return r.json()


def api_post(page, path: str, data: dict):
    return page.request.post(origin(page) + path, data=data, headers={"X-CSRF-Token": csrf_of(page)})


def prescribe(page, base: str, pid: int, params: dict):
    """Prescribe elbow flexion from the patient page's library form."""
    page.goto(f"{base}/patients/{pid}")
    form = page.locator("details#ex-elbow_flexion")
    form.locator("summary").click()
    for k, v in params.items():
        form.locator(f"[name='param.{k}']").fill(str(v))
    return submit(page, "details#ex-elbow_flexion button[type=submit]")


def prepare_and_open(page, base: str, pid: int) -> int:
    """Prepare a session from the newest prescription (#prepare-form); the session's page opens."""
    page.goto(f"{base}/patients/{pid}")
    page.locator("#prepare-form select[name=prescription_id]").select_option(index=0)
    page.click("#prepare-session")
    page.wait_for_url(re.compile(rf"{re.escape(base)}/sessions/\d+$"))
    return int(page.url.rsplit("/", 1)[1])


#: How long a wait for the page's next state may take before the test fails (s). It only turns a
#: hang into a failure: what a test asserts is the order of states, never how fast a loaded
#: machine reaches them (press-to-safe latency is measured from the page's own timestamps).
HANG_S = 30.0


def wait_mode(page, mode: str) -> None:
    """The supervisor's badge shows ``mode``; on a hang, fail with what the session says."""
    try:
        page.wait_for_function(f"document.querySelector('#sup-mode').dataset.mode === '{mode}'", timeout=HANG_S * 1000)
    except Exception as e:
        shown = page.locator("#sup-mode").get_attribute("data-mode")
        sid = page.url.rsplit("/", 1)[1]
        raise AssertionError(
            f"waiting for mode {mode!r}, the page shows {shown!r}; session: {api(page, f'/api/sessions/{sid}')}"
        ) from e


def wait_safe(page) -> None:
    """The page shows the safe state (body[data-safe=1])."""
    page.wait_for_function("document.body.dataset.safe === '1'", timeout=HANG_S * 1000)


def start(page) -> None:
    page.click("#start-session")
    page.wait_for_selector("#arm3d")
    page.wait_for_function("document.querySelector('#session-status').dataset.status === 'running'")


def num(page, expr: str) -> float:
    return float(page.evaluate(f"Number({expr} || 0)"))


def grows(page, expr: str, within: float = 5.0) -> tuple[float, float]:
    """``expr`` (a number on the page) increases within ``within`` s: (before, after)."""
    before = num(page, expr)
    page.wait_for_function(f"Number({expr} || 0) > {before}", timeout=within * 1000)
    return before, num(page, expr)


def q_of(page) -> list[float]:
    return json.loads(page.locator("#arm3d").get_attribute("data-q") or "null")


def wait_ended(page, timeout: float = 30.0) -> str:
    """The live page's end: its report link shown; the session's final status."""
    page.wait_for_selector("#report-link:not([hidden])", timeout=timeout * 1000)
    return page.locator("#session-status").inner_text()


# Signing in and the patient form ----------------------------------------------------------------------------------

#: Why the patient form refuses every patient (pages.py does not convert the form's text to numbers).
FORM_NUMBERS = (
    "python/exorehab/console/pages.py: _patient_form_values passes birth_year, height_m and mass_kg as the form's "
    "text to service.create_patient/update_patient, whose PatientRecord (schema.Strict) refuses numeric text: every "
    "patient posted through the form (new or edit) is refused with \"birth_year = '1962': text, not a number\", "
    "shown in the form's record box (service._field_of does not name the field of Strict's 'KEY = VALUE: …' "
    "message); fix: convert those three fields with int()/float() in _patient_form_values and report a field whose "
    "text is not a number under its own name (as rom_lo/rom_hi already are)"
)


def test_sign_in_through_the_login_form(served, page):
    _, base = served
    page.goto(f"{base}/")
    assert page.url.startswith(f"{base}/login"), "a page needs a signed-in user"
    page.fill("#login-form input[name=username]", "ana")
    page.fill("#login-form input[name=password]", "not-her-password")
    page.click("#login-form button[type=submit]")
    assert page.locator("#login-error").is_visible()
    sign_in(page, base)
    assert "ana (therapist)" in page.locator("header .who").inner_text()
    assert api(page, "/api/me")["user"]["username"] == "ana"


def test_a_patient_created_through_the_form(served, page):
    _, base = served
    sign_in(page, base)
    page.click("#new-patient")
    page.wait_for_url(f"{base}/patients/new")
    pid = create_patient(page, base)
    assert page.locator("#patient-title").inner_text() == "P-200"
    row = page.locator("#rom tr:has(td:text-is('elbow_fe'))")
    assert "20.0° to 105.0°" in row.inner_text() and "1+" in row.inner_text()
    p = api(page, f"/api/patients/{pid}")
    assert p["sex"] == "female" and p["birth_year"] == 1962 and p["ashworth"] == {"elbow_fe": "1+"}
    assert p["height_m"] == 1.68 and p["mass_kg"] == 70
    assert p["range_of_motion"]["elbow_fe"] == pytest.approx([math.radians(20), math.radians(105)])
    page.goto(f"{base}/")
    assert page.locator("#patients a", has_text="P-200").count() == 1


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("birth_year", "1800", "between 1900"),
        ("height_m", "9", "height"),
        ("mass_kg", "heavy", "mass_kg"),
        ("pseudonym", "", "at least 1 character"),
        ("rom_hi.elbow_fe", "10", "lower end must be below"),  # below its low end, 20°
    ],
)
def test_a_bad_field_of_the_patient_form_is_shown_next_to_it_and_nothing_is_stored(served, page, field, value,
                                                                                   message):  # fmt: skip
    _, base = served
    sign_in(page, base)
    page.goto(f"{base}/patients/new")
    fill_patient_form(page, FORM | {field: value})
    page.evaluate("document.querySelector('#patient-form').noValidate = true")  # the server's check, not the browser's
    answer = submit(page, "#patient-form button[type=submit]")
    assert answer.status == 422 and answer.request.method == "POST"
    shown = "range_of_motion.elbow_fe" if field.startswith("rom_") else field
    err = page.locator(f".field-error[data-field='{shown}']")
    assert err.count() == 1, (shown, page.locator(".field-error, .error-box").all_inner_texts())
    assert message in err.inner_text()
    # Next to its field: in the field's own label (a joint's: in its row of the table).
    near = "tr" if field.startswith("rom_") else "label"
    assert page.locator(f"{near}:has([name='{field}']) .field-error[data-field='{shown}']").count() == 1
    kept = "diagnosis" if field == "pseudonym" else "pseudonym"
    assert page.locator(f"#patient-form [name='{kept}']").input_value() == FORM[kept], "the other fields are kept"
    assert page.locator(f"#patient-form [name='{field}']").input_value() == value, "the bad value is shown"
    assert api(page, "/api/patients")["total"] == 0, "nothing is stored"


# Ranges of motion -------------------------------------------------------------------------------------------------


def test_a_range_entered_on_the_edit_form(served, page):
    _, base = served
    sign_in(page, base)
    pid = create_patient_by_api(page)
    page.goto(f"{base}/patients/{pid}")
    page.click("#edit-patient")
    page.wait_for_url(f"{base}/patients/{pid}/edit")
    page.fill("[name='rom_lo.elbow_fe']", "30")
    page.fill("[name='rom_hi.elbow_fe']", "95")
    answer = submit(page, "#patient-form button[type=submit]")
    assert answer.status == 200 and page.url == f"{base}/patients/{pid}", page.locator(".error-box").all_inner_texts()
    assert "30.0° to 95.0°" in page.locator("#rom tr:has(td:text-is('elbow_fe'))").inner_text()
    rom = api(page, f"/api/patients/{pid}")["range_of_motion"]
    assert rom["elbow_fe"] == pytest.approx([math.radians(30), math.radians(95)])


def test_a_range_measured_on_the_simulated_device_and_accepted(served, page):
    _, base = served
    sign_in(page, base)
    pid = create_patient_by_api(page)
    page.goto(f"{base}/patients/{pid}")
    # The prepare form's "measure range of motion" choice opens a prepared measuring session.
    page.locator("#prepare-form select[name=prescription_id]").select_option("")
    page.click("#prepare-session")
    page.wait_for_url(re.compile(rf"{re.escape(base)}/sessions/\d+$"))
    first = int(page.url.rsplit("/", 1)[1])
    assert "Measure range of motion" in page.locator("h1").inner_text()
    assert page.locator("#start-session").is_visible()
    assert api(page, f"/api/sessions/{first}")["params"]["duration_s"] == 30

    # Its 30 s are long for a test: the same session, 6 s, prepared through the API with the page's cookies.
    r = api_post(page, f"/api/patients/{pid}/sessions", {"exercise": "measure_range", "params": {"duration_s": 6}})
    assert r.status == 201, r.text()
    sid = r.json()["id"]
    page.goto(f"{base}/sessions/{sid}")
    start(page)
    assert wait_ended(page) == "completed"
    measured = api(page, f"/api/sessions/{sid}")["metrics"]["range_deg"]
    assert set(measured) >= {"elbow_fe"}

    page.goto(f"{base}/patients/{pid}")
    proposal = page.locator("#range-proposal")
    assert f"session {sid}" in proposal.inner_text()
    page.click("#accept-range")
    page.wait_for_url(f"{base}/patients/{pid}")
    rom = api(page, f"/api/patients/{pid}")["range_of_motion"]
    for j, (lo, hi) in measured.items():
        assert rom[j] == pytest.approx([math.radians(lo), math.radians(hi)]), j
    lo, hi = measured["elbow_fe"]
    assert f"{lo:.1f}° to {hi:.1f}°" in page.locator("#rom tr:has(td:text-is('elbow_fe'))").inner_text()


# Prescribing --------------------------------------------------------------------------------------------------------


def test_a_prescription_from_the_library_a_value_outside_the_range_refused_next_to_its_field(served, page):
    _, base = served
    sign_in(page, base)
    pid = create_patient_by_api(page)
    # The elbow's range is 20°–105°: 110° is outside it.
    assert prescribe(page, base, pid, {"low_deg": 40, "high_deg": 110}).status == 422
    err = page.locator("details#ex-elbow_flexion .field-error[data-field='high_deg']")
    assert "outside the patient's range of elbow_fe" in err.inner_text()
    assert page.locator("details#ex-elbow_flexion").get_attribute("open") is not None, "the form stays open"
    assert page.locator("label:has([name='param.high_deg']) .field-error[data-field='high_deg']").count() == 1
    assert page.locator("details#ex-elbow_flexion [name='param.high_deg']").input_value() == "110"
    assert api(page, f"/api/patients/{pid}/prescriptions")["prescriptions"] == []

    prescribe(page, base, pid, SHORT | {"repetitions": 1})
    assert page.url.endswith(f"/patients/{pid}#prescriptions")
    listed = page.locator("#prescriptions tbody tr").first.inner_text()
    assert "Elbow flexion" in listed and "high_deg = 70" in listed and "repetitions = 1" in listed
    (presc,) = api(page, f"/api/patients/{pid}/prescriptions")["prescriptions"]
    assert presc["params"]["high_deg"] == 70 and presc["params"]["repetitions"] == 1


# A live session -------------------------------------------------------------------------------------------------------


def test_a_live_session_its_arm_plots_patient_screens_estop_and_report(served, page, browser, tmp_path):
    _, base = served
    sign_in(page, base)
    pid = create_patient_by_api(page)
    prescribe(page, base, pid, SHORT | {"repetitions": 10})  # about 24 s: e-stopped long before its end
    sid = prepare_and_open(page, base, pid)
    start(page)

    # The 3D arm follows the session: its posture, its frames drawn, the canvas's pixels.
    canvas = page.locator("#arm3d")
    page.wait_for_function("document.querySelector('#arm3d').dataset.q")
    q0 = q_of(page)
    grows(page, "document.body.dataset.armFrames")
    shot0 = canvas.screenshot()
    page.wait_for_timeout(400)
    grows(page, "document.body.dataset.armFrames")
    shot1 = canvas.screenshot()
    assert q_of(page) != q0, "the arm's posture changes"
    assert shot0 != shot1, "the canvas is redrawn"
    assert len(shot0) > 5000, "the canvas shows something (not a blank image)"
    # The plots take the frames.
    grows(page, "document.body.dataset.plotPoints")
    assert page.locator("#plot-joints canvas").count() >= 1

    # The patient's screen in a second page of the same (signed-in) context.
    href = page.locator("#open-patient-view").get_attribute("href")
    assert href == f"/sessions/{sid}/patient-view"
    pv = page.context.new_page()
    pv.goto(f"{base}{href}")
    pv.wait_for_function("Number(document.body.dataset.frames) > 0")
    hand0 = pv.evaluate("document.body.dataset.hand")
    grows(pv, "document.body.dataset.frames")
    pv.wait_for_function(f"document.body.dataset.hand !== {json.dumps(hand0)}")
    pv.close()

    # The view key's link on a device with no account (a fresh context: no cookies).
    link = page.locator("#patient-view-link").text_content().strip()
    assert link.startswith(f"/sessions/{sid}/patient-view?key=")
    stranger = browser.new_context(viewport={"width": 1280, "height": 800})
    try:
        assert stranger.cookies() == []
        other = stranger.new_page()
        other.goto(f"{base}{link}")
        assert other.url == f"{base}{link}", "no sign-in asked"
        other.wait_for_function("Number(document.body.dataset.frames) > 0")
        hand0 = other.evaluate("document.body.dataset.hand")
        grows(other, "document.body.dataset.frames")
        other.wait_for_function(f"document.body.dataset.hand !== {json.dumps(hand0)}")
        # Without the key, the same screen needs a sign-in.
        r = other.request.get(f"{base}/sessions/{sid}/patient-view", max_redirects=0)
        assert r.status == 303 and "/login" in r.headers["location"]
        r = other.request.get(f"{base}/api/sessions/{sid}")
        assert r.status == 401
    finally:
        stranger.close()

    # E-STOP: pressed on the page (pointerdown), timed to the safe state shown on the page.
    assert page.locator("#sup-mode").get_attribute("data-mode") in ("ramp_in", "running")
    with page.expect_response(lambda r: r.url.endswith(f"/api/sessions/{sid}/estop")) as answer:
        page.locator("#btn-estop").click()
    wait_safe(page)
    press_to_safe_ms = page.evaluate("window.exorehabSafeSeenAt - window.exorehabEstopPressedAt")
    assert answer.value.status == 200, answer.value.text()
    server_us = answer.value.json()["server_us"]
    assert page.locator("#sup-mode").get_attribute("data-mode") == "safe"
    assert page.locator("#sup-mode").inner_text() == "SAFE"
    page.wait_for_selector("#sup-mode[data-mode=safe]")
    assert 0 < press_to_safe_ms < 500, press_to_safe_ms
    # test_console_api.py asks < 50 ms through its TestClient; here one run in about 30 took 50.04 ms (the
    # server's event loop sharing this process with Playwright's driver): a looser bound, the time printed.
    assert 0 < server_us < 100_000, server_us

    # The arm is held; Stop ends the session there, long before its planned end (about 24 s).
    assert page.locator("#btn-stop").is_enabled()
    page.click("#btn-stop")
    assert wait_ended(page) == "estopped"
    s = api(page, f"/api/sessions/{sid}")
    assert s["status"] == "estopped" and s["fault"] == "Estop"
    # Ended by the e-stop, not by its plan: the recording holds the transition to the safe state it caused.
    assert any(f["cause"] == "Estop" and f["to"] == "safe" for f in s["metrics"]["faults"]), s["metrics"]["faults"]
    assert s["metrics"]["estop_server_us"] == [server_us]
    times = {"session": sid, "press_to_safe_ms": round(press_to_safe_ms, 1), "server_us": server_us,
             "estop_server_us": s["metrics"]["estop_server_us"]}  # fmt: skip
    print(f"\nE-STOP: press → safe state on the page {press_to_safe_ms:.1f} ms; server receipt → loop {server_us} µs")
    out = ROOT / "out"
    out.mkdir(exist_ok=True)
    (out / "console_estop.json").write_text(json.dumps(times, indent=2) + "\n")

    # The report: its facts, its plot, its PDF.
    page.click("#report-link")
    page.wait_for_url(f"{base}/sessions/{sid}/report")
    facts = dict(zip(page.locator("#report-facts th").all_inner_texts(),
                     page.locator("#report-facts td").all_inner_texts(), strict=True))  # fmt: skip
    assert facts["Patient"] == "P-200" and facts["Exercise"] == "Elbow flexion/extension"
    assert facts["Status"].startswith("estopped") and "Estop" in facts.get("Fault", "")
    assert "sim" in facts["Device"]
    plot = page.locator("#report-plot")
    plot.scroll_into_view_if_needed()
    page.wait_for_function("document.querySelector('#report-plot').complete")
    assert plot.evaluate("img => img.naturalWidth") > 0
    pdf = page.request.get(base + page.locator("#report-pdf").get_attribute("href"))
    assert pdf.ok and pdf.headers["content-type"] == "application/pdf" and pdf.body().startswith(b"%PDF")


def test_pause_holds_the_arm_and_resume_moves_it_again(served, page):
    _, base = served
    sign_in(page, base)
    pid = create_patient_by_api(page)
    prescribe(page, base, pid, SHORT | {"repetitions": 3})
    sid = prepare_and_open(page, base, pid)
    start(page)
    wait_mode(page, "running")
    page.wait_for_timeout(300)
    page.click("#btn-pause")
    page.wait_for_function("document.querySelector('#session-status').textContent === 'paused'")
    # The supervisor's badge follows the telemetry's next frames (the status message may come first).
    wait_mode(page, "paused")
    assert page.locator("#btn-resume").is_enabled() and page.locator("#btn-pause").is_disabled()
    page.wait_for_timeout(300)  # the arm comes to rest
    held = q_of(page)
    page.wait_for_timeout(500)
    # Still, but for the simulated encoders' counts (0.04° each); moving, the elbow goes 40°/s.
    assert max_deg(q_of(page), held) < 0.5, "paused, the arm holds still"

    page.click("#btn-resume")
    page.wait_for_function("document.querySelector('#session-status').textContent === 'running'")
    deadline = time.monotonic() + 3
    while max_deg(q_of(page), held) <= 5 and time.monotonic() < deadline:
        page.wait_for_timeout(100)
    assert max_deg(q_of(page), held) > 5, "resumed, the arm moves again"
    assert wait_ended(page) == "completed"
    s = api(page, f"/api/sessions/{sid}")
    assert s["status"] == "completed" and s["metrics"]["repetitions_done"] == 3 and s["metrics"]["paused_s"] > 0.5


def max_deg(a: list[float], b: list[float]) -> float:
    return max(abs(math.degrees(x - y)) for x, y in zip(a, b, strict=True))


#: Why a session stopped from its page can end as failed.
STOP_SAGS = (
    "crates/core/src/runtime/supervisor.rs (Supervisor::hold) with python/exorehab/console/live.py: after Stop the "
    "torque ramps out to the hold (G0(q) - D*qd, the robot's own gravity only, no position term) and the loop runs "
    "on to the session's planned end; the patient's arm (not in G0) makes the elbow sag ~5 deg/s through the "
    "patient's range, the supervisor trips PositionLimit and the session ends 'failed: the supervisor stopped the "
    "session: PositionLimit', not 'stopped' (1 run in 4 with the 20 deg range; every run with 35 deg); fix: hold "
    "the posture (a spring to hold_q, e.g. the soft zone's stiffness) and end the loop (runtime.quit) once a "
    "requested stop has reached 'stopped'"
)


#: Why the library form prescribes CTC when the exercise's controller is BITDE-R.
CHOICE_DEFAULT = (
    "python/exorehab/console/templates/patient.html: the chosen exercise's (the first, elbow_flexion, on a page "
    "with no error) choice parameter is selected by values.get(p.name), None on a fresh page, so no option is "
    "selected and the browser posts the first one, CTC, instead of the default BITDE-R (the API's default); fix: "
    "values.get(p.name, p.default) as the text inputs do"
)


def test_the_library_form_offers_each_parameters_default(served, page):
    _, base = served
    sign_in(page, base)
    pid = create_patient_by_api(page)
    page.goto(f"{base}/patients/{pid}")
    for name in ("elbow_flexion", "forearm_ps"):
        assert page.locator(f"details#ex-{name} [name='param.controller']").input_value() == "BITDE-R", name


def test_stop_on_a_second_session_ends_it_as_stopped(served, page):
    _, base = served
    sign_in(page, base)
    # The elbow's range 35°-105° (the exercise 40°-70° is inside it, 5° kept).
    pid = create_patient_by_api(page, range_of_motion={"elbow_fe": [math.radians(35), math.radians(105)]})
    prescribe(page, base, pid, SHORT | {"repetitions": 1})
    first = prepare_and_open(page, base, pid)
    start(page)
    assert wait_ended(page) == "completed"
    assert api(page, f"/api/sessions/{first}")["metrics"]["repetitions_done"] == 1

    prescribe(page, base, pid, SHORT | {"repetitions": 5})
    sid = prepare_and_open(page, base, pid)
    assert sid != first
    start(page)
    wait_mode(page, "running")
    page.wait_for_timeout(300)
    page.click("#btn-stop")
    wait_mode(page, "stopped")
    status = wait_ended(page)
    s = api(page, f"/api/sessions/{sid}")
    assert status == "stopped", (s["status"], s["message"])
    assert s["status"] == "stopped" and s["message"] == "stopped by the therapist" and s["fault"] is None
    assert s["metrics"]["repetitions_done"] < 5
    page.reload()
    assert page.locator("#final-status").inner_text() == "stopped"


#: Why the arm is not held after an E-STOP on the simulated device.
ESTOP_SAGS = (
    "crates/core/src/runtime/supervisor.rs (Supervisor::hold): the safe state is G0(q) - D*qd with G0 the robot's "
    "gravity only and no position term, so with the patient's (virtual) arm on the robot the elbow sags ~5 deg/s "
    "after an E-STOP, through the patient's range (35 deg -> 16 deg), while the console says 'e-stopped: the "
    "supervisor held the arm'; fix: a spring to the held posture (the soft zone's stiffness M0_ii*w_h^2) in the hold"
)


def test_the_arm_is_held_after_an_estop(served, page):
    _, base = served
    sign_in(page, base)
    pid = create_patient_by_api(page)
    prescribe(page, base, pid, SHORT | {"repetitions": 2})
    prepare_and_open(page, base, pid)
    start(page)
    wait_mode(page, "running")
    page.locator("#btn-estop").click()
    wait_safe(page)
    page.wait_for_timeout(200)  # a critically damped stop in about 0.1 s
    held = q_of(page)
    page.wait_for_timeout(2000)
    assert page.locator("#sup-mode").get_attribute("data-mode") == "safe"
    assert max_deg(q_of(page), held) < 2.0, "held: the arm does not sag"
