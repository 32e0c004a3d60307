"""A linear stand-in rig: the discrete closed loop of P, C (and F) at the loop rate.

:class:`LinearLoopRig` implements the rig protocol used by
:class:`~nanopos.control.ilc.runner.IlcRun`::

    measured = rig.run_iteration(reference, ilc_input)      # arrays [m], length N

for the serial ILC architecture of Fig. 3.10: the loop command is F(z)·y_d + u (the ILC
input bypasses F, so the learning sees T(z) = PC/(1+PC), the T of Eq. 3.10).  The sensor
adds white noise (RMS ``noise_rms`` [m], e.g. the 4 nm encoder jitter of §3.2) and,
optionally, quantisation; the measured output is T·r_loop + S·n.  Consecutive calls
continue from the previous state (continuous periodic operation, like the rig), so the
first iterations contain the start-up transient; :meth:`reset` returns to rest and restarts
the noise, :meth:`rest` returns to rest with the noise going on (the ``reset`` trial mode).

All filtering is done by ``scipy.signal.sosfilt`` over the whole iteration with the
filter state carried between calls (no per-sample Python loop).

The models are built as series connections of the printed factors (``TransferFunctionSpec.as_ss``)
rather than by multiplying out the polynomials: the 14th-order XY loop has poles and
zeros clustered near z = 1, and the expanded transfer function is numerically wrong (its
discretised closed loop comes out unstable).
"""

from __future__ import annotations

import json

import control
import numpy as np
import scipy.signal as sps

from nanopos.control.ilc.filters import discrete_zpk
from nanopos.errors import NanoposError, require


def sampled(sys, fs: float, method: str) -> control.StateSpace:
    """Discretise ``sys`` at ``fs`` [Hz] (``"zoh"`` for plants, ``"tustin"`` for controllers).

    Parameters
    ----------
    sys : control.LTI
        Continuous-time system.
    fs : float
        Sample rate [Hz].
    method : str
        Discretisation method of ``control.sample_system`` (e.g. ``'zoh'``, ``'tustin'``).

    Returns
    -------
    control.StateSpace
        Discrete system with dt = 1/fs [s].
    """
    return control.sample_system(control.ss(sys), 1.0 / fs, method)


def closed_loop(P, C, fs: float = 10_000.0, controller_method: str = "tustin",
                loop_gain_factor: float = 1.0, delay_samples: int = 0) -> tuple[control.StateSpace, control.StateSpace]:
    """(T(z), S(z)) of the sampled loop: P by ZOH, C by ``controller_method``, loop gain × k.

    T = kPC/(1+kPC) from the loop command to the output, S = 1/(1+kPC) from sensor noise to
    the measured output; ``delay_samples`` of computation delay z^-d sit in the loop (the twin's
    ``delay``).  ``loop_gain_factor`` k = 1 is the thesis' printed models.

    Parameters
    ----------
    P : control.LTI
        Continuous-time plant.
    C : control.LTI
        Continuous-time controller.
    fs : float, optional
        Sample rate [Hz].
    controller_method : str, optional
        Discretisation method of the controller.
    loop_gain_factor : float, optional
        Loop gain factor k [-], > 0.
    delay_samples : int, optional
        Computation delay d [samples], 0 to 3.

    Returns
    -------
    T : control.StateSpace
        Discrete complementary sensitivity [-].
    S : control.StateSpace
        Discrete sensitivity [-].

    Raises
    ------
    NanoposError
        If ``loop_gain_factor`` <= 0, ``delay_samples`` is not 0..3, or the sampled closed
        loop is unstable.
    """
    require(loop_gain_factor > 0, f"loop gain factor must be positive, got {loop_gain_factor}")
    Pd = sampled(P, fs, "zoh")
    Cd = sampled(C, fs, controller_method)
    Lz = loop_gain_factor * (Pd * Cd)
    require(delay_samples in (0, 1, 2, 3), f"computation delay must be 0..3 samples, got {delay_samples}")
    for _ in range(int(delay_samples)):          # one-sample computation delay z^-1 per sample
        Lz = Lz * control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], 1.0 / fs)
    T = control.feedback(Lz, 1)
    S = control.feedback(control.ss([], [], [], [[1.0]], 1.0 / fs), Lz)
    for name, sys in (("T", T), ("S", S)):
        if np.max(np.abs(control.poles(sys))) >= 1.0:
            raise NanoposError(f"the sampled closed loop is unstable ({name} has a pole outside the unit circle)")
    return T, S


