"""The console's security, on a real database (SQLite and PostgreSQL): who
sees what on every route (enumerated from the app, so a route added later
without its check fails here), CSRF on every state-changing route, sign-in
throttling, passwords never in clear, injection stored as text and shown
escaped, disabled accounts, an append-only audit log, the session cookie and
its idle timeout, the patient-view key and the live WebSocket.

Routes are taken from ``clinic.app.routes``; a route these tests do not know
gets a generic request (an empty body or form), which is enough to tell a
missing check: the answer must still be the refusal.
"""

from __future__ import annotations

import csv
import datetime as dt
import io
import json
import logging
import re

from console_services import PASSWORDS, PATIENT
from markupsafe import escape

#: The injection probes: SQL, HTML element, HTML attribute, template.
PROBES = ["'); DROP TABLE patients;--", "<script>alert(1)</script>", '" onmouseover="x', "{{7*7}}"]
#: A short elbow-flexion prescription (one repetition: a session runs in a few seconds on the simulated device).
PRESC = {"exercise": "elbow_flexion", "params": {"low_deg": 40, "high_deg": 70, "speed_deg_s": 40, "repetitions": 1}}
STATE_CHANGING = {"POST", "PUT", "PATCH", "DELETE"}
TABLES = {"users", "patients", "patient_access", "audit_log", "login_sessions", "prescriptions", "therapy_sessions"}


# Helpers -----------------------------------------------------------------------------------------------------------


def _routes(app, *, params=("pid", "sid"), methods=None):
    """(kind, method, path) of the app's routes with one of ``params`` in their path (kind: "http" or "ws")."""
    from fastapi.routing import APIRoute, APIWebSocketRoute

    out = []
    for path, r, verbs in _flat(app.routes):
        if params and not any(f"{{{p}}}" in path for p in params):
            continue
        if isinstance(r, APIRoute):
            out += [("http", m, path) for m in sorted(verbs) if methods is None or m in methods]
        elif isinstance(r, APIWebSocketRoute) and methods is None:
            out.append(("ws", "WS", path))
    return out


def _flat(routes):
    """(path, route, methods) of every route, through included routers (FastAPI keeps them as
    ``_IncludedRouter`` entries whose ``effective_candidates()`` are the routes as served)."""
    for r in routes:
        if hasattr(r, "effective_candidates"):
            yield from _flat(r.effective_candidates())
        elif hasattr(r, "original_route"):
            o = r.original_route
            yield r.path or o.path, o, set(getattr(r, "methods", None) or getattr(o, "methods", None) or ())
        else:
            yield r.path, r, set(getattr(r, "methods", None) or ())


def _fill(path: str, **values) -> str:
    def sub(m):
        name = m.group(1)
        assert name in values, f"{path}: no value for the path parameter {name!r} (a new route: teach the test)"
        return str(values[name])

    return re.sub(r"\{(\w+)\}", sub, path)


def _is_login_redirect(r) -> bool:
    return r.status_code in (302, 303, 307) and r.headers.get("location", "").startswith("/login")


def _ws(c, url, headers=None):
    """("open", first frame) or ("closed", close code) of a WebSocket connection."""
    from starlette.websockets import WebSocketDisconnect

    try:
        with c.websocket_connect(url, headers=dict(headers or {})) as ws:
            return "open", json.loads(ws.receive_text())
    except WebSocketDisconnect as e:
        return "closed", e.code


def _bare(clinic, who):
    """A signed-in client that sends no CSRF header by itself (its token in ``.csrf``)."""
    c = clinic.client(who)
    del c.headers["X-CSRF-Token"]
    return c


def _client_at(clinic, ip: str):
    from fastapi.testclient import TestClient

    return TestClient(clinic.app, base_url="http://testserver", client=(ip, 50000))


def _rows(clinic, *, skip=("login_sessions.last_seen",)):
    """Every row of every table (reflected, so a table added later is included), as text."""
    import sqlalchemy as sa

    md = getattr(clinic, "_reflected", None)
    if md is None:  # reflected once per clinic (the schema does not change during a test)
        md = clinic._reflected = sa.MetaData()
        md.reflect(clinic.console.engine)
    out = {}
    with clinic.console.engine.connect() as conn:
        for t in md.sorted_tables:
            cols = [c for c in t.columns if f"{t.name}.{c.name}" not in skip]
            out[t.name] = sorted(tuple(_text(v) for v in row) for row in conn.execute(sa.select(*cols)))
    return out


def _text(v) -> str:
    return json.dumps(v, ensure_ascii=False, sort_keys=True) if isinstance(v, dict | list) else str(v)


def _state(clinic, *, tables=None):
    rows = _rows(clinic)
    if tables is not None:
        rows = {k: v for k, v in rows.items() if k in tables}
    rows["recordings"] = sorted(p.name for p in (clinic.data_dir / "recordings").iterdir())
    rows["live"] = sorted(clinic.console.live.sessions)
    return rows


def _audit(clinic):
    from sqlalchemy import select

    from exorehab.console.db import AuditEntry

    with clinic.console.db() as s:
        return [(a.id, a.at.isoformat(), a.user_id, a.action, a.target, _text(a.detail))
                for a in s.scalars(select(AuditEntry).order_by(AuditEntry.id))]  # fmt: skip


def _view_key(clinic, sid):
    from exorehab.console.db import TherapySession

    with clinic.console.db() as s:
        return s.get(TherapySession, sid).view_key


def _wait_end(c, sid, timeout=30):
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        s = c.get(f"/api/sessions/{sid}").json()
        if s["status"] not in ("starting", "running", "paused"):
            return s
        time.sleep(0.1)
    raise AssertionError(f"session {sid} still {s['status']}")


def _world(c, *, run: bool, pseudonym="P-100"):
    """A patient of ``c``'s user with a prescription, a session run to its end on
    the simulated device (recording, metrics; if ``run``) and a prepared one."""
    r = c.post("/api/patients", json=PATIENT | {"pseudonym": pseudonym})
    assert r.status_code == 201, r.text
    pid = r.json()["id"]
    presc = c.post(f"/api/patients/{pid}/prescriptions", json=PRESC).json()["id"]
    w = {"pid": pid, "presc": presc, "pseudonym": pseudonym}
    if run:
        sid = c.post(f"/api/patients/{pid}/sessions", json={"prescription_id": presc}).json()["id"]
        assert c.post(f"/api/sessions/{sid}/start").status_code == 200
        end = _wait_end(c, sid)
        assert end["status"] == "completed" and end["recording"] and end["metrics"].get("range_deg"), end
        w["sid_done"] = sid
    w["sid_prep"] = c.post(f"/api/patients/{pid}/sessions", json={"prescription_id": presc}).json()["id"]
    return w


#: A full patient form (pages).
def _patient_form(**over):
    form = {"pseudonym": "P-100", "birth_year": "1960", "sex": "male", "height_m": "1.75", "mass_kg": "80",
            "side": "right", "diagnosis": "stroke", "notes": "", "robot": "ets_marse"}  # fmt: skip
    return form | over


