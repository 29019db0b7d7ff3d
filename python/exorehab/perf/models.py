"""Model loading time against model size: URDF text of N links (a chain of
revolute joints carrying fixed sensor links) loaded by ``Robot.from_urdf_string``
and, for comparison, by Pinocchio's URDF parser (when installed); DH tables.

Run: ``exorehab perf models`` (documented in docs/performance.md). Loading is
linear in the size up to the caps (``MAX_LINKS`` links, ``MAX_DOF`` joints).
"""

from __future__ import annotations

import time

from exorehab import _core

#: Link counts timed; the last is the cap, the largest file loaded.
LINKS = (1_000, 5_000, 20_000, 40_000, 100_000)
#: Largest file Pinocchio is timed on: its parser is super-linear (0.45 s at
#: 4,000 links on the reference machine), so larger files would take minutes.
PIN_MAX_LINKS = 5_000
#: Moving joints in each generated file (the rest of the links are fixed).
REVOLUTE = 64

_INERTIAL = (
    '<inertial><mass value="0.5"/><origin xyz="0 0 0.05"/>'
    '<inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>'
)


def urdf_text(links: int, revolute: int = REVOLUTE) -> str:
    """A robot of `links` links: a chain of `revolute` joints, the other links
    fixed to the chain's links in turn (sensor and marker frames)."""
    parts = ['<?xml version="1.0"?>\n<robot name="generated">', f'<link name="l0">{_INERTIAL}</link>']
    for i in range(1, revolute + 1):
        parts.append(f'<link name="l{i}">{_INERTIAL}</link>')
        parts.append(
            f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/>'
            f'<origin xyz="0 0 0.1"/><axis xyz="0 {i % 2} {(i + 1) % 2}"/>'
            '<limit lower="-1" upper="1" effort="10" velocity="2"/></joint>'
        )
    for k in range(revolute + 1, links):
        parts.append(f'<link name="s{k}"/>')
        parts.append(
            f'<joint name="f{k}" type="fixed"><parent link="l{k % (revolute + 1)}"/><child link="s{k}"/>'
            '<origin xyz="0.01 0 0"/></joint>'
        )
    parts.append("</robot>")
    return "\n".join(parts)


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def run(links=LINKS, repeat: int = 2) -> list[dict]:
    """One row per size: seconds to load (best of `repeat`), per link (µs), Pinocchio's."""
    try:
        import pinocchio as pin
    except ImportError:  # an optional comparison
        pin = None
    rows = []
    for n in links:
        text = urdf_text(n)
        ours = _best(lambda text=text: _core.Robot.from_urdf_string(text), repeat)
        theirs = (
            _best(lambda text=text: pin.buildModelFromXML(text), repeat)
            if pin is not None and n <= PIN_MAX_LINKS
            else None
        )
        rows.append({"links": n, "bytes": len(text), "ours_s": ours, "us_per_link": ours / n * 1e6, "pin_s": theirs})
    return rows


def dh_rows(rows: int) -> list[dict]:
    """A DH table of `rows` revolute joints."""
    return [{"alpha": 1.5707963 * (i % 2), "a": 0.1, "d": 0.0, "mass": 0.5, "effort": 10.0} for i in range(rows)]


def run_dh(sizes=(8, 64, 512), repeat: int = 3) -> list[dict]:
    out = []
    for n in sizes:
        table = dh_rows(n)
        out.append({"rows": n, "ours_s": _best(lambda table=table: _core.Robot.from_dh(table), repeat)})
    return out
