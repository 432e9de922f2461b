"""C extensions of the hot paths (issue 18); everything else about the package is in pyproject.toml."""
from setuptools import Extension, setup
CFLAGS = ["-O2", "-ffp-contract=off"]
setup(ext_modules=[
    Extension("firmware_io._sigma7_wire", ["firmware_io/_sigma7_wire.c"], extra_compile_args=CFLAGS),
    Extension("firmware_io._psm_wire", ["firmware_io/_psm_wire.c"], extra_compile_args=CFLAGS),
    Extension("firmware_io._socket_io", ["firmware_io/_socket_io.c"], extra_compile_args=CFLAGS),
    Extension("controller._kinematics", ["controller/_kinematics.c"], depends=["controller/_doubles.h"],
              extra_compile_args=CFLAGS),
    Extension("controller._servo_math", ["controller/_servo_math.c"], depends=["controller/_doubles.h"],
              extra_compile_args=CFLAGS),
    Extension("harness.emulators._physics_step", ["harness/emulators/_physics_step.c"], extra_compile_args=CFLAGS,
              extra_link_args=["-pthread"]),
])
