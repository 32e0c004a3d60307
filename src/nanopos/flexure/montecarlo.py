"""Monte Carlo of random asymmetry x operating points -> probability of NMP zeros (§4.5).

Per-stage mass and per-PFM stiffness deviations are drawn uniformly within a tolerance,
for every operating point of a grid over the workspace (2-D (X, Y) for the XY mechanism,
1-D for mechanisms with one operating-point load).  Work is split into chunks, each one
batched evaluation (stacked eigen-problems, no Python loop per model), run on a
dask.distributed cluster: a LocalCluster by default or an existing scheduler address.
The residue screen (Rath, Cui & Awtar 2021) skips the exact zero computation for models
where complex NMP zeros are impossible.  Results go to an HDF5 file that :func:`load` reopens.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from nanopos import validate as V
from nanopos.errors import NanoposError
from nanopos.distributed import dask_client
from nanopos.progress import progress_bar
from nanopos.fileio import atomic_path, default_permissions, write_hdf5_guarded
from nanopos.flexure import analysis as A
from nanopos.flexure import library as L
from nanopos.flexure import mechanism as Mm

FORMAT = "nanopos.flexure.montecarlo/1"


@dataclass
class MonteCarloSpec:
    """What to sample. Percentages are uniform half-widths; lengths in metres.

    Attributes
    ----------
    mechanism : str or pathlib.Path or dict
        Mechanism name (``"mech1"``, ``"mech2"``, ``"xy"``), TOML path or description dict
        (default ``"xy"``).
    samples : int
        Random draws per operating point, >= 1 (default 200).
    grid : int
        Operating points per workspace axis, in [1, ``MAX_GRID``] (default 5; 1: the centre only).
    half_range : float
        Workspace half range [m], in (0, ``MAX_HALF_RANGE``] (default 5e-3).
    mass_tol_pct : float
        Uniform half-width of the per-stage mass deviation [%], in [0, 100) (default 5).
    stiffness_tol_pct : float
        Uniform half-width of the per-PFM stiffness deviation [%], in [0, 100) (default 2).
    mass_offset_pct : dict of str to float
        Fixed mass deviation [%] per stage name, applied before the random one (default none).
    band_hz : tuple of float
        (low, high) band [Hz] in which NMP pairs are counted (default (100, 200)).
    seed : int
        Seed of the random generator, in [0, ``MAX_SEED``] (default 0).
    chunk : int
        Models per batched evaluation (one task), in [1, ``MAX_MODELS``] (default 500).
    op_inputs : tuple of str, optional
        Loads that set the operating point; None: ``("Fx", "Fy")`` for a mechanism with
        those inputs and outputs ``X1``/``Y1``, else the description's ``operating_point.input``.
    op_outputs : tuple of str, optional
        Outputs the grid values refer to, one per input (with ``op_inputs``).
    input : str, optional
        Input (force) of the analysed transfer function; None: the mechanism's default.
    output : str, optional
        Output (measured displacement) of the analysed transfer function; None: the mechanism's
        default.
    """

    mechanism: Any = "xy"                 # name, TOML path or description dict
    samples: int = 200                    # draws per operating point
    grid: int = 5                         # operating points per axis
    half_range: float = 5e-3              # workspace half range [m]
    mass_tol_pct: float = 5.0
    stiffness_tol_pct: float = 2.0
    mass_offset_pct: Mapping[str, float] = field(default_factory=dict)
    band_hz: tuple[float, float] = (100.0, 200.0)
    seed: int = 0
    chunk: int = 500
    op_inputs: tuple[str, ...] | None = None
    op_outputs: tuple[str, ...] | None = None
    input: str | None = None
    output: str | None = None

    def validate(self) -> None:
        """Refuse sizes, seeds and ranges outside their bounds (one line naming the field)."""
        # samples x operating points is bounded by MAX_MODELS in run(), once the grid is known
        for name, hi in (("samples", 2**63), ("grid", MAX_GRID), ("chunk", MAX_MODELS)):
            V.integer(f"Monte Carlo '{name}'", getattr(self, name), 1, hi, "a positive integer")
        V.integer("Monte Carlo 'seed'", self.seed, 0, MAX_SEED, "a non-negative integer seed")
        V.in_range("workspace half range", self.half_range, 0.0, MAX_HALF_RANGE, "m", what="a length",
                   lo_open=True)
        for name in ("mass_tol_pct", "stiffness_tol_pct"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 <= v < 100):
                raise NanoposError(f"Monte Carlo '{name}' must be in [0, 100) percent, got {v}")


#: Largest number of models (operating points x samples) one run holds in memory.
MAX_MODELS = 5_000_000
#: Most operating points per axis (a 1-D grid of 1000, or 1000 x 1000 = 1e6 points in 2-D).
MAX_GRID = 1000
#: Most workers of a local dask cluster (each a process of a few hundred MB).
MAX_WORKERS = 64
#: Largest random seed (numpy's SeedSequence accepts any non-negative integer; 63 bits suffice).
MAX_SEED = 2**63 - 1
#: Largest workspace half range [m] (the thesis stage: +-5 mm; the BCM holds to |y| <= 0.1 L).
MAX_HALF_RANGE = 10e-3


def _description(spec: MonteCarloSpec) -> dict:
    return dict(spec.mechanism) if isinstance(spec.mechanism, Mapping) else L.description(spec.mechanism)


def _ops(mech: Mm.Mechanism, spec: MonteCarloSpec) -> tuple[list[str], list[str]]:
    if spec.op_inputs is not None:
        return list(spec.op_inputs), list(spec.op_outputs or ())
    ins = [n for n, _, _ in mech.inputs]
    outs = [n for n, _, _ in mech.outputs]
    if {"Fx", "Fy"} <= set(ins) and {"X1", "Y1"} <= set(outs):
        return ["Fx", "Fy"], ["X1", "Y1"]
    op = mech.operating_point
    if "input" not in op or "output" not in op:
        raise NanoposError(f"mechanism '{mech.name}': the Monte Carlo needs an [operating_point] with 'input' and "
                           "'output' (the load that moves the stage over the workspace and the coordinate it sets)")
    return [op["input"]], [op["output"]]


def draw(spec: MonteCarloSpec, mech: Mm.Mechanism, n_ops: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Operating-point index, mass factors (n, n_stage) and stiffness factors (n, n_pfm) of all draws.

    Parameters
    ----------
    spec : MonteCarloSpec
        Tolerances, mass offsets, samples per point and seed.
    mech : Mechanism
        The built mechanism (stages and PFMs).
    n_ops : int
        Number of operating points; n = n_ops * ``spec.samples`` draws in all.

    Returns
    -------
    op_index : numpy.ndarray, shape (n,)
        Operating-point index of each draw (``spec.samples`` consecutive draws per point).
    m_factor : numpy.ndarray, shape (n, n_stage)
        Stage mass factors [-].
    k_factor : numpy.ndarray, shape (n, n_pfm)
        PFM stiffness factors [-].
    """
    rng = np.random.default_rng(spec.seed)
    n = n_ops * spec.samples
    base = Mm.mass_factors(mech, spec.mass_offset_pct)
    mf = base * (1.0 + rng.uniform(-1, 1, (n, len(mech.stages))) * spec.mass_tol_pct / 100.0)
    kf = 1.0 + rng.uniform(-1, 1, (n, len(mech.pfms))) * spec.stiffness_tol_pct / 100.0
    op_idx = np.repeat(np.arange(n_ops), spec.samples)
    return op_idx, mf, kf


