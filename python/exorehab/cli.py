"""The ``exorehab`` command line."""

from __future__ import annotations

import math
import time

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from exorehab import _core, robots

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,  # a user's mistake is one line (main), not a traceback
    help="Upper-limb rehabilitation exoskeletons: models, dynamics, control.",
)
perf_app = typer.Typer(
    no_args_is_help=True,
    help="Speed measurements (printed, never asserted): per-call dynamics, a whole trial, IK, the quick suite.",
)
app.add_typer(perf_app, name="perf")
session_app = typer.Typer(no_args_is_help=True, help="Sessions: a controller driving a device in real time.")
app.add_typer(session_app, name="session")
device_app = typer.Typer(no_args_is_help=True, help="The device emulator: the simulated robot behind the protocol.")
app.add_typer(device_app, name="device")
log_app = typer.Typer(no_args_is_help=True, help="Session recordings (MCAP): summarise, export.")
app.add_typer(log_app, name="log")
console_app = typer.Typer(
    invoke_without_command=True,
    help="The therapist console: `exorehab console` serves it; `exorehab console init-admin` makes the first "
    "administrator (docs/console.md).",
)
app.add_typer(console_app, name="console")
console = Console()
if console.width < 110:  # pipes and CI logs: keep the tables readable
    console = Console(width=110)


class _PlainProgress:
    """Progress as plain log lines, for a pipe or a CI log where a live bar
    prints nothing until the end: one line at every whole 10 % of a task (or
    every 30 s without a total), with its description and count."""

    def __init__(self, out):
        self.out, self.tasks = out, {}
        self.is_started = False
        self.live = self  # rich's Progress.live.is_started, which the bench command asks

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def start(self):
        self.is_started = True

    def stop(self):
        self.is_started = False

    def add_task(self, description, total=None, **_):
        key = len(self.tasks)
        self.tasks[key] = {"description": description, "total": total, "completed": 0, "step": -1, "at": 0.0}
        return key

    def update(self, key, completed=None, total=None, description=None, advance=None, **_):
        t = self.tasks[key]
        if total is not None:
            t["total"] = total
        if description is not None:
            t["description"] = description
        if advance is not None:
            t["completed"] += advance
        if completed is not None:
            t["completed"] = completed
        now = time.monotonic()
        if t["total"]:
            step = int(10 * t["completed"] / t["total"])
            if step > t["step"]:
                t["step"] = step
                self.out.print(f"{t['description']}: {t['completed']:g}/{t['total']:g}", highlight=False)
        elif now - t["at"] >= 30.0:
            t["at"] = now
            self.out.print(f"{t['description']}: {t['completed']:g}", highlight=False)


def _progress_bar():
    """The progress of every long command: on a terminal a bar (description,
    bar, count, time remaining), elsewhere plain log lines."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    if not console.is_terminal:
        return _PlainProgress(console)
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TimeRemainingColumn(),
        console=console,
    )


def _data_file(path: str):
    """A suite or experiment file; the shipped ones are found from any directory (`exorehab.resources`)."""
    from exorehab import resources

    return resources.find(path)


# A sample state per robot: the documents' start postures, moving.
SAMPLE_POSTURE = {
    "ets_marse": robots.ETS_MARSE_HOME,  # elbow 90 deg, others 0 (002)
    "nuaa7": np.deg2rad([0, 10, 30, 90, 0, 0, 0]),
    "pam4": np.deg2rad([40, 0, 0, 70]),  # rehabilitation 2 posture (001)
}


def _fmt(v, digits=3) -> str:
    return "[" + ", ".join(f"{x:+.{digits}f}" for x in np.asarray(v).ravel()) + "]"


@app.command()
def demo() -> None:
    """The three robots' dynamics, a trial, the documents' experiments shortened, the quick leaderboard, speed."""
    console.rule("[bold]exorehab — the three exoskeletons of the source documents")
    for name in _core.BUILTIN_ROBOTS:
        r = robots.by_name(name)
        q = SAMPLE_POSTURE[name]
        qd = np.full(r.dof, 0.5)
        qdd = np.full(r.dof, 1.0)
        m = r.mass_matrix(q)
        table = Table(
            title=f"{name}: {r.dof} DOF, end effector '{r.end_effector}'", show_header=True, header_style="bold"
        )
        table.add_column("joint")
        for col in ("q (deg)", "lower..upper (deg)", "effort (N·m)", "M_ii (kg·m²)", "G (N·m)", "C·q̇ (N·m)", "τ (N·m)"):
            table.add_column(col, justify="right")
        g = r.gravity(q)
        cq = r.coriolis_matrix(q, qd) @ qd
        tau = r.inverse_dynamics(q, qd, qdd)
        for i, jn in enumerate(r.joint_names):
            table.add_row(
                jn,
                f"{np.rad2deg(q[i]):.0f}",
                f"{np.rad2deg(r.lower[i]):.0f}..{np.rad2deg(r.upper[i]):.0f}",
                f"{r.effort_limit[i]:.1f}",
                f"{m[i, i]:.4f}",
                f"{g[i]:+.3f}",
                f"{cq[i]:+.3f}",
                f"{tau[i]:+.3f}",
            )
        console.print(table)
        pose = r.fk(q)
        console.print(
            f"  end effector at {_fmt(pose[:3, 3])} m; q̇ = 0.5 rad/s, q̈ = 1 rad/s² for C·q̇ and τ; "
            f"cond(M) = {np.linalg.cond(m):.1f}"
        )
    console.rule("[bold]a 10 s trial: ETS-MARSE, CTC, subject 1 of document 002 ch. 5, realistic sensors")
    import exorehab as ex

    r = robots.ets_marse()
    task = ex.tasks.Sinusoid(
        r, amplitude_rad={"shoulder_ie": 0.3, "elbow_fe": 0.4, "forearm_ps": 0.3}, frequency_hz=0.5
    )
    for label, ctl in (("CTC", ex.controllers.CTC()), ("PD + gravity", ex.controllers.PDGravity())):
        start = time.perf_counter()
        trial = ex.simulate(r, ctl, task, subject=ex.subjects.brahmi2019(5, 1), seed=0)
        wall = time.perf_counter() - start
        met = trial.metrics()
        console.print(
            f"  {label:13s} MAE (deg) {_fmt(met['mae_deg'], 2)}  ‖e‖_RMS {met['rms_error']:.4f} rad  "
            f"‖τ‖_RMS {met['rms_torque']:.2f} N·m  ({len(trial.t)} steps at {trial.control_rate_hz:.0f} Hz, "
            f"plant {trial.plant_rate_hz:.0f} Hz, {wall * 1000:.0f} ms)"
        )
    console.rule("[bold]the documents' experiments, shortened (one subject, 2 s; full runs: exorehab run FILE)")
    import pathlib

    from exorehab import bench as S
    from exorehab import experiments as E
    from exorehab import resources

    root = resources.root()
    start = time.perf_counter()
    paths = sorted((root / "experiments").glob("*.toml"))
    verdicts = []
    with _progress_bar() as bar:
        job = bar.add_task("experiments", total=len(paths))
        for k, path in enumerate(paths):
            exp = E.load(path)

            def progress(done, total, label, k=k, name=exp.name):
                bar.update(job, completed=k + done / total, description=f"{name}: {label}")

            ran = E.run(exp, pathlib.Path("out/demo_experiments") / exp.name, quick=True, progress=progress)
            claims = [f"{c['better']} > {c['worse']}: {c['verdict']}" for c in ran["claims"] if c["cells"]]
            verdicts.append((exp.name, "; ".join(claims) or "no claim"))
        bar.update(job, completed=len(paths), description="experiments")
    for name, text in verdicts:
        console.print(f"  {name:24s} {text}")
    console.print(
        f"  ({time.perf_counter() - start:.0f} s; reports in out/demo_experiments/*/report.md; "
        "the full runs and what holds: docs/experiments.md)"
    )
    console.rule("[bold]leaderboard: every controller over virtual patients (quick suite, top 3 of each task)")
    import shutil

    suite = S.load(root / "suites" / "default.toml")
    start = time.perf_counter()
    shutil.rmtree("out/demo_bench", ignore_errors=True)  # fresh: the demo shows this build's results
    with _progress_bar() as bar:
        job = bar.add_task("quick suite", total=None)

        def suite_progress(done, total, what):
            bar.update(job, completed=done, total=total, description=f"quick suite: {what}")

        res = S.run(suite, "out/demo_bench", quick=True, progress=suite_progress)
    for t in S.tables(suite, pathlib.Path(res["out"]) / "results.csv"):
        console.print(f"  [bold]{t.title}[/bold]  ({t.header[2]}, p95, failed / unstable / limit hits / runs)")
        for row in t.rows[:3]:
            console.print(f"    {row[0]}. {row[1]:20s} {row[2]:>10s} {row[3]:>10s}   {row[7]}")
    console.print(
        f"  {res['runs']} runs in {time.perf_counter() - start:.1f} s. Report with plots: {res['out']}/report.html; "
        f"leaderboard: {res['out']}/leaderboard.md (full suite: exorehab bench suites/default.toml --out out/bench)"
    )
    console.rule("[bold]speed (per call, ETS-MARSE, 7 DOF)")
    r = robots.ets_marse()
    t0 = time.perf_counter()
    native = dict(_core.native_timings(r, 100000))
    q, v, a = np.full(7, 0.3), np.full(7, -0.2), np.full(7, 0.1)
    n = 20000
    start = time.perf_counter()
    for _ in range(n):
        r.inverse_dynamics(q, v, a)
    py_rnea = (time.perf_counter() - start) / n * 1e9
    console.print(
        "Rust native: "
        + ", ".join(f"{k} {native[k] / 1000:.2f} µs" for k in ("rnea", "crba", "coriolis", "aba", "jacobian"))
        + f"; RNEA through Python {py_rnea / 1000:.2f} µs"
        + f"  ({time.perf_counter() - t0:.1f} s; full table: exorehab perf calls)"
    )


@perf_app.command("calls")
def perf_calls(
    robot: str = typer.Option("ets_marse", help="built-in robot"),
    quick: bool = typer.Option(False, help="fewer iterations (smoke run)"),
) -> None:
    """Per-call time of every algorithm: Rust native, through Python, and Pinocchio's Python binding."""
    from exorehab.perf import calls as benchmarks

    rows = benchmarks.run(robot, quick=quick)
    table = Table(title=f"{robot}: mean time per call (µs)", header_style="bold")
    for col in ("algorithm", "Rust native", "exorehab (Python)", "Pinocchio (Python)", "Python ratio ours/pin"):
        table.add_column(col, justify="right")
    for row in rows:
        pin = f"{row.pinocchio_ns / 1000:.3f}" if row.pinocchio_ns else "n/a"
        ratio = f"{row.python_ns / row.pinocchio_ns:.2f}" if row.pinocchio_ns else "n/a"
        table.add_row(row.algorithm, f"{row.native_ns / 1000:.3f}", f"{row.python_ns / 1000:.3f}", pin, ratio)
    console.print(table)
    console.print(f"machine: {benchmarks.machine()}")


