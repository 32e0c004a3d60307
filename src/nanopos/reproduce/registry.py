"""Claims registry: catalogue loading, producer discovery, status rules, results.json.

Status rules (applied in :meth:`Claim.evaluate`):

* ``not-implemented`` - no computed value yet;
* ``withheld`` - the thesis keeps the value back (thesis is null); the computed value is
  reported for independent comparison;
* ``reproduced`` - |computed - thesis| <= tolerance (absolute, in the claim's unit); for a
  claim the thesis states as a bound, ``bound = "lower"`` ("more than"): computed >=
  thesis - tolerance, ``bound = "upper"`` ("within"): |computed| <= thesis + tolerance;
* ``deviates`` - outside the tolerance; a written reason (``note``) is mandatory.

A claim may also carry a ``reconciled`` value: a second, clearly labelled number obtained
under a stated hypothesis (e.g. a loop-gain factor).  It never replaces ``computed``.

A catalogued ``role`` marks claims that are not predictions (catalog.toml, with ``role_reason``):

* ``calibration`` - the thesis value was used to set a model parameter (e.g. the floor
  vibration level from the open/closed-loop hold-noise ratio of Fig. 5.7);
* ``by-construction`` - the computed value is true by construction (the amplifier SNR/THD
  measured back from the values it was set to, a hold noise that is the encoder jitter it was
  set to, resonances identified on a twin built from the same equation).

Such a claim gets its role as ``status`` (it is never counted as reproduced); whether it meets
the thesis value under the tolerance rule is kept in ``agrees``.
"""

from __future__ import annotations

import importlib
import json
import math
import pkgutil
import time
import tomllib
import traceback
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Iterable

from nanopos.errors import NanoposError
from nanopos.fileio import json_safe, save_figure_atomic, write_text_atomic

STATUSES = ("reproduced", "deviates", "withheld", "not-implemented", "calibration", "by-construction")
ROLES = ("calibration", "by-construction")
CHAPTER_TITLES = {
    "ch2": "Chapter II - Moving magnet actuation and single-axis design",
    "appb": "Appendix B - Servo amplifier",
    "ch3": "Chapter III - Control of the single-axis system",
    "ch4": "Chapter IV - Dynamics of the XY flexure mechanism",
    "ch5": "Chapter V - Control of the XY system",
}
CHAPTER_ORDER = ("ch2", "appb", "ch3", "ch4", "ch5")


@dataclass(frozen=True)
class ClaimSpec:
    """A catalogued thesis claim (what is claimed, not what we computed).

    Attributes
    ----------
    id : str
        Claim id, ``"<chapter>.<name>"``.
    chapter : str
        Chapter key, one of :data:`CHAPTER_ORDER`.
    source : str
        Where the thesis states it (section, equation, figure).
    quantity : str
        What is claimed.
    unit : str
        Unit of ``thesis``, ``tolerance`` and the computed value.
    thesis : float or None
        The thesis value in ``unit``; None where the thesis withholds it.
    tolerance : float or None
        Absolute tolerance in ``unit``; None if none is catalogued.
    bound : str or None
        ``"lower"`` ("more than"), ``"upper"`` ("within") or None (an equality claim).
    role : str or None
        None for a prediction, else one of :data:`ROLES`.
    role_reason : str
        Why the claim has its ``role`` (required with one).
    """

    id: str
    chapter: str
    source: str
    quantity: str
    unit: str
    thesis: float | None
    tolerance: float | None
    bound: str | None = None
    role: str | None = None          # None: a prediction; else one of ROLES
    role_reason: str = ""


