import pathlib

import pytest

# The console's services: a fresh database per test (SQLite and PostgreSQL) and
# a headless Chromium, as fixtures (database_url, browser, page); tests/console_services.py.
pytest_plugins = ["console_services"]

ROOT = pathlib.Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
TREE_URDF = ROOT / "crates" / "core" / "tests" / "data" / "tree.urdf"

LOCKED = '["shoulder_aa", "elbow_fe", "forearm_ps", "wrist_fe", "wrist_ur"]'


#: A one-second PAM-4 elbow task and two controllers (100 Hz control, 1 kHz plant: fast
#: trials), the tables that small experiment files in the tests end with.
PAM4_ELBOW = """
[[tasks]]
name = "elbow"
kind = "Sinusoid"
duration_s = 1.0
amplitude_deg = { elbow_fe = 10.0 }
frequency_hz = 0.5
offset_deg = { elbow_fe = 45.0 }
joints = ["elbow_fe"]

[[controllers]]
name = "CTC"

[[controllers]]
name = "PDGravity"
"""


def nuaa7_suite(name: str, seed: int, size: int, duration_s: float, scenario: str = "") -> str:
    """The start of a small test suite: NUAA-7 with every joint but the
    shoulder's flexion locked, and its task "sine" (20° at 0.5 Hz for
    `duration_s`); `scenario` adds fields (e.g. "perturbation = 0.05, ").
    Callers append more tasks and the controllers."""
    return f"""
name = "{name}"
seed = {seed}
[population]
size = {size}
[[entries]]
robot = "nuaa7"
scenario = {{ {scenario}locked_joints = {LOCKED} }}
[[entries.tasks]]
name = "sine"
kind = "Sinusoid"
joints = ["shoulder_fe"]
duration_s = {duration_s}
amplitude_deg = {{ shoulder_fe = 20.0 }}
frequency_hz = 0.5
offset_deg = {{ shoulder_fe = 40.0, elbow_fe = 90.0 }}
"""


def example_robot_urdf(relative: str) -> pathlib.Path:
    """A URDF shipped by the example-robot-data wheel (a test dependency)."""
    import importlib.metadata

    dist = importlib.metadata.distribution("example-robot-data")
    path = pathlib.Path(dist.locate_file(f"cmeel.prefix/share/example-robot-data/robots/{relative}"))
    if not path.exists():
        raise FileNotFoundError(path)
    return path


@pytest.fixture(scope="session")
def root():
    return ROOT
