"""exorehab: control, simulation and benchmarking of upper-limb rehabilitation exoskeletons.

The rigid-body core is compiled Rust (``exorehab._core``); this package is
its Python face::

    import exorehab as ex
    r = ex.robots.ets_marse()
    r.mass_matrix(q); r.inverse_dynamics(q, qd, qdd)
"""

from exorehab import robots
from exorehab._core import BUILTIN_ROBOTS, ModelError, PamMuscle, Robot

__all__ = ["BUILTIN_ROBOTS", "ModelError", "PamMuscle", "Robot", "robots"]
__version__ = "0.1.0"