@perf_app.command("ik")
def perf_ik(solves: int = typer.Option(20000, min=1, help="solves timed")) -> None:
    """Time per inverse-kinematics solve on ETS-MARSE (document 002 Table 2.3's IKs)."""
    from exorehab.perf import calls

    ik = dict(_core_ik_timings("ets_marse", solves))
    console.print(
        f"inverse kinematics per solve (document 002 Table 2.3): human-like {ik['hik']:.2f} µs; "
        f"pseudo-inverse point-to-point {ik['pik_tracking']:.2f} µs seeded one sample away, "
        f"{ik['pik_from_start']:.0f} µs from the start posture"
    )
    console.print(f"machine: {calls.machine()}")


@perf_app.command("models")
def perf_models() -> None:
    """Model loading time against size: URDFs of 1,000 to 100,000 links (ours and Pinocchio's parser), DH tables."""
    from exorehab.perf import calls, models

    table = Table(title="URDF loading (best of 2)", header_style="bold")
    for col in ("links", "file (MB)", "exorehab (s)", "per link (µs)", "Pinocchio (s)"):
        table.add_column(col, justify="right")
    for r in models.run():
        pin = "n/a" if r["pin_s"] is None else f"{r['pin_s']:.3f}"
        table.add_row(str(r["links"]), f"{r['bytes'] / 1e6:.1f}", f"{r['ours_s']:.3f}", f"{r['us_per_link']:.1f}", pin)
    console.print(table)
    dh = ", ".join(f"{r['rows']} rows {r['ours_s'] * 1e3:.2f} ms" for r in models.run_dh())
    console.print(f"DH tables: {dh}")
    console.print(f"machine: {calls.machine()}")


def _print_table(title: str, header: list[str], rows: list[list[str]]) -> None:
    """A table of strings, every column right-aligned, on the console."""
    table = Table(title=title, header_style="bold")
    for col in header:
        table.add_column(col, justify="right")
    for row in rows:
        table.add_row(*row)
    console.print(table)


@perf_app.command("gym")
def perf_gym(
    seconds: float = typer.Option(2.0, min=0.1, max=600.0, help="wall time of each measurement"),
    write_docs: bool = typer.Option(
        False, "--write-docs", help="also replace this command's generated block of docs/performance.md"
    ),
) -> None:
    """Steps per second of ex.Simulator (a NumPy policy, a built-in law stepped by hand) and of the
    Gymnasium environments (random actions), per robot, with each robot's default plant."""
    from exorehab.perf import calls, ecosystem

    header = ["robot", "control rate (Hz)", "plant", "NumPy policy (steps/s)", "built-in CTC stepped (steps/s)"]
    rows = []
    for name in _core.BUILTIN_ROBOTS:
        r = ecosystem.simulator_steps(name, seconds)
        d = _core.robot_defaults(robots.by_name(name))
        plant = f"{d['plant_rate_hz'] / 1000:g} kHz {d['plant_integrator']}"
        rows.append(
            [
                name,
                f"{r['control_rate_hz']:.0f}",
                plant,
                f"{r['python_policy_steps_s']:.0f}",
                f"{r['builtin_law_steps_s']:.0f}",
            ]
        )
    env_header = ["environment", "robot", "frame_skip", "env steps/s", "control samples/s"]
    env_rows = []
    for env_id in ("exorehab/JointTracking-v0", "exorehab/Reach-v0"):
        for name in _core.BUILTIN_ROBOTS:
            r = ecosystem.env_steps(env_id, name, seconds)
            env_rows.append(
                [
                    env_id,
                    name,
                    str(r["frame_skip"]),
                    f"{r['env_steps_s']:.0f}",
                    f"{r['env_steps_s'] * r['frame_skip']:.0f}",
                ]
            )
    _print_table("ex.Simulator.step (one control sample)", header, rows)
    _print_table("Gymnasium env.step (frame_skip control samples)", env_header, env_rows)
    console.print(f"machine: {calls.machine()}")
    if write_docs:
        from exorehab.perf import report

        text = (
            f"{report.heading('exorehab perf gym', calls.machine())}\n\n"
            f"{report.table(header, rows)}\n\n{report.table(env_header, env_rows)}\n"
        )
        console.print(f"wrote {report.replace_block('gym', text)}")


@perf_app.command("data")
def perf_data(
    duration: float = typer.Option(60.0, min=1.0, max=600.0, help="trial length (s) at 2 kHz"),
    write_docs: bool = typer.Option(
        False, "--write-docs", help="also replace this command's generated block of docs/performance.md"
    ),
) -> None:
    """A long ETS-MARSE trial's data out: to_dataframe (wide, long), save to Parquet, load_trial."""
    from exorehab.perf import calls, ecosystem

    r = ecosystem.data_out(duration)
    console.print(
        f"{duration:g} s trial at 2 kHz ({r['samples']:.0f} samples): to_dataframe {r['to_dataframe_s'] * 1e3:.0f} ms, "
        f"long form {r['to_dataframe_long_s'] * 1e3:.0f} ms, save {r['save_s'] * 1e3:.0f} ms "
        f"({r['file_mb']:.1f} MB), load {r['load_s'] * 1e3:.0f} ms"
    )
    console.print(f"machine: {calls.machine()}")
    if write_docs:
        from exorehab.perf import report

        header = [
            "trial",
            "to_dataframe (ms)",
            "long form (ms)",
            "save to Parquet (ms)",
            "file (MB)",
            "load_trial (ms)",
        ]
        row = [
            f"ETS-MARSE, {duration:g} s at 2 kHz ({r['samples']:.0f} samples)",
            f"{r['to_dataframe_s'] * 1e3:.0f}",
            f"{r['to_dataframe_long_s'] * 1e3:.0f}",
            f"{r['save_s'] * 1e3:.0f}",
            f"{r['file_mb']:.1f}",
            f"{r['load_s'] * 1e3:.0f}",
        ]
        text = f"{report.heading('exorehab perf data', calls.machine())}\n\n{report.table(header, [row])}\n"
        console.print(f"wrote {report.replace_block('data', text)}")


