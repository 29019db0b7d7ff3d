"""Controllers, generated from the core's registry.

Every controller is declared once, next to its law in ``crates/core/src/control``
(name, source, parameters with unit, shape, default or default rule, valid
range, tuning search range, meaning and equation). This module makes one class
per registered controller from those declarations, so the signatures and
docstrings here, the tuning spaces (:func:`search_space`) and the parameter
tables of docs/controllers.md can never drift from the law:

- the class is named after the controller, ``-`` spelt ``_``:
  ``ex.controllers.BITDE_R()`` is ``BITDE-R``, ``AGSOSMC_TDE`` is ``AGSOSMC-TDE``;
- its keywords are the parameters' names; ``lambda``, a Python keyword, is
  spelt ``lambda_`` (PEP 8), or passed as ``**{"lambda": value}``;
- a per-joint parameter takes a scalar (every joint), a sequence (one per
  joint) or a ``{joint: value}`` dict (joints left out get 0);
- every parameter left out takes its default for the robot and trial.

Bad names and values are refused when the object is made, naming the
controller, the parameter and the value.

Any object with a ``step(t, q, qd, q_des, qd_des, qdd_des, extras)`` method
(returning n joint torques) also works, slower, for prototyping, with the same
semantics: it sees measured q and estimated q̇ only; ``extras`` holds ``dt``,
``wrench`` (the handle's F/T, or None), ``cuff`` (the upper-arm cuff's F/T
on a robot with one, or None), ``camera`` and ``x_des``; ``reset(robot)`` is
called first with the *nominal* robot if defined.
"""

from __future__ import annotations

import inspect
import keyword

import numpy as np

from exorehab import _core

__all__ = ["Controller", "SPECS", "by_name", "names", "search_space", "python_name"]

#: Every registered controller's declaration, by name, in registry order.
SPECS: dict[str, dict] = {s["name"]: s for s in _core.controller_specs()}


def python_name(name: str) -> str:
    """The class (or keyword) spelling of a registry name: ``-`` → ``_``,
    a trailing ``_`` on a Python keyword."""
    py = name.replace("-", "_")
    return py + "_" if keyword.iskeyword(py) else py


def names() -> list[str]:
    """Every controller's name, in registry order."""
    return list(SPECS)


def search_space(name: str) -> dict[str, tuple[float, float]]:
    """The tuning search space of controller ``name``: {parameter: (low, high)},
    log-uniform, a per-joint gain tuned as one value broadcast to every joint."""
    spec = _spec(name)
    return {p["name"]: tuple(p["search"]) for p in spec["params"] if p["search"] is not None}


def _spec(name: str) -> dict:
    if name not in SPECS:
        raise ValueError(f"controller: unknown name {name!r}; known: {list(SPECS)}")
    return SPECS[name]


def _flat(controller: str, name: str, value):
    """A parameter value as the core checks it without a robot (a {joint:
    value} dict as its values); a value that is no number is an error naming
    the controller and the parameter."""
    try:
        items = value.values() if isinstance(value, dict) else value if isinstance(value, (list, tuple)) else [value]
        if any(isinstance(v, (str, bytes)) for v in items):  # float("1e3") and float(b"1") would take it
            raise TypeError("text is no number")
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        if isinstance(value, dict):
            return [float(v) for v in value.values()]
        if np.isscalar(value):
            return float(value)
        return [float(v) for v in np.asarray(value, dtype=float).ravel()]
    except (TypeError, ValueError):
        raise ValueError(
            f"{controller}: parameter {name!r} must be a number, numbers or a flag, got {value!r}"
        ) from None


