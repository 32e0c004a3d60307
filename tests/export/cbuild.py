"""Compile generated controller code into a shared library and call it through ctypes (tests, benchmark)."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np

CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-shared", "-fPIC"]


def compiler() -> str | None:
    """The system C compiler (``cc``), or None."""
    return shutil.which("cc")


class Compiled:
    """A generated controller compiled to a shared library: state and block step through ctypes."""

    def __init__(self, source: Path, name: str, precision: str, n_states: int, out: Path):
        lib = out / f"lib{name}.so"
        subprocess.run([compiler(), *CFLAGS, str(source), "-o", str(lib)], check=True, capture_output=True,
                       text=True)
        self.lib = ctypes.CDLL(str(lib))
        self.ct = ctypes.c_double if precision == "double" else ctypes.c_float
        self.dtype = np.float64 if precision == "double" else np.float32
        self.state = (ctypes.c_double * (n_states + 8))()       # >= sizeof(NAME_state), 8-byte aligned
        self._step = getattr(self.lib, f"{name}_step")
        self._step.restype = self.ct
        self._step.argtypes = [ctypes.c_void_p, self.ct]
        self._block = getattr(self.lib, f"{name}_step_block")
        self._block.restype = None
        self._block.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_ulong]
        self._ilc = getattr(self.lib, f"{name}_ilc_next")
        self._ilc.restype = self.ct
        self._ilc.argtypes = [ctypes.c_void_p]
        getattr(self.lib, f"{name}_init")(ctypes.byref(self.state))

    def reset(self) -> None:
        getattr(self.lib, self._step.__name__.replace("_step", "_reset"))(ctypes.byref(self.state))

    def step(self, e: float) -> float:
        return float(self._step(ctypes.byref(self.state), e))

    def block(self, e: np.ndarray) -> np.ndarray:
        e = np.ascontiguousarray(e, self.dtype)
        u = np.empty_like(e)
        self._block(ctypes.byref(self.state), e.ctypes.data, u.ctypes.data, e.size)
        return u

    def ilc_next(self) -> float:
        return float(self._ilc(ctypes.byref(self.state)))