def _bodies(w):
    """A plausible body per state-changing route (what its form or script sends)."""
    api = {
        "/api/patients": PATIENT | {"pseudonym": "P-NEW"},
        "/api/patients/{pid}": {"notes": "changed"},
        "/api/patients/{pid}/access": {"username": "ben"},
        "/api/patients/{pid}/prescriptions": PRESC,
        "/api/patients/{pid}/sessions": {"prescription_id": w["presc"]},
        "/api/users": {"username": "newuser", "password": "new-user-pass-1", "role": "therapist"},
        "/api/users/{uid}/password": {"password": "a-new-pass-123"},
    }
    pages = {
        "/patients/new": _patient_form(pseudonym="P-NEWPAGE"),
        "/patients/{pid}/edit": _patient_form(pseudonym=w["pseudonym"], diagnosis="edited"),
        "/patients/{pid}/range/accept": {"session_id": str(w.get("sid_done", w["sid_prep"]))},
        "/patients/{pid}/delete": {"confirm": w.get("confirm", w["pseudonym"])},
        "/patients/{pid}/share": {"username": "ben"},
        "/patients/{pid}/prescribe": {"exercise": "elbow_flexion", "param.low_deg": "40", "param.high_deg": "70"},
        "/patients/{pid}/sessions": {"prescription_id": str(w["presc"]), "device": "sim"},
        "/admin/users": {
            "action": "create",
            "username": "newpageuser",
            "password": "new-page-pass-1",
            "role": "therapist",
        },  # fmt: skip
    }
    return api, pages


def _send(c, method, template, url, w, *, csrf, query=None):
    """One request to a route as its page or script would send it, with ``csrf`` as the token (None: no token)."""
    api, pages = _bodies(w)
    if method == "GET":
        return c.get(url, params=query, follow_redirects=False)
    if template.startswith("/api/"):
        headers = {} if csrf is None else {"X-CSRF-Token": csrf}
        body = api.get(template, {}) if method != "DELETE" else None
        return c.request(method, url, json=body, headers=headers, params=query, follow_redirects=False)
    form = dict(pages.get(template, {}))
    if csrf is not None:
        form["csrf_token"] = csrf
    return c.request(method, url, data=form, params=query, follow_redirects=False)


#: Routes with a known bug (an xfail test each below); the sweep checks them there. None now.
KNOWN_UNCHECKED: set[tuple[str, str]] = set()


# 1. Who sees what ---------------------------------------------------------------------------------------------------


def test_no_route_tells_another_therapist_anything_of_a_patient_or_session(clinic):
    with clinic.client("ana") as ana:
        w = _world(ana, run=True)
        ben, eva, anon = clinic.client("ben"), clinic.client("eva"), clinic.client()
        routes = _routes(clinic.app)
        assert {("http", "GET", "/api/patients/{pid}"), ("http", "DELETE", "/api/patients/{pid}"),
                ("http", "GET", "/sessions/{sid}/recording.mcap"), ("http", "POST", "/patients/{pid}/share"),
                ("ws", "WS", "/api/sessions/{sid}/live")} <= set(routes), routes  # fmt: skip
        assert len(routes) >= 30, routes
        before = _state(clinic, tables=TABLES - {"audit_log", "login_sessions"})
        wrong = []
        for kind, method, template in routes:
            if (method, template) in KNOWN_UNCHECKED:
                continue
            sid = w["sid_done"] if method == "GET" or kind == "ws" else w["sid_prep"]
            ids = {"pid": w["pid"], "sid": sid, "fmt": "json"}
            missing = {"pid": 10**6, "sid": 10**6, "fmt": "json"}
            query = {"format": "csv"} if template == "/api/patients/{pid}/export" else None
            for who, c in (("ben", ben), ("eva", eva), ("anonymous", anon)):
                if kind == "ws":
                    got = _ws(c, _fill(template, **ids))
                    want = ("closed", 4401 if who == "anonymous" else 4404)
                    if got[0] != want[0] or got[1] != want[1]:
                        wrong.append(f"{who} {template}: {got}, want {want}")
                    continue
                r = _send(c, method, template, _fill(template, **ids), w, csrf=c.csrf, query=query)
                if who == "anonymous":
                    ok = r.status_code == 401 if template.startswith("/api/") else _is_login_redirect(r)
                    if not ok:
                        wrong.append(f"anonymous {method} {template}: {r.status_code} {r.text[:200]}")
                    continue
                if r.status_code != 404:
                    wrong.append(f"{who} {method} {template}: {r.status_code} {r.text[:200]}")
                    continue
                if w["pseudonym"].encode() in r.content:
                    wrong.append(f"{who} {method} {template}: the 404 names the patient")
                # The same answer as for an id that does not exist: nothing to tell them apart.
                r2 = _send(c, method, template, _fill(template, **missing), w, csrf=c.csrf, query=query)
                if r2.status_code != 404:
                    wrong.append(f"{who} {method} {template} (no such id): {r2.status_code}")
                elif template.startswith("/api/"):
                    a = r.json()["detail"].replace(str(ids.get("sid" if "{sid}" in template else "pid")), "N")
                    b = r2.json()["detail"].replace(str(10**6), "N")
                    if a != b:
                        wrong.append(f"{who} {method} {template}: {a!r} vs {b!r} for a missing id")
        assert not wrong, "\n".join(wrong)
        assert _state(clinic, tables=TABLES - {"audit_log", "login_sessions"}) == before, "nothing changed"
        # The same ids answer their owner and an administrator: the 404s above are the check, not bad ids.
        admin = clinic.client("admin")
        for kind, method, template in routes:
            if kind != "http" or method != "GET":
                continue
            url = _fill(template, pid=w["pid"], sid=w["sid_done"], fmt="json")
            for who, c in (("ana", ana), ("admin", admin)):
                r = c.get(url, follow_redirects=False)
                assert r.status_code == 200, (who, url, r.status_code, r.text[:200])
        for c in (ana, admin):
            assert _ws(c, f"/api/sessions/{w['sid_done']}/live")[0] == "open"
        # Listing and searching show none of ana's patients to the others.
        for c in (ben, eva):
            assert c.get("/api/patients").json() == {"total": 0, "patients": []}
            assert c.get("/api/patients", params={"q": "P-1"}).json()["total"] == 0
            assert w["pseudonym"] not in c.get("/", params={"q": "P"}).text
        assert admin.get("/api/patients").json()["total"] == 1


def test_another_therapist_cannot_probe_a_session_through_the_estop(sqlite_clinic):
    clinic = sqlite_clinic
    ana = clinic.client("ana")
    w = _world(ana, run=False)
    ben = clinic.client("ben")
    missing = ben.post("/api/sessions/999999/estop")
    assert missing.status_code == 404
    r = ben.post(f"/api/sessions/{w['sid_prep']}/estop")
    assert r.status_code == 404, r.text