@perf_app.command("rt")
def perf_rt(
    robot: str = typer.Option("ets_marse", help="built-in robot (its control rate: 2 kHz ETS-MARSE, 100 Hz NUAA-7)"),
    seconds: float = typer.Option(60.0, min=0.1, max=3600.0, help="length of each run"),
    spin_us: float = typer.Option(100.0, min=0.0, help="spin this long before each deadline (the first run)"),
) -> None:
    """A real-time session on the simulated robot: SCHED_FIFO with a spin before each deadline, SCHED_FIFO
    sleeping only, the default scheduler: wake-up jitter, cycle time, misses. Then the same session over UDP
    against the device emulator on loopback, with and without SCHED_FIFO: cycle time and round trip."""
    from exorehab.perf import calls

    r = robots.by_name(robot)
    table = Table(title=f"{robot}: {seconds:g} s real-time session on the simulated device", header_style="bold")
    for col in ("scheduler", "cycles", "jitter p50 / p99 / p99.9 / max (µs)", "cycle p50 / p99 / max (µs)", "misses"):
        table.add_column(col, justify="right")
    for fifo, spin in ((True, spin_us), (True, 0.0), (False, 0.0)):
        d = _core.rt_timings(r, seconds, fifo, spin)
        for w in d["warnings"]:
            console.print(f"[yellow]warning:[/yellow] {w}")
        sched = ("SCHED_FIFO" if d["fifo"] else "default") + (" + mlockall" if d["memory_locked"] else "")
        sched += f", spin {spin:g} µs" if spin else ", sleep"
        table.add_row(
            sched,
            str(d["cycles"]),
            " / ".join(f"{d[f'jitter_{k}_us']:.1f}" for k in ("p50", "p99", "p999", "max")),
            " / ".join(f"{d[f'cycle_{k}_us']:.1f}" for k in ("p50", "p99", "max")),
            str(d["misses"]),
        )
    console.print(table)
    udp = Table(
        title=f"{robot}: {seconds:g} s over UDP against the emulator (loopback, paced by the device)",
        header_style="bold",
    )
    for col in ("scheduler", "cycles", "round trip p50 / p99 / p99.9 / max (µs)", "cycle p50 / p99 / max (µs)"):
        udp.add_column(col, justify="right")
    for fifo in (True, False):
        d = _core.rt_udp_timings(r, seconds, fifo)
        for w in d["warnings"]:
            console.print(f"[yellow]warning:[/yellow] {w}")
        udp.add_row(
            ("SCHED_FIFO" if d["fifo"] else "default") + (" + mlockall" if d["memory_locked"] else ""),
            f"{d['cycles']} ({d['round_trips']} answered in time)",
            " / ".join(f"{d[f'rtt_{k}_us']:.1f}" for k in ("p50", "p99", "p999", "max")),
            " / ".join(f"{d[f'cycle_{k}_us']:.1f}" for k in ("p50", "p99", "max")),
        )
    console.print(udp)
    console.print(f"machine: {calls.machine()}")


@perf_app.command("console")
def perf_console(
    seconds: float = typer.Option(20.0, min=2.0, max=600.0, help="length of each watched session"),
    viewers: int = typer.Option(20, min=1, max=100, help="live pages watching the session"),
    clients: str = typer.Option("browser", help="browser (headless Chromium pages) or ws (bare WebSocket clients)"),
    patients: int = typer.Option(10_000, min=1, help="patients in the latency run's database"),
    sessions: int = typer.Option(100_000, min=1, help="sessions in the latency run's database"),
) -> None:
    """The console: the loop's jitter with and without live viewers of a 2 kHz session, then page and API
    latency (p50/p99) on a database of many patients and sessions (docs/performance.md)."""
    from exorehab.perf import calls
    from exorehab.perf import console as bench

    if clients not in ("browser", "ws"):
        raise ValueError(f"--clients: {clients!r} must be browser or ws")
    rows = bench.watched(seconds, viewers, clients)
    table = Table(title=f"a {seconds:g} s ETS-MARSE session at 2 kHz on the simulated device, watched live",
                  header_style="bold")  # fmt: skip
    for col in ("viewers", "scheduler", "cycles", "wake jitter p99 / max (µs)", "cycle p99 (µs)", "misses",
                "frames / viewer"):  # fmt: skip
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(f"{r['viewers']} {r['clients']}", "SCHED_FIFO" if r["fifo"] else "default", str(r["cycles"]),
                      f"{r['jitter_p99_us']:.1f} / {r['jitter_max_us']:.1f}", f"{r['cycle_p99_us']:.1f}",
                      str(r["misses"]), f"{r['frames_per_viewer']:.0f}")  # fmt: skip
    console.print(table)
    lat, fill_s = bench.api(patients, sessions)
    table = Table(title=f"latency over HTTP on loopback: {patients} patients, {sessions} sessions (SQLite; filled in "
                  f"{fill_s:.1f} s)", header_style="bold")  # fmt: skip
    for col in ("request", "p50 (ms)", "p99 (ms)", "requests"):
        table.add_column(col, justify="right")
    for r in lat:
        table.add_row(r["case"], f"{r['p50_ms']:.1f}", f"{r['p99_ms']:.1f}", str(r["n"]))
    console.print(table)
    console.print(f"machine: {calls.machine()}")


@perf_app.command("suite")
def perf_suite(
    suite: str = typer.Argument("suites/default.toml", help="benchmark suite file"),
    out: str = typer.Option("out/perf_suite", "--out", help="output folder (emptied first)"),
    full: bool = typer.Option(False, "--full", help="the whole suite, not the quick one (minutes)"),
    write_docs: bool = typer.Option(
        False, "--write-docs", help="also replace this command's generated block of docs/performance.md"
    ),
) -> None:
    """The quick suite (or with --full the whole one) with 1 and 2 workers: runs per second of each, and
    whether their results are identical."""
    import pathlib
    import shutil

    from exorehab import bench as S
    from exorehab.perf import calls

    spec = S.load(_data_file(suite))
    shutil.rmtree(out, ignore_errors=True)
    walls = {}
    for workers in (1, 2):
        start = time.perf_counter()
        res = S.run(spec, f"{out}/w{workers}", workers=workers, quick=not full)
        walls[workers] = (time.perf_counter() - start, res["runs"])
    same = (pathlib.Path(out) / "w1" / "results.csv").read_bytes() == (
        pathlib.Path(out) / "w2" / "results.csv"
    ).read_bytes()
    for workers, (wall, runs) in walls.items():
        console.print(
            f"{workers} worker{'s' if workers > 1 else ''}: {runs} runs in {wall:.1f} s ({runs / wall:.1f} runs/s)"
        )
    console.print(f"speed-up ×{walls[1][0] / walls[2][0]:.2f}; results.csv identical: {same}")
    console.print(f"machine: {calls.machine()}")
    if write_docs:
        from exorehab.perf import report

        name = "suite --full" if full else "suite"
        rows = [[str(w), str(runs), f"{wall:.1f}", f"{runs / wall:.1f}"] for w, (wall, runs) in walls.items()]
        body = report.table(["workers", "runs", "wall clock (s)", "runs / s"], rows)
        text = (
            f"{report.heading('exorehab perf ' + name, calls.machine())}\n\n{body}\n\n"
            f"results.csv identical between 1 and 2 workers: {same}.\n"
        )
        console.print(f"wrote {report.replace_block('suite-full' if full else 'suite', text)}")


def _core_ik_timings(robot: str, solves: int):
    from exorehab import _core, robots

    return _core.ik_timings(robots.by_name(robot), solves)


