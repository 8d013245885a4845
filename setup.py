"""Build of the optional compiled control step (src/cobot_avoidance/_kernel.c).

Everything else is in pyproject.toml. The extension is optional: without a C compiler the package
installs and runs on the plain numpy/Pinocchio path (Controller(backend="numpy")).
"""

import numpy
from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "cobot_avoidance._kernel",
            sources=["src/cobot_avoidance/_kernel.c"],
            include_dirs=[numpy.get_include()],
            extra_compile_args=["-O3", "-ffp-contract=off", "-std=c99"],
            optional=True,
        )
    ]
)