@dataclass
class Claim:
    """A claim with its computed value and status, as written to results.json.

    Attributes
    ----------
    id : str
        Claim id, ``"<chapter>.<name>"``.
    chapter : str
        Chapter key, one of :data:`CHAPTER_ORDER`.
    source : str
        Where the thesis states it.
    quantity : str
        What is claimed.
    unit : str
        Unit of ``thesis``, ``computed`` and ``tolerance``.
    thesis : float or None
        The thesis value in ``unit``; None where withheld.
    computed : float or None
        The value nanopos computed, in ``unit``; None until a producer sets it.
    tolerance : float or None
        Absolute tolerance in ``unit``.
    status : str
        One of :data:`STATUSES` (see the module docstring).
    note : str
        The producer's remark; mandatory for a deviation.
    reconciled : dict or None
        ``{"value": float, "hypothesis": str}``: a second value under a stated hypothesis.
    bound : str or None
        ``"lower"``, ``"upper"`` or None.
    role : str or None
        None for a prediction, else one of :data:`ROLES`.
    role_reason : str
        Why the claim has its ``role``.
    agrees : bool or None
        For a claim with a ``role``: whether it meets the thesis value under the tolerance
        rule; None otherwise.
    """

    id: str
    chapter: str
    source: str
    quantity: str
    unit: str
    thesis: float | None
    computed: float | None
    tolerance: float | None
    status: str
    note: str
    reconciled: dict[str, Any] | None = None
    bound: str | None = None
    role: str | None = None
    role_reason: str = ""
    agrees: bool | None = None

    @classmethod
    def from_spec(cls, spec: ClaimSpec) -> "Claim":
        return cls(spec.id, spec.chapter, spec.source, spec.quantity, spec.unit, spec.thesis,
                   None, spec.tolerance, "not-implemented", "", bound=spec.bound, role=spec.role,
                   role_reason=spec.role_reason)

    def within_tolerance(self) -> bool:
        """Whether ``computed`` agrees with ``thesis`` under the tolerance (and bound) rule."""
        tol = (self.tolerance or 0.0) * (1 + 1e-12)
        if self.bound == "lower":
            return self.computed >= self.thesis - tol
        if self.bound == "upper":
            return abs(self.computed) <= self.thesis + tol
        return self.tolerance is not None and abs(self.computed - self.thesis) <= tol

    def evaluate(self) -> None:
        """Set ``status`` from ``computed``, ``thesis``, ``tolerance`` and the catalogued ``role``."""
        self.agrees = None
        if self.computed is None:
            self.status = "not-implemented"
        elif self.thesis is None:
            self.status = "withheld"
        elif self.role is not None:
            self.agrees = bool(self.within_tolerance())
            self.status = self.role
        elif self.within_tolerance():
            self.status = "reproduced"
        else:
            self.status = "deviates"
            if not self.note.strip():
                self.note = "MISSING REASON: the producer reported a deviation without explaining it"

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        if d["bound"] is None:  # only claims stated as bounds carry the key
            del d["bound"]
        if d["role"] is None:   # only calibration / by-construction claims carry their role
            for k in ("role", "role_reason", "agrees"):
                del d[k]
        return d


def load_catalog() -> dict[str, ClaimSpec]:
    """All catalogued claims, keyed by id, in catalogue order."""
    with (resources.files("nanopos.reproduce") / "catalog.toml").open("rb") as fh:
        data = tomllib.load(fh)
    out: dict[str, ClaimSpec] = {}
    for entry in data["claim"]:
        thesis = entry["thesis"]
        if thesis == "withheld":
            thesis = None
        spec = ClaimSpec(entry["id"], entry["chapter"], entry["source"], entry["quantity"],
                         entry["unit"], None if thesis is None else float(thesis),
                         None if "tolerance" not in entry else float(entry["tolerance"]),
                         entry.get("bound"), entry.get("role"), entry.get("role_reason", ""))
        if spec.bound not in (None, "lower", "upper"):
            raise RuntimeError(f"claim {spec.id}: bound must be 'lower' or 'upper', got {spec.bound!r}")
        if spec.role not in (None, *ROLES) or (spec.role is not None and not spec.role_reason.strip()):
            raise RuntimeError(f"claim {spec.id}: role must be one of {', '.join(ROLES)} with a role_reason, "
                               f"got {spec.role!r}")
        if spec.id in out:
            raise RuntimeError(f"duplicate claim id in catalog: {spec.id}")
        out[spec.id] = spec
    return out


@dataclass
class Figure:
    """A figure a producer saved for the report.

    Attributes
    ----------
    chapter : str
        Chapter key the figure belongs to.
    name : str
        File stem of the figure.
    path : str
        Path of the PNG, relative to the report directory (``figures/<name>.png``).
    caption : str
        Caption shown in the report.
    claims : tuple of str
        Ids of the claims the figure supports: the report shows it right after their rows
        (empty: placed by the thesis figure it reproduces, else at the end of its chapter).
    """

    chapter: str
    name: str
    path: str  # relative to the report directory
    caption: str
    #: ids of the claims the figure supports: the report shows it right after their rows
    #: (empty: placed by the thesis figure it reproduces, else at the end of its chapter)
    claims: tuple[str, ...] = ()