def system_loop(system=None, axis: int | str = 0, loop_gain_factor: float = 1.0, fs: float | None = None,
                plant: str = "auto"):
    """(T, S, F) of one axis of any system: plant by ZOH, controller and pre-filter by Tustin.

    ``system``: a :class:`~nanopos.system.System`, a bundled name or a system file (default the
    single-axis stage); ``plant``: "auto" (identified where the system gives one, else the
    physics), "physics" or "identified"; ``fs`` defaults to the system's loop rate [Hz].
    F is None when the system has no feedforward.

    Parameters
    ----------
    system : nanopos.system.System or str or path-like, optional
        A system, a bundled name or a system file; default the single-axis stage.
    axis : int or str, optional
        Axis index or name.
    loop_gain_factor : float, optional
        Loop gain factor k [-] (1: the printed models).
    fs : float or None, optional
        Sample rate [Hz]; None: the system's loop rate.
    plant : str, optional
        ``'auto'``, ``'physics'`` or ``'identified'``.

    Returns
    -------
    T : control.StateSpace
        Discrete complementary sensitivity [-].
    S : control.StateSpace
        Discrete sensitivity [-].
    F : control.StateSpace or None
        Discrete command pre-filter [-], None without feedforward.

    Raises
    ------
    NanoposError
        If the system cannot be loaded or the sampled closed loop is unstable (see
        :func:`closed_loop`).
    """
    from nanopos.plant import compose
    from nanopos.system import load_system

    s = load_system("single-axis" if system is None else system)
    rate = s.rate_hz if fs is None else float(fs)
    P = compose.axis_plant(s, axis, plant)
    C = compose.controller(s, axis, form="ss")
    T, S = closed_loop(P, C, rate, "tustin", loop_gain_factor, int(s.loop["delay_samples"]))
    Fc = compose.feedforward(s, axis, form="ss")
    return T, S, (None if Fc is None else sampled(Fc, rate, "tustin"))


def single_axis_loop(fs: float = 10_000.0, loop_gain_factor: float = 1.0, system=None):
    """(T, S, F) of the single-axis system: Eq. (3.1)-(3.4) sampled at ``fs`` [Hz].

    Parameters
    ----------
    fs : float, optional
        Sample rate [Hz].
    loop_gain_factor : float, optional
        Loop gain factor k [-] (1: the printed models).
    system : nanopos.system.System or str or path-like, optional
        System to use instead of the bundled single-axis stage.

    Returns
    -------
    tuple
        (T, S, F) as returned by :func:`system_loop`.
    """
    return system_loop("single-axis" if system is None else system, 0, loop_gain_factor, fs)


def xy_axis_loop(fs: float = 10_000.0, loop_gain_factor: float = 1.0, system=None):
    """(T, S) of one XY axis: G_yy, C_yy of Eq. (5.2)-(5.3) sampled at ``fs`` [Hz].

    Parameters
    ----------
    fs : float, optional
        Sample rate [Hz].
    loop_gain_factor : float, optional
        Loop gain factor k [-] (1: the printed models).
    system : nanopos.system.System or str or path-like, optional
        System to use instead of the bundled XY stage (its first axis is used).

    Returns
    -------
    tuple of control.StateSpace
        (T, S), discrete complementary sensitivity and sensitivity [-].
    """
    return system_loop("xy" if system is None else system, 0, loop_gain_factor, fs)[:2]


