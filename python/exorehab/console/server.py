"""``exorehab console``: serve the app with uvicorn (one process: the live
sessions' loops run in it, so it is never forked into workers)."""

from __future__ import annotations

import contextlib
import pathlib

#: The demo clinic's own data directory, beside (never inside) a clinic's.
DEMO_DIR = "console-demo"


def serve(host: str, port: int, data_dir: str, database_url: str | None, demo: bool, say=print) -> None:
    import uvicorn

    from exorehab.console import app as console_app
    from exorehab.console import db

    if demo:
        if database_url:
            raise ValueError("--demo: the demo clinic has its own SQLite database; leave out --database-url")
        data_dir = DEMO_DIR if data_dir == "console-data" else data_dir
    dist = console_app.STATIC / "dist" / "live.js"
    if not dist.exists():
        raise ValueError(
            f"{dist}: the console's front end is not built; run `make install` (npm ci and esbuild in "
            f"{console_app.HERE / 'frontend'})"
        )
    import sys

    # The GIL's switch interval (5 ms by default) bounds how long an e-stop's request may wait for
    # the interpreter while another Python thread (a report's figure, a metrics computation) runs:
    # 0.1 ms keeps that wait under a 2 kHz control period.
    sys.setswitchinterval(1e-4)
    cfg = console_app.Config(data_dir=pathlib.Path(data_dir), database_url=database_url)
    app = console_app.create_app(cfg)
    console = app.state.console
    say(f"data directory: {console.data_dir.resolve()}")
    say(f"database: {db._safe(console.url)}")
    if console.recovered:
        say(f"sessions interrupted by the last shutdown, marked so (recordings kept): {console.recovered}")
    if demo:
        from exorehab.console import demo as demo_clinic

        accounts = demo_clinic.load(console, say)
        say("demo accounts (user password): " + ", ".join(f"{k} {v}" for k, v in accounts.items()))
    else:
        from sqlalchemy import func, select

        with console.db() as s:
            if not s.scalar(select(func.count()).select_from(db.User)):
                say(
                    "no accounts yet: create the first administrator with "
                    f"`exorehab console init-admin --data-dir {data_dir} --username NAME`"
                )
    say(f"serving on http://{host}:{port}  (Ctrl-C stops; running sessions are e-stopped and closed)")
    uvicorn.run(app, host=host, port=port, log_level="warning", ws="websockets-sansio")


@contextlib.contextmanager
def serving(app):
    """``app`` served by uvicorn on a free loopback port in a thread (tests and benchmarks); yields its base URL."""
    import socket
    import threading
    import time

    import uvicorn

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning",
                                           ws="websockets-sansio"))  # fmt: skip
    t = threading.Thread(target=server.run, daemon=True)
    t.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if time.monotonic() > deadline or not t.is_alive():
            raise RuntimeError("the console did not start serving")
        time.sleep(0.02)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        t.join(30)