def evaluate_chunk(description: Mapping[str, Any], y_op: np.ndarray, m_factor: np.ndarray,
                   k_factor: np.ndarray, band_hz=(100.0, 200.0), op_inputs=None, op_outputs=None,
                   input: str | None = None, output: str | None = None) -> dict[str, np.ndarray]:
    """One batched evaluation (runs on a worker): NMP pairs, margin, damping, screen flag.

    Parameters
    ----------
    description : Mapping
        Mechanism description (rebuilt and compiled on the worker).
    y_op : numpy.ndarray, shape (n,) or (n, k)
        Operating-point values [m] of the ``op_outputs``.
    m_factor : numpy.ndarray, shape (n, n_stage)
        Stage mass factors [-].
    k_factor : numpy.ndarray, shape (n, n_pfm)
        PFM stiffness factors [-].
    band_hz : tuple of float
        (low, high) band [Hz] for the NMP count (default (100, 200)).
    op_inputs : sequence of str, optional
        Loads that set the operating point (see :func:`nanopos.flexure.analysis.linear_models`).
    op_outputs : sequence of str, optional
        Outputs ``y_op`` refers to.
    input : str, optional
        Input of the analysed SISO transfer function; None: the mechanism's default.
    output : str, optional
        Output of the analysed SISO transfer function; None: the mechanism's default.

    Returns
    -------
    dict
        Arrays of shape (n,): ``nmp_pairs`` (int16), ``nmp_margin`` [-], ``damping_beta_s``
        [s], ``zeta`` [-], ``screen_possible`` (bool) and ``mode1_hz`` [Hz]; models the
        residue screen rules out keep zeros.
    """
    cm = Mm.compile_mechanism(Mm.build(description))
    fm = A.linear_models(cm, y_op, m_factor, k_factor, op_inputs=op_inputs, op_outputs=op_outputs, check=False)
    b, c = fm.siso(input, output)
    f, r = A.residues(fm.lin, b, c)
    possible = A.residue_screen(r)
    n = len(possible)
    pairs = np.zeros(n, dtype=np.int16)
    margin = np.zeros(n)
    beta = np.zeros(n)
    zeta = np.zeros(n)
    idx = np.nonzero(possible)[0]
    if idx.size:
        sub = Mm.Linearized(fm.lin.M[idx], fm.lin.K[idx], fm.lin.b[idx], fm.lin.c[idx], fm.lin.T[idx],
                            fm.lin.coord_names, fm.lin.input_names, fm.lin.output_names)
        s = A.nmp_summary(A.zeros_mu(sub, b[idx], c[idx]), band_hz)
        pairs[idx] = s.nmp_pairs
        margin[idx] = s.nmp_margin
        beta[idx] = s.damping_to_min_phase
        zeta[idx] = s.zeta_equivalent
    return {"nmp_pairs": pairs, "nmp_margin": margin, "damping_beta_s": beta, "zeta": zeta,
            "screen_possible": possible, "mode1_hz": f[:, 0]}