@app.command("bench")
def bench(
    suite: str = typer.Argument("suites/default.toml", help="benchmark suite file"),
    out: str = typer.Option(
        "out/bench", "--out", help="output folder: new, empty, or one this suite wrote (then it resumes)"
    ),
    workers: int = typer.Option(0, help="processes (0 = all cores)"),
    quick: bool = typer.Option(False, help="reduced suite: 2 subjects, 2 tasks per robot, 2 s (CI, smoke checks)"),
    scheduler: str = typer.Option("", help="a Dask scheduler address (tcp://HOST:PORT) to run on a cluster"),
    timeout: float = typer.Option(
        600.0,
        min=0.0,
        help="seconds a run may take before its worker is killed and the run recorded as failed (0 = no limit)",
    ),
    retry_failed: bool = typer.Option(False, "--retry-failed", help="run again the runs recorded as failed"),
    fresh: bool = typer.Option(
        False, "--fresh", help="discard the results already in --out (a bench folder of ours only) and start again"
    ),
    save_trials: bool = typer.Option(
        False, "--save-trials", help="also write each run's time series: OUT/trials/*.parquet (ex.load_trial)"
    ),
) -> None:
    """Every controller on every task over a population of virtual patients: results.csv and leaderboard.md."""
    from exorehab import bench as S

    spec = S.load(_data_file(suite))
    client = None
    if scheduler:
        from dask.distributed import Client

        client = Client(scheduler)
    # The bar starts with the first finished run: a refused folder prints its one error line only.
    bar = _progress_bar()
    job = bar.add_task(spec.name, total=None)

    def progress(done, total, what):
        if not bar.live.is_started:
            bar.start()
        bar.update(job, completed=done, total=total, description=f"{spec.name}: {what}")

    start = time.perf_counter()
    try:
        res = S.run(
            spec,
            out,
            workers=workers or None,
            quick=quick,
            progress=progress,
            client=client,
            timeout=timeout or None,
            retry_failed=retry_failed,
            fresh=fresh,
            save_trials=save_trials,
        )
    finally:
        if bar.live.is_started:
            bar.stop()
    wall = time.perf_counter() - start
    rate = f", {res['ran'] / wall:.1f} runs/s" if res["ran"] else ""
    retried = f", {res['retried']} failed ones retried" if res["retried"] else ""
    console.print(
        f"{res['runs']} runs ({res['ran']} run now in {wall:.1f} s{rate}{retried}, the rest resumed); "
        f"{res['failed']} failed; results in {res['out']}/results.csv (and results.parquet), "
        f"failures in {res['out']}/failures.csv"
    )
    if res["repaired"]:
        console.print(
            f"[yellow]{res['repaired']} runs recorded as finished had lost rows in the store; they were run again"
        )
    import pathlib

    for t in S.summary(S.tables(spec, pathlib.Path(res["out"]) / "results.csv")):
        table = Table(title=t.title, header_style="bold")
        for col in t.header:
            table.add_column(col, justify="left" if col == "controller" else "right")
        for row in t.rows:
            table.add_row(*row)
        console.print(table)
    console.print(f"full leaderboard: {res['out']}/leaderboard.md; report with plots: {res['out']}/report.html")


@app.command("calibrate")
def calibrate_cmd(
    robot: str = typer.Argument(..., help="robot whose plant to calibrate: nuaa7, pam4 or ets_marse"),
    trials: int = typer.Option(40, min=1, help="Optuna trials (each runs the baseline on every fitted cell)"),
    seed: int = typer.Option(0, min=0, max=2**32 - 1, help="the optimiser's seed"),
    out: str = typer.Option("", help="the calibration file to write (default models/ROBOT.calibration.toml)"),
) -> None:
    """Fit the plant's unknown parameters to one baseline's published cells per document (exorehab.calibration).

    The experiment files on ROBOT with a [calibration] table name the baseline and the metrics; the result
    (values, provenance, residuals per cell) is the robot's calibration file, which scenarios with
    calibration = "calibrated" take."""
    from exorehab import calibration

    with _progress_bar() as bar:
        job = bar.add_task(f"calibrate {robot}", total=trials)

        def progress(done, total, value):
            bar.update(job, completed=done, total=total, description=f"calibrate {robot}: last {value:.4g}")

        res = calibration.calibrate(robot, trials, seed, progress=progress)
    path = calibration.write(res, out or None)
    fit = res["fit"]
    console.print(
        f"objective (mean squared log-ratio to the published cells): as published {fit.as_published_objective:.4g}"
        f" → calibrated {fit.calibrated_objective:.4g}"
    )
    for k, v in res["values"].items():
        console.print(f"  {k} = {v:g}")
    within = sum(abs(math.log(r.calibrated / r.document)) <= math.log(1.25) for r in fit.residuals if r.calibrated > 0)
    console.print(f"{within} of {len(fit.residuals)} fitted cells within ±25 % of the document's; wrote {path}")


#: Where ``exorehab tune`` writes by default: a scratch folder, never the
#: committed tuned/ files that suites and experiment files reference (issue
#: 15, item 18: the README's example replaced one).
TUNE_OUT = "out/tuned"


@app.command("tune")
def tune_cmd(
    controller: str = typer.Argument(..., help="controller name, e.g. BITDE-R"),
    robot: str = typer.Option("", help="robot of the suite entry (required unless --nominal)"),
    task: str = typer.Option("", help="task name in that entry (required unless --nominal)"),
    suite: str = typer.Option("suites/default.toml", help="suite file (population, scenario, tasks)"),
    nominal: str = typer.Option(
        "",
        help="tune on the nominal model instead (no subject, no perturbation) over this experiment file's "
        "first task, as document 000 optimised its baseline offline",
    ),
    trials: int = typer.Option(30, min=1, help="Optuna trials"),
    seed: int = typer.Option(
        0, min=0, max=2**32 - 1, help="study seed (the study is reproducible from it; Optuna's sampler takes 32 bits)"
    ),
    train: int = typer.Option(4, min=1, help="training patients"),
    test: int = typer.Option(8, min=1, help="test patients (disjoint from the training ones)"),
    out: str = typer.Option(
        TUNE_OUT,
        help="folder for the tuned controller entry (CONTROLLER_ROBOT_TASK.toml in it), or a .toml file; "
        "the committed tuned/ files are replaced only with --out tuned --force",
    ),
    force: bool = typer.Option(False, "--force", help="overwrite the tuned file if it exists"),
    baseline_from: str = typer.Option(
        "",
        help="compare with this experiment/suite file's gains for the controller, and hold those outside the "
        "search space (default: library defaults)",
    ),
    scenario: str = typer.Option("", help="the robot entry's named scenario (default: the task's first)"),
    experiment: str = typer.Option(
        "",
        "--experiment",
        help="tune controller KEY of this experiment file (or 'all' of them) by the documents' one rule "
        "(exorehab.tune.experiment); --train subjects (default 3), --out folder (default tuned/experiments)",
    ),
) -> None:
    """Tune a controller's gains on a training population; score them on a disjoint test population
    (or, with --nominal, on the nominal model alone; with --experiment, by the experiments' one rule)."""
    from exorehab import bench as S
    from exorehab import tune as T

    if experiment:
        _tune_experiment(controller, experiment, trials, seed, train if train != 4 else 3, out, force)
        return
    if nominal:
        _tune_nominal(controller, nominal, trials, seed, out, force)
        return
    if not robot or not task:
        raise typer.BadParameter("--robot and --task are required (or --nominal EXPERIMENT)")
    target = _tuned_file(out, f"{controller}_{robot}_{task}.toml", force)  # before the study, not after it
    spec = S.load(_data_file(suite))
    with _progress_bar() as bar:
        job = bar.add_task(f"tune {controller}", total=trials + 4)

        def progress(done, total, score):
            bar.update(job, completed=done, total=total, description=f"tune {controller}: last {score:.4g}")

        baseline = T.baseline_from(baseline_from, controller) if baseline_from else None
        res = T.tune(spec, controller, robot, task, trials, seed, train, test, progress, baseline, scenario or None)
    res["baseline_source"] = baseline_from or "library defaults"
    path = T.write(res, target)
    console.print(
        f"{controller} on {robot}/{task} ({res['scenario']}): test patients' mean {res['metric']} "
        f"{res['test_tuned']:.4g} tuned vs "
        f"{res['test_default']:.4g} {'baseline' if baseline else 'default'} "
        f"(training {res['train_tuned']:.4g} vs {res['train_default']:.4g}); "
        f"gains {res['params']} → {path}"
    )