@dataclass
class Table:
    """A table a producer reports beside the claims (e.g. model parameters with their sources).

    ``columns`` are the header cells (units in them where not per row); ``rows`` the cells as
    strings or numbers.  ``claims``: ids of the claims it supports (the report shows it after
    their rows; empty: at the end of its chapter).

    Attributes
    ----------
    chapter : str
        Chapter key the table belongs to.
    name : str
        Name of the table.
    caption : str
        Caption shown in the report.
    columns : tuple of str
        Header cells.
    rows : list of tuple
        Cells of each row (strings or numbers), as many as ``columns``.
    claims : tuple of str
        Ids of the claims it supports.
    """

    chapter: str
    name: str
    caption: str
    columns: tuple[str, ...]
    rows: list[tuple]
    claims: tuple[str, ...] = ()


class ProducerContext:
    """What a producer writes into: claim values and figures.

    Producers must only set claims of the chapters they declare in ``CHAPTERS``.

    Parameters
    ----------
    claims : dict of str to Claim
        The claims being reproduced, by id (written into in place).
    out_dir : Path
        Report directory; figures go to ``out_dir / "figures"``.
    producer : str
        Name of the producer module (for error messages).
    chapters : iterable of str
        The chapters the producer declares.
    catalog : dict of str to ClaimSpec, optional
        All catalogued claims (default: the keys of ``claims``).
    selected : set of str, optional
        The chapters being reproduced (None: all).
    """

    def __init__(self, claims: dict[str, Claim], out_dir: Path, producer: str, chapters: Iterable[str],
                 catalog: dict[str, ClaimSpec] | None = None, selected: set[str] | None = None):
        self._claims = claims
        self._catalog = catalog if catalog is not None else {k: None for k in claims}
        self.selected = selected  # chapters being reproduced (None: all)
        self.out_dir = out_dir
        self.figures_dir = out_dir / "figures"
        self.producer = producer
        self.chapters = tuple(chapters)
        self.figures: list[Figure] = []
        self.tables: list[Table] = []
        self.extra: dict[str, Any] = {}

    def set(self, claim_id: str, computed: float | bool | None, note: str = "",
            reconciled: dict[str, Any] | None = None) -> None:
        """Record the computed value of ``claim_id`` (booleans are stored as 1/0).

        ``reconciled`` is an optional ``{"value": float, "hypothesis": str}``.

        Parameters
        ----------
        claim_id : str
            A catalogued claim id of one of the producer's chapters.
        computed : float, bool or None
            The computed value in the claim's unit (None: not computed).
        note : str
            Remark shown with the claim (mandatory for a deviation).
        reconciled : dict, optional
            ``{"value": float, "hypothesis": str}``.

        Raises
        ------
        KeyError
            If the id is not catalogued or outside the producer's chapters.
        ValueError
            If ``computed`` is not finite or ``reconciled`` is malformed.
        """
        if claim_id not in self._catalog:
            raise KeyError(f"{self.producer}: unknown claim id '{claim_id}' (not in catalog.toml)")
        chapter = claim_id.split(".")[0]
        if chapter not in self.chapters:
            raise KeyError(f"{self.producer}: claim '{claim_id}' is outside its chapters {self.chapters}")
        if claim_id not in self._claims:  # catalogued, but its chapter is not being reproduced
            return
        claim = self._claims[claim_id]
        if computed is not None:
            computed = float(computed)
            if not math.isfinite(computed):
                raise ValueError(f"{self.producer}: computed value of '{claim_id}' is not finite")
        if reconciled is not None:
            if set(reconciled) - {"value", "hypothesis"} or "value" not in reconciled:
                raise ValueError("reconciled must be {'value': float, 'hypothesis': str}")
            reconciled = {"value": float(reconciled["value"]),
                          "hypothesis": str(reconciled.get("hypothesis", ""))}
        claim.computed = computed
        claim.note = note
        claim.reconciled = reconciled
        claim.evaluate()

    def wants(self, chapter: str) -> bool:
        """True if ``chapter`` is being reproduced (producers may skip work for the others)."""
        return self.selected is None or chapter in self.selected

    def _check_place(self, kind: str, name: str, chapter: str, claims: Iterable[str]) -> tuple[str, ...]:
        """The claim ids of a figure or table, checked: its chapter is the producer's, its claims are catalogued."""
        if chapter not in self.chapters:
            raise KeyError(f"{self.producer}: {kind} chapter '{chapter}' not in {self.chapters}")
        claims = tuple(claims)
        unknown = [cid for cid in claims if cid not in self._catalog]
        if unknown:
            raise KeyError(f"{self.producer}: {kind} '{name}' names unknown claim id(s) {', '.join(unknown)}")
        return claims

    def figure(self, chapter: str, name: str, fig, caption: str, claims: Iterable[str] = ()) -> Path:
        """Save a matplotlib Figure as ``figures/<name>.png`` and list it in the report.

        ``claims``: ids of the claims the figure supports; the report places it right after
        their table rows (see :func:`nanopos.reproduce.report.place_figures`).

        Parameters
        ----------
        chapter : str
            One of the producer's chapters.
        name : str
            File stem of the PNG.
        fig : matplotlib.figure.Figure
            The figure (saved at 100 dpi).
        caption : str
            Caption shown in the report.
        claims : iterable of str
            Ids of the claims the figure supports.

        Returns
        -------
        Path
            ``out_dir / "figures" / f"{name}.png"`` (not written when ``chapter`` is not being
            reproduced).

        Raises
        ------
        KeyError
            If the chapter is not the producer's or a claim id is unknown.
        """
        claims = self._check_place("figure", name, chapter, claims)
        path = self.figures_dir / f"{name}.png"
        if not self.wants(chapter):
            return path
        self.figures_dir.mkdir(parents=True, exist_ok=True)
        save_figure_atomic(fig, path, dpi=100, bbox_inches="tight")
        self.figures.append(Figure(chapter, name, f"figures/{name}.png", caption, claims))
        return path


    def table(self, chapter: str, name: str, caption: str, columns: Iterable[str], rows: Iterable[Iterable],
              claims: Iterable[str] = ()) -> None:
        """List a table in the report (and in results.json under ``tables``); see :class:`Table`.

        Parameters
        ----------
        chapter : str
            One of the producer's chapters.
        name : str
            Name of the table.
        caption : str
            Caption shown in the report.
        columns : iterable of str
            Header cells.
        rows : iterable of iterable
            Cells of each row, as many as ``columns``.
        claims : iterable of str
            Ids of the claims the table supports.

        Raises
        ------
        KeyError
            If the chapter is not the producer's or a claim id is unknown.
        ValueError
            If a row has a different number of cells than ``columns``.
        """
        claims, columns = self._check_place("table", name, chapter, claims), tuple(str(c) for c in columns)
        rows = [tuple(r) for r in rows]
        bad = [i for i, r in enumerate(rows) if len(r) != len(columns)]
        if bad:
            raise ValueError(f"{self.producer}: table '{name}' row {bad[0]} has {len(rows[bad[0]])} cells, "
                             f"expected {len(columns)}")
        if self.wants(chapter):
            self.tables.append(Table(chapter, name, caption, columns, rows, claims))


