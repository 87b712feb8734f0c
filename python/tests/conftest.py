"""Fixtures of the roam Python tests."""

import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture
def ros_map() -> str:
    """The ROS map fixture of roam-sim's tests (a 160 × 160 cell `map.yaml`)."""
    path = ROOT / "sim" / "tests" / "data" / "map.yaml"
    assert path.is_file(), path
    return str(path)
