"""Sessions: a controller driving a device in real time, behind the safety
supervisor (docs/runtime.md).

The loop runs in compiled code on a thread of its own; this object starts
it, reads its status and sends e-stop, stop and reset::

    s = ex.runtime.Session(robot, ex.controllers.BITDE_R(), task, device="sim", seconds=10,
                           record="out/run.mcap", live="127.0.0.1:8765")
    s.start()
    s.status()        # {"cycle": …, "mode": "running", "misses": …, "last_cycle_us": …, "error_deg": …, ...}
    s.estop()         # the safe state from the next cycle
    s.wait()          # {"mode": "safe", "fault": "Estop", "transitions": [...], "record": {...}, ...}
    log = ex.log.read("out/run.mcap")   # NumPy arrays named as a trial's

``record``: an MCAP file every cycle is written to, crash-safe (a kill -9
loses at most the last 0.1 s); it must not exist yet. ``live``: "HOST:PORT"
of a Foxglove WebSocket server streaming the same topics while the session
runs (port 0: any free port, see ``live_port``). ``mode``
(``ex.active.Compliance`` / ``Intention``): the reference follows the force
at the handle, as in a trial; the task gives the start posture and the
duration. The F/T reading comes from the device.

``subject`` (an ``ex.Subject``) wears the simulated robot and ``patient``
(an ``ex.active.VirtualPatient``) pushes its handle, as in a trial (device
``"sim"`` only). ``pause()`` holds the reference still (the robot holds the
posture, the supervisor runs as ever) and ``resume()`` goes on from there;
time paused does not count in the session's length, at most
``MAX_PAUSE_S`` (300 s) in all, after which the session stops.

``fifo``: the loop under SCHED_FIFO, and (``lock_memory``, default: as
``fifo``) the process's memory locked first; a large process (a web
console) locks slowly and may leave it off: the loop's own buffers are
touched before its first cycle either way.

``device``: ``"sim"`` (the simulated robot under ``scenario``) or
``"udp://HOST:PORT"`` (a device speaking the protocol of docs/protocol.md,
e.g. ``exorehab device serve``). ``limits``: overrides of the session's
limits by name (``lower``, ``upper``, ``velocity``, ``torque`` per joint;
``ramp_in_s``, ``ramp_out_s``; ``handle_box``: ``[[xmin, ymin, zmin], [xmax,
ymax, zmax]]`` (m, base frame), a box the handle must stay in;
``approach_speed`` (rad/s), ``approach_jerk`` (rad/s³), the bounds of the
move back to the reference after a reset; ``following_error_rad`` (rad,
``math.inf``: unchecked) and ``following_s`` (s), the tracking error a joint
may keep while torque flows, and for how long); ``carry_wearer`` (default
``True``): with a ``subject``, the supervisor carries their arm's weight and
passive pull under the law (``False``: the law alone, as in a batch trial,
which the session then equals cycle for cycle); the rest are the robot's.

After a fault or an e-stop the reference freezes and the arm is held;
``safe_wait_s`` (default 0: the session ends) is how long the session then
waits for ``reset_fault()``. The session's clock is the runtime's (cycles
× period); the device's timestamps are checked against it, never used.
"""

from __future__ import annotations

import json
import pathlib

from exorehab import _core, controllers
from exorehab.scenario import Scenario
from exorehab.schema import check_number, check_seed

__all__ = ["Session", "DeviceEmulator", "MAX_PAUSE_S"]

MAX_PAUSE_S: float = _core.MAX_PAUSE_S  # the longest a session may stay paused in all (s), runner::MAX_PAUSE_S