class Controller:
    """A registered controller with its parameters (the rest default).
    Subclasses, one per controller, are generated below; ``name`` is the
    registry name."""

    name = ""

    def __init__(self, **params):
        spec = _spec(self.name)
        known = {python_name(p["name"]): p["name"] for p in spec["params"]}
        given = {}
        for key, value in params.items():
            if value is None:
                continue
            given[known.get(key, key)] = value
        shapes = {p["name"]: p["shape"] for p in spec["params"]}
        for k, v in given.items():
            items = v.values() if isinstance(v, dict) else v if isinstance(v, (list, tuple, np.ndarray)) else [v]
            flags = [isinstance(x, (bool, np.bool_)) for x in np.asarray(list(items), dtype=object).ravel()]
            # A flag where a number goes (True → 1.0), or anything but a flag where one goes: a mistake.
            if shapes.get(k) == "flag" and not (
                len(flags) == 1 and flags[0] and not isinstance(v, (list, tuple, dict))
            ):
                raise ValueError(f"{self.name}: parameter {k!r} is a flag (True or False), got {v!r}")
            if shapes.get(k) not in (None, "flag") and any(flags):
                raise ValueError(f"{self.name}: parameter {k!r} must be a number or numbers, got {v!r}")
        flat = {k: _flat(self.name, k, v) for k, v in given.items()}
        for p in spec["params"]:
            v = flat.get(p["name"])
            # A fixed-length parameter (e.g. BFO's k3, six axes): a scalar or exactly its values, refused
            # here rather than in the trial (issue 15, item 17: k3 = [1, 2] failed as a numpy broadcast).
            if p["shape"] == "fixed" and isinstance(v, list) and len(v) not in (1, p["length"]):
                raise ValueError(
                    f"{self.name}: parameter {p['name']!r} takes a scalar or {p['length']} values, got {len(v)}"
                )
        try:
            _core.check_controller(self.name, flat)
        except (TypeError, ValueError) as e:
            raise ValueError(str(e)) from None
        self.params = given

    def spec(self, robot) -> dict:
        """Plain data for the compiled core: the name and the parameters as
        given, per-joint ones as one value per joint of ``robot``."""
        from exorehab.tasks import per_joint

        out = {"kind": self.name}
        for p in SPECS[self.name]["params"]:
            if p["name"] not in self.params:
                continue
            value = self.params[p["name"]]
            if p["shape"] == "per_joint":
                out[p["name"]] = per_joint(robot, value, p["name"])
            elif p["shape"] == "fixed":  # a scalar or the values; the core broadcasts and checks the length
                out[p["name"]] = _flat(self.name, p["name"], value)
            elif p["shape"] == "flag":
                out[p["name"]] = bool(value)
            else:
                out[p["name"]] = float(value)
        return out

    def __repr__(self):
        def show(v):
            return np.round(v, 4).tolist() if isinstance(v, (list, tuple, np.ndarray)) else v

        args = ", ".join(f"{python_name(k)}={show(v)}" for k, v in self.params.items())
        return f"{type(self).__name__}({args})"


def _default_text(p: dict) -> str:
    if p["default_rule"] == "unset":
        return "unset"
    if p["default_rule"] is not None:
        return p["default_rule"]
    d = p["default"]
    if isinstance(d, bool):
        return str(d).lower()
    return f"{d:g}"


def _doc(spec: dict) -> str:
    lines = [f"{spec['name']}: {spec['summary']}.", "", f"Source: {spec['source']}."]
    if spec["requires"]:
        lines.append(f"Requires: {', '.join(spec['requires'])}.")
    if spec["uses"]:
        lines.append(f"Uses when available: {', '.join(spec['uses'])}.")
    if spec["params"]:
        lines += ["", "Parameters:"]
    for p in spec["params"]:
        shape = {"per_joint": "per joint", "fixed": f"{p['length']} values"}.get(p["shape"], p["shape"])
        unit = f" [{p['unit']}]" if p["unit"] else ""
        eq = f" — {p['equation']}" if p["equation"] else ""
        lines.append(
            f"    {python_name(p['name'])}{unit} ({shape}, default {_default_text(p)}, in {p['bounds_text']}): "
            f"{p['meaning']}{eq}"
        )
    return "\n".join(lines)


def _make(spec: dict) -> type:
    params = [
        inspect.Parameter(python_name(p["name"]), inspect.Parameter.KEYWORD_ONLY, default=None) for p in spec["params"]
    ]

    def __init__(self, **kw):
        Controller.__init__(self, **kw)

    cls = type(python_name(spec["name"]), (Controller,), {"name": spec["name"], "__init__": __init__})
    cls.__doc__ = _doc(spec)
    cls.__init__.__signature__ = inspect.Signature(
        [inspect.Parameter("self", inspect.Parameter.POSITIONAL_ONLY), *params]
    )
    cls.__module__ = __name__
    return cls


for _s in SPECS.values():
    _cls = _make(_s)
    globals()[_cls.__name__] = _cls
    __all__.append(_cls.__name__)
del _s, _cls


def by_name(name: str, **params) -> Controller:
    """A controller from its registry name and parameters (registry spellings)."""
    _spec(name)
    return globals()[python_name(name)](**params)