def test_sharing_assigning_and_the_roles(clinic):
    ana, ben, eva, admin = (clinic.client(n) for n in ("ana", "ben", "eva", "admin"))
    w = _world(ana, run=False)
    pid = w["pid"]
    other = ana.post("/api/patients", json=PATIENT | {"pseudonym": "P-101"}).json()["id"]
    bens = ben.post("/api/patients", json=PATIENT | {"pseudonym": "P-200"}).json()["id"]
    # An administrator sees every patient.
    assert {p["pseudonym"] for p in admin.get("/api/patients").json()["patients"]} == {"P-100", "P-101", "P-200"}
    for p in (pid, other, bens):
        assert admin.get(f"/api/patients/{p}").status_code == 200
    # Only the owner (or an administrator) shares: ben, not shared with, gets 404; eva 404.
    assert ben.post(f"/api/patients/{pid}/access", json={"username": "ben"}).status_code == 404
    assert eva.post(f"/api/patients/{pid}/access", json={"username": "eva"}).status_code == 404
    # Shared with ben: ben reads and edits it, prescribes and prepares; does not delete nor share it.
    assert ana.post(f"/api/patients/{pid}/access", json={"username": "ben"}).status_code == 200
    assert ben.get(f"/api/patients/{pid}").status_code == 200
    r = ben.patch(f"/api/patients/{pid}", json={"notes": "seen by ben"})
    assert r.status_code == 200 and ana.get(f"/api/patients/{pid}").json()["notes"] == "seen by ben"
    assert ben.post(f"/api/patients/{pid}/prescriptions", json=PRESC).status_code == 201
    assert ben.get(f"/api/sessions/{w['sid_prep']}").status_code == 200
    assert ben.post(f"/api/patients/{pid}/access", json={"username": "eva"}).status_code == 403
    assert ben.delete(f"/api/patients/{pid}").status_code == 403
    assert [p["pseudonym"] for p in ben.get("/api/patients").json()["patients"]] == ["P-100", "P-200"]
    assert ben.get(f"/api/patients/{other}").status_code == 404
    # eva, the engineer, sees only what is assigned to her.
    assert eva.get("/api/patients").json()["total"] == 0
    assert eva.get(f"/api/patients/{pid}").status_code == 404
    assert ana.post(f"/api/patients/{pid}/access", json={"username": "eva"}).status_code == 200
    assert [p["id"] for p in eva.get("/api/patients").json()["patients"]] == [pid]
    assert eva.get(f"/api/patients/{other}").status_code == 404 and eva.get(f"/api/patients/{bens}").status_code == 404
    assert eva.get(f"/api/patients/{pid}").status_code == 200 and eva.get(f"/patients/{pid}").status_code == 200
    # ... cannot edit the record nor prescribe (403), by the API or the pages; cannot create, share or delete.
    before = ana.get(f"/api/patients/{pid}").json()
    assert eva.patch(f"/api/patients/{pid}", json={"notes": "engineer"}).status_code == 403
    r = eva.post(f"/patients/{pid}/edit", data=_patient_form(notes="engineer") | {"csrf_token": eva.csrf},
                 follow_redirects=False)  # fmt: skip
    assert r.status_code == 403
    assert eva.post(f"/api/patients/{pid}/prescriptions", json=PRESC).status_code == 403
    r = eva.post(f"/patients/{pid}/prescribe", data={"csrf_token": eva.csrf, "exercise": "elbow_flexion"},
                 follow_redirects=False)  # fmt: skip
    assert r.status_code == 403
    assert eva.post("/api/patients", json=PATIENT | {"pseudonym": "P-300"}).status_code == 403
    assert eva.post(f"/api/patients/{pid}/access", json={"username": "eva"}).status_code == 403
    assert eva.delete(f"/api/patients/{pid}").status_code == 403
    after = ana.get(f"/api/patients/{pid}").json()
    assert after == before, "nothing the engineer was refused changed the record"
    assert len(ana.get(f"/api/patients/{pid}/prescriptions").json()["prescriptions"]) == 2
    # ... but prepares a session for the assigned patient (API and page), with her own device and gains.
    r = eva.post(f"/api/patients/{pid}/sessions", json={"prescription_id": w["presc"], "device": "udp://127.0.0.7:5005",
                 "gains": {"k1": 12}, "max_speed_deg_s": 30})  # fmt: skip
    assert r.status_code == 201, r.text
    assert r.json()["device"] == "udp://127.0.0.7:5005" and r.json()["gains"] == {"k1": 12}
    r = eva.post(f"/patients/{pid}/sessions", data={"csrf_token": eva.csrf, "prescription_id": str(w["presc"]),
                 "device": "sim"}, follow_redirects=False)  # fmt: skip
    assert r.status_code == 303 and r.headers["location"].startswith("/sessions/")
    assert eva.post(f"/api/patients/{other}/sessions", json={"prescription_id": w["presc"]}).status_code == 404


# 2. CSRF -----------------------------------------------------------------------------------------------------------


def test_every_state_changing_route_refuses_a_missing_or_wrong_csrf_token_and_changes_nothing(clinic):
    routes = _routes(clinic.app, params=(), methods=STATE_CHANGING)
    paths = {p for _, _, p in routes}
    expected = {"/api/patients", "/api/patients/{pid}", "/api/sessions/{sid}/estop", "/api/users/{uid}/password",
                "/patients/{pid}/edit", "/admin/users", "/logout", "/api/logout", "/login", "/api/login"}  # fmt: skip
    assert expected <= paths, paths
    with clinic.client("admin") as admin:
        w = _world(admin, run=True)
        deleted = admin.post("/api/patients", json=PATIENT | {"pseudonym": "P-DEL"}).json()["id"]
        del admin.headers["X-CSRF-Token"]  # from here, each request sends the token it is given
        other_token = clinic.client("ana").csrf  # a valid token, of another session
        wrongs = [None, "", "wrong-token", admin.csrf + "x", other_token]
        ids = {"pid": w["pid"], "sid": w["sid_prep"], "uid": clinic.ids["ben"]}
        checked, bad = [], []
        for _, method, template in routes:
            if template in ("/login", "/api/login"):
                continue  # no session yet: test_the_sign_in_forms_own_csrf_protection
            over = {"pid": deleted} if "delete" in template or method == "DELETE" else {}
            url = _fill(template, **(ids | over))
            wo = w | ({"confirm": "P-DEL"} if over else {})
            for token in wrongs:
                before = _state(clinic)
                r = _send(admin, method, template, url, wo, csrf=token)
                if r.status_code != 403:
                    bad.append(f"{method} {template} token={token!r}: {r.status_code} {r.text[:200]}")
                elif "CSRF" not in r.text:
                    bad.append(f"{method} {template}: 403 but not for the token: {r.text[:200]}")
                if _state(clinic) != before:
                    bad.append(f"{method} {template} token={token!r}: the state changed")
            checked.append((method, template, url, wo))
        assert not bad, "\n".join(bad)
        # With the right token, each one is accepted: the refusals above were the token's.
        order = sorted(checked, key=lambda x: ("logout" in x[1], x[0] == "DELETE" or "delete" in x[1]))
        for method, template, url, wo in order:
            r = _send(admin, method, template, url, wo, csrf=admin.csrf)
            assert r.status_code != 403 and r.status_code < 500, (method, template, r.status_code, r.text[:300])
        assert admin.get("/api/me").status_code == 401, "signed out by the last one"
        with clinic.console.db() as s:
            from exorehab.console.db import Patient, TherapySession

            assert s.get(Patient, deleted) is None and s.get(Patient, w["pid"]).diagnosis == "edited"
            assert s.get(TherapySession, w["sid_prep"]).status.value != "prepared", "it was started"
        _wait_end(clinic.client("admin"), w["sid_prep"])