@dataclass
class ProducerInfo:
    """A discovered producer module.

    Attributes
    ----------
    name : str
        Module name in :mod:`nanopos.reproduce.producers`.
    chapters : tuple of str
        The chapters it declares (``CHAPTERS``).
    produce : callable
        Its ``produce(ctx)`` function, called with a :class:`ProducerContext`.
    title : str
        First line of the module docstring.
    """

    name: str
    chapters: tuple[str, ...]
    produce: Callable[[ProducerContext], None]
    title: str


def producers() -> list[ProducerInfo]:
    """Discover producer modules in :mod:`nanopos.reproduce.producers` (sorted by ORDER, name)."""
    import nanopos.reproduce.producers as pkg

    found = []
    for mod in pkgutil.iter_modules(pkg.__path__):
        if mod.name.startswith("_"):
            continue
        m = importlib.import_module(f"{pkg.__name__}.{mod.name}")
        if not hasattr(m, "produce") or not hasattr(m, "CHAPTERS"):
            continue
        found.append((getattr(m, "ORDER", 50), ProducerInfo(mod.name, tuple(m.CHAPTERS), m.produce,
                                                            (m.__doc__ or mod.name).strip().splitlines()[0])))
    found.sort(key=lambda t: (t[0], t[1].name))
    return [p for _, p in found]


@dataclass
class ReproductionResult:
    """The outcome of :func:`run_reproduction`.

    Attributes
    ----------
    claims : list of Claim
        The claims of the selected chapters, evaluated.
    figures : list of Figure
        The figures the producers saved.
    errors : dict of str to str
        Error message and traceback of each failed producer, by name.
    timings_s : dict of str to float
        Run time of each producer in s, by name.
    out_dir : Path or None
        Report directory.
    extra : dict of str to dict
        Numbers the producers report beside the claims (``ctx.extra``), by producer name.
    tables : list of Table
        The tables the producers listed.
    """

    claims: list[Claim]
    figures: list[Figure]
    errors: dict[str, str] = field(default_factory=dict)
    timings_s: dict[str, float] = field(default_factory=dict)
    out_dir: Path | None = None
    #: numbers the producers report beside the claims (``ctx.extra``), by producer name
    extra: dict[str, dict] = field(default_factory=dict)
    tables: list[Table] = field(default_factory=list)

    def by_status(self) -> dict[str, int]:
        counts = {s: 0 for s in STATUSES}
        for c in self.claims:
            counts[c.status] += 1
        return counts


