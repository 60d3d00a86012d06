"""`pinwalk compare`: the multibody robot against the SWM on the same stabilizer and start."""

import pytest

from pinwalk.compare import CompareConfig, compare
from pinwalk.errors import ParameterError


@pytest.mark.slow
def test_compare_figures():
    """The issue's acceptance figures (measured here: q error mean 0.86 cm / max 1.24 cm,
    convergence within one step for S2, S4 and the optimal controller)."""
    res = compare(CompareConfig(stabilizers=("s2", "s4", "optimal")))
    s = res["step_to_step"]
    assert not s["fell"] and s["steps"] == 19
    assert s["mean_m"] <= 0.01 and s["max_m"] <= 0.03
    assert res["principal_equation"]["max_m"] < 5e-3
    mt = res["momentum_tracking"]
    assert mt["fraction_of_walk"] > 0.5
    assert mt["rms_x_N"] < 20.0  # 2.7 % of M g
    for name, c in res["convergence"].items():
        assert not c["robot_fell"], name
        assert c["within_one_step"], (name, c)


def test_compare_rejects_unknown_stabilizer():
    with pytest.raises(ParameterError, match="s9.*available"):
        CompareConfig(stabilizers=("s9",))