def test_a_non_ascii_wrong_csrf_token_is_refused_with_403(sqlite_clinic):
    from fastapi.testclient import TestClient

    clinic = sqlite_clinic
    ana = clinic.client("ana")
    c = TestClient(clinic.app, raise_server_exceptions=False)
    c.cookies = ana.cookies
    before = _state(clinic)
    # A header's bytes: httpx refuses non-ASCII text there; the server reads them as Latin-1 text.
    r = c.post("/api/patients", json=PATIENT, headers={"X-CSRF-Token": ("é" * 8).encode()})
    assert r.status_code == 403, r.status_code
    r = c.post("/patients/new", data=_patient_form() | {"csrf_token": "jeton-été"}, follow_redirects=False)
    assert r.status_code == 403, r.status_code
    assert _state(clinic) == before


def test_the_sign_in_forms_own_csrf_protection(clinic):
    from fastapi.testclient import TestClient

    def logins():
        return len(_rows(clinic)["login_sessions"])

    def form(c):
        page = c.get("/login")
        assert page.status_code == 200
        return re.search(r'name="login_csrf" value="([^"]+)"', page.text).group(1)

    creds = {"username": "ana", "password": PASSWORDS["ana"], "next": "/"}
    c = TestClient(clinic.app)
    token = form(c)
    other = form(TestClient(clinic.app))  # a valid pair, of another browser
    n = logins()
    audit = len(_audit(clinic))
    cases = {"no field": {}, "empty field": {"login_csrf": ""}, "wrong field": {"login_csrf": "x" * 43},
             "another browser's field": {"login_csrf": other}}  # fmt: skip
    for name, extra in cases.items():
        r = c.post("/login", data=creds | extra, follow_redirects=False)
        assert r.status_code == 403, (name, r.status_code)
        assert "exorehab_session" not in r.headers.get("set-cookie", ""), name
    # The right field without its cookie (another site's form posting it): refused.
    r = TestClient(clinic.app).post("/login", data=creds | {"login_csrf": token}, follow_redirects=False)
    assert r.status_code == 403
    assert logins() == n and len(_audit(clinic)) == audit, "no session, no sign-in attempt on record"
    r = c.post("/login", data=creds | {"login_csrf": token}, follow_redirects=False)
    assert r.status_code == 303 and "exorehab_session=" in r.headers["set-cookie"] and logins() == n + 1
    # The JSON sign-in: only a JSON body (which no other site's form can send) signs in.
    body = json.dumps({"username": "ana", "password": PASSWORDS["ana"]})
    n = logins()
    for ctype in (None, "text/plain", "application/x-www-form-urlencoded", "multipart/form-data; boundary=x",
                  "application/x-json+json"):  # fmt: skip
        r = TestClient(clinic.app).post("/api/login", content=body, headers={"Content-Type": ctype} if ctype else {})
        # 403 from the route's check; 422 where FastAPI refuses the body (not JSON) before it.
        assert r.status_code in (403, 422), (ctype, r.status_code, r.text)
        assert "set-cookie" not in r.headers and "csrf" not in r.text, ctype
    assert logins() == n
    r = TestClient(clinic.app).post("/api/login", content=body, headers={"Content-Type": "application/json"})
    assert r.status_code == 200 and logins() == n + 1


# 3. Throttling -----------------------------------------------------------------------------------------------------


def test_wrong_passwords_are_throttled_per_user_name(clinic):
    from exorehab.console import auth

    n = auth.MAX_FAILURES
    wrong = [f"Wrong-Guess-{i}!" for i in range(n)]
    for i, pw in enumerate(wrong):  # from as many addresses: the user name alone is counted
        r = _client_at(clinic, f"10.0.0.{i + 1}").post("/api/login", json={"username": "ana", "password": pw})
        assert r.status_code == 401, (i, r.text)
    c = _client_at(clinic, "127.0.9.9")
    r = c.post("/api/login", json={"username": "ana", "password": PASSWORDS["ana"]})
    assert r.status_code == 429, r.text
    retry = int(r.headers["Retry-After"])
    assert 0 < retry <= auth.FAILURE_WINDOW_S and "set-cookie" not in r.headers
    # The form too; the address itself is not blocked (ben signs in from it).
    page = c.get("/login")
    token = re.search(r'name="login_csrf" value="([^"]+)"', page.text).group(1)
    r = c.post("/login", data={"username": "ana", "password": PASSWORDS["ana"], "login_csrf": token},
               follow_redirects=False)  # fmt: skip
    assert r.status_code == 429 and "exorehab_session" not in r.headers.get("set-cookie", "")
    assert c.post("/api/login", json={"username": "ben", "password": PASSWORDS["ben"]}).status_code == 200
    _failures_on_record(clinic, {"username:ana": n}, [*wrong, PASSWORDS["ana"]])


def test_wrong_passwords_are_throttled_per_client_address(clinic):
    from exorehab.console import auth

    n = auth.MAX_FAILURES
    c = _client_at(clinic, "127.1.1.1")
    names = ["ben", *[f"nobody{i}" for i in range(n - 1)]]
    wrong = [f"Addr-Guess-{i}!" for i in range(n)]
    for name, pw in zip(names, wrong, strict=True):
        assert c.post("/api/login", json={"username": name, "password": pw}).status_code == 401
    r = c.post("/api/login", json={"username": "eva", "password": PASSWORDS["eva"]})
    assert r.status_code == 429 and 0 < int(r.headers["Retry-After"]) <= auth.FAILURE_WINDOW_S
    r = c.post("/api/login", json={"username": "someone-new", "password": "whatever-123"})
    assert r.status_code == 429
    # Another address, the same accounts: signed in (ben had one failure only).
    other = _client_at(clinic, "10.1.1.2")
    assert other.post("/api/login", json={"username": "eva", "password": PASSWORDS["eva"]}).status_code == 200
    assert other.post("/api/login", json={"username": "ben", "password": PASSWORDS["ben"]}).status_code == 200
    _failures_on_record(clinic, {f"username:{u}": 1 for u in names}, [*wrong, PASSWORDS["eva"]])


def _failures_on_record(clinic, per_target: dict, secrets: list[str]):
    entries = _audit(clinic)
    failed = [e for e in entries if e[3] == "login.failed"]
    got: dict = {}
    for e in failed:
        got[e[4]] = got.get(e[4], 0) + 1
    assert got == per_target, got
    text = json.dumps(entries)
    for s in secrets:
        assert s not in text, "a password is in the audit log"
    # ... and through the API, as the administrator reads it (from an address not throttled).
    admin = _client_at(clinic, "10.2.2.2")
    assert admin.post("/api/login", json={"username": "admin", "password": PASSWORDS["admin"]}).status_code == 200
    api = admin.get("/api/audit", params={"limit": 1000}).json()["entries"]
    assert sum(e["action"] == "login.failed" for e in api) == sum(per_target.values())
    assert all(s not in json.dumps(api) for s in secrets)


# 4. Passwords never in clear ---------------------------------------------------------------------------------------


