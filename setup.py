"""C extensions of the hot paths (issue 18); everything else about the package is in pyproject.toml."""
from setuptools import Extension, setup
CFLAGS = ["-O2", "-ffp-contract=off"]
setup(ext_modules=[
    Extension("firmware_io._sigma7_wire", ["firmware_io/_sigma7_wire.c"], extra_compile_args=CFLAGS),
])