def sampled_loop_gain(system=None, axis: int | str = 0, loop_gain_factor: float = 1.0, fs: float | None = None):
    """Sampled loop gain k P_zoh(z) C_tustin(z) of one axis (for robustness analyses).

    Parameters
    ----------
    system : nanopos.system.System or str or path-like, optional
        A system, a bundled name or a system file; default the single-axis stage.
    axis : int or str, optional
        Axis index or name.
    loop_gain_factor : float, optional
        Loop gain factor k [-] (1: the printed models).
    fs : float or None, optional
        Sample rate [Hz]; None: the system's loop rate.

    Returns
    -------
    control.StateSpace
        Discrete loop gain [-], including the system's computation delay.
    """
    from nanopos.plant import compose
    from nanopos.system import load_system

    s = load_system("single-axis" if system is None else system)
    rate = s.rate_hz if fs is None else float(fs)
    L = loop_gain_factor * (sampled(compose.axis_plant(s, axis), rate, "zoh")
                            * sampled(compose.controller(s, axis, form="ss"), rate, "tustin"))
    for _ in range(int(s.loop["delay_samples"])):
        L = L * control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], 1.0 / rate)
    return L


def to_sos(sys) -> np.ndarray:
    """Second-order sections of a discrete SISO system (via its accurate zeros and poles).

    ``zpk2sos`` realises k·Π(1 - z_i z^-1)/Π(1 - p_i z^-1); the relative degree d of
    k·Π(z - z_i)/Π(z - p_i) is restored with pure-delay sections (b = [0, 1, 0] or [0, 0, 1]).

    Parameters
    ----------
    sys : control.LTI
        Discrete-time SISO system.

    Returns
    -------
    numpy.ndarray
        Second-order sections, shape (n_sections, 6).

    Raises
    ------
    NanoposError
        If ``sys`` is not a discrete SISO system or is improper.
    """
    z, p, k, _ = discrete_zpk(sys)
    require(len(z) <= len(p), "system must be proper to be simulated")
    sos = sps.zpk2sos(z, p, k)
    d = len(p) - len(z)
    delays = [[0.0, 0.0, 1.0, 1.0, 0.0, 0.0]] * (d // 2) + ([[0.0, 1.0, 0.0, 1.0, 0.0, 0.0]] if d % 2 else [])
    return np.vstack([sos] + [np.asarray(delays)]) if delays else sos


class _SosChannel:
    """A SISO discrete filter with carried state (sosfilt over whole blocks)."""

    def __init__(self, sys):
        self.sos = to_sos(sys) if sys is not None else None
        self.reset()

    def reset(self):
        self.zi = None if self.sos is None else np.zeros((self.sos.shape[0], 2))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.sos is None:
            return np.asarray(x, float).copy()
        y, self.zi = sps.sosfilt(self.sos, x, zi=self.zi)
        return y


class LinearLoopRig:
    """Discrete closed loop of P, C, F with sensor noise; a rig for :class:`IlcRun`.

    Parameters
    ----------
    T : control.LTI
        Discrete closed loop from the loop command to the output (see :func:`single_axis_loop`).
    S : control.LTI or None, optional
        Discrete sensitivity from sensor noise to the measured output (used when
        ``noise_rms`` > 0); None: no noise.
    F : control.LTI or None, optional
        Command pre-filter; None for none.
    noise_rms : float, optional
        White sensor noise RMS [m], >= 0.
    quantization : float, optional
        Sensor step [m], >= 0 (0 for none).
    seed : int, optional
        Seed of the noise generator.
    fs : float, optional
        Sample rate [Hz].
    stroke : float or None, optional
        Stroke [m]: :meth:`run_iteration` raises when |y| exceeds it; None for no limit.

    Raises
    ------
    NanoposError
        If ``noise_rms`` or ``quantization`` is negative, or ``stroke`` is not positive.
    """

    def __init__(self, T, S=None, F=None, noise_rms: float = 0.0, quantization: float = 0.0,
                 seed: int = 0, fs: float = 10_000.0, stroke: float | None = None):
        require(noise_rms >= 0 and quantization >= 0, "noise RMS and quantization must be >= 0 m")
        require(stroke is None or stroke > 0, f"stroke must be positive [m] or None, got {stroke}")
        self.stroke = stroke
        self.fs = float(fs)
        self.T = T
        self._t = _SosChannel(T)
        self._s = _SosChannel(S) if (S is not None and noise_rms > 0) else None
        self._f = _SosChannel(F) if F is not None else None
        self.noise_rms = float(noise_rms)
        self.quantization = float(quantization)
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)

    @classmethod
    def single_axis(cls, noise_rms: float = 4e-9, quantization: float = 0.0, seed: int = 0,
                    loop_gain_factor: float = 1.0, fs: float = 10_000.0, stroke: float | None = None) -> "LinearLoopRig":
        """The single-axis loop of Chapter III (P, C, F of Eqs. 3.1-3.4) at ``fs``.

        Parameters
        ----------
        noise_rms : float, optional
            White sensor noise RMS [m].
        quantization : float, optional
            Sensor step [m].
        seed : int, optional
            Noise seed.
        loop_gain_factor : float, optional
            Loop gain factor k [-].
        fs : float, optional
            Sample rate [Hz].
        stroke : float or None, optional
            Stroke [m]; None for no limit.

        Returns
        -------
        LinearLoopRig
            The rig.
        """
        T, S, F = single_axis_loop(fs, loop_gain_factor)
        return cls(T, S, F, noise_rms, quantization, seed, fs, stroke)

    @classmethod
    def xy_axis(cls, noise_rms: float = 4e-9, seed: int = 0, loop_gain_factor: float = 1.0,
                fs: float = 10_000.0, stroke: float | None = None) -> "LinearLoopRig":
        """One axis of the XY stage (G_yy, C_yy of Eqs. 5.2-5.3), no pre-filter.

        Parameters
        ----------
        noise_rms : float, optional
            White sensor noise RMS [m].
        seed : int, optional
            Noise seed.
        loop_gain_factor : float, optional
            Loop gain factor k [-].
        fs : float, optional
            Sample rate [Hz].
        stroke : float or None, optional
            Stroke [m]; None for no limit.

        Returns
        -------
        LinearLoopRig
            The rig.
        """
        T, S = xy_axis_loop(fs, loop_gain_factor)
        return cls(T, S, None, noise_rms, 0.0, seed, fs, stroke)

    def reset(self) -> None:
        """Return to rest and restart the noise sequence."""
        for ch in (self._t, self._s, self._f):
            if ch is not None:
                ch.reset()
        self._rng = np.random.default_rng(self.seed)

    def rest(self) -> None:
        """Bring the loop to rest (zero filter states) between trials; the noise sequence goes on.

        Used by the ``reset`` trial mode of :class:`~nanopos.control.ilc.runner.IlcRun`.
        """
        for ch in (self._t, self._s, self._f):
            if ch is not None:
                ch.reset()

    def settling_time(self, fraction: float = 0.01) -> float:
        """Time [s] for the slowest closed-loop pole of T to decay to ``fraction`` (1 %: 4.6 time constants).

        Parameters
        ----------
        fraction : float, optional
            Decay fraction [-] in (0, 1).

        Returns
        -------
        float
            Settling time [s] (see :func:`~nanopos.control.ilc.analysis.settling_time`).
        """
        from nanopos.control.ilc.analysis import settling_time

        return settling_time(self.T, fraction)

    def run_iteration(self, reference, ilc_input) -> np.ndarray:
        """Run one iteration: measured output [m] for ``reference`` y_d and ILC input u [m].

        Parameters
        ----------
        reference : array_like
            Reference y_d [m], 1-D of length N.
        ilc_input : array_like
            ILC input u [m], same shape.

        Returns
        -------
        numpy.ndarray
            Measured output [m], length N.

        Raises
        ------
        NanoposError
            If the arrays are not 1-D of equal length or not finite, or the output exceeds
            ``stroke``.
        """
        r = np.asarray(reference, float)
        u = np.asarray(ilc_input, float)
        require(r.ndim == 1 and r.shape == u.shape, f"reference and ILC input must be 1-D of equal length, got {r.shape}, {u.shape}")
        require(bool(np.all(np.isfinite(r)) and np.all(np.isfinite(u))), "reference/ILC input must be finite")
        cmd = (self._f(r) if self._f is not None else r) + u
        y = self._t(cmd)
        if self._s is not None:
            y = y + self._s(self._rng.normal(0.0, self.noise_rms, r.size))
        if self.quantization > 0:
            y = np.round(y / self.quantization) * self.quantization
        if self.stroke is not None and not np.max(np.abs(y)) <= self.stroke:
            raise NanoposError(f"the stage would reach {np.max(np.abs(y)) * 1e3:.4g} mm, beyond its "
                               f"+-{self.stroke * 1e3:g} mm stroke (the linear rig stops here; lower the "
                               "learning gain or the amplitude)")
        return y

    # ------------------------------------------------------------------ resume support
    def get_state(self) -> str:
        """Everything needed to continue identically (filter states, noise generator), as JSON.

        Returns
        -------
        str
            JSON state for :meth:`set_state`.
        """
        st = {"rng": self._rng.bit_generator.state,
              "zi": [None if ch is None or ch.zi is None else ch.zi.tolist() for ch in (self._t, self._s, self._f)]}
        return json.dumps(st)

    def set_state(self, state: str) -> None:
        """Restore a state from :meth:`get_state`.

        Parameters
        ----------
        state : str
            JSON state from :meth:`get_state`.
        """
        st = json.loads(state)
        self._rng = np.random.default_rng()
        self._rng.bit_generator.state = st["rng"]
        for ch, zi in zip((self._t, self._s, self._f), st["zi"]):
            if ch is not None and zi is not None:
                ch.zi = np.asarray(zi, float)