def test_passwords_are_never_stored_nor_logged_in_clear(clinic, caplog, capsys):
    import pathlib

    import httpx

    caplog.set_level(logging.DEBUG)
    # Libraries set their own loggers' levels (SQLAlchemy's is WARNING): every one at DEBUG too.
    for name, logger in list(logging.root.manager.loggerDict.items()):
        if isinstance(logger, logging.Logger) and logger.level != logging.NOTSET:
            caplog.set_level(logging.DEBUG, logger=name)
    clear = dict(PASSWORDS)
    admin = clinic.client("admin")
    clear |= {"zoe": "Zoe-Clear-Pass-1", "zoe2": "Zoe-Reset-Pass-3", "yan": "Yan-Clear-Pass-2",
              "yan2": "Yan-Reset-Pass-4", "w1": "Wrong-Zoe-Pass-9", "w2": "Wrong-Yan-Pass-8",
              "w3": "Wrong-Uvi-Pass-7", "dup": "Dup-Clear-Pass-5"}  # fmt: skip
    r = admin.post("/api/users", json={"username": "zoe", "password": clear["zoe"], "role": "therapist"})
    assert r.status_code == 201
    zoe = r.json()["id"]
    r = admin.post("/admin/users", data={"csrf_token": admin.csrf, "action": "create", "username": "yan",
                   "password": clear["yan"], "role": "engineer"}, follow_redirects=False)  # fmt: skip
    assert r.status_code == 303
    r = admin.post("/api/users", json={"username": "zoe", "password": clear["dup"], "role": "therapist"})
    assert r.status_code == 422 and clear["dup"] not in r.text
    yan = next(u["id"] for u in admin.get("/api/users").json()["users"] if u["username"] == "yan")
    c = clinic.client()
    assert c.post("/api/login", json={"username": "zoe", "password": clear["zoe"]}).status_code == 200
    assert c.post("/api/login", json={"username": "zoe", "password": clear["w1"]}).status_code == 401
    token = re.search(r'name="login_csrf" value="([^"]+)"', c.get("/login").text).group(1)
    r = c.post("/login", data={"username": "yan", "password": clear["w2"], "login_csrf": token},
               follow_redirects=False)  # fmt: skip
    assert r.status_code == 401 and clear["w2"] not in r.text
    token = re.search(r'name="login_csrf" value="([^"]+)"', r.text).group(1)
    r = c.post("/login", data={"username": "yan", "password": clear["yan"], "login_csrf": token},
               follow_redirects=False)  # fmt: skip
    assert r.status_code == 303
    assert admin.post(f"/api/users/{zoe}/password", json={"password": clear["zoe2"]}).status_code == 200
    r = admin.post("/admin/users", data={"csrf_token": admin.csrf, "action": "password", "user_id": str(yan),
                   "password": clear["yan2"]}, follow_redirects=False)  # fmt: skip
    assert r.status_code == 303
    assert c.post("/api/login", json={"username": "zoe", "password": clear["zoe2"]}).status_code == 200
    assert c.post("/api/login", json={"username": "zoe", "password": clear["zoe"]}).status_code == 401
    # Served by uvicorn, its own logs at debug with the access log.
    with _uvicorn(clinic.app) as base:
        with httpx.Client(base_url=base) as h:
            assert h.post("/api/login", json={"username": "yan", "password": clear["yan2"]}).status_code == 200
            assert h.post("/api/login", json={"username": "yan", "password": clear["w3"]}).status_code == 401
    # The database: every column of every table; hashes are argon2id.
    rows = _rows(clinic, skip=())
    hashes = [r[-1] for r in _password_hashes(clinic)]
    assert len(hashes) == 6 and all(h.startswith("$argon2id$") for h in hashes), hashes
    found = []
    for table, rs in rows.items():
        for row in rs:
            for v in row:
                found += [f"{table}: {k}" for k, pw in clear.items() if pw in v]
    url = clinic.console.url
    if url.startswith("sqlite"):
        path = pathlib.Path(url.removeprefix("sqlite:///"))
        files = [p for p in (path, pathlib.Path(f"{path}-wal"), pathlib.Path(f"{path}-journal")) if p.exists()]
        assert path in files
        for f in files:
            data = f.read_bytes()
            found += [
                f"{f.name}: {k}" for k, pw in clear.items() if pw.encode() in data or pw.encode("utf-16-le") in data
            ]
    # Everything logged, and everything printed.
    out = capsys.readouterr()
    logged = caplog.text + "\n".join(f"{r.getMessage()} {r.args!r}" for r in caplog.records)
    assert any(r.name.startswith("sqlalchemy.engine") for r in caplog.records), "the SQL was logged (and scanned)"
    assert any(r.name.startswith("uvicorn") for r in caplog.records), "uvicorn's logs were captured"
    for name, text in (("logs", logged), ("stdout", out.out), ("stderr", out.err)):
        found += [f"{name}: {k}" for k, pw in clear.items() if pw in text]
    assert not found, found


def _password_hashes(clinic):
    import sqlalchemy as sa

    with clinic.console.engine.connect() as conn:
        return conn.execute(sa.text("SELECT username, password_hash FROM users")).all()


class _uvicorn:
    """The app served by uvicorn in a thread, logging at debug into Python's logging (so caplog sees it)."""

    def __init__(self, app):
        self.app = app

    def __enter__(self):
        import socket
        import threading
        import time

        import uvicorn

        self.levels = {n: logging.getLogger(n).level for n in ("uvicorn", "uvicorn.error", "uvicorn.access",
                                                                "uvicorn.asgi")}  # fmt: skip
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        self.server = uvicorn.Server(uvicorn.Config(self.app, host="127.0.0.1", port=port, log_level="debug",
                                                    log_config=None, access_log=True, ws="websockets-sansio",
                                                    lifespan="off"))  # fmt: skip
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.thread.start()
        deadline = time.monotonic() + 20
        while not self.server.started:
            assert time.monotonic() < deadline and self.thread.is_alive(), "uvicorn did not start"
            time.sleep(0.02)
        return f"http://127.0.0.1:{port}"

    def __exit__(self, *exc):
        self.server.should_exit = True
        self.thread.join(30)
        for n, level in self.levels.items():
            logging.getLogger(n).setLevel(level)


# 5. Injection ------------------------------------------------------------------------------------------------------


def _shown_escaped(html: str, value: str, where: str):
    assert str(escape(value)) in html, f"{where}: {value!r} is not shown (escaped)"
    if str(escape(value)) != value:
        assert value not in html, f"{where}: {value!r} is in the page unescaped"