def parse_chapters(only: str | Iterable[str] | None) -> set[str] | None:
    """Validate a chapter selection such as ``"ch3,ch5"``."""
    if only is None:
        return None
    items = [s.strip() for s in (only.split(",") if isinstance(only, str) else only) if s.strip()]
    bad = [s for s in items if s not in CHAPTER_ORDER]
    if bad or not items:
        raise NanoposError(
            f"unknown chapter(s) {', '.join(bad) or '(empty)'}; choose from {', '.join(CHAPTER_ORDER)}")
    return set(items)


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (see :mod:`nanopos.fileio`).

    Parameters
    ----------
    path : Path
        Target file.
    text : str
        Its content.
    """
    write_text_atomic(path, text)


def run_reproduction(out_dir: str | Path = "nanopos-report", only: str | Iterable[str] | None = None,
                     on_progress: Callable[[str, int, int], None] | None = None,
                     write: bool = True, producer_names: Iterable[str] | None = None) -> ReproductionResult:
    """Compute the registered claims (optionally of some chapters only) and write the report.

    Writes ``out_dir/results.json`` (``{"claims": [...]}``), ``out_dir/report.html`` and
    ``out_dir/figures/``.  ``producer_names`` restricts the run to some producers (by module
    name); claims of the others stay ``not-implemented``.  A producer that fails is recorded in ``errors`` and its claims
    stay ``not-implemented``; the other producers still run.

    Parameters
    ----------
    out_dir : str or Path
        Report directory (default ``"nanopos-report"``).
    only : str or iterable of str, optional
        Chapters to reproduce, e.g. ``"ch3,ch5"`` (None: all); see :func:`parse_chapters`.
    on_progress : callable, optional
        ``on_progress(title, k, n)`` is called before producer k of n runs and before the
        report is written.
    write : bool
        Write results.json and report.html (default True).
    producer_names : iterable of str, optional
        Run only these producers (module names).

    Returns
    -------
    ReproductionResult
        Claims, figures, tables, errors and timings.

    Raises
    ------
    NanoposError
        If a chapter or producer name is unknown.
    """
    chapters = parse_chapters(only)
    out = Path(out_dir)
    catalog = load_catalog()
    claims = {cid: Claim.from_spec(s) for cid, s in catalog.items()
              if chapters is None or s.chapter in chapters}
    selected = [p for p in producers() if chapters is None or set(p.chapters) & chapters]
    if producer_names is not None:
        names = set(producer_names)
        unknown = names - {p.name for p in producers()}
        if unknown:
            raise NanoposError(f"unknown producer(s): {', '.join(sorted(unknown))}")
        selected = [p for p in selected if p.name in names]
    result = ReproductionResult([], [], out_dir=out)
    for k, prod in enumerate(selected):
        if on_progress:
            on_progress(prod.title, k, len(selected))
        ctx = ProducerContext(claims, out, prod.name, prod.chapters, catalog, chapters)
        t0 = time.perf_counter()
        try:
            prod.produce(ctx)
        except Exception as exc:  # recorded, shown in the report and by the CLI
            result.errors[prod.name] = f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=6)}"
        result.timings_s[prod.name] = time.perf_counter() - t0
        result.figures += ctx.figures
        result.tables += ctx.tables
        if ctx.extra:
            result.extra[prod.name] = ctx.extra
    if on_progress:
        on_progress("writing report", len(selected), len(selected))
    for c in claims.values():
        if c.computed is None and not c.note:
            c.note = "not implemented yet"
    result.claims = list(claims.values())
    if write:
        write_results(result)
    return result


def write_results(result: ReproductionResult) -> None:
    from nanopos.reproduce.report import render_html

    out = result.out_dir
    assert out is not None
    payload = {"claims": [c.to_json() for c in result.claims], "extra": json_safe(result.extra),
               "tables": json_safe([asdict(t) for t in result.tables])}
    write_atomic(out / "results.json", json.dumps(payload, indent=2, default=str))
    write_atomic(out / "report.html", render_html(result))
