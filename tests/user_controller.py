"""A user-written Python controller, benchmarked against the built-ins (tests/test_bench.py)."""

import numpy as np


class MyPD:
    """PD + gravity written in Python: τ = K_p e + K_d ė + G(q)."""

    def __init__(self, kp=200.0, kd=20.0):
        self.kp, self.kd = kp, kd
        self.robot = None

    def reset(self, robot):
        self.robot = robot

    def step(self, t, q, qd, q_des, qd_des, qdd_des, extras):
        return self.kp * (np.asarray(q_des) - q) + self.kd * (np.asarray(qd_des) - qd) + self.robot.gravity(q)


class Broken:
    """Fails at its first step: the bench must record it, not drop it."""

    def step(self, t, q, qd, q_des, qd_des, qdd_des, extras):
        raise RuntimeError("this controller is broken on purpose")


class Dies:
    """Ends its worker process at its first step, as a segfault or the OOM killer would."""

    def step(self, t, q, qd, q_des, qd_des, qdd_des, extras):
        import os

        os._exit(3)


class Hangs:
    """Never returns from its first step: the bench's per-run timeout must stop it."""

    def step(self, t, q, qd, q_des, qd_des, qdd_des, extras):
        import time

        while True:
            time.sleep(1.0)


class SlowPD(MyPD):
    """MyPD that takes 2 ms of wall time per step: it paces the chaos test's
    suite (tests/test_bench_chaos.py), so that its kills land while runs are
    still going on any machine's speed. The results are MyPD's."""

    def step(self, t, q, qd, q_des, qd_des, qdd_des, extras):
        import time

        time.sleep(0.002)
        return super().step(t, q, qd, q_des, qd_des, qdd_des, extras)
