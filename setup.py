"""Builds the native helpers (cycle clock, TLB fill, exception frames): plain shared libraries
cosim loads with ctypes."""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "cosim.iss.timing._cycleclock",
            sources=["cosim/iss/timing/_cycleclock.c"],
            extra_compile_args=["-O3", "-std=c99"],
            optional=True,  # without a compiler the pure-Python clock takes over
        ),
        Extension(
            "cosim.iss._tlbfill",
            sources=["cosim/iss/_tlbfill.c"],
            extra_compile_args=["-O3", "-std=c99"],
            optional=True,  # without a compiler the Python TLB fill takes over
        ),
        Extension(
            "cosim.iss._frames",
            sources=["cosim/iss/_frames.c"],
            extra_compile_args=["-O3", "-std=c99"],
            optional=True,  # without a compiler the Python exception frames take over
        ),
    ]
)
