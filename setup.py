"""The build's one step beyond pyproject.toml: the sampler's kernels compiled ahead of time.

``pip install .`` (or ``-e .``, or ``python -m build`` for a wheel) compiles
``pikupiku_usd/sampler/_ckernel.c`` into the extension ``pikupiku_usd.sampler._ckernel``,
so a run has nothing to compile. The extension is optional: where no C compiler is
found the build says so and goes on, and the sampler runs numba's kernels instead
(compiled at the first run, then loaded from numba's cache).

Floating point: FMA contraction off and no fast-math, so each sum is made one IEEE
operation at a time in the source's order, as numba's kernels and the NumPy reference
make it (the sampler's results are bit for bit the exhaustive search's).
"""

import numpy
from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

FLAGS = {
    "msvc": ["/O2", "/fp:precise"],
    "unix": ["-O3", "-ffp-contract=off", "-fno-fast-math", "-std=c99"],
}


class BuildExt(build_ext):
    """The compiler's flags by its kind (MSVC or a Unix-style gcc/clang)."""

    def build_extensions(self):
        flags = FLAGS.get(self.compiler.compiler_type, FLAGS["unix"])
        for extension in self.extensions:
            extension.extra_compile_args = flags
        super().build_extensions()


setup(
    ext_modules=[
        Extension(
            "pikupiku_usd.sampler._ckernel",
            ["pikupiku_usd/sampler/_ckernel.c"],
            include_dirs=[numpy.get_include()],
            define_macros=[("NPY_TARGET_VERSION", "NPY_1_22_API_VERSION")],
            optional=True,
        )
    ],
    cmdclass={"build_ext": BuildExt},
)
