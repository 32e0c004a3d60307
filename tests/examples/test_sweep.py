"""nanopos.sim.sweep on the example stage: what-ifs, input validation, a small sweep, file and figure."""

from pathlib import Path

import h5py
import numpy as np
import pytest

from nanopos.errors import NanoposError
from nanopos.sim import sweep as SW
from nanopos.system import load_system

STAGE = Path(__file__).resolve().parents[2] / "examples" / "voice_coil_stage" / "stage.toml"
KW = {"iterations": 6, "margins": False}


@pytest.fixture(scope="module")
def stage():
    return load_system(STAGE)


def test_what_if_follows_the_design_change(stage):
    thin = SW.what_if(stage, {"axis.x.flexure.thickness": 0.4e-3}, **KW)
    thick = SW.what_if(stage, {"axis.x.flexure.thickness": 0.7e-3}, **KW)
    for r in (thin, thick):
        assert r["status"] == "ok", r["message"]
        assert r["final_rms_m"] < 0.05 * r["initial_rms_m"]
    # stiffness ~ T^3: first mode ~ T^1.5, DC gain ~ 1/T^3
    assert thick["first_mode_hz"] / thin["first_mode_hz"] == pytest.approx((0.7 / 0.4) ** 1.5, rel=0.02)
    assert thin["dc_gain_m_per_v"] / thick["dc_gain_m_per_v"] == pytest.approx((0.7 / 0.4) ** 3, rel=0.02)
    assert thin["overrides"] == {"axis.x.flexure.thickness": 0.4e-3}


def test_what_if_predicted_error_and_margins(stage):
    r = SW.what_if(stage, {}, waveform="triangle", iterations=15)
    assert r["status"] == "ok" and 0 < r["criterion_max"] < 1
    assert r["final_rms_m"] == pytest.approx(r["predicted_rms_m"], rel=0.1)      # converged = Eq. (3.12)
    assert r["phase_margin_deg"] > 35 and 100 < r["crossover_hz"] < 150


def test_what_if_unstable_design_is_reported_not_raised(stage):
    r = SW.what_if(stage, {"axis.x.actuator.force_constant": 60.0}, **KW)     # 12x loop gain
    assert r["status"] == "unstable" and np.isnan(r["final_rms_m"])


@pytest.mark.parametrize("grid, match", [
    ({}, "non-empty"),
    ({"axis.x.flexure.nonsense": [1.0]}, "nonsense"),
    ({"axis.x.flexure.thickness": [-1e-3]}, "thickness"),
    ({"axis.x.flexure.thickness": [float("nan")]}, "finite"),
    ({"axis.x.flexure.thickness": []}, "1..1000"),
    ({"axis.x.flexure.thickness": list(np.linspace(3e-4, 8e-4, 100)),
      "axis.x.actuator.force_constant": list(np.linspace(1, 10, 100))}, "at most 5000"),
    ({"a.b": [1.0], "c.d": [1.0], "e.f": [1.0], "g.h": [1.0], "i.j": [1.0]}, "at most 4 keys"),
])
def test_sweep_refuses_bad_grids(stage, grid, match):
    with pytest.raises(NanoposError, match=match):
        SW.sweep(stage, grid, workers=0)


def test_sweep_refuses_bad_settings_and_files(stage, tmp_path):
    g = {"axis.x.flexure.thickness": [5e-4]}
    with pytest.raises(NanoposError, match="unknown what-if setting"):
        SW.sweep(stage, g, workers=0, iteration=3)
    with pytest.raises(NanoposError, match="iterations"):
        SW.sweep(stage, g, workers=0, iterations=0)
    with pytest.raises(NanoposError, match=r"\.h5"):
        SW.sweep(stage, g, workers=0, out_h5=tmp_path / "r.txt")
    (tmp_path / "x.h5").write_bytes(b"")
    with pytest.raises(NanoposError, match="exists"):
        SW.sweep(stage, g, workers=0, out_h5=tmp_path / "x.h5")


def test_sweep_in_process_file_and_figure(tmp_path):
    from matplotlib.figure import Figure

    grid = {"axis.x.flexure.thickness": [0.45e-3, 0.55e-3], "axis.x.actuator.force_constant": [5.0, 6.0]}
    res = SW.sweep(STAGE, grid, workers=0, out_h5=tmp_path / "s.h5", **KW)
    assert res.values.shape == (4, 2) and res.status == ["ok"] * 4
    back = SW.load_sweep(tmp_path / "s.h5")
    assert back.keys == list(grid) and np.allclose(back.values, res.values)
    assert np.allclose(back.array("final_rms_m"), res.array("final_rms_m"))
    with h5py.File(tmp_path / "s.h5") as h:
        assert h.attrs["format"] == SW.FORMAT and h["rms_history_m"].shape == (4, KW["iterations"])
    assert not list(tmp_path.glob(".s.*"))                 # no temporary file left behind
    assert isinstance(SW.plot_sweep(back), Figure)
    assert res.best()["overrides"] in [dict(zip(grid, v)) for v in res.values.tolist()]


@pytest.mark.timeout(180)
def test_sweep_on_a_local_dask_cluster_matches_in_process():
    grid = {"axis.x.flexure.thickness": [0.45e-3, 0.6e-3]}
    local = SW.sweep(STAGE, grid, workers=0, **KW)
    dist = SW.sweep(STAGE, grid, workers=1, **KW)
    assert dist.workers == 1
    assert np.allclose(dist.array("final_rms_m"), local.array("final_rms_m"), rtol=1e-9)
