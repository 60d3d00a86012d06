"""Fixtures shared by several test modules."""

import pytest

from pinwalk.studies.recording import RecordedWalk, record_robot_walk


@pytest.fixture(scope="session")
def recorded_walk() -> RecordedWalk:
    """A 4-step robot walk (S2 from the cycle) with every controller and simulator input."""
    rec = record_robot_walk(4)
    assert not rec.result.fell and len(rec.sim_inputs) > 1000
    return rec
