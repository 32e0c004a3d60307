"""C99 code generation for a discrete realisation (see docs/export.md).

The generated pair ``NAME.h`` / ``NAME.c``:

* no allocation, no libm, no globals that change: the state lives in ``NAME_state``, a struct
  the caller owns (reentrant: one struct per loop / axis);
* ``NAME_init`` / ``NAME_reset`` (zero state, ILC index 0), ``NAME_step`` (one sample: error in
  input units -> command in output units), ``NAME_step_block`` (n samples, for tests/timing);
* input scaling ``NAME_IN_SCALE`` [m per input unit, e.g. per encoder count] and output scaling
  ``NAME_OUT_SCALE`` [output units per V, e.g. DAC codes per volt], macros of the header, as
  are the saturation limits ``NAME_SAT_LO`` / ``NAME_SAT_HI`` [V] when there are any;
* optional saturation of the command [V] with clamping anti-windup (conditional integration:
  while the command is clipped and the error pushes it further out, the controller states
  are held);
* optional ILC table (input units) with a periodic playback index: ``NAME_ilc_next``.
Coefficients are written as C99 hexadecimal floating constants: exact, no decimal rounding.
"""

from __future__ import annotations

import math
import re

import numpy as np

import nanopos
from nanopos.errors import NanoposError
from nanopos.export.realise import Realisation

NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,62}$")


def literal(v: float, precision: str) -> str:
    """An exact C99 hexadecimal floating constant of ``v`` rounded to ``precision``.

    Parameters
    ----------
    v : float
        The value.
    precision : str
        ``"single"`` rounds to float32 and appends the ``f`` suffix; any other value keeps
        float64.

    Returns
    -------
    str
        The constant, e.g. ``0x1.8000000000000p+0``.

    Raises
    ------
    NanoposError
        If the (rounded) value is not finite.
    """
    if precision == "single":
        x = float(np.float32(v))
        if not math.isfinite(x):
            raise NanoposError(f"coefficient {v!r} overflows single precision")
        return x.hex() + "f"
    x = float(v)
    if not math.isfinite(x):
        raise NanoposError(f"coefficient {v!r} is not finite")
    return x.hex()


def _array(vals, precision: str, per_line: int = 3) -> str:
    items = [f"{literal(v, precision)} /* {float(v):.17g} */" for v in vals]
    lines = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
    return "    " + ",\n    ".join(lines) if items else ""


def _header(name: str, real: Realisation, precision: str, opts: dict, n_ilc: int) -> str:
    ctype = "double" if precision == "double" else "float"
    N = name.upper()
    nstates = max(real.n_states, 1)
    sat = opts["saturation"]
    return f"""{_banner(name, real, precision, opts)}
#ifndef {N}_H
#define {N}_H

#define {N}_FS_HZ {real.fs_hz!r}
#define {N}_N_STATES {real.n_states}
#define {N}_ILC_LEN {n_ilc}u
#define {N}_SATURATES {1 if sat is not None else 0}
{_scale_defines(N, precision, opts)}
typedef {ctype} {name}_real;

/* Controller state: owned by the caller, one per loop; initialise with {name}_init. */
typedef struct {{
    {name}_real x[{nstates}];   /* realisation states */
    unsigned long ilc_index;     /* next ILC table sample (periodic) */
    unsigned long n_saturated;   /* samples whose command was clipped */
}} {name}_state;

void {name}_init({name}_state *st);
void {name}_reset({name}_state *st);
/* One sample: error e_in (input units) -> command (output units): e = e_in * {N}_IN_SCALE [m],
 * u [V] = the controller on e (clipped to [{N}_SAT_LO, {N}_SAT_HI] when {N}_SATURATES),
 * returned as u * {N}_OUT_SCALE. */
{name}_real {name}_step({name}_state *st, {name}_real e);
/* n samples in a row: u[k] = {name}_step(st, e[k]). */
void {name}_step_block({name}_state *st, const {name}_real *e, {name}_real *u, unsigned long n);
/* Next sample of the ILC input table (input units; 0 without a table); the index wraps. */
{name}_real {name}_ilc_next({name}_state *st);

#endif /* {N}_H */
"""


def _scale_defines(N: str, precision: str, opts: dict) -> str:
    """The scaling (and saturation) constants of the header, exact literals of ``precision``."""
    sat = opts["saturation"]
    rows = [(f"{N}_IN_SCALE", opts["in_scale"], "m per input unit (encoder scaling): e [m] = e_in * IN_SCALE"),
            (f"{N}_OUT_SCALE", opts["out_scale"], "output units per V (DAC scaling): output = u [V] * OUT_SCALE")]
    if sat is not None:
        rows += [(f"{N}_SAT_LO", sat[0], "lower command limit [V], before OUT_SCALE"),
                 (f"{N}_SAT_HI", sat[1], "upper command limit [V], before OUT_SCALE")]

    def lit(v):                  # a negative constant in parentheses, safe in any expression
        x = literal(v, precision)
        return f"({x})" if x.startswith("-") else x

    return "".join(f"#define {m} {lit(v)} /* {float(v)!r}: {what} */\n" for m, v, what in rows)


def _banner(name: str, real: Realisation, precision: str, opts: dict) -> str:
    sat = opts["saturation"]
    aw = "clamping (states held while clipped and the error pushes outwards)" if sat is not None and \
        opts["anti_windup"] == "clamp" else "none"
    return (f"/* {name}: generated by nanopos {nanopos.__version__} -- do not edit.\n"
            f" * Source model : {real.description}\n"
            f" * Sample rate  : {real.fs_hz:g} Hz (Ts = {1.0 / real.fs_hz:g} s), discretised by Tustin as in the twin\n"
            f" * Precision    : {precision}\n"
            f" * Form         : {_form_line(real)}\n"
            f" * Scaling      : input x {opts['in_scale']!r} m/unit, output x {opts['out_scale']!r} unit/V\n"
            f" * Saturation   : {'none' if sat is None else f'[{sat[0]!r}, {sat[1]!r}] V'}; anti-windup: {aw}\n"
            f" */")