class Session:
    """A session on its own thread (module docs): made (everything checked),
    then ``start()``; also a context manager that starts it and, on leaving,
    stops it safely and waits."""

    def __init__(
        self,
        robot,
        controller,
        task,
        device: str = "sim",
        seconds: float | None = None,
        scenario=None,
        seed: int = 0,
        limits: dict | None = None,
        fifo: bool = False,
        spin_us: float = 0.0,
        record=None,
        live: str | None = None,
        task_name: str | None = None,
        mode=None,
        subject=None,
        patient=None,
        lock_memory: bool | None = None,
        safe_wait_s: float = 0.0,
    ):
        if not isinstance(controller, controllers.Controller):
            raise ValueError("controller: a registered controller (ex.controllers.…) is needed for a session")
        from exorehab.simulation import check_scenario_for, check_trial_args

        seed = check_seed(seed)
        check_trial_args(robot, task, subject, mode, patient)
        if not isinstance(device, str):
            raise ValueError(f"device: {device!r} must be 'sim' or 'udp://HOST:PORT[?key=FILE]'")
        if device != "sim" and (subject is not None or patient is not None):
            raise ValueError(f"subject, patient: a simulated wearer is for device 'sim', not {device!r}")
        spin_us = check_number("spin_us", spin_us, 0.0, 1e6, unit="µs")
        safe_wait_s = check_number("safe_wait_s", safe_wait_s, 0.0, MAX_PAUSE_S, unit="s")
        if live is not None and not isinstance(live, str):
            raise ValueError(f"live: {live!r} must be 'HOST:PORT' or None")
        if seconds is not None and not (isinstance(seconds, (int, float)) and 0 < seconds <= 24 * 3600):
            raise ValueError(f"seconds: {seconds!r} must be in (0, 86400] (None: the task's duration)")
        lim = None
        if limits is not None:
            from exorehab.tasks import per_joint

            def field(k, v):
                if k in ("lower", "upper", "velocity", "torque"):
                    return per_joint(robot, v, f"limits.{k}")
                if k == "handle_box":
                    box = [[float(x) for x in corner] for corner in v]
                    if len(box) != 2 or any(len(c) != 3 for c in box):
                        raise ValueError(
                            f"limits.handle_box: {v!r} must be [[xmin, ymin, zmin], [xmax, ymax, zmax]] (m)"
                        )
                    return box
                if k == "carry_wearer":
                    if not isinstance(v, bool):
                        raise ValueError(f"limits.carry_wearer: {v!r} must be True or False")
                    return v
                return float(v)

            lim = {k: field(k, v) for k, v in limits.items()}
        path = None
        if record is not None:
            path = pathlib.Path(record)
            if path.exists():
                raise ValueError(f"record: {path} exists; a recording is never overwritten")
            if path.suffix != ".mcap":
                raise ValueError(f"record: {path} should end in .mcap (an MCAP file)")
        scen = Scenario.load(scenario)
        check_scenario_for(robot, scen)
        ctl = controller.spec(robot)
        tspec = task.spec(robot)
        from exorehab import __version__

        meta = {
            "robot": robot.name,
            "joint_names": json.dumps(robot.joint_names),
            "controller": ctl["kind"],
            # The parameters as given; the compiled core replaces them with every value resolved.
            "controller_params": json.dumps({k: v for k, v in ctl.items() if k != "kind"}, default=float),
            "task": task_name or tspec.get("kind", ""),
            "task_spec": json.dumps(tspec, default=float),
            "device": device,
            "seconds": "" if seconds is None else repr(float(seconds)),
            "seed": str(seed),
            "scenario": json.dumps(scen.spec(robot.name), default=float) if device == "sim" else "",
            "limits": json.dumps(lim or {}),
            "mode": "" if mode is None else json.dumps(mode.spec(), default=float),
            "subject": "" if subject is None else json.dumps(subject.spec(), default=float),
            "patient": "" if patient is None else json.dumps(patient.spec(), default=float),
            "exorehab": __version__,
        }
        self.record = None if path is None else str(path)
        self._s = _core.Session(
            robot,
            ctl,
            tspec,
            device,
            None if seconds is None else float(seconds),
            scen.spec(robot.name),
            int(seed),
            lim,
            bool(fifo),
            float(spin_us),
            None if path is None else str(path),
            live,
            meta,
            None if mode is None else mode.spec(),
            None if subject is None else subject.spec(),
            None if patient is None else patient.spec(),
            None if lock_memory is None else bool(lock_memory),
            float(safe_wait_s),
        )

    def start(self) -> Session:
        """Start the loop; opens the recording and the live server first
        (a path that cannot be written or a port in use is an error here)."""
        self._s.start()
        return self

    @property
    def seconds(self) -> float:
        """The session's length before its ramp out (s): as given, or the task's duration."""
        return self._s.seconds

    @property
    def live_port(self) -> int | None:
        """The live server's port once started, when ``live`` was given."""
        return self._s.live_port

    def __enter__(self) -> Session:
        return self.start()

    def __exit__(self, *exc) -> None:
        st = self._s.status()
        if not st["done"]:
            self._s.stop()
            import time

            while not self._s.status()["done"] and self._s.status()["mode"] not in ("stopped", "safe"):
                time.sleep(0.01)
            self._s.quit()
        self.outcome = self._s.wait()

    def status(self) -> dict:
        """The loop's latest cycle, mode, deadline misses, cycle time (µs),
        largest joint tracking error (deg) and records dropped."""
        return self._s.status()

    def estop(self) -> None:
        """E-stop: the safe state from the next cycle (latched)."""
        self._s.estop()

    def stop(self) -> None:
        """Stop: torque ramps out, then the hold."""
        self._s.stop()

    def pause(self) -> None:
        """Pause: the reference held still from the next cycle (module docs)."""
        self._s.pause()

    def resume(self) -> None:
        """Resume: the reference goes on from where it was held."""
        self._s.resume()

    def reset_fault(self) -> None:
        """Clear a latched fault (or an e-stop): torque ramps in again and the
        arm moves from where it is held back to the frozen reference along a
        planned approach (at most ``approach_speed``, default 30°/s), then
        leads into the task. Waits for the loop's answer (a few cycles);
        raises ``RuntimeError`` naming the reason when it refuses: the
        fault's cause persists, a check has not been able to run again, an
        e-stop came in the same cycle, or the session has ended (a session
        waits ``safe_wait_s`` in the safe state for a reset)."""
        self._s.reset_fault()

    def quit(self) -> None:
        """End the loop after its current cycle (after estop or stop)."""
        self._s.quit()

    def wait(self) -> dict:
        """Wait for the end: final mode, fault, cycles, misses, timing
        percentiles, every mode change with its cause, what was recorded."""
        return self._s.wait()