@perf_app.command("convergence")
def perf_convergence(
    suite: str = typer.Argument("suites/default.toml", help="benchmark suite file"),
    out: str = typer.Option("out/perf_convergence", "--out", help="output folder (runs.csv, summary.csv, plot)"),
    subjects: int = typer.Option(4, min=1, help="the suite's first patients run"),
    robot: str = typer.Option("", "--robot", help="only this robot (default: every robot)"),
    workers: int = typer.Option(2, min=1, help="processes"),
    write_docs: bool = typer.Option(
        False, "--write-docs", help="also replace this command's generated block of docs/performance.md (and its plot)"
    ),
) -> None:
    """The plant integrator's convergence study: each robot's default scenario at several plant rates and
    Runge–Kutta schemes against the 50 kHz RK4 reference; the metrics' error against the cost per trial
    (exorehab.perf.convergence)."""
    import pathlib

    from exorehab import bench as S
    from exorehab.perf import calls
    from exorehab.perf import convergence as C

    spec = S.load(_data_file(suite))
    if robot and robot not in C.CONFIGS:
        raise typer.BadParameter(f"--robot {robot!r}: the study has configurations for {sorted(C.CONFIGS)}")
    runs = C.study_runs(spec, subjects, (robot,) if robot else None)
    with _progress_bar() as bar:
        job = bar.add_task("convergence", total=None)
        rows = C.run_study(runs, workers, progress=lambda d, t: bar.update(job, completed=d, total=t))
    table = C.summarise(rows)
    C.add_stress(table)
    command = (
        "exorehab perf convergence"
        + (f" --robot {robot}" if robot else "")
        + (f" --subjects {subjects}" if subjects != 4 else "")
    )
    paths = C.write(rows, table, pathlib.Path(out), calls.machine(), command)
    console.print(paths["markdown"].read_text())
    for r in sorted({e["robot"] for e in table}):
        best = C.converged_plant(table, r)
        console.print(f"{r}: cheapest converged plant {C.label(*best)}" if best else f"{r}: none converged")
    console.print(f"plot: {paths['plot']}; per run: {paths['runs']}")
    if write_docs:
        import shutil

        from exorehab.perf import report

        figure = report.DOC.parent / "figures" / "plant_convergence.png"
        figure.parent.mkdir(exist_ok=True)
        shutil.copyfile(paths["plot"], figure)
        text = paths["markdown"].read_text() + "\n![Plant rate: error against cost](figures/plant_convergence.png)\n"
        console.print(f"wrote {report.replace_block('convergence', text)} and {figure}")


@perf_app.command("anchors")
def perf_anchors(
    robot: str = typer.Option("ets_marse", help="built-in robot"),
    seconds: float = typer.Option(10.0, min=0.5, max=600.0, help="length of the open-loop trial (s) at 2 kHz"),
    repeats: int = typer.Option(3, min=1, help="runs of each trial; the best is reported"),
    write_docs: bool = typer.Option(
        False, "--write-docs", help="also replace this command's generated block of docs/performance.md"
    ),
) -> None:
    """exorehab, Pinocchio and MuJoCo in one run: per call (FK, RNEA, ABA) and per open-loop trial
    (MuJoCo's C loop through mujoco.rollout), with the ratios (exorehab.perf.anchors)."""
    from exorehab.perf import anchors, report

    rb = robots.by_name(robot)
    call_header = [
        "call",
        "exorehab native (µs)",
        "exorehab via Python (µs)",
        "Pinocchio via Python (µs)",
        "MuJoCo via Python (µs)",
        "Pinocchio / exorehab",
        "MuJoCo / exorehab",
    ]
    call_rows = []
    for r in anchors.per_call(rb):
        ours = r["exorehab_python_us"]
        call_rows.append(
            [
                r["call"],
                f"{r['exorehab_native_us']:.3f}",
                f"{ours:.3f}",
                f"{r['pinocchio_python_us']:.3f}",
                f"{r['mujoco_python_us']:.3f}",
                f"{r['pinocchio_python_us'] / ours:.2f}",
                f"{r['mujoco_python_us'] / ours:.2f}",
            ]
        )
    t = anchors.per_trial(rb, seconds, repeats)
    trial_header = [
        "loop",
        "ms",
        "µs / step",
        "× exorehab",
        f"max abs Δq vs exorehab, first {anchors.AGREE_S:g} s (rad)",
    ]
    trial_rows = []
    for name, ms, dq in (
        ("exorehab compiled trial", t["exorehab_ms"], "–"),
        ("MuJoCo mujoco.rollout (C loop)", t["mujoco_rollout_ms"], f"{t['mujoco_max_dq']:.1e}"),
        (
            f"Python + Pinocchio aba ({t['pinocchio_steps_timed']} steps timed, scaled)",
            t["pinocchio_python_ms"],
            f"{t['pinocchio_max_dq']:.1e}",
        ),
    ):
        trial_rows.append([name, f"{ms:.1f}", f"{ms * 1e3 / t['steps']:.2f}", f"{ms / t['exorehab_ms']:.2f}", dq])
    titles = (
        f"{robot}: per call (through Python: best of 5 × 3000 calls; native: 200 000 calls)",
        f"{robot}: open-loop trial, {seconds:g} s at 2 kHz ({t['steps']} steps, RK4 at the control rate), "
        f"best of {repeats}",
    )
    for title, header, rows in zip(titles, (call_header, trial_header), (call_rows, trial_rows), strict=True):
        _print_table(title, header, rows)
    console.print(f"machine: {t['machine']}")
    if write_docs:
        cmd = "exorehab perf anchors" + (f" --robot {robot}" if robot != "ets_marse" else "")
        text = (
            f"{report.heading(cmd, t['machine'])}\n\n{titles[0]}:\n\n{report.table(call_header, call_rows)}\n\n"
            f"{titles[1]}:\n\n{report.table(trial_header, trial_rows)}\n"
        )
        console.print(f"wrote {report.replace_block('anchors', text)}")


@perf_app.command("trial")
def perf_trial(
    duration: float = typer.Option(10.0, help="trial length (s)"),
    repeats: int = typer.Option(3, min=1, help="runs of each trial; the best is reported"),
    write_docs: bool = typer.Option(
        False, "--write-docs", help="also replace this command's generated block of docs/performance.md"
    ),
) -> None:
    """One whole CTC trial on ETS-MARSE: compiled exorehab against the same loop in Python + Pinocchio."""
    from exorehab.perf import trial as sim_benchmark

    res = sim_benchmark.run(duration=duration, repeats=repeats)
    table = Table(
        title=f"ETS-MARSE CTC trial, {duration:g} s at 2 kHz ({res['steps']} control steps), best of {repeats}",
        header_style="bold",
    )
    for col in ("trial", "wall clock (ms)", "µs / step", "‖e‖_RMS (rad)"):
        table.add_column(col, justify="right")
    for row in sim_benchmark.format_rows(res):
        table.add_row(*row)
    console.print(table)
    console.print(
        f"speed-up (Python + Pinocchio / exorehab): {res['speedup']:.1f}×; exorehab / floor: {res['floor_ratio']:.2f}"
    )
    console.print(f"machine: {res['machine']}")
    if write_docs:
        from exorehab.perf import report

        body = report.table(
            ["trial", "wall clock (ms)", "µs / step", "‖e‖_RMS (rad)"],
            [list(r) for r in sim_benchmark.format_rows(res)],
        )
        text = (
            f"{report.heading('exorehab perf trial', res['machine'])}\n\n"
            f"ETS-MARSE CTC trial, {duration:g} s at 2 kHz ({res['steps']} control steps), best of {repeats}.\n\n"
            f"{body}\n\nSpeed-up (Python + Pinocchio / exorehab): {res['speedup']:.1f}×; "
            f"exorehab / floor: {res['floor_ratio']:.2f}.\n"
        )
        console.print(f"wrote {report.replace_block('trial', text)}")


@app.command()
def view(
    what: str = typer.Argument(..., help="a built-in robot, a URDF file, or a saved trial (.parquet)"),
    out: str = typer.Option("", "--out", help="the MCAP file to write (default: beside a trial, or out/ROBOT.mcap)"),
    seconds: float = typer.Option(2.0, min=0.1, max=600.0, help="a robot: how long it is shown holding its home"),
) -> None:
    """Write what to look at in 3D as an MCAP file for Foxglove (open it there, or drag it onto
    app.foxglove.dev): a saved trial replays (what the controller saw, the reference, the torques, the
    links' poses at 50 Hz and the URDF); a robot holds its home posture."""
    from pathlib import Path

    import exorehab as ex

    given = Path(what)
    if given.suffix == ".parquet":
        trial = ex.load_trial(given)
        robot = robots.by_name(trial.robot)
        target = Path(out) if out else given.with_suffix(".mcap")
    else:
        if given.suffix == ".urdf":
            from exorehab.schema import read_text

            read_text(what, "URDF")
            robot = ex.Robot.from_urdf(what)
        else:
            robot = robots.by_name(what)
        hold = ex.tasks.Sinusoid(robot, 0.0, 0.0, duration_s=seconds)
        trial = ex.simulate(robot, ex.controllers.PDGravity(), hold, scenario={"sensors": "ideal"})
        target = Path(out) if out else Path("out") / f"{robot.name}.mcap"
        target.parent.mkdir(parents=True, exist_ok=True)
    trial.save(target, robot=robot)
    console.print(f"wrote {target}: open it in Foxglove (3D panel: /tf and /robot_description; plots: /exorehab/cycle)")


