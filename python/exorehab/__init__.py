"""exorehab: control, simulation and benchmarking of upper-limb rehabilitation exoskeletons.

The rigid-body core is compiled Rust (``exorehab._core``); this package is
its Python face::

    import exorehab as ex
    r = ex.robots.ets_marse()
    r.mass_matrix(q); r.inverse_dynamics(q, qd, qdd)
"""

from importlib.metadata import version as _version

from exorehab import active, controllers, kinematics, log, metrics, robots, runtime, subjects, tasks
from exorehab._core import BUILTIN_ROBOTS, ModelError, PamMuscle, Robot, Unreachable
from exorehab.scenario import Scenario
from exorehab.simulation import Trial, plant_model, simulate
from exorehab.simulator import Simulator
from exorehab.subjects import Subject
from exorehab.trial_data import load_trial

__all__ = [
    "BUILTIN_ROBOTS",
    "ModelError",
    "PamMuscle",
    "Robot",
    "Scenario",
    "Simulator",
    "Subject",
    "Trial",
    "Unreachable",
    "active",
    "controllers",
    "kinematics",
    "load_trial",
    "log",
    "metrics",
    "plant_model",
    "robots",
    "runtime",
    "simulate",
    "subjects",
    "tasks",
]
__version__ = _version("exorehab")  # from the package metadata: Cargo.toml's workspace version
