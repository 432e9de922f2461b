"""pybullet, loaded without its build-time banner, with the PSM world's GIL-free step bound to it.

pybullet's C extension writes "pybullet build time: ..." to the process's stderr when it
loads. A command's bad-input error must be its only line on stderr, and a dry run's
stderr is its log, so for the import alone file descriptor 2 points at /dev/null.
Before pybullet loads, `harness.emulators._physics_step` goes into the process's global
symbol scope, so that pybullet's connect(DIRECT) hands it the new client's handle: the
PSM world then steps and reads its arms in C, on a thread of its own where asked (`PsmWorld`;
the C source says why and how).
Modules of the harness import pybullet from here: `from harness.emulators.pybullet_quiet import p`.
"""
from __future__ import annotations

import ctypes
import importlib.util
import os
import sys
from types import ModuleType


def _load_quietly() -> ModuleType:
    ctypes.CDLL(importlib.util.find_spec("harness.emulators._physics_step").origin, mode=os.RTLD_GLOBAL)
    sys.stderr.flush()
    saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    from harness.emulators import _physics_step

    _physics_step.bind(pybullet.__file__)
    return pybullet


p = _load_quietly()