@app.command()
def info(robot: str = typer.Argument(..., help="built-in robot name or URDF path")) -> None:
    """Print a robot's joints, limits and frames."""
    from pathlib import Path

    from exorehab import Robot

    if Path(robot).suffix == ".urdf":
        from exorehab.schema import read_text

        read_text(robot, "URDF")  # a regular file of bounded size: not a FIFO or /dev/zero (the parser reads it all)
        r = Robot.from_urdf(robot)
    else:
        r = robots.by_name(robot)
    console.print(r)
    for i, jn in enumerate(r.joint_names):
        console.print(
            f"  {jn:28s} [{np.rad2deg(r.lower[i]):7.1f}, {np.rad2deg(r.upper[i]):7.1f}] deg  "
            f"effort {r.effort_limit[i]:7.2f} N·m  gear {r.gear_ratio[i]:6.1f}  "
            f"Coulomb {r.coulomb[i]:.2f}  viscous {r.viscous[i]:.2f}"
        )
    console.print("  frames: " + ", ".join(r.frame_names))


@app.command()
def run(
    experiment: str = typer.Argument(..., help="experiment file (TOML), e.g. experiments/wu2019_table1.toml"),
    out: str = typer.Option("out", "--out", help="output directory"),
    quick: bool = typer.Option(False, help="one subject, 2 s per trial (smoke run)"),
    device: str = typer.Option("", help="run on a device instead (sim or udp://HOST:PORT), in real time, recorded"),
    subjects: str = typer.Option(
        "file",
        "--subjects",
        help="'file': the file's subjects (plus its [statistics] sample); 'population:N': N new healthy "
        "subjects drawn around them instead",
    ),
    seed: int = typer.Option(None, "--seed", help="replaces the file's seed (the subjects drawn and the trials)"),
    save_trials: bool = typer.Option(
        False, "--save-trials", help="also write every trial's time series: OUT/trials/*.parquet (ex.load_trial)"
    ),
) -> None:
    """Run an experiment file: metrics.csv, report.md and figures in OUT (or, with --device, sessions on a device).

    A trial that fails (e.g. an unstable plant) is listed in OUT/failures.csv and the others go on; the
    exit status is then 1 (2: a bad file, field or value, found before the first trial)."""
    from exorehab import experiments
    from exorehab.schema import output_dir

    exp = experiments.with_subjects(experiments.load(_data_file(experiment)), subjects, seed)
    output_dir(out, "--out folder")
    if device and save_trials:
        raise ValueError("--save-trials: a device run records its sessions (MCAP) already; use one or the other")
    if device:
        from exorehab.experiments.device import run_on_device

        with _progress_bar() as bar:
            job = bar.add_task(f"{exp.name} on {device}", total=None)

            def on_device(done, total, label):
                bar.update(job, completed=done, total=total, description=f"{exp.name} on {device}: {label}")

            res = run_on_device(exp, out, device, quick=quick, progress=on_device)
        for task_name, key, mode, fault, cycles, misses, dropped, late, repeated, lost, unrec, rec in res["sessions"]:
            console.print(
                f"{task_name} {key}: ended {mode}{' (' + fault + ')' if fault else ''}, {cycles} cycles, "
                f"misses {misses}, dropped {dropped}; readings late {late}, repeated {repeated}, lost {lost}; "
                f"cycles not recorded {unrec} → {rec}",
                highlight=False,
            )
        console.print(f"wrote {res['out']}/metrics.csv and sessions.csv")
        return
    with _progress_bar() as bar:
        job = bar.add_task(exp.name, total=None)

        def progress(done, total, label):
            bar.update(job, completed=done, total=total, description=f"{exp.name}: {label}")

        result = experiments.run(exp, out, quick=quick, progress=progress, save_trials=save_trials)
    colour = {"holds": "green", "reversed": "red"}
    for c in result["claims"]:
        mark = f"[{colour.get(c['verdict'], 'yellow')}]{c['verdict']}[/]"
        ratio = "" if math.isnan(c["ci"][0]) else f", ratio {c['ratio']:.3g} [{c['ci'][0]:.3g}, {c['ci'][1]:.3g}]"
        lost = f"; not counted, a trial failed: {', '.join(c['dropped'])}" if c["dropped"] else ""
        counts = c["counts"]
        console.print(
            f"{c['better']} better than {c['worse']} on {', '.join(c['metrics'])}: {mark}{ratio} "
            f"({c['subjects']} subjects; cells {counts['holds']} hold, {counts['no detectable difference']} "
            f"undecided, {counts['reversed']} reversed{lost})"
        )
    console.print(f"wrote {result['out']}/metrics.csv, samples.csv, verdicts.csv, report.md and figures")
    failures = result["failures"]
    if failures:
        # The finished trials are kept; the run still says it is incomplete (exit status 1).
        for _, task_name, subject, ctl, why in failures[:10]:
            console.print(f"[yellow]failed:[/yellow] {task_name} {subject} {ctl}: {why}", highlight=False)
        more = f" ({len(failures) - 10} more)" if len(failures) > 10 else ""
        console.print(
            f"[red]{len(failures)} trial{'s' if len(failures) > 1 else ''} failed{more}[/red]: "
            f"listed in {result['out']}/failures.csv; metrics.csv has the {result['trials'] - len(failures)} that "
            "finished",
            highlight=False,
        )
        raise typer.Exit(1)


#: The rehearsal a session runs when no task is named and none of the suite's
#: robot entry fits the robot's speed limits: the elbow ±14° (0.25 rad) and
#: the shoulder's flexion ±9° (0.15 rad) about home at 0.4 Hz, 36°/s at the
#: fastest (the safety tests' sinusoid; below the console's 60°/s).
REHEARSAL = {"elbow": 0.25, "shoulder_fe": 0.15, "frequency_hz": 0.4, "duration_s": 20.0}


def _rehearsal(robot: str, r):
    """The REHEARSAL sinusoid as a task spec of robot ``r``."""
    import math

    from exorehab.experiments import TaskSpec

    amp = {j: REHEARSAL["elbow"] for j in r.joint_names if "elbow" in j}
    amp.update({j: REHEARSAL["shoulder_fe"] for j in r.joint_names if "shoulder" in j and "fe" in j})
    return TaskSpec(
        name="rehearsal",
        kind="Sinusoid",
        joints=list(amp),
        duration_s=REHEARSAL["duration_s"],
        amplitude_deg={j: math.degrees(a) for j, a in amp.items()},
        frequency_hz=REHEARSAL["frequency_hz"],
    )


def _session_task(robot: str, r, task: str):
    """A task name of the default suite's robot entry or a task file (TOML, one task); none named:
    the entry's first task that fits the robot's speed limits, else the REHEARSAL."""
    import pathlib

    from exorehab import bench as S

    if task.endswith(".toml"):
        from exorehab.experiments import TaskSpec
        from exorehab.schema import load_toml

        return load_toml(TaskSpec, pathlib.Path(task), "task")
    entry = S.load(_data_file("suites/default.toml")).entry(robot)
    names = [t.name for t in entry.tasks]
    if not task:
        limit = list(r.velocity_limit)
        fits = (t for t in entry.tasks if all(p <= v for p, v in zip(t.build(r).peak_speed(r), limit, strict=True)))
        return next(fits, None) or _rehearsal(robot, r)
    found = next((t for t in entry.tasks if t.name == task), None)
    if found is None:
        raise ValueError(
            f"task {task!r} is not in the default suite's {robot} entry (nor a .toml file); it has {names}"
        )
    return found


class _Keys:
    """Single keys from a terminal, without Enter (nothing when stdin is not one)."""

    def __init__(self):
        import sys

        self.fd = sys.stdin.fileno() if sys.stdin and sys.stdin.isatty() else None
        self.saved = None

    def __enter__(self):
        if self.fd is not None:
            import termios
            import tty

            self.saved = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)
        return self

    def read(self, timeout: float) -> str:
        import os
        import select

        if self.fd is None:
            time.sleep(timeout)
            return ""
        ready, _, _ = select.select([self.fd], [], [], timeout)
        return os.read(self.fd, 16).decode(errors="ignore") if ready else ""

    def __exit__(self, *exc):
        if self.saved is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self.saved)


# After an e-stop from a signal, the safe hold lasts this long before the loop
# ends and the device is deactivated (the arm is held, not dropped, meanwhile).
SIGNAL_HOLD_S = 0.3


