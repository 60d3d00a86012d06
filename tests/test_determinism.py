"""The same robot walk in fresh processes gives the same bits.

Issue 16: eight identical runs of the main job gave two results — the ProxSuite iteration
count differed by one at one tick, then the joint positions by up to 3.3e-7 rad. Cause: the
AVX2 build of ProxSuite 0.8 computes differently on 16- and 32-byte aligned heap blocks (the
same QP bytes give a fixed but different answer under valgrind ``--alignment=16`` and ``64``),
and the heap layout of a process varies with ASLR and Python's hash seed. pinwalk loads the
generic build, whose results do not depend on the alignment (``pinwalk/__init__.py``).

Three fresh interpreters, each with another hash seed and another heap layout (a block of a
different size allocated before anything else), walk the main job's first 4 steps (2.2 s,
the optimal controller from standing) and log q, v and τ; the three logs must be equal bit
for bit. Twice: with the controller's active-set step off, so that ProxSuite solves every
constrained tick (225 of the 1603, 14 %; 471 of 1969 before the optimal controller's plans
were kept within the robot's step limits, which made these steps shorter and its QP's bounds
bind less), and as the main job runs (the verified active-set step solves all of them in
these 4 steps, so ProxSuite's bits are the first run's).
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent

WALK = """
import sys
pad = bytearray(int(sys.argv[2]))  # a different heap layout in each process
import numpy as np
from pinwalk.multibody import wbc
from pinwalk.gait import walk
from pinwalk.studies.runner import WalkSpec, prepare
import dataclasses
plant, stab, init, _ = prepare(WalkSpec(plant="robot", stabilizer="optimal", steps=4))
if sys.argv[3] == "off":  # (the layouts are built at the first tick, from these params)
    plant.wbc.params = dataclasses.replace(plant.wbc.params, exact_active_set=False)
r = walk(plant, stab, init, 4)
s = r.signals
np.savez(sys.argv[1], q=s["robot_q"], v=s["robot_v"], tau=s["tau"],
         iterations=s["qp_iterations"], build=np.array(wbc.PROXSUITE_BUILD))
"""


@pytest.mark.slow
@pytest.mark.parametrize("active_set", ["off", "on"])
def test_same_walk_in_three_fresh_processes_is_bit_identical(tmp_path, active_set):
    logs = []
    for k, (seed, pad) in enumerate(((0, 1), (1, 4099), (2, 100003))):
        out = tmp_path / f"walk{k}.npz"
        env = dict(os.environ, PYTHONHASHSEED=str(seed),
                   PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
        env.pop("PINWALK_PROXSUITE", None)
        subprocess.run([sys.executable, "-c", WALK, str(out), str(pad), active_set], env=env, check=True,
                       cwd=tmp_path, timeout=600)
        logs.append(np.load(out))
    assert str(logs[0]["build"]) == "proxsuite_pywrap"  # the alignment-independent build
    first = logs[0]
    assert len(first["q"]) > 4 * 300  # 4 steps, each at least T_min = 0.3 s (1 ms ticks)
    if active_set == "off":  # ProxSuite solved a tenth of the ticks at least
        assert np.count_nonzero(first["iterations"]) > 0.1 * len(first["q"])
    for other in logs[1:]:
        for key in ("q", "v", "tau", "iterations"):
            assert first[key].shape == other[key].shape
            assert first[key].tobytes() == other[key].tobytes(), key
