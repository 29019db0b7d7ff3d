"""Screenshots of the therapist console for docs/console.md.

Builds the demo clinic (``exorehab.console.demo``: three accounts, three
patients, sessions really run on the simulated device) in a temporary data
directory, serves it on loopback, drives Debian's Chromium (headless,
Playwright) through the main pages at 1280x800 and writes PNGs::

    .venv/bin/python tools/console_screenshots.py [--out docs/console]

login, patients, patient, patient_form, prescription_refused, live,
patient_view, estop, report, users, audit.
"""

from __future__ import annotations

import argparse
import pathlib
import re
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from console_services import CHROMIUM, CHROMIUM_ARGS, serving  # noqa: E402

VIEWPORT = {"width": 1280, "height": 800}


def sign_in(page, base: str, user: str, password: str) -> None:
    page.goto(f"{base}/login")
    page.fill("#login-form input[name=username]", user)
    page.fill("#login-form input[name=password]", password)
    page.click("#login-form button[type=submit]")
    page.wait_for_url(f"{base}/")


def shoot(page, out: pathlib.Path, name: str, full_page: bool = False) -> None:
    path = out / f"{name}.png"
    page.screenshot(path=str(path), full_page=full_page)
    print(f"{path} ({path.stat().st_size // 1024} KiB)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=pathlib.Path, default=ROOT / "docs" / "console", help="where the PNGs go")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    from playwright.sync_api import sync_playwright

    from exorehab.console import demo
    from exorehab.console.app import Config, create_app

    with tempfile.TemporaryDirectory(prefix="exorehab-console-") as tmp:
        app = create_app(Config(data_dir=pathlib.Path(tmp)))
        console = app.state.console
        accounts = demo.load(console, say=lambda m: print(m, file=sys.stderr))
        try:
            with serving(app) as base, sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
                try:
                    run(browser, base, accounts, args.out)
                finally:
                    browser.close()
        finally:
            console.engine.dispose()
    return 0


def run(browser, base: str, accounts: dict[str, str], out: pathlib.Path) -> None:
    ctx = browser.new_context(viewport=VIEWPORT)
    page = ctx.new_page()
    page.goto(f"{base}/login")
    shoot(page, out, "login")

    sign_in(page, base, "therapist", accounts["therapist"])
    shoot(page, out, "patients")

    page.click("#patients a:text-is('P-0001')")
    page.wait_for_url(re.compile(r".*/patients/\d+$"))
    pid = int(page.url.rsplit("/", 1)[1])
    page.wait_for_load_state("networkidle")  # the progress plot
    shoot(page, out, "patient", full_page=True)

    page.goto(f"{base}/patients/{pid}/edit")
    shoot(page, out, "patient_form", full_page=True)

    # A prescription refused: a high end beyond the patient's range (20°-105°).
    page.goto(f"{base}/patients/{pid}")
    form = page.locator("details#ex-elbow_flexion")
    form.locator("summary").click()
    form.locator("[name='param.high_deg']").fill("120")
    with page.expect_navigation():
        form.locator("button[type=submit]").click()
    page.locator("details#ex-elbow_flexion").scroll_into_view_if_needed()
    page.evaluate("document.querySelector('#prescriptions').scrollIntoView()")
    shoot(page, out, "prescription_refused")

    # A live session: a prescription within the range, prepared and started on the simulated device.
    page.goto(f"{base}/patients/{pid}")
    form = page.locator("details#ex-elbow_flexion")
    form.locator("summary").click()
    for k, v in {"low_deg": 35, "high_deg": 95, "speed_deg_s": 30, "repetitions": 6}.items():
        form.locator(f"[name='param.{k}']").fill(str(v))
    with page.expect_navigation():
        form.locator("button[type=submit]").click()
    page.locator("#prepare-form select[name=prescription_id]").select_option(index=0)
    with page.expect_navigation():
        page.click("#prepare-session")
    sid = int(page.url.rsplit("/", 1)[1])
    with page.expect_navigation():
        page.click("#start-session")
    page.wait_for_function("document.querySelector('#sup-mode').dataset.mode === 'running'", timeout=10_000)
    # The plot shows the first joint (the shoulder, still in this exercise): the elbow's is the one that moves.
    page.wait_for_function("document.querySelectorAll('#plot-joint option').length > 3")
    page.select_option("#plot-joint", "elbow_fe")
    page.wait_for_function("Number(document.body.dataset.plotPoints || 0) > 150", timeout=10_000)
    page.wait_for_timeout(1500)
    shoot(page, out, "live", full_page=True)

    pv = ctx.new_page()
    pv.goto(f"{base}/sessions/{sid}/patient-view")
    pv.wait_for_function("Number(document.body.dataset.frames) > 30", timeout=10_000)
    pv.wait_for_timeout(1000)
    shoot(pv, out, "patient_view")

    page.bring_to_front()
    page.locator("#btn-estop").click()
    page.wait_for_function("document.body.dataset.safe === '1'", timeout=5000)
    page.wait_for_timeout(500)
    shoot(page, out, "estop", full_page=True)
    pv.close()

    # The report of a finished demo session (the e-stopped one runs on until its planned end).
    page.goto(f"{base}/patients/{pid}")
    first = page.locator("#sessions a[href$='/report']").last.get_attribute("href")
    page.goto(base + first)
    page.wait_for_function("document.querySelector('#report-plot').complete")
    shoot(page, out, "report", full_page=True)
    ctx.close()

    admin = browser.new_context(viewport=VIEWPORT)
    page = admin.new_page()
    sign_in(page, base, "admin", accounts["admin"])
    page.goto(f"{base}/admin/users")
    shoot(page, out, "users")
    page.goto(f"{base}/admin/audit")
    shoot(page, out, "audit")
    admin.close()


if __name__ == "__main__":
    sys.exit(main())