class MultiAxisRig:
    """Independent per-axis rigs driven with (N, k) arrays (the XY stage until the XY twin exists).

    Parameters
    ----------
    rigs : sequence of LinearLoopRig
        One rig per axis, at least one; the first one's ``fs`` is used.

    Raises
    ------
    NanoposError
        If ``rigs`` is empty.
    """

    def __init__(self, rigs):
        require(len(rigs) >= 1, "need at least one axis rig")
        self.rigs = list(rigs)
        self.fs = self.rigs[0].fs

    def reset(self) -> None:
        """Return every axis to rest and restart the noise sequences; see :meth:`LinearLoopRig.reset`."""
        for r in self.rigs:
            r.reset()

    def rest(self) -> None:
        """Bring every axis to rest (noise sequences go on); see :meth:`LinearLoopRig.rest`."""
        for r in self.rigs:
            r.rest()

    def settling_time(self, fraction: float = 0.01) -> float:
        """The slowest axis' settling time [s] (see :meth:`LinearLoopRig.settling_time`).

        Parameters
        ----------
        fraction : float, optional
            Decay fraction [-] in (0, 1).

        Returns
        -------
        float
            Largest settling time of the axes [s].
        """
        return max(r.settling_time(fraction) for r in self.rigs)

    def run_iteration(self, reference, ilc_input) -> np.ndarray:
        """Run one iteration on every axis.

        Parameters
        ----------
        reference : array_like
            Reference y_d (N, k) [m].
        ilc_input : array_like
            ILC input u (N, k) [m].

        Returns
        -------
        numpy.ndarray
            Measured output (N, k) [m].

        Raises
        ------
        NanoposError
            If the arrays are not (N, k) with k the number of rigs, or an axis rig raises.
        """
        r = np.asarray(reference, float)
        u = np.asarray(ilc_input, float)
        require(r.ndim == 2 and r.shape == u.shape and r.shape[1] == len(self.rigs),
                f"expected (N, {len(self.rigs)}) reference and ILC input, got {r.shape}, {u.shape}")
        return np.column_stack([rig.run_iteration(r[:, k], u[:, k]) for k, rig in enumerate(self.rigs)])

    def get_state(self) -> str:
        """The states of all axis rigs, as JSON.

        Returns
        -------
        str
            JSON list of the rigs' :meth:`LinearLoopRig.get_state`.
        """
        return json.dumps([r.get_state() for r in self.rigs])

    def set_state(self, state: str) -> None:
        """Restore a state from :meth:`get_state`.

        Parameters
        ----------
        state : str
            JSON state from :meth:`get_state`.
        """
        for r, s in zip(self.rigs, json.loads(state)):
            r.set_state(s)