class DeviceEmulator:
    """The simulated robot, at rest at ``q0`` (default: the robot's home
    posture, where tasks start), worn by ``subject`` (an ``ex.Subject``;
    default none), served in real time over the device protocol on
    ``host:port`` (port 0: any free port; ``address`` says which).

    ``faults``: ``"KEY=VALUE,…"`` injected faults (docs/runtime.md, "Fault
    injection"): network ``loss``, ``duplicate``, ``reorder``
    (probabilities), ``burst_at``/``burst_len``, ``disconnect_at`` (cycles),
    ``latency_us``, ``jitter_us``, ``seed``; sensor ``nan_at``,
    ``frozen_from``, ``spike_at`` with ``spike_rad``, ``device_fault_at``,
    with ``joint``. Like a device's firmware, the emulator goes to its own
    safe state (FAULT set, the arm held by its own hold, brakes engaged if it
    has them) when no command has come for 25 ms, and releases a client that
    stays silent 1 s more.

    It serves sessions one after another, each on a fresh arm at ``q0``; a
    second client while one is served is refused as busy (a NAK).
    ``key``: a file holding a pre-shared key in hex (at least 32 bytes): every
    session must then be authenticated with it (``udp://HOST:PORT?key=FILE``
    on the runtime's side). ``brakes``: the arm has holding brakes (40 ms to
    engage, 60 ms to release; docs/protocol.md)."""

    def __init__(
        self,
        robot,
        host: str = "127.0.0.1",
        port: int = 9870,
        scenario=None,
        seed: int = 0,
        q0=None,
        subject=None,
        faults: str = "",
        key=None,
        brakes: bool = False,
    ):
        from exorehab.robots import home
        from exorehab.simulation import check_trial_args

        seed = check_seed(seed)
        check_trial_args(robot, None, subject, need_task=False)
        if not isinstance(host, str) or not isinstance(faults, str):
            raise ValueError(f"host {host!r} and faults {faults!r} must be strings")
        if not isinstance(brakes, bool):
            raise ValueError(f"brakes: {brakes!r} must be True or False")
        if key is not None and not pathlib.Path(key).is_file():
            raise ValueError(f"key: {key} is not a file (a pre-shared key in hex)")
        check_number("port", port, 0, 65535)
        if int(port) != port:
            raise ValueError(f"port: {port!r} must be an integer in [0, 65535]")
        start = home(robot) if q0 is None else q0
        self._e = _core.DeviceEmulator(
            robot,
            host,
            int(port),
            Scenario.load(scenario).spec(robot.name),
            start,
            int(seed),
            None if subject is None else subject.spec(),
            str(faults),
            None if key is None else str(key),
            brakes,
        )

    @property
    def address(self) -> str:
        """HOST:PORT served on."""
        return self._e.address

    @property
    def last_refusal(self) -> str | None:
        """Why the last runtime refused this device's HELLO, if one did."""
        return self._e.last_refusal

    def stop(self) -> dict:
        """Stop serving: cycles run, commands applied, cycles held, malformed
        frames, frames dropped/duplicated/reordered on purpose, cycles in its
        own safe state, sessions served, NAKs sent, handshakes refused."""
        return self._e.stop()
