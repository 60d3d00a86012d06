"""Build of the optional C extensions (everything else is in pyproject.toml).

``pinwalk.multibody._wbc_kernel`` is the compiled assembly of the whole-body controller's
reduced QP (:mod:`pinwalk.multibody.wbc`); ``pinwalk.multibody._sim_kernel`` the compiled
numerics of a simulator step after its Pinocchio pass (:mod:`pinwalk.multibody.simulator`);
``pinwalk.plants._cwm_kernel`` the tick of the CWM / torso walker plant
(:mod:`pinwalk.plants.cwm`). They need only a C compiler and the Python headers; without them
the build skips them (``optional=True``) and the controller, the simulator and the CWM plant
use their NumPy / Python paths, which compute the same quantities.
"""

from setuptools import Extension, setup

setup(ext_modules=[Extension(f"pinwalk.multibody._{name}_kernel",
                             [f"pinwalk/multibody/_{name}_kernel.c"],
                             depends=["pinwalk/multibody/_dense.h"],
                             extra_compile_args=["-O2", "-std=c99"], optional=True)
                   for name in ("wbc", "sim")]
            + [Extension("pinwalk.plants._cwm_kernel", ["pinwalk/plants/_cwm_kernel.c"],
                         extra_compile_args=["-O2", "-std=c99"], optional=True)])