def test_injected_text_is_stored_as_text_and_shown_escaped(clinic):
    import sqlalchemy as sa

    admin = clinic.client("admin")
    with clinic.client("ana") as ana:
        created = []
        for i, v in enumerate(PROBES):
            r = ana.post("/api/patients", json=PATIENT | {"pseudonym": f"P-INJ{i}", "diagnosis": v, "notes": v})
            assert r.status_code == 201, r.text
            p = r.json()
            assert p["diagnosis"] == v and p["notes"] == v
            r = ana.patch(f"/api/patients/{p['id']}", json={"notes": f"{v}\n{v}"})
            assert r.status_code == 200 and r.json()["notes"] == f"{v}\n{v}"
            back = ana.get(f"/api/patients/{p['id']}").json()
            assert back["diagnosis"] == v and back["notes"] == f"{v}\n{v}"
            created.append(p["id"])
        listing = ana.get("/").text
        for i, (pid, v) in enumerate(zip(created, PROBES, strict=True)):
            page = ana.get(f"/patients/{pid}").text
            dd = re.search(r"<dt>Diagnosis</dt><dd[^>]*>(.*?)</dd>", page, re.S).group(1)
            assert dd == str(escape(v)), (v, dd)
            _shown_escaped(page, v, f"patient page {i}")
            _shown_escaped(listing, v, "patients list")
            _shown_escaped(ana.get(f"/patients/{pid}/edit").text, v, "patient form")
            # Exported as data: the JSON's value and the CSV's cells are the text itself.
            doc = json.loads(ana.get(f"/patients/{pid}/export.json").content)
            assert doc["patient"]["diagnosis"] == v and doc["patient"]["notes"] == f"{v}\n{v}"
        # The search: a text, not SQL (nothing found, nothing broken), shown escaped in the search box.
        for v in [*PROBES, "' OR '1'='1", "P-INJ0' --"]:
            r = ana.get("/api/patients", params={"q": v})
            assert r.status_code == 200 and r.json()["total"] == 0, (v, r.json()["total"])
            page = ana.get("/", params={"q": v})
            assert page.status_code == 200
            _shown_escaped(page.text, v, "search box")
        # A session whose device, gains and parameters are probed.
        pid = created[0]
        presc = ana.post(f"/api/patients/{pid}/prescriptions", json=PRESC).json()["id"]
        sessions = []
        for v in PROBES:
            device = f"udp://{v}:9"
            r = ana.post(f"/api/patients/{pid}/sessions", json={"prescription_id": presc, "device": device})
            assert r.status_code == 201, r.text
            s = r.json()
            assert s["device"] == device and ana.get(f"/api/sessions/{s['id']}").json()["device"] == device
            sessions.append((s["id"], device))
            _shown_escaped(ana.get(f"/sessions/{s['id']}").text, device, "session page")
            _shown_escaped(ana.get(f"/sessions/{s['id']}/report").text, device, "report page")
            # Gains: JSON whose keys or values are the probe, and the probe as the gains' text: refused cleanly.
            for gains in ({v: 1}, {"k1": v}, v):
                r = ana.post(f"/api/patients/{pid}/sessions", json={"prescription_id": presc, "gains": gains})
                assert r.status_code == 422 and "gains" in r.json()["fields"], (gains, r.text)
                r = ana.post(f"/patients/{pid}/sessions", data={"csrf_token": ana.csrf, "prescription_id": str(presc),
                             "gains": json.dumps(gains) if isinstance(gains, dict) else gains},
                             follow_redirects=False)  # fmt: skip
                assert r.status_code == 422 and 'data-field="gains"' in r.text, (gains, r.status_code)
                _shown_escaped(r.text, json.dumps(gains) if isinstance(gains, dict) else gains, "prepare form")
            # Exercise parameters are numbers: the probe is refused, naming the parameter, and echoed escaped.
            r = ana.post(f"/api/patients/{pid}/prescriptions", json={"exercise": "elbow_flexion",
                         "params": {"low_deg": v}})  # fmt: skip
            assert r.status_code == 422 and "is not a number" in r.json()["fields"]["low_deg"], r.text
            r = ana.post(f"/api/patients/{pid}/prescriptions", json={"exercise": v, "params": {}})
            assert r.status_code == 422 and "exercise" in r.json()["fields"]
            r = ana.post(f"/patients/{pid}/prescribe", data={"csrf_token": ana.csrf, "exercise": "elbow_flexion",
                         "param.low_deg": v, "param.high_deg": "70"}, follow_redirects=False)  # fmt: skip
            assert r.status_code == 422 and 'data-field="low_deg"' in r.text
            _shown_escaped(r.text, v, "prescription form")
        csv_rows = list(csv.reader(io.StringIO(ana.get(f"/patients/{pid}/export.csv").text)))
        assert {row[csv_rows[0].index("device")] for row in csv_rows[1:]} >= {d for _, d in sessions}
        doc = ana.get(f"/api/patients/{pid}/export", params={"format": "json"}).json()
        assert {s["device"] for s in doc["sessions"]} >= {d for _, d in sessions}
        # The pseudonym has a pattern: the probe is refused cleanly (422 naming it), nothing stored.
        n = ana.get("/api/patients").json()["total"]
        for v in PROBES:
            r = ana.post("/api/patients", json=PATIENT | {"pseudonym": v})
            assert r.status_code == 422 and r.headers["content-type"].startswith("application/json")
            assert list(r.json()["fields"]) == ["pseudonym"], r.text
            r = ana.patch(f"/api/patients/{pid}", json={"pseudonym": v})
            assert r.status_code == 422 and list(r.json()["fields"]) == ["pseudonym"]
            r = ana.post("/patients/new", data=_patient_form(pseudonym=v) | {"csrf_token": ana.csrf},
                         follow_redirects=False)  # fmt: skip
            assert r.status_code == 422 and 'data-field="pseudonym"' in r.text
            _shown_escaped(r.text, v, "new patient form")
        assert ana.get("/api/patients").json()["total"] == n
        assert ana.get(f"/api/patients/{pid}").json()["pseudonym"] == "P-INJ0"
        # User names have a pattern too: refused cleanly by the API and the page; the page echoes them escaped.
        users = len(admin.get("/api/users").json()["users"])
        for v in PROBES:
            r = admin.post("/api/users", json={"username": v, "password": "a-fine-pass-1", "role": "therapist"})
            assert r.status_code == 422 and list(r.json()["fields"]) == ["username"], r.text
            r = admin.post("/admin/users", data={"csrf_token": admin.csrf, "action": "create", "username": v,
                           "password": "a-fine-pass-1", "role": "therapist"}, follow_redirects=False)  # fmt: skip
            assert r.status_code == 422 and 'data-field="username"' in r.text
            _shown_escaped(r.text, v, "users page")
            # A sign-in with it as the user name: on record as text, shown escaped in the audit page.
            anon = _client_at(clinic, f"10.3.0.{PROBES.index(v) + 1}")
            assert anon.post("/api/login", json={"username": v, "password": "whatever-123"}).status_code == 401
        assert len(admin.get("/api/users").json()["users"]) == users
        entries = admin.get("/api/audit", params={"limit": 1000}).json()["entries"]
        targets = {e["target"] for e in entries if e["action"] == "login.failed"}
        assert targets == {f"username:{v}" for v in PROBES}
        audit_page = admin.get("/admin/audit").text
        for v in PROBES:
            _shown_escaped(audit_page, f"username:{v}", "audit page")
        assert "<script>alert(1)</script>" not in audit_page and 'onmouseover="x' not in audit_page
        # The tables are all there, with what was stored.
        names = set(sa.inspect(clinic.console.engine).get_table_names())
        assert TABLES <= names, names
        assert admin.get("/api/patients").json()["total"] == len(PROBES)


def test_the_patient_form_stores_injected_text_as_text(sqlite_clinic):
    ana = sqlite_clinic.client("ana")
    r = ana.post("/patients/new", data=_patient_form(pseudonym="P-FORM", diagnosis=PROBES[1], notes=PROBES[2])
                 | {"csrf_token": ana.csrf}, follow_redirects=False)  # fmt: skip
    assert r.status_code == 303, r.text
    pid = int(r.headers["location"].rsplit("/", 1)[1])
    back = ana.get(f"/api/patients/{pid}").json()
    assert back["diagnosis"] == PROBES[1] and back["notes"] == PROBES[2]
    r = ana.post(f"/patients/{pid}/edit", data=_patient_form(pseudonym="P-FORM", diagnosis=PROBES[3],
                 notes=PROBES[0]) | {"csrf_token": ana.csrf}, follow_redirects=False)  # fmt: skip
    assert r.status_code == 303, r.text
    back = ana.get(f"/api/patients/{pid}").json()
    assert back["diagnosis"] == PROBES[3] and back["notes"] == PROBES[0]
    _shown_escaped(ana.get(f"/patients/{pid}").text, PROBES[0], "patient page")
    r = ana.post("/patients/new", data=_patient_form(pseudonym=PROBES[1]) | {"csrf_token": ana.csrf})
    assert r.status_code == 422 and 'data-field="pseudonym"' in r.text and 'data-field="birth_year"' not in r.text


