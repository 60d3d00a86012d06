"""Build of the optional C extension (everything else is in pyproject.toml).

``pinwalk._wbc_kernel`` is the compiled assembly of the whole-body controller's reduced QP
(:mod:`pinwalk.wbc`). It needs only a C compiler and the Python headers; without them the build
skips it (``optional=True``) and the controller uses its NumPy assembly, which computes the
same quantities.
"""

from setuptools import Extension, setup

setup(ext_modules=[Extension("pinwalk._wbc_kernel", ["pinwalk/_wbc_kernel.c"],
                             extra_compile_args=["-O2", "-std=c99"], optional=True)])