@dataclass
class MonteCarloResult:
    """Draws and per-model results of a Monte Carlo run (:func:`run`, :func:`load`).

    Attributes
    ----------
    spec : dict
        The :class:`MonteCarloSpec` as a plain dict (a description dict's mechanism replaced
        by its name).
    grid_x : numpy.ndarray, shape (gx,)
        X grid of operating points [m] (a single 0 for a 1-D workspace).
    grid_y : numpy.ndarray, shape (gy,)
        Y grid of operating points [m].
    op_index : numpy.ndarray, shape (n,)
        Operating-point index of each model (row-major over (gy, gx)).
    y_op : numpy.ndarray, shape (n, k)
        Operating-point values [m] of each model.
    m_factor : numpy.ndarray, shape (n, n_stage)
        Stage mass factors [-].
    k_factor : numpy.ndarray, shape (n, n_pfm)
        PFM stiffness factors [-].
    data : dict of str to numpy.ndarray
        Per-model results of :func:`evaluate_chunk`, each shape (n,).
    wall_s : float
        Wall-clock time of the evaluations [s].
    path : pathlib.Path or None
        HDF5 file the results were written to or read from; None: not saved.
    """

    spec: dict
    grid_x: np.ndarray     # (gx,) m
    grid_y: np.ndarray     # (gy,) m
    op_index: np.ndarray   # (n,)
    y_op: np.ndarray       # (n, k) m
    m_factor: np.ndarray
    k_factor: np.ndarray
    data: dict[str, np.ndarray]
    wall_s: float
    path: Path | None = None

    def probability_map(self) -> np.ndarray:
        """P(at least one NMP pair in the band) per operating point, shape (gy, gx)."""
        n_ops = len(self.grid_x) * len(self.grid_y)
        hit = np.bincount(self.op_index, weights=(self.data["nmp_pairs"] > 0).astype(float), minlength=n_ops)
        cnt = np.bincount(self.op_index, minlength=n_ops)
        return (hit / np.maximum(cnt, 1)).reshape(len(self.grid_y), len(self.grid_x))

    def summary(self) -> dict:
        """JSON-ready overview: model count, timing, grids [m], probability map, NMP statistics.

        Returns
        -------
        dict
            ``models``, ``wall_s`` [s], ``models_per_s``, ``grid_x_m`` and ``grid_y_m`` [m],
            ``map`` (:meth:`probability_map` as nested lists), ``p_nmp_overall`` [-],
            ``median_margin_when_nmp`` [-] (0 if no model is NMP), ``screened_out_fraction``
            [-] and ``path`` (str or None).
        """
        n = len(self.op_index)
        return {"models": int(n), "wall_s": float(self.wall_s), "models_per_s": float(n / max(self.wall_s, 1e-9)),
                "grid_x_m": self.grid_x.tolist(), "grid_y_m": self.grid_y.tolist(),
                "map": self.probability_map().tolist(),
                "p_nmp_overall": float(np.mean(self.data["nmp_pairs"] > 0)),
                "median_margin_when_nmp": float(np.median(self.data["nmp_margin"][self.data["nmp_pairs"] > 0]))
                if np.any(self.data["nmp_pairs"] > 0) else 0.0,
                "screened_out_fraction": float(1.0 - np.mean(self.data["screen_possible"])),
                "path": str(self.path) if self.path else None}


