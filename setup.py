"""Builds the native helpers (cycle clock, TLB fill, exception frames, plant DOPRI5): plain shared
libraries cosim loads with ctypes; and the ZOH event scan, a Python extension module."""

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
        Extension(
            "cosim.analog.native._dopri",
            sources=["cosim/analog/native/_dopri.c"],
            # No contraction into fused multiply-adds: the same roundings as the Python
            # reference, which tests compare it with.
            extra_compile_args=["-O2", "-std=c99", "-ffp-contract=off", "-fno-fast-math"],
            libraries=["m"],
            optional=True,  # without a compiler the Python DOPRI5 takes over
        ),
        Extension(
            "cosim.analog.native._zohscan",
            sources=["cosim/analog/native/_zohscan.c"],
            depends=["cosim/analog/native/zoh_step.h"],
            # No fused multiply-add: the event values must round as their expressions do.
            extra_compile_args=["-O2", "-std=c99", "-ffp-contract=off", "-fno-fast-math"],
            optional=True,  # without a compiler the numpy ZOH step and scan take over
        ),
        Extension(
            "cosim.sync._fastio",
            sources=["cosim/sync/_fastio.c"],
            depends=["cosim/sync/_access_plan.h"],
            # No fused multiply-add: the plant's sums must round as written.
            extra_compile_args=["-O3", "-std=c99", "-ffp-contract=off"],
            libraries=["m"],
            optional=True,  # without a compiler the plant and peripherals stay in Python
        ),
        Extension(
            "cosim.iss.peripherals._servoregs",
            sources=["cosim/iss/peripherals/_servoregs.c"],
            extra_compile_args=["-O3", "-std=c99"],
            optional=True,  # without a compiler the servo demodulator's registers stay in Python
        ),
        Extension(
            "cosim.sync._timedwrite",
            sources=["cosim/sync/_timedwrite.c"],
            depends=["cosim/sync/_access_plan.h"],
            extra_compile_args=["-O3", "-std=c99"],
            optional=True,  # without a compiler Python times every timed write
        ),
        Extension(
            "cosim.sync._zohturn",
            sources=["cosim/sync/_zohturn.c"],
            depends=["cosim/analog/native/zoh_step.h", "cosim/iss/_wake_source.h"],
            # The flags of _zohscan: the plant's step must round as the solver's does.
            extra_compile_args=["-O2", "-std=c99", "-ffp-contract=off", "-fno-fast-math"],
            libraries=["m"],
            optional=True,  # without a compiler the servo mark's turn stays in Python
        ),
        Extension(
            "cosim.sync._fastregs",
            sources=["cosim/sync/_fastregs.c"],
            depends=["cosim/iss/_wake_source.h"],
            extra_compile_args=["-O2", "-std=c99"],
            optional=True,  # without a compiler the timers' registers stay in Python
        ),
        Extension(
            "cosim.sync._sampletick",
            sources=["cosim/sync/_sampletick.c"],
            depends=["cosim/iss/_wake_source.h"],
            extra_compile_args=["-O2", "-std=c99"],
            optional=True,  # without a compiler the native wake leaves samples to Python
        ),
        Extension(
            "cosim.sync._fastgpio",
            sources=["cosim/sync/_fastgpio.c"],
            # included: the same DOPRI5 code, and the access locator
            depends=["cosim/analog/native/_dopri.c", "cosim/sync/_access_plan.h"],
            # The flags of _dopri: the same roundings as the Python stepper runner.
            extra_compile_args=["-O2", "-std=c99", "-ffp-contract=off", "-fno-fast-math"],
            libraries=["m"],
            optional=True,  # without a compiler GPIO writes and the stepper stay in Python
        ),
        Extension(
            "cosim.iss._fastreturn",
            sources=["cosim/iss/_fastreturn.c"],
            depends=["cosim/iss/_fastreturn.h"],
            extra_compile_args=["-O3", "-std=c99"],
            optional=True,  # without a compiler every exception return stays in Python
        ),
        Extension(
            "cosim.iss._wake",
            sources=["cosim/iss/_wake.c"],
            depends=["cosim/iss/_fastreturn.h", "cosim/iss/_wake_source.h"],
            extra_compile_args=["-O3", "-std=c99"],
            optional=True,  # without a compiler every wake from WFI stays in Python
        ),
    ]
)
