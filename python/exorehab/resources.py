"""Where the project's data lives: the experiment files, the benchmark suites,
the tuned gains and the robots' models and calibrations.

In a source checkout they are the repository's ``experiments/``, ``suites/``,
``tuned/`` and ``models/``; in an installed wheel, the same folders under the
package (``exorehab/data``, staged at build time by
``tools/stage_package_data.py``). Either way they keep their layout, so the
files' relative references (``from = "../tuned/…"``) resolve the same.
"""

from __future__ import annotations

import importlib.resources
import pathlib

__all__ = ["FOLDERS", "root", "path", "find"]

#: The data folders, in the checkout and in the wheel alike.
FOLDERS = ("experiments", "suites", "tuned", "models")


def _package() -> pathlib.Path:
    return pathlib.Path(str(importlib.resources.files("exorehab")))


def root() -> pathlib.Path:
    """The folder that holds :data:`FOLDERS`: the checkout's when the package
    runs from one (an editable install), else the installed copy."""
    pkg = _package()
    checkout = pkg.parents[1]
    if (checkout / "pyproject.toml").is_file() and all((checkout / f).is_dir() for f in FOLDERS):
        return checkout
    data = pkg / "data"
    if all((data / f).is_dir() for f in FOLDERS):
        return data
    raise RuntimeError(
        f"exorehab's data folders ({', '.join(FOLDERS)}) are neither in a source checkout ({checkout}) "
        f"nor in the installed package ({data}): a wheel built without tools/stage_package_data.py?"
    )


def path(*parts: str) -> pathlib.Path:
    """A path inside the data root, e.g. ``path("suites", "default.toml")``."""
    return root().joinpath(*parts)


def find(given: str | pathlib.Path) -> pathlib.Path:
    """A file as the user named it if it exists (or is absolute), else the same
    relative path inside the data root: ``exorehab run experiments/X.toml``
    and ``exorehab bench suites/default.toml`` work from any directory."""
    p = pathlib.Path(given)
    if p.exists() or p.is_absolute():
        return p
    bundled = root() / p
    return bundled if bundled.exists() else p