def test_the_search_takes_like_wildcards_as_text(sqlite_clinic):
    ana = sqlite_clinic.client("ana")
    for p in ("P-100", "PX1"):
        assert ana.post("/api/patients", json=PATIENT | {"pseudonym": p}).status_code == 201
    assert ana.get("/api/patients", params={"q": "%"}).json()["total"] == 0
    assert ana.get("/api/patients", params={"q": "_"}).json()["total"] == 0
    assert [p["pseudonym"] for p in ana.get("/api/patients", params={"q": "P_1"}).json()["patients"]] == []


# 6. Disabled accounts ----------------------------------------------------------------------------------------------


def test_a_disabled_account_cannot_sign_in_and_its_sessions_end_at_once(clinic):
    admin, ana = clinic.client("admin"), clinic.client("ana")
    w = _world(ana, run=False)
    ana.post(f"/api/patients/{w['pid']}/access", json={"username": "ben"})
    ben, eva = clinic.client("ben"), clinic.client("eva")
    assert ben.get(f"/api/patients/{w['pid']}").status_code == 200
    wrong = clinic.client().post("/api/login", json={"username": "ana", "password": "not-her-password"})
    assert wrong.status_code == 401
    # Disabled by the API (ben) and by the page (eva).
    assert admin.post(f"/api/users/{clinic.ids['ben']}/disable").json()["disabled"] is True
    r = admin.post("/admin/users", data={"csrf_token": admin.csrf, "action": "disable",
                   "user_id": str(clinic.ids["eva"])}, follow_redirects=False)  # fmt: skip
    assert r.status_code == 303
    for c in (ben, eva):
        assert c.get("/api/me").status_code == 401
        assert c.get("/api/patients").status_code == 401
        assert c.get(f"/api/patients/{w['pid']}").status_code == 401
        assert c.post("/api/patients", json=PATIENT | {"pseudonym": "P-X"}).status_code == 401
        assert c.post(f"/api/sessions/{w['sid_prep']}/estop").status_code == 401
        assert _is_login_redirect(c.get("/", follow_redirects=False))
        assert _ws(c, f"/api/sessions/{w['sid_prep']}/live") == ("closed", 4401)
    assert not [r for r in _rows(clinic)["login_sessions"] if r[3] in (str(clinic.ids["ben"]), str(clinic.ids["eva"]))]
    # Signing in again: refused as a wrong password is, by the API and the form.
    for name in ("ben", "eva"):
        r = _client_at(clinic, f"10.4.0.{len(name)}").post("/api/login", json={"username": name,
                                                                              "password": PASSWORDS[name]})  # fmt: skip
        assert r.status_code == 401 and r.json() == wrong.json(), r.text
    c = clinic.client()
    token = re.search(r'name="login_csrf" value="([^"]+)"', c.get("/login").text).group(1)
    r = c.post("/login", data={"username": "ben", "password": PASSWORDS["ben"], "login_csrf": token},
               follow_redirects=False)  # fmt: skip
    assert r.status_code == 401 and str(escape(wrong.json()["detail"])) in r.text
    assert "exorehab_session" not in r.headers.get("set-cookie", "")
    # Enabled again: signs in.
    assert admin.post(f"/api/users/{clinic.ids['ben']}/enable").status_code == 200
    assert clinic.client("ben").get("/api/me").status_code == 200


# 7. The audit log --------------------------------------------------------------------------------------------------


def test_no_route_edits_the_audit_log_and_it_only_grows(clinic):
    for kind, method, path in _routes(clinic.app, params=()):
        if "audit" in path:
            assert kind == "http" and method in ("GET", "HEAD"), (method, path)
    seen = [_audit(clinic)]

    def step():
        now = _audit(clinic)
        assert now[: len(seen[-1])] == seen[-1], "an entry changed or went away"
        assert len(now) >= len(seen[-1])
        seen.append(now)

    with clinic.client("admin") as admin:
        ana, ben = clinic.client("ana"), clinic.client("ben")
        step()
        start, first = len(seen[-1]), seen[-1][-1][0]
        for url in ("/api/audit", f"/api/audit/{first}", "/admin/audit", f"/admin/audit/{first}"):
            for method in ("PUT", "PATCH", "DELETE", "POST"):
                r = admin.request(method, url, json={"action": "nothing"})
                assert r.status_code in (404, 405), (method, url, r.status_code)
                step()
        assert len(seen[-1]) == start, "refused, and nothing on record changed"
        w = _world(ana, run=False)
        step()
        pid, sid = w["pid"], w["sid_prep"]
        tour = [
            lambda: clinic.client().post("/api/login", json={"username": "ana", "password": "no-such-pass"}),
            lambda: ana.get(f"/api/patients/{pid}"),
            lambda: ana.patch(f"/api/patients/{pid}", json={"notes": "tour"}),
            lambda: ana.get(f"/api/patients/{pid}/export", params={"format": "csv"}),
            lambda: ana.post(f"/api/patients/{pid}/access", json={"username": "ben"}),
            lambda: ben.post(f"/api/patients/{pid}/prescriptions", json=PRESC),
            lambda: admin.post(f"/api/sessions/{sid}/start"),
            lambda: _wait_end(admin, sid),
            lambda: admin.get(f"/sessions/{sid}/report.pdf"),
            lambda: admin.get(f"/sessions/{sid}/recording.mcap"),
            lambda: admin.post(f"/api/users/{clinic.ids['eva']}/disable"),
            lambda: admin.post(f"/api/users/{clinic.ids['eva']}/enable"),
            lambda: admin.post(f"/api/users/{clinic.ids['eva']}/password", json={"password": "eva-new-pass-1"}),
            lambda: admin.post("/api/users", json={"username": "tom", "password": "tom-pass-123", "role": "admin"}),
            lambda: ben.post("/api/logout"),
            lambda: ana.delete(f"/api/patients/{pid}"),
            lambda: admin.delete("/api/audit"),
        ]
        for do in tour:
            do()
            step()
        actions = [e[3] for e in seen[-1]]
        wanted = ("login.failed", "patient.view", "patient.edit", "patient.export", "patient.share",
                  "prescription.create", "session.start", "session.end", "session.report_pdf", "session.download",
                  "user.disable", "user.enable", "user.password_reset", "user.create", "logout",
                  "patient.delete")  # fmt: skip
        assert set(wanted) <= set(actions), set(wanted) - set(actions)
        assert any(e[4] == f"patient:{pid}" for e in seen[-1]), "a deleted patient's history is kept"
        assert len(seen[-1]) > start


# 8. The session cookie and its idle timeout ------------------------------------------------------------------------


def _cookie_attrs(r, name):
    for header in r.headers.get_list("set-cookie"):
        if header.startswith(f"{name}="):
            parts = [p.strip() for p in header.split(";")]
            return {p.split("=", 1)[0].lower(): (p.split("=", 1)[1] if "=" in p else True) for p in parts[1:]}
    raise AssertionError(f"no {name} cookie in {r.headers.get_list('set-cookie')}")


