import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
TREE_URDF = ROOT / "crates" / "core" / "tests" / "data" / "tree.urdf"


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