def _form_line(real: Realisation) -> str:
    if real.form == "sos":
        return f"sos ({real.sos.shape[0]} sections, direct form II transposed, input gain)"
    return f"ss ({real.n_states} states, the twin's realisation)"


def _sos_body(name: str, real: Realisation, p: str) -> tuple[str, str, str]:
    n = real.sos.shape[0]
    coefs = real.sos[:, [0, 1, 2, 4, 5]].ravel()
    consts = (f"static const {name}_real {name.upper()}_GAIN = {literal(real.gain, p)}; /* {real.gain:.17g} */\n"
              f"static const {name}_real {name}_sos[{max(5 * n, 1)}] = {{ /* b0 b1 b2 a1 a2 per section */\n"
              f"{_array(coefs, p, 5) if n else '    0'}\n}};\n")
    out = (f"    {name}_real v[{n + 1}];\n    int s;\n    v[0] = {name.upper()}_GAIN * e;\n"
           f"    for (s = 0; s < {n}; ++s) {{\n"
           f"        v[s + 1] = {name}_sos[5 * s] * v[s] + st->x[2 * s];\n    }}\n"
           f"    u = v[{n}];\n")
    upd = (f"        for (s = 0; s < {n}; ++s) {{\n"
           f"            st->x[2 * s] = {name}_sos[5 * s + 1] * v[s] - {name}_sos[5 * s + 3] * v[s + 1] + st->x[2 * s + 1];\n"
           f"            st->x[2 * s + 1] = {name}_sos[5 * s + 2] * v[s] - {name}_sos[5 * s + 4] * v[s + 1];\n"
           f"        }}\n")
    return consts, out, upd


def _dot(terms: list[tuple[float, str]], p: str) -> str:
    parts = [f"{literal(c, p)} * {v}" for c, v in terms if c != 0.0]
    return " + ".join(parts) if parts else literal(0.0, p)


def _ss_body(name: str, real: Realisation, p: str) -> tuple[str, str, str]:
    n = real.n_states
    xs = [f"st->x[{j}]" for j in range(n)]
    yterms = [(real.C[0, j], xs[j]) for j in range(n)] + [(real.D[0, 0], "e")]
    out = f"    u = {_dot(yterms, p)};\n"
    upd = ""
    if n:
        upd = ("        {\n"
               + "".join(f"            {name}_real t{j} = "
                         f"{_dot([(real.A[j, i], xs[i]) for i in range(n)] + [(real.B[j, 0], 'e')], p)};\n"
                         for j in range(n))
               + "".join(f"            st->x[{j}] = t{j};\n" for j in range(n)) + "        }\n")
    return "", out, upd


def _source(name: str, real: Realisation, precision: str, opts: dict, ilc) -> str:
    p = precision
    N = name.upper()
    consts, out, upd = _sos_body(name, real, p) if real.form == "sos" else _ss_body(name, real, p)
    sat = opts["saturation"]
    sat_code = "    int hold = 0;\n"
    if sat is not None:
        aw = opts["anti_windup"] == "clamp"
        pos, neg = ("e > 0", "e < 0") if real.integrator_sign() > 0 else ("e < 0", "e > 0")
        sat_code += (f"    if (u > {N}_SAT_HI) {{\n        u = {N}_SAT_HI;\n        ++st->n_saturated;\n"
                     + (f"        hold = ({pos});\n" if aw else "") +
                     f"    }} else if (u < {N}_SAT_LO) {{\n        u = {N}_SAT_LO;\n"
                     f"        ++st->n_saturated;\n" + (f"        hold = ({neg});\n" if aw else "") + "    }\n")
    ilc_tab = (f"static const {name}_real {name}_ilc[{len(ilc)}] = {{\n{_array(ilc, p, 3)}\n}};\n"
               if ilc is not None else "")
    ilc_fn = (f"    {name}_real v = {name}_ilc[st->ilc_index];\n"
              f"    st->ilc_index = (st->ilc_index + 1u >= {N}_ILC_LEN) ? 0u : st->ilc_index + 1u;\n    return v;\n"
              if ilc is not None else f"    (void)st;\n    return {literal(0.0, p)};\n")
    return f"""{_banner(name, real, precision, opts)}
#include "{name}.h"

{consts}{ilc_tab}
void {name}_reset({name}_state *st)
{{
    int j;
    for (j = 0; j < {max(real.n_states, 1)}; ++j) {{
        st->x[j] = {literal(0.0, p)};
    }}
    st->ilc_index = 0u;
    st->n_saturated = 0u;
}}

void {name}_init({name}_state *st)
{{
    {name}_reset(st);
}}

{name}_real {name}_step({name}_state *st, {name}_real e_in)
{{
    const {name}_real e = e_in * {N}_IN_SCALE;
    {name}_real u;
{out}{sat_code}    if (!hold) {{
{upd}    }}
    return u * {N}_OUT_SCALE;
}}

void {name}_step_block({name}_state *st, const {name}_real *e, {name}_real *u, unsigned long n)
{{
    unsigned long k;
    for (k = 0; k < n; ++k) {{
        u[k] = {name}_step(st, e[k]);
    }}
}}

{name}_real {name}_ilc_next({name}_state *st)
{{
{ilc_fn}}}
"""
