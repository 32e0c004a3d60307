"""Shared helpers of the hardening tests: run the CLI in-process, write MATLAB v7.3 files."""

from __future__ import annotations

import numpy as np
import pytest

from nanopos.cli.main import main


@pytest.fixture
def cli(capsys):
    """Run ``nanopos ARGS`` in this process; return (exit code, stdout, stderr)."""
    def run(*args):
        code = main([str(a) for a in args])
        out, err = capsys.readouterr()
        return code, out, err
    return run


def one_line_error(code: int, err: str) -> bool:
    """True for a refusal printed as exactly one ``nanopos: error:`` line (no traceback, no warning)."""
    return code != 0 and err.startswith("nanopos: error:") and err.count("\n") == 1


def write_mat73(path, **variables) -> None:
    """A MATLAB v7.3 MAT file (HDF5 with the 512-byte MATLAB header) holding real vectors."""
    import h5py

    with h5py.File(path, "w", userblock_size=512) as f:
        for k, v in variables.items():
            d = f.create_dataset(k, data=np.atleast_2d(np.asarray(v, dtype=float)).T)  # MATLAB: column-major
            d.attrs["MATLAB_class"] = np.bytes_("double")
    head = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
    head = head.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM"
    with open(path, "r+b") as fh:
        fh.write(head.ljust(512, b"\x00"))
