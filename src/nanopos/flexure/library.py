"""The thesis' mechanisms as builder descriptions: Mechanism I (Fig. 4.5), II (Fig. 4.9), XY (Fig. 4.14).

Each function returns a plain description dict (the same schema as a user's TOML file), built
from a mechanism parameter set ``ps`` (default: the bundled thesis set ``xy_mechanism``,
Table 4.1, §4.1.1).  Nothing here writes matrices:
the equations of motion are derived by :mod:`nanopos.flexure.mechanism`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from nanopos import params
from nanopos.errors import NanoposError
from nanopos.validate import load_toml
from nanopos.flexure.pfm import BCM_A, bending_stiffness_scale

NAMES = ("mech1", "mech2", "xy")


def _p(thickness: float | None = None, ps: "params.ParameterSet | None" = None) -> dict[str, float]:
    """Beam [m, Pa], masses [kg] and operating point [m] of the mechanism set ``ps``."""
    ps = params.resolve(ps, "xy_mechanism")
    return {
        "L": ps.value("beam_length"),
        "T": ps.value("beam_thickness") if thickness is None else float(thickness),
        "H": ps.value("beam_height"),
        "E": ps.value("youngs_modulus"),
        "m1": ps.value("mass_motion_stage"),
        "m": ps.value("mass_secondary_stage"),
        "M": ps.value("mass_intermediate_stage"),
        "Ma": ps.value("mass_actuator"),
        "y_op": ps.value("operating_point_y"),
    }


def _beam(p: dict[str, float]) -> dict[str, float]:
    return {"length": p["L"], "thickness": p["T"], "height": p["H"], "youngs_modulus": p["E"]}


def dpfm_stiffness(p: dict[str, float]) -> float:
    """k_A = a EI/L^3, Eq. (4.7): transverse stiffness of one DPFM [N/m]."""
    return BCM_A * float(bending_stiffness_scale(p["E"], p["H"], p["T"], p["L"]))


def mech1(thickness: float | None = None, ps: "params.ParameterSet | None" = None) -> dict[str, Any]:
    """Mechanism I (Fig. 4.5): motion stage 1 - DPFM (secondary 2) - moving frame 3 on a roller.

    Frame 3 moves only in X, is held by the spring k_A = a EI/L^3 (Eq. 4.7) and carries the
    X force P; the operating point is set by a Y force on stage 1; output X of stage 1.

    Parameters
    ----------
    thickness : float, optional
        Beam thickness T [m]; default: ``beam_thickness`` of ``ps``.
    ps : ParameterSet, optional
        Mechanism parameter set (default: the bundled thesis set ``xy_mechanism``).

    Returns
    -------
    dict
        Builder description (schema of :func:`nanopos.flexure.mechanism.build`).
    """
    p = _p(thickness, ps)
    return {
        "name": "mech1",
        "description": "Mechanism I, Fig. 4.5 / Eq. (4.11)",
        "model": "simplified",
        "beam": _beam(p),
        "stage": [{"name": "1", "mass": p["m1"]}, {"name": "2", "mass": p["m"]}, {"name": "3", "mass": p["M"]}],
        "dpfm": [{"name": "D", "ends": ["1", "3"], "secondary": "2", "beam_axis_deg": 0.0}],
        "roller": [{"name": "r3", "stage": "3", "free_axis_deg": 0.0}],
        "spring": [{"name": "kA", "stages": ["3", "ground"], "axis_deg": 0.0, "stiffness": dpfm_stiffness(p)}],
        "input": [{"name": "P", "stage": "3", "axis_deg": 0.0}, {"name": "F", "stage": "1", "axis_deg": 90.0}],
        "output": [{"name": "X1", "stage": "1", "axis_deg": 0.0}, {"name": "Y1", "stage": "1", "axis_deg": 90.0}],
        "operating_point": {"input": "F", "output": "Y1", "value": p["y_op"]},
    }


def mech2(thickness: float | None = None, ps: "params.ParameterSet | None" = None) -> dict[str, Any]:
    """Mechanism II (Fig. 4.9): Mechanism I extended symmetrically; the second DPFM is mirrored.

    Stage 1 sits between DPFM (secondary 2) to frame 3 and a mirrored DPFM (secondary 4)
    to frame 5; frames 3 and 5 ride on rollers along X, held by k_A and k_A'.

    Parameters
    ----------
    thickness : float, optional
        Beam thickness T [m]; default: ``beam_thickness`` of ``ps``.
    ps : ParameterSet, optional
        Mechanism parameter set (default: the bundled thesis set ``xy_mechanism``).

    Returns
    -------
    dict
        Builder description (schema of :func:`nanopos.flexure.mechanism.build`).
    """
    p = _p(thickness, ps)
    kA = dpfm_stiffness(p)
    return {
        "name": "mech2",
        "description": "Mechanism II, Fig. 4.9 / Eq. (4.14) (second DPFM mirrored)",
        "model": "simplified",
        "beam": _beam(p),
        "stage": [{"name": "1", "mass": p["m1"]}, {"name": "2", "mass": p["m"]}, {"name": "3", "mass": p["M"]},
                  {"name": "4", "mass": p["m"]}, {"name": "5", "mass": p["M"]}],
        "dpfm": [{"name": "D1", "ends": ["1", "3"], "secondary": "2", "beam_axis_deg": 0.0},
                 {"name": "D2", "ends": ["1", "5"], "secondary": "4", "beam_axis_deg": 180.0}],
        "roller": [{"name": "r3", "stage": "3", "free_axis_deg": 0.0},
                   {"name": "r5", "stage": "5", "free_axis_deg": 0.0}],
        "spring": [{"name": "kA", "stages": ["3", "ground"], "axis_deg": 0.0, "stiffness": kA},
                   {"name": "kA'", "stages": ["5", "ground"], "axis_deg": 0.0, "stiffness": kA}],
        "input": [{"name": "P", "stage": "3", "axis_deg": 0.0}, {"name": "F", "stage": "1", "axis_deg": 90.0}],
        "output": [{"name": "X1", "stage": "1", "axis_deg": 0.0}, {"name": "Y1", "stage": "1", "axis_deg": 90.0}],
        "operating_point": {"input": "F", "output": "Y1", "value": p["y_op"]},
    }


def xy(thickness: float | None = None, ps: "params.ParameterSet | None" = None) -> dict[str, Any]:
    """The XY mechanism (Fig. 4.14): 13 stages, 8 DPFMs (16 PFMs), 10 DoF.

    Stage numbering follows the thesis: 1 motion stage; chains
    1-DPFM(2)-3-DPFM(4)-ground, ground-DPFM(5)-6-DPFM(7)-1, 1-DPFM(8)-9-DPFM(10)-ground,
    ground-DPFM(11)-12-DPFM(13)-1.  X actuator on 3, Y actuator on 6 (each with the
    actuator moving mass).  Layout: chain C mirrors chain A about the Y axis, chains B and D
    are chain A and C turned by 90 degrees (four-fold symmetric layout of Fig. 4.1).

    Parameters
    ----------
    thickness : float, optional
        Beam thickness T [m]; default: ``beam_thickness`` of ``ps``.
    ps : ParameterSet, optional
        Mechanism parameter set (default: the bundled thesis set ``xy_mechanism``).

    Returns
    -------
    dict
        Builder description (schema of :func:`nanopos.flexure.mechanism.build`); the
        operating point is Y1 = 0 m.
    """
    p = _p(thickness, ps)
    st = [{"name": "1", "mass": p["m1"]}]
    for j in range(2, 14):
        if j in (3, 6):
            m = p["M"] + p["Ma"]
        elif j in (9, 12):
            m = p["M"]
        else:
            m = p["m"]
        st.append({"name": str(j), "mass": m})
    # schematic drawing positions (Fig. 4.14 layout; not used by the physics)
    layout = {"1": (0, 0), "2": (-1, 0.45), "3": (-2, 0), "4": (-2.6, -0.8), "5": (0.8, -2.6), "6": (0, -2),
              "7": (0.45, -1), "8": (1, 0.45), "9": (2, 0), "10": (2.6, -0.8), "11": (0.8, 2.6), "12": (0, 2),
              "13": (0.45, 1)}
    for s_ in st:
        s_["position"] = list(layout[s_["name"]])
    d = [
        {"name": "A1", "ends": ["1", "3"], "secondary": "2", "beam_axis_deg": 0.0},        # DoF Y
        {"name": "A2", "ends": ["3", "ground"], "secondary": "4", "beam_axis_deg": 90.0},  # DoF X
        {"name": "B1", "ends": ["ground", "6"], "secondary": "5", "beam_axis_deg": 180.0},  # DoF Y
        {"name": "B2", "ends": ["6", "1"], "secondary": "7", "beam_axis_deg": 90.0},       # DoF X
        {"name": "C1", "ends": ["1", "9"], "secondary": "8", "beam_axis_deg": 180.0},      # DoF Y (mirror of A1)
        {"name": "C2", "ends": ["9", "ground"], "secondary": "10", "beam_axis_deg": 90.0},  # DoF X
        {"name": "D1", "ends": ["ground", "12"], "secondary": "11", "beam_axis_deg": 180.0},  # DoF Y
        {"name": "D2", "ends": ["12", "1"], "secondary": "13", "beam_axis_deg": 270.0},    # DoF X (mirror of B2)
    ]
    return {
        "name": "xy",
        "description": "XY flexure mechanism, Fig. 4.14 (13 stages, 16 PFMs, 10 DoF)",
        "model": "simplified",
        "beam": _beam(p),
        "stage": st,
        "dpfm": d,
        "input": [{"name": "Fx", "stage": "3", "axis_deg": 0.0}, {"name": "Fy", "stage": "6", "axis_deg": 90.0}],
        "output": [{"name": "X1", "stage": "1", "axis_deg": 0.0}, {"name": "Y1", "stage": "1", "axis_deg": 90.0}],
        "operating_point": {"input": "Fy", "output": "Y1", "value": 0.0},
    }


def description(name_or_path: str | Path, thickness: float | None = None,
                ps: "params.ParameterSet | None" = None) -> dict[str, Any]:
    """A bundled description (``mech1``, ``mech2``, ``xy``) or a user's TOML file.

    ``thickness`` [m] replaces the beam thickness; ``ps`` is the mechanism parameter set the
    bundled descriptions are built from (default: the bundled ``xy_mechanism``; ignored for a
    TOML file, which carries its own values).

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        ``"mech1"``, ``"mech2"``, ``"xy"``, or the path of a ``.toml`` description.
    thickness : float, optional
        Beam thickness [m] replacing the description's; None: keep it.
    ps : ParameterSet, optional
        Mechanism parameter set for the bundled descriptions (default: the bundled
        ``xy_mechanism``).

    Returns
    -------
    dict
        Builder description; a TOML file without ``name`` is named after its stem.

    Raises
    ------
    NanoposError
        If the name is unknown and not a ``.toml`` path, the file does not exist, or its
        ``[beam]`` is not a table.
    """
    s = str(name_or_path)
    if s in NAMES:
        return {"mech1": mech1, "mech2": mech2, "xy": xy}[s](thickness, ps)
    path = Path(s)
    if path.suffix != ".toml":
        raise NanoposError(f"unknown mechanism '{s}'; choose mech1, mech2, xy or a .toml file")
    if not path.exists():
        raise NanoposError(f"mechanism file '{s}' does not exist")
    data = load_toml(path, "mechanism file")
    data.setdefault("name", path.stem)
    if thickness is not None:
        beam = data.setdefault("beam", {})
        if not isinstance(beam, dict):
            raise NanoposError(f"{s}: [beam] must be a table of beam properties")
        beam["thickness"] = float(thickness)
    return data