@session_app.command("run")
def session_run(
    robot: str = typer.Option("ets_marse", help="built-in robot"),
    controller: str = typer.Option("CTC", help="controller name, e.g. BITDE-R"),
    task: str = typer.Option(
        "",
        help="a task of the default suite's robot entry (default: its first within the robot's speed limits, "
        "else a gentle elbow rehearsal), or a task file",
    ),
    device: str = typer.Option(
        "sim", help="sim, or udp://HOST:PORT[?key=FILE] (e.g. exorehab device serve; key: a pre-shared key file)"
    ),
    seconds: float = typer.Option(0.0, min=0.0, max=86400.0, help="session length (0: the task's duration)"),
    record: str = typer.Option("", help="MCAP file to record every cycle to (must not exist)"),
    live: str = typer.Option("", help="HOST:PORT of a Foxglove WebSocket server to stream to (e.g. 127.0.0.1:8765)"),
    seed: int = typer.Option(0, min=0, max=2**64 - 1, help="seed of the simulated device"),
    fifo: bool = typer.Option(True, help="ask for SCHED_FIFO and locked memory"),
) -> None:
    """Run a controller on a device behind the safety supervisor, with a live status line.

    Keys: e or space e-stop, s stop (torque ramps out), r reset a fault, q quit. Ctrl-C and SIGTERM
    e-stop: the arm is held safe, then the device is deactivated. Exit status: 0 ran its course,
    3 ended in an e-stop, 4 ended on a fault, 5 e-stopped by a signal, 6 quit before its end."""
    import signal
    import sys

    import exorehab as ex

    r = robots.by_name(robot)
    spec = _session_task(robot, r, task)
    ctl = ex.controllers.by_name(controller)
    s = ex.runtime.Session(
        r,
        ctl,
        spec.build(r),
        device=device,
        seconds=seconds or None,
        seed=seed,
        fifo=fifo,
        record=record or None,
        live=live or None,
        task_name=spec.name,
        # At a terminal the operator can reset a fault (key r): the session waits for it.
        safe_wait_s=ex.runtime.MAX_PAUSE_S if sys.stdin and sys.stdin.isatty() else 0.0,
    )
    caught: list[int] = []

    def on_signal(signum, frame):
        # E-stop at once, from the handler: the loop takes it on its next cycle.
        caught.append(signum)
        try:
            s.estop()
        except ValueError:  # not started yet: nothing moves
            pass

    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        s.start()
        where = f", live on ws://{live.rsplit(':', 1)[0]}:{s.live_port}" if live else ""
        console.print(
            f"{controller} on {robot} ({device}), task {spec.name}{where} — e e-stop, s stop, r reset, q quit, "
            "Ctrl-C e-stops"
        )
        estopped_at = None
        with _Keys() as keys:
            while not (st := s.status())["done"]:
                console.print(
                    f"  cycle {st['cycle']:>8d}  {st['mode']:<9s}  cycle {st['last_cycle_us']:6.1f} µs  "
                    f"misses {st['misses']}  error {st['error_deg']:6.2f}°"
                    + (f"  dropped {st['dropped']}" if st["dropped"] else ""),
                    end="\r",
                )
                key = keys.read(0.1)
                if caught and estopped_at is None:
                    s.estop()
                    estopped_at = time.monotonic()
                    console.print(f"\n  {signal.Signals(caught[0]).name}: e-stop")
                if estopped_at is not None and time.monotonic() - estopped_at > SIGNAL_HOLD_S:
                    s.quit()
                if key in ("e", " "):
                    s.estop()
                    console.print("\n  e-stop")
                elif key == "s":
                    s.stop()
                elif key == "r":
                    try:
                        s.reset_fault()
                    except RuntimeError as e:
                        console.print(f"\n  {e}")
                elif key == "q":
                    s.stop()
                    estopped_at = time.monotonic()
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
    out = s.wait()
    out["signal"] = bool(caught)
    console.print()
    for cycle, t, frm, to, cause in out["transitions"]:
        console.print(f"  {t:8.3f} s  cycle {cycle:>8d}  {frm} → {to}" + (f"  ({cause})" if cause else ""))
    console.print(
        f"ended {out['mode']}"
        + (f", fault {out['fault']}" if out["fault"] else "")
        + f"; {out['cycles']} cycles, misses {out['misses']}, cycle p99 {out['cycle_p99_us']:.1f} µs"
    )
    if "record" in out:
        rec = out["record"]
        console.print(
            f"recorded {rec['cycles']} cycles, {rec['transitions']} transitions to {record}"
            + (f", [red]{rec['dropped']} dropped[/red]" if rec["dropped"] else "")
        )
    for w in out["warnings"]:
        console.print(f"[yellow]warning:[/yellow] {w}")
    code = session_exit_code(out, quit_early=estopped_at is not None and not caught and out["fault"] is None)
    if code:
        raise typer.Exit(code)


# `exorehab session run`'s exit status by outcome (docs/runtime.md, "Exit status").
SESSION_EXIT = {"completed": 0, "estop": 3, "fault": 4, "signal": 5, "quit": 6}


def session_exit_code(out: dict, quit_early: bool = False) -> int:
    """0: the session ran its course and stopped; 3: it ended in an e-stop
    (the operator's, a key or the API); 4: it ended on any other fault
    (device, link, sensor, controller, limits); 5: SIGINT or SIGTERM e-stopped
    it; 6: the operator quit before its end. (1: it could not run; 2: bad
    arguments.)"""
    fault = out.get("fault")
    if fault == "Estop":
        return SESSION_EXIT["signal"] if out.get("signal") else SESSION_EXIT["estop"]
    if fault:
        return SESSION_EXIT["fault"]
    return SESSION_EXIT["quit"] if quit_early else SESSION_EXIT["completed"]


@log_app.command("show")
def log_show(
    path: str = typer.Argument(..., help="a session's MCAP file"),
    csv: str = typer.Option("", "--csv", help="also export every cycle to this CSV file"),
    parquet: str = typer.Option("", "--parquet", help="also export every cycle to this Parquet file"),
) -> None:
    """Summarise a recording: the session, its timing, every transition, the tracking; export CSV or Parquet."""
    from exorehab import log

    for out in (csv, parquet):
        if out:
            log.check_export(out)  # a bad export path is found before the recording is read
    rec = log.read(path)
    d = rec.describe()
    table = Table(title=f"{path}", header_style="bold", show_header=False)
    for k in (
        "robot",
        "controller",
        "task",
        "device",
        "cycles",
        "first_cycle",
        "last_cycle",
        "cycle_gaps",
        "duration_s",
        "misses",
        "wake_jitter_p99_us",
        "cycle_p99_us",
        "cycle_max_us",
        "final_mode",
        "fault",
        "dropped",
        "complete",
    ):
        v = d[k]
        table.add_row(k, f"{v:.3f}" if isinstance(v, float) else str(v))
    console.print(table)
    for p in d["problems"]:
        console.print(f"[yellow]{p}[/yellow]")
    for t in rec.transitions:
        console.print(
            f"  {t['t']:8.3f} s  cycle {t['cycle']:>8d}  {t['from']} → {t['to']}"
            + (f"  ({t['cause']})" if t["cause"] else "")
        )
    if len(rec.t) >= 2:
        m = rec.metrics()
        jt = Table(title="tracking (measured angle)", header_style="bold")
        for c in ("joint", "MAE (deg)", "max error (deg)", "RMS torque (N·m)"):
            jt.add_column(c)
        rms_tau = np.sqrt(np.mean(rec.tau**2, axis=0))
        for j, name in enumerate(rec.joint_names):
            jt.add_row(name, f"{m['mae_deg'][j]:.3f}", f"{m['maxe_deg'][j]:.3f}", f"{rms_tau[j]:.3f}")
        console.print(jt)
    for out in (csv, parquet):
        if out:
            console.print(f"wrote {log.export(rec, out)}")