def test_the_session_cookie_flags_and_the_idle_timeout(clinic):
    import sqlalchemy as sa

    from exorehab.console import auth
    from exorehab.console.db import LoginSession, utcnow

    c, c2 = clinic.client(), clinic.client()
    r = c.post("/api/login", json={"username": "ana", "password": PASSWORDS["ana"]})
    page = c2.get("/login")
    token = re.search(r'name="login_csrf" value="([^"]+)"', page.text).group(1)
    form = c2.post("/login", data={"username": "ben", "password": PASSWORDS["ben"], "login_csrf": token},
                  follow_redirects=False)  # fmt: skip
    for resp in (r, form):
        a = _cookie_attrs(resp, auth.COOKIE)
        assert a.get("httponly") is True and str(a.get("samesite")).lower() == "strict" and a.get("path") == "/", a
    a = _cookie_attrs(page, auth.LOGIN_COOKIE)
    assert a.get("httponly") is True and str(a.get("samesite")).lower() == "strict" and a.get("path") == "/login"

    def aged(who, seconds, column="last_seen"):
        with clinic.console.engine.begin() as conn:
            conn.execute(sa.update(LoginSession).where(LoginSession.user_id == clinic.ids[who])
                         .values({column: utcnow() - dt.timedelta(seconds=seconds)}))  # fmt: skip

    def count(who):
        with clinic.console.engine.connect() as conn:
            q = sa.select(sa.func.count()).select_from(LoginSession).where(LoginSession.user_id == clinic.ids[who])
            return conn.execute(q).scalar()

    ana, ben, eva = clinic.client("ana"), clinic.client("ben"), clinic.client("eva")
    assert count("ana") == 2  # r's and ana's
    aged("ana", auth.IDLE_TIMEOUT_S - 60)
    assert ana.get("/api/me").status_code == 200, "not yet idle for long enough"
    aged("ana", auth.IDLE_TIMEOUT_S + 5)
    r = ana.get("/api/me")
    assert r.status_code == 401 and "inactivity" in r.json()["detail"]
    assert count("ana") == 1, "the idle session was removed"
    assert c.get("/api/me").status_code == 401 and count("ana") == 0
    # A page, and a state-changing request: the same.
    aged("ben", auth.IDLE_TIMEOUT_S + 5)
    assert _is_login_redirect(ben.get("/", follow_redirects=False)) and count("ben") == 1  # c2's is left
    assert c2.post("/api/patients", json=PATIENT).status_code == 401 and count("ben") == 0
    # No session outlives MAX_AGE_S, used or not.
    aged("eva", auth.MAX_AGE_S + 5, "created_at")
    assert eva.get("/api/me").status_code == 401 and count("eva") == 0


# 9. The patient-view key -------------------------------------------------------------------------------------------


def test_the_patient_view_key_opens_that_screen_and_nothing_else(clinic):
    ana = clinic.client("ana")
    w = _world(ana, run=False)
    sid = w["sid_prep"]
    other = ana.post(f"/api/patients/{w['pid']}/sessions", json={"prescription_id": w["presc"]}).json()["id"]
    key, other_key = _view_key(clinic, sid), _view_key(clinic, other)
    assert key and other_key and key != other_key and len(key) >= 32
    assert key in ana.get(f"/sessions/{sid}").text, "the therapist's page gives the link"
    anon = clinic.client()
    r = anon.get(f"/sessions/{sid}/patient-view", params={"key": key}, follow_redirects=False)
    assert r.status_code == 200 and f"/api/sessions/{sid}/live?key=" in r.text
    assert w["pseudonym"] not in r.text, "the patient's screen shows the scene only"
    for bad in ("", "x", key[:-1], key + "x", other_key, key.upper() if key.upper() != key else key.lower()):
        r = anon.get(f"/sessions/{sid}/patient-view", params={"key": bad} if bad else None, follow_redirects=False)
        assert _is_login_redirect(r), (bad, r.status_code)
    ben = clinic.client("ben")
    assert ben.get(f"/sessions/{sid}/patient-view", follow_redirects=False).status_code == 404
    assert ben.get(f"/sessions/{sid}/patient-view", params={"key": key}).status_code == 200
    # The key opens no other route: anonymous, it is 401 or the sign-in page; for ben, 404.
    wrong = []
    for kind, method, template in _routes(clinic.app):
        if template == "/sessions/{sid}/patient-view":
            continue
        url = _fill(template, pid=w["pid"], sid=sid, fmt="json")
        if kind == "ws":
            # The live stream is the patient's screen's feed: the key opens it for its session only.
            assert _ws(anon, f"{url}?key={key}")[0] == "open"
            assert _ws(anon, _fill(template, sid=other) + f"?key={key}") == ("closed", 4401)
            assert _ws(ben, _fill(template, sid=other) + f"?key={key}") == ("closed", 4404)
            continue
        for who, c in (("anonymous", anon), ("ben", ben)):
            if who == "ben" and (method, template) in KNOWN_UNCHECKED:
                continue
            r = _send(c, method, template, url, w, csrf=c.csrf, query={"key": key})
            if who == "ben":
                ok = r.status_code == 404
            else:
                ok = r.status_code == 401 if template.startswith("/api/") else _is_login_redirect(r)
            if not ok:
                wrong.append(f"{who} {method} {template}?key=: {r.status_code}")
    assert not wrong, "\n".join(wrong)


def test_a_non_ascii_view_key_is_refused_like_any_wrong_key(sqlite_clinic):
    from fastapi.testclient import TestClient

    ana = sqlite_clinic.client("ana")
    sid = _world(ana, run=False)["sid_prep"]
    c = TestClient(sqlite_clinic.app, raise_server_exceptions=False)
    r = c.get(f"/sessions/{sid}/patient-view", params={"key": "clé"}, follow_redirects=False)
    assert _is_login_redirect(r), r.status_code


# 10. The live WebSocket --------------------------------------------------------------------------------------------


def test_the_live_websocket_refuses_strangers_and_other_sites(clinic):
    with clinic.client("ana") as ana:
        w = _world(ana, run=False)
        url = f"/api/sessions/{w['sid_prep']}/live"
        ben, anon = clinic.client("ben"), clinic.client()
        assert _ws(anon, url) == ("closed", 4401)
        assert _ws(ben, url) == ("closed", 4404)
        assert _ws(ben, url, {"Origin": "http://testserver"}) == ("closed", 4404)
        for origin in ("http://evil.example", "https://testserver.evil.example", "null", "http://evil.example:80"):
            assert _ws(ana, url, {"Origin": origin}) == ("closed", 4403), origin
        state, hello = _ws(ana, url, {"Origin": "http://testserver"})
        assert state == "open" and hello["type"] == "hello" and hello["session"] == w["sid_prep"]
        # A running session too: the stream's frames go to its own therapist only.
        assert ana.post(f"/api/sessions/{w['sid_prep']}/start").status_code == 200
        assert _ws(ben, url) == ("closed", 4404)
        assert _ws(anon, url) == ("closed", 4401)
        assert _ws(ana, url, {"Origin": "http://evil.example"}) == ("closed", 4403)
        state, hello = _ws(ana, url)
        assert state == "open" and hello["type"] == "hello" and "joint_names" in hello
        assert ana.post(f"/api/sessions/{w['sid_prep']}/stop").status_code == 200
        _wait_end(ana, w["sid_prep"])
