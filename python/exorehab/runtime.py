"""Sessions: a controller driving a device in real time, behind the safety
supervisor (docs/runtime.md).

The loop runs in compiled code on a thread of its own; this object reads
its status and sends e-stop, stop and reset::

    s = ex.runtime.Session(robot, ex.controllers.BITDE_R(), task, device="sim", seconds=10)
    s.status()        # {"cycle": …, "mode": "running", "misses": …, "last_cycle_us": …, "done": False}
    s.estop()         # the safe state from the next cycle
    s.wait()          # {"mode": "safe", "fault": "Estop", "transitions": [...], ...}

``device``: ``"sim"`` (the simulated robot under ``scenario``) or
``"udp://HOST:PORT"`` (a device speaking the protocol of docs/protocol.md,
e.g. ``exorehab device serve``). ``limits``: overrides of the session's
limits by name (``lower``, ``upper``, ``velocity``, ``torque`` per joint;
``ramp_in_s``, ``ramp_out_s``); the rest are the robot's.
"""

from __future__ import annotations

from exorehab import _core, controllers
from exorehab.scenario import Scenario

__all__ = ["Session", "DeviceEmulator"]


class Session:
    """A session on its own thread (module docs). It starts when made."""

    def __init__(
        self,
        robot,
        controller,
        task,
        device: str = "sim",
        seconds: float = 10.0,
        scenario=None,
        seed: int = 0,
        limits: dict | None = None,
        fifo: bool = False,
    ):
        if not isinstance(controller, controllers.Controller):
            raise ValueError("controller: a registered controller (ex.controllers.…) is needed for a session")
        if not (isinstance(seconds, (int, float)) and 0 < seconds <= 24 * 3600):
            raise ValueError(f"seconds: {seconds!r} must be in (0, 86400]")
        lim = None
        if limits is not None:
            from exorehab.tasks import per_joint

            lim = {
                k: (per_joint(robot, v, f"limits.{k}") if k in ("lower", "upper", "velocity", "torque") else float(v))
                for k, v in limits.items()
            }
        self._s = _core.Session(
            robot,
            controller.spec(robot),
            task.spec(robot),
            device,
            float(seconds),
            Scenario.load(scenario).spec(),
            int(seed),
            lim,
            bool(fifo),
        )

    def status(self) -> dict:
        """The loop's latest cycle, mode, deadline misses and cycle time."""
        return self._s.status()

    def estop(self) -> None:
        """E-stop: the safe state from the next cycle (latched)."""
        self._s.estop()

    def stop(self) -> None:
        """Stop: torque ramps out, then the hold."""
        self._s.stop()

    def reset_fault(self) -> None:
        """Clear a latched fault: torque ramps in again."""
        self._s.reset_fault()

    def quit(self) -> None:
        """End the loop after its current cycle (after estop or stop)."""
        self._s.quit()

    def wait(self) -> dict:
        """Wait for the end: final mode, fault, cycles, misses, every mode change with its cause."""
        return self._s.wait()


class DeviceEmulator:
    """The simulated robot, at rest at ``q0`` (default: the robot's home
    posture, where tasks start), served in real time over the device protocol
    on ``host:port`` (port 0: any free port; ``address`` says which)."""

    def __init__(self, robot, host: str = "127.0.0.1", port: int = 9870, scenario=None, seed: int = 0, q0=None):
        from exorehab.robots import home

        start = home(robot) if q0 is None else q0
        self._e = _core.DeviceEmulator(robot, host, int(port), Scenario.load(scenario).spec(), start, int(seed))

    @property
    def address(self) -> str:
        """HOST:PORT served on."""
        return self._e.address

    def stop(self) -> dict:
        """Stop serving: cycles run, commands applied, cycles held, malformed frames."""
        return self._e.stop()