@device_app.command("serve")
def device_serve(
    robot: str = typer.Option("ets_marse", help="built-in robot"),
    host: str = typer.Option("127.0.0.1", help="address to serve on (loopback by default)"),
    port: int = typer.Option(9870, min=0, max=65535, help="UDP port (0: any free one)"),
    seconds: float = typer.Option(0.0, min=0.0, help="stop after this long (0: until Ctrl-C)"),
    task: str = typer.Option("", help="rest at the start of this default-suite task (default: the home posture)"),
    subject: str = typer.Option("none", help="who wears it: wu2019:S1, brahmi2019:CHAPTER:ID, chen2020 or none"),
    faults: str = typer.Option(
        "", help="injected faults, KEY=VALUE,… (e.g. loss=0.01,latency_us=100; docs/runtime.md)"
    ),
    seed: int = typer.Option(0, min=0, max=2**64 - 1, help="seed of the plant's noise"),
    key: str = typer.Option("", help="pre-shared key file (hex): every session must be authenticated with it"),
    brakes: bool = typer.Option(False, help="the arm has holding brakes (40 ms to engage, 60 ms to release)"),
) -> None:
    """Serve the simulated robot in real time over the device protocol (docs/protocol.md): sessions one
    after another, each on a fresh arm; a second client meanwhile is told the device is busy."""
    import exorehab as ex
    from exorehab import bench as S
    from exorehab.experiments import subject_by_ref

    r = robots.by_name(robot)
    q0 = None
    if task:
        entry = S.load(_data_file("suites/default.toml")).entry(robot)
        spec = next((t for t in entry.tasks if t.name == task), None)
        if spec is None:
            raise ValueError(
                f"task {task!r} is not in the default suite's {robot} entry; it has {[t.name for t in entry.tasks]}"
            )
        q0 = spec.build(r).sample(r, [0.0])["q"][0]
    e = ex.runtime.DeviceEmulator(
        r,
        host,
        port,
        q0=q0,
        subject=subject_by_ref(subject),
        faults=faults,
        seed=seed,
        key=key or None,
        brakes=brakes,
    )
    auth = f"?key={key}" if key else ""
    console.print(
        f"serving {robot} on udp://{e.address}{auth} (protocol version 2"
        f"{', authenticated' if key else ''}{', brakes' if brakes else ''}) — Ctrl-C stops",
        highlight=False,
    )
    start = time.perf_counter()
    try:
        while seconds == 0.0 or time.perf_counter() - start < seconds:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    st = e.stop()
    console.print(
        f"served {st['sessions']} session(s): {st['cycles']} cycles, {st['commands']} commands, {st['held']} held, "
        f"{st['malformed']} malformed, {st['watchdog']} in its own safe state, {st['naks']} NAK(s) sent",
        highlight=False,
    )


def _tuned_file(out: str, name: str, force: bool):
    """The tuned file to write: ``out`` itself if it ends in .toml, else
    ``out/name``; its folder writable, and not overwritten unless ``force``."""
    import pathlib

    from exorehab.schema import output_file

    if not out.strip():
        raise ValueError("--out: an empty path; name a folder (default out/tuned) or a .toml file")
    path = pathlib.Path(out)
    return output_file(path if path.suffix == ".toml" else path / name, "tuned-gains file", force=force)


def _tune_experiment(key: str, file: str, trials: int, seed: int, train: int, out: str, force: bool) -> None:
    from exorehab import controllers, experiments
    from exorehab.tune import experiment as TE

    exp = experiments.load(_data_file(file))
    keys = [c.key for c in exp.controllers if controllers.search_space(c.name)] if key == "all" else [key]
    folder = "tuned/experiments" if out == TUNE_OUT else out
    targets = {k: _tuned_file(folder, f"{exp.name}_{k}.toml", force) for k in keys}  # before any study
    for k in keys:
        with _progress_bar() as bar:
            job = bar.add_task(f"tune {k}", total=trials + 1)

            def progress(done, total, score, k=k, job=job):
                bar.update(job, completed=done, total=total, description=f"tune {k} ({exp.name}): last {score:.4g}")

            res = TE.tune(exp, k, trials, seed, train, progress)
        path = TE.write(res, targets[k])
        console.print(
            f"{k}: training {res['metric']} {res['train_tuned']:.4g} tuned vs {res['train_previous']:.4g} with the "
            f"file's gains; {res['params']} → {path}"
        )


def _tune_nominal(controller: str, experiment: str, trials: int, seed: int, out: str, force: bool) -> None:
    from exorehab import experiments
    from exorehab import tune as T

    exp = experiments.load(_data_file(experiment))
    target = _tuned_file(out, f"{controller}_{exp.robot}_nominal.toml", force)
    with _progress_bar() as bar:
        job = bar.add_task(f"tune {controller} (nominal)", total=trials)

        def progress(done, total, score):
            bar.update(job, completed=done, total=total, description=f"tune {controller} (nominal): last {score:.4g}")

        res = T.nominal.optimise(exp, controller, trials=trials, seed=seed, progress=progress)
    path = T.nominal.write(res, target)
    console.print(
        f"{controller} on the nominal {exp.robot}: objective {res['objective']:.4g}, gains {res['params']} → {path}"
    )


#: What a user gets wrong — a bad file, field or value, a missing or
#: unreadable file, an output folder that cannot be written, an address that
#: does not answer: one line naming it, exit status 2. ValueError covers
#: pydantic's ValidationError, TOML decode errors, UnicodeDecodeError,
#: ModelError and Unreachable; OSError covers missing files and permissions.
#: Any other exception is a bug in exorehab and keeps its traceback.
USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError)


def user_message(e: BaseException) -> str:
    """A user error in one line: pydantic's field errors as ``field = value:
    what is allowed``, other messages with their lines joined."""
    from pydantic import ValidationError

    from exorehab.schema import describe

    if isinstance(e, ValidationError):
        text = describe(e)
    elif isinstance(e, OSError) and e.filename is not None and str(e.filename) not in str(e.strerror or ""):
        text = f"{e.filename}: {e.strerror or e}"
    else:
        text = str(e).strip() or type(e).__name__
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return "; ".join(lines) if lines else type(e).__name__


@app.callback()
def _options(
    debug: bool = typer.Option(
        False, "--debug", help="show the full traceback of an error (a user error is otherwise one line)"
    ),
) -> None:
    """Upper-limb rehabilitation exoskeletons: models, dynamics, control."""


def main(argv: list[str] | None = None) -> None:
    """The command line. A user error (``USER_ERRORS``) is one line on
    stderr naming the file, field, value and what is allowed, exit status 2
    (with ``--debug``, anywhere on the line, its traceback too); anything
    else is a bug and keeps its traceback. Every command goes through here,
    ``bench`` included."""
    import os
    import sys

    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args or os.environ.get("EXOREHAB_DEBUG", "") not in ("", "0")
    args = [a for a in args if a != "--debug"]
    try:
        app(args=args, prog_name="exorehab")
    except USER_ERRORS as e:
        if debug:
            import traceback

            traceback.print_exc()
        print(f"exorehab: error: {user_message(e)}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()


@console_app.callback()
def console_serve(
    ctx: typer.Context,
    host: str = typer.Option("127.0.0.1", "--host", help="address to serve on (0.0.0.0: every interface)"),
    port: int = typer.Option(8000, "--port", help="port to serve on"),
    data_dir: str = typer.Option("console-data", "--data-dir", help="folder of the database and the recordings"),
    database_url: str | None = typer.Option(None, "--database-url", help="postgresql+psycopg://… instead of SQLite"),
    demo: bool = typer.Option(False, "--demo", help="serve a demo clinic from its own folder (console-demo)"),
) -> None:
    """Serve the console (the database is migrated first; sessions a previous server left running are marked
    interrupted)."""
    if ctx.invoked_subcommand is not None:
        return
    from exorehab.console import server

    if not 0 < port < 65536:
        raise ValueError(f"--port: {port} must be in 1–65535")
    server.serve(host, port, data_dir, database_url, demo, say=console.print)


@console_app.command("init-admin")
def console_init_admin(
    username: str = typer.Option(..., "--username", help="the administrator's user name"),
    data_dir: str = typer.Option("console-data", "--data-dir", help="folder of the console's SQLite database"),
    database_url: str | None = typer.Option(None, "--database-url", help="postgresql://… instead of --data-dir"),
    password_file: str | None = typer.Option(
        None, "--password-file", help="file holding the password (one line); asked for when not given"
    ),
) -> None:
    """Create the first administrator (there is no default account or password). Migrates the database first."""
    from sqlalchemy.orm import Session

    from exorehab import schema
    from exorehab.console import accounts, db

    accounts.check_username(username)
    if password_file is not None:
        text = schema.read_text(password_file, "password file")
        password = text[:-1] if text.endswith("\n") else text
        if password.endswith("\r"):
            password = password[:-1]
    else:
        password = typer.prompt("password", hide_input=True, confirmation_prompt=True)
    accounts.check_password(password)
    url = db.database_url(data_dir, database_url)
    db.upgrade(url)
    engine = db.engine_for(url)
    with Session(engine) as session, session.begin():
        user = accounts.create_user(session, username, password, db.Role.admin)
        uid = user.id
    engine.dispose()
    console.print(f"administrator {username!r} created (user {uid}) in {db._safe(url)}")