def _grid(spec: MonteCarloSpec, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    g = np.linspace(-spec.half_range, spec.half_range, spec.grid) if spec.grid > 1 else np.zeros(1)
    if k == 2:
        X, Y = np.meshgrid(g, g)
        return g, g, np.stack([X.ravel(), Y.ravel()], axis=1)
    return np.zeros(1), g, g[:, None]


def run(spec: MonteCarloSpec, out: str | Path | None = None, *, workers: int = 2, scheduler: str | None = None,
        processes: bool = True, overwrite: bool = False, progress: bool = False, client=None,
        connect_timeout: str = "10s") -> MonteCarloResult:
    """Run the Monte Carlo; ``workers=0`` runs in this process (no dask). Writes HDF5 to ``out``.

    Parameters
    ----------
    spec : MonteCarloSpec
        What to sample (validated first).
    out : str or pathlib.Path, optional
        Results file ending in ``.h5`` or ``.hdf5``; None: not written.
    workers : int
        Local dask workers, in [0, ``MAX_WORKERS``] (default 2; 0 with no ``scheduler`` or
        ``client``: run in this process).
    scheduler : str, optional
        Address of an existing dask scheduler.
    processes : bool
        Local cluster workers as processes (default True) rather than threads.
    overwrite : bool
        Replace an existing ``out`` (default False: refuse).
    progress : bool
        Show a progress bar over the chunks (default False).
    client : dask.distributed.Client, optional
        An existing client to submit to.
    connect_timeout : str
        Timeout for connecting to ``scheduler`` (dask duration string, default ``"10s"``).

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    NanoposError
        If the spec or ``workers`` is out of range, ``out`` is a folder, exists without
        ``overwrite`` or has the wrong suffix, the run exceeds ``MAX_MODELS`` models, or the
        nominal mechanism leaves the BCM's deflection range over the workspace.
    """
    spec.validate()
    V.integer("workers", workers, 0, MAX_WORKERS, "a number of workers (0: no dask)")
    if out is not None:
        out = Path(out)
        if out.is_dir():
            raise NanoposError(f"{out} is a folder; give a results file name ending in .h5")
        if out.exists() and not overwrite:
            raise NanoposError(f"{out} exists; pass --force (overwrite=True) to replace it")
        if out.suffix not in (".h5", ".hdf5"):
            raise NanoposError(f"results file must end in .h5 or .hdf5, got '{out.name}'")
    desc = _description(spec)
    mech = Mm.build(desc)
    ins, outs = _ops(mech, spec)
    gx, gy, ops = _grid(spec, len(ins))
    if len(ops) * spec.samples > MAX_MODELS:
        raise NanoposError(f"Monte Carlo of {len(ops)} operating points x {spec.samples} samples = "
                           f"{len(ops) * spec.samples} models exceeds {MAX_MODELS}; the draws and results are held "
                           "in memory (about 0.1 kB per model): use fewer --samples or a coarser --grid")
    # the nominal mechanism over the workspace must stay inside the BCM's range (|y| <= 0.1 L, §4.4.1)
    cm = Mm.compile_mechanism(mech)
    nominal = A.linear_models(cm, ops, op_inputs=ins, op_outputs=outs, check=False)
    nominal.siso(spec.input, spec.output)          # an unknown input/output: one line, before any work
    A.check_deflection_range(cm, nominal.equilibrium)
    op_idx, mf, kf = draw(spec, mech, len(ops))
    y = ops[op_idx]
    chunks = [slice(a, min(a + spec.chunk, len(op_idx))) for a in range(0, len(op_idx), spec.chunk)]
    args = [(desc, y[s], mf[s], kf[s], tuple(spec.band_hz), ins, outs, spec.input, spec.output) for s in chunks]
    t0 = time.perf_counter()
    results: list[dict | None] = [None] * len(chunks)
    with progress_bar("Monte Carlo chunks", len(chunks), progress) as advance:
        if workers == 0 and scheduler is None and client is None:
            for j, a in enumerate(args):
                results[j] = evaluate_chunk(*a)
                advance()
        else:
            results = _run_dask(args, workers, scheduler, processes, client, advance, connect_timeout)
    wall = time.perf_counter() - t0
    data = {k: np.concatenate([r[k] for r in results]) for k in results[0]}
    spec_d = {k: (v if not isinstance(v, Mapping) else dict(v)) for k, v in asdict(spec).items()}
    if isinstance(spec.mechanism, Mapping):
        spec_d["mechanism"] = desc.get("name", "user")
    res = MonteCarloResult(spec_d, gx, gy, op_idx, y, mf, kf, data, wall, out)
    if out is not None:
        save(res, out, desc)
    return res


def _run_dask(args, workers, scheduler, processes, client, advance, connect_timeout="10s"):
    from dask.distributed import as_completed

    with dask_client(scheduler, workers, processes, client, connect_timeout) as client:
        futs = [client.submit(evaluate_chunk, *a, pure=False) for a in args]
        index = {f.key: j for j, f in enumerate(futs)}
        results = [None] * len(futs)
        for f in as_completed(futs):
            results[index[f.key]] = f.result()
            advance()
        return results


def save(res: MonteCarloResult, path: str | Path, description: Mapping | None = None) -> Path:
    """Write results to HDF5 atomically (temp file in the same folder, then rename).

    HDF5 writes through :class:`nanopos.fileio.GuardedFile`: a full disk or a file-size limit
    ends in one error line, with the temporary file removed (never a crash inside HDF5).

    Parameters
    ----------
    res : MonteCarloResult
        Results to write.
    path : str or pathlib.Path
        Destination HDF5 file (replaced if it exists).
    description : Mapping, optional
        Mechanism description stored as a JSON attribute.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    path = Path(path)

    def fill(h) -> None:
        h.attrs["format"] = FORMAT
        h.attrs["spec"] = json.dumps(res.spec, default=str)
        if description is not None:
            h.attrs["description"] = json.dumps(description, default=float)
        h.attrs["wall_s"] = res.wall_s
        for name in ("grid_x", "grid_y", "op_index", "y_op", "m_factor", "k_factor"):
            h.create_dataset(name, data=getattr(res, name), compression="gzip")
        g = h.create_group("results")
        for k, v in res.data.items():
            g.create_dataset(k, data=v, compression="gzip")
        h.create_dataset("probability_map", data=res.probability_map())

    with atomic_path(path, overwrite=True) as tmp:   # run() has already refused an unwanted overwrite
        write_hdf5_guarded(tmp, fill)
        default_permissions(tmp)
    return path


def load(path: str | Path) -> MonteCarloResult:
    """Reopen a results file written by :func:`run`."""
    import h5py

    path = Path(path)
    if not path.is_file():
        raise NanoposError(f"no such results file: {path}")
    try:
        with h5py.File(path, "r") as h:
            if h.attrs.get("format") != FORMAT:
                raise NanoposError(f"{path} is not a nanopos Monte Carlo results file")
            data = {k: h["results"][k][()] for k in h["results"]}
            return MonteCarloResult(json.loads(h.attrs["spec"]), h["grid_x"][()], h["grid_y"][()],
                                    h["op_index"][()], h["y_op"][()], h["m_factor"][()], h["k_factor"][()],
                                    data, float(h.attrs["wall_s"]), path)
    except OSError as exc:
        raise NanoposError(f"{path}: cannot read HDF5 ({exc})") from None
