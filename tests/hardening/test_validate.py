"""The boundary validation helpers: one line, the name, what is allowed (with unit) and the value."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from nanopos import validate as V
from nanopos.errors import NanoposError


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "x", None, True])
def test_finite_refuses(value):
    with pytest.raises(NanoposError, match="--width must be a"):
        V.finite("--width", value, "m")


def test_in_range_messages():
    assert V.in_range("--width", 0.5, 0, 1, "m", lo_open=True) == 0.5
    with pytest.raises(NanoposError, match=r"--width must be a length in \(0, 1\] m, got 1e\+308"):
        V.in_range("--width", 1e308, 0, 1, "m", what="a length", lo_open=True)
    with pytest.raises(NanoposError, match=r"> 0 Hz \(finite\), got inf"):
        V.positive("--f-max", math.inf, "Hz", what="a frequency")


@pytest.mark.parametrize("value", [-1, 10**20, 1.5, "3", True])
def test_integer_bounds(value):
    with pytest.raises(NanoposError, match=r"--grid must be .* in 1\.\.1000"):
        V.integer("--grid", value, 1, 1000, "a number of points")
    assert V.integer("--grid", np.int64(7), 1, 1000) == 7


def test_integer_message_shortens_huge_values():
    with pytest.raises(NanoposError) as info:
        V.integer("--grid", 10**200, 1, 10)
    assert "201 digits" in str(info.value) and len(str(info.value)) < 120


def test_regular_file(tmp_path):
    with pytest.raises(NanoposError, match="no such file"):
        V.regular_file(tmp_path / "none.csv", "recording")
    with pytest.raises(NanoposError, match="folder"):
        V.regular_file(tmp_path, "recording")
    os.mkfifo(tmp_path / "f")
    with pytest.raises(NanoposError, match="FIFO"):
        V.regular_file(tmp_path / "f", "recording")
    with pytest.raises(NanoposError, match="device"):
        V.regular_file("/dev/null", "recording")
    (tmp_path / "a.csv").write_text("x" * 100)
    with pytest.raises(NanoposError, match="larger than"):
        V.regular_file(tmp_path / "a.csv", "recording", max_bytes=10)
    assert V.regular_file(tmp_path / "a.csv", "recording", max_bytes=100).name == "a.csv"


def test_load_toml_depth_and_binary(tmp_path):
    p = tmp_path / "a.toml"
    p.write_text("x = " + "[" * 3000 + "]" * 3000)
    with pytest.raises(NanoposError, match="nested too deeply"):
        V.load_toml(p)
    p.write_text("x = " + "[" * 20 + "]" * 20)
    with pytest.raises(NanoposError, match="nested more than 16"):
        V.load_toml(p)
    p.write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(NanoposError, match="not valid TOML"):
        V.load_toml(p)


def test_validate_imports_only_errors():
    import ast
    import inspect

    tree = ast.parse(inspect.getsource(V))
    mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    mods |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert {m for m in mods if m and m.startswith("nanopos")} == {"nanopos.errors"}
