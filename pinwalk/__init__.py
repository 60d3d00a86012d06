"""pinwalk: momentum-based stability control of walking bipeds.

Reference implementation of M. Ghobadi Shahreza, *Stability Control of Walking Biped Robots
based on Total Momentum*, M.Sc. thesis, Isfahan University of Technology, 2012, carried onto a
Pinocchio multibody robot.

Conventions: thesis axes are X forward, Y up; code uses x forward, **z up** (thesis ``y`` is code
``z``), pitch about y. The thesis's ``z`` (CoP, a horizontal coordinate) keeps its name ``z`` only
inside :mod:`pinwalk.lipm`, where no vertical axis appears. SI units throughout.
"""

__version__ = "0.1.0"


def _use_generic_proxsuite() -> None:
    """Load ProxSuite's generic (SSE2) build instead of its AVX2 / AVX-512 ones.

    ``proxsuite`` picks its vectorised extension by the CPU's instruction set. With the AVX2
    build (0.8.0, measured on this project's machine) the arithmetic of a solve depends on the
    16- vs 32-byte alignment of the heap blocks it works in: the same QP, fed the same bytes,
    gives different iterates in processes whose heap is laid out differently (valgrind with
    ``--alignment=16`` vs ``64``: a fixed, different result each; ASLR and Python's hash seed
    vary the layout from run to run), and near-infeasible solves then differ in their
    iteration count and their last bits. The generic build's results do not depend on the
    alignment (same valgrind check), so pinwalk's walks are bit-reproducible across processes.
    Done before ``proxsuite`` is first imported, by shadowing its instruction-set probe; if
    it was imported before pinwalk (or the generic build is missing), nothing changes — see
    :data:`pinwalk.wbc.PROXSUITE_BUILD`. ``PINWALK_PROXSUITE=native`` keeps the vectorised
    build.
    """
    import importlib.util
    import os
    import sys
    import types

    if "proxsuite" in sys.modules or os.environ.get("PINWALK_PROXSUITE") == "native":
        return
    spec = importlib.util.find_spec("proxsuite")
    if spec is None or not spec.submodule_search_locations:
        return
    if not any(f.startswith("proxsuite_pywrap.") for loc in spec.submodule_search_locations
               for f in os.listdir(loc)):
        return
    probe = types.ModuleType("proxsuite.instructionset")
    probe.has_AVX2 = probe.has_AVX512F = lambda: False
    sys.modules["proxsuite.instructionset"] = probe


_use_generic_proxsuite()
