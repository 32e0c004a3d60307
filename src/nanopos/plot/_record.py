"""A digital-twin record: reference, position, error and the actuator signals with their limits."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

__all__ = ["record"]

# (record field, axis label, scale, limit keys in SimRecord.limits as (key, label, symmetric))
_SIGNALS = (
    ("u", "command [V]", 1.0, (("dac_range_v", "DAC range", True),)),
    ("current", "current [A]", 1.0, (("current_limit_a", "current limit", True),)),
    ("voltage", "drive voltage [V]", 1.0, (("voltage_limit_v", "supply", True),)),
    ("power", "coil power [W]", 1.0, (("power_rating_w", "continuous rating", False),
                                      ("peak_power_rating_w", "peak rating", False))),
)


def _cols(x) -> np.ndarray:
    x = np.asarray(x, float)
    return x[:, None] if x.ndim == 1 else x


def record(sim_record, limits: bool = True, *, actuator: bool = True, title: str | None = None) -> Figure:
    """Reference, measured position, error and the actuator signals of one twin run.

    Parameters
    ----------
    sim_record : SimRecord or ExperimentResult
        A :class:`~nanopos.sim.twin.SimRecord`, or an
        :class:`~nanopos.sim.experiments.ExperimentResult` (its record; an open-loop chirp
        has no position reference, so none is drawn).
    limits : bool
        Draw the limits of the record's limit report as horizontal lines: ± the DAC range [V]
        on the command, ± the current limit [A], ± the supply [V] on the drive voltage and
        the continuous and peak power ratings [W] (those the system rates; gid ``limit:KEY``).
    actuator : bool
        Add the command, current, voltage and power panels (False: position and error only).
    title : str, optional
        Figure title (default: the experiment's name).

    Returns
    -------
    matplotlib.figure.Figure
        One column of axes sharing time [s]: position [um] (reference dashed), r - y [um],
        then command [V], current [A], drive voltage [V] and coil power [W]. Two-axis records
        draw X and Y.
    """
    rec = getattr(sim_record, "record", sim_record)
    name = getattr(sim_record, "name", None)
    y, r, e = _cols(rec.y), _cols(rec.r), _cols(rec.error)
    labels = ["X", "Y"] if y.shape[1] == 2 else [""]
    rows = 2 + (len(_SIGNALS) if actuator else 0)
    fig = Figure(figsize=(7.5, 2.0 + 1.6 * rows))
    axes = fig.subplots(rows, 1, sharex=True)
    a1, a2 = axes[0], axes[1]
    open_loop = name == "chirp" or not np.any(r)
    for j, lab in enumerate(labels):
        if not open_loop:
            a1.plot(rec.t, r[:, j] * 1e6, lw=0.9, ls="--", color="k", label=f"reference {lab}".strip())
        a1.plot(rec.t, y[:, j] * 1e6, lw=0.6, label=f"measured {lab}".strip())
        a2.plot(rec.t, e[:, j] * 1e6, lw=0.6, label=f"error {lab}".strip())
    a1.set_ylabel("position [um]")
    a2.set_ylabel("r - y [um]")
    a1.legend(fontsize=7)
    if len(labels) > 1:
        a2.legend(fontsize=7)
    lim = dict(getattr(rec, "limits", None) or {})
    for ax, (field, ylabel, scale, keys) in zip(axes[2:], _SIGNALS if actuator else ()):
        x = _cols(getattr(rec, field))
        for j, lab in enumerate(labels):
            ax.plot(rec.t, x[:, j] * scale, lw=0.6, label=lab or None)
        if limits:
            for k, (key, what, symmetric) in enumerate(keys):
                v = lim.get(key)
                if v is None or not np.isfinite(v):
                    continue
                style = dict(color="C3", lw=0.9, ls="--" if k == 0 else ":")
                unit = ylabel[ylabel.index("[") + 1:-1]
                ax.axhline(v * scale, gid=f"limit:{key}", label=f"{what} {'±' if symmetric else ''}{v:g} {unit}",
                           **style)
                if symmetric:
                    ax.axhline(-v * scale, gid=f"limit:{key}", **style)
        ax.set_ylabel(ylabel)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="upper right")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    if title is None:
        title = name or ""
    if title:
        a1.set_title(title)
    fig.tight_layout()
    return fig
