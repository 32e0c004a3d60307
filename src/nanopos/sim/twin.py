"""Digital twins of the single-axis (Ch. III) and XY (Ch. V) rigs.

``SingleAxisTwin`` : P(s) of Eq. (3.1) (``fidelity="linear"``) or the physical plant of
:mod:`nanopos.plant.physical` (``"full"``: K_t(x) non-uniformity, reluctance force,
driver distortion, bobbin option) under C(s) of Eq. (3.2) discretised (Tustin) at 10 kHz,
F(s) of Eq. (3.4) as command pre-filter, 16-bit DAC, amplifier noise (SNR 110 dB), encoder
quantization (5 nm) and jitter (4 nm RMS).

``XYTwin`` : G_yy(s) of Eq. (5.2) on both axes with cross-axis coupling, C_yy(s) of Eq.
(5.3) per axis, current-mode driver (1 A/V), encoder + capacitance probe sum (§4.1.2);
``fidelity="physics"``: the Chapter IV mechanism with the two voice coils, linearised at the
X-Y operating point of each call (:mod:`nanopos.plant.xy_physical`).

``StageTwin`` : any system description (:mod:`nanopos.system`), its plant composed by
:mod:`nanopos.plant.compose`.

Both keep their state between calls (continuous periodic operation as on the rig, what
the ILC runner needs); :meth:`reset` returns to rest, :meth:`get_state` / :meth:`set_state`
save and restore everything (as arrays) so that a resumed run continues bit-identically.
Deterministic for a given seed.
Actuator limits (DAC range, 25 V, 20 W) are checked after each call; by default a
violation raises :class:`~nanopos.errors.NanoposError` (``on_limit="raise"``), or is
reported in the record with a warning (``"warn"``).
"""

from __future__ import annotations

import math
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import control
import numba
import numpy as np
from scipy import signal

from nanopos import params
from nanopos.electronics.driver import ServoAmplifier
from nanopos.errors import ActuatorLimitError, NanoposError
from nanopos.system import System, load_system
from nanopos.plant import compose, physical
from nanopos.sim import disturbances as dist
from nanopos.sim.engine import (block_diag_ss, closed_loop_spectral_radius, current_drive_electrical,
                                discrete_controller, sample_checked,
                                loop_kernel, modal_form, row_ranges, zoh_matrices)

FIDELITIES = ("linear", "full")
ON_LIMIT = ("raise", "warn", "ignore")
# Longest run accepted in one call [samples]: 2e7 samples = 2000 s at 10 kHz, about 3 GB of
# working arrays (noise streams, states, record).  Longer experiments are refused with a
# message instead of exhausting memory; run them as several consecutive calls.
MAX_SAMPLES = 20_000_000


def check_samples(n: float, what: str, fs: float) -> int:
    """Return ``n`` as an int, refusing a run longer than :data:`MAX_SAMPLES` samples.

    Parameters
    ----------
    n : float
        Number of samples of the run (may be a float, e.g. a duration times a rate).
    what : str
        What needs the samples, for the message (e.g. ``"reference"``).
    fs : float
        Sample rate [Hz], for the message.

    Returns
    -------
    int
        ``n`` as an int.

    Raises
    ------
    NanoposError
        If ``n`` is not finite or exceeds :data:`MAX_SAMPLES`.
    """
    if not math.isfinite(n) or n > MAX_SAMPLES:
        raise NanoposError(f"{what} needs {n:.3g} samples at {fs:g} Hz; at most {MAX_SAMPLES:.0e} "
                           f"({MAX_SAMPLES / fs:g} s) fit in one run")
    return int(n)


@dataclass
class SimRecord:
    """Time series of one run (SI units; arrays are (N,) single-axis or (N, 2) XY).

    t [s], r: reference as given [m], r_loop: reference seen by the loop after F(s) and the
    ILC input [m], u: DAC output = amplifier command [V], y: measured position [m], y_true:
    true position [m], current [A], voltage: drive voltage [V], power: coil dissipation i^2 R
    [W]; limits: the actuator-limit report (DAC range, peak drive voltage vs 25 V, mean coil
    power per channel vs the 20 W continuous rating; Appendix B's own test ran at 20.5 W mean).

    ``record["y"]`` is ``record.y`` (dict-style access).

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Sample times [s] (the twin's clock: continues across calls; from 0 in a batch run).
    r : numpy.ndarray, shape (N,) or (N, 2)
        Reference as given [m] (zeros in an open-loop record).
    r_loop : numpy.ndarray, shape (N,) or (N, 2)
        Reference seen by the loop after F(s) and the ILC input [m] (zeros in open loop).
    u : numpy.ndarray, shape (N,) or (N, 2)
        DAC output = amplifier command [V].
    y : numpy.ndarray, shape (N,) or (N, 2)
        Measured position [m].
    y_true : numpy.ndarray, shape (N,) or (N, 2)
        True position [m].
    current : numpy.ndarray, shape (N,) or (N, 2)
        Coil current [A].
    voltage : numpy.ndarray, shape (N,) or (N, 2)
        Drive voltage [V].
    power : numpy.ndarray, shape (N,) or (N, 2)
        Coil dissipation i^2 R [W].
    fs : float
        Sample (loop) rate [Hz].
    limits : dict
        The actuator-limit report: peaks and ratings (``peak_voltage_v``, ``run_mean_power_w``,
        ``peak_current_a``, ``peak_position_m``, ...), saturation counts, ``exceeded`` (the
        limits violated) and ``warnings`` (advisory ratings exceeded).
    """

    t: np.ndarray
    r: np.ndarray
    r_loop: np.ndarray
    u: np.ndarray
    y: np.ndarray
    y_true: np.ndarray
    current: np.ndarray
    voltage: np.ndarray
    power: np.ndarray
    fs: float
    limits: dict = field(default_factory=dict)

    @property
    def error(self) -> np.ndarray:
        """Tracking error r - y (measured) [m]."""
        return self.r - self.y

    def __getitem__(self, key):  # dict-style access as in the interface sketch
        return getattr(self, key)


class _Twin:
    nch = 1

    def __init__(self, plant: physical.PlantModel, controller, amp: ServoAmplifier, fs: float,
                 prefilter, seed, noise: bool, delay: bool, n_sub: int, on_limit: str,
                 floor_rms: float, thermal_delta_t: float, nonlinear: bool, system: System,
                 expansion: float = 0.0):
        if on_limit not in ON_LIMIT:
            raise NanoposError(f"on_limit must be one of {', '.join(ON_LIMIT)}, got {on_limit!r}")
        if not (isinstance(n_sub, (int, np.integer)) and 1 <= n_sub <= 100):
            raise NanoposError(f"n_sub must be an integer in 1..100, got {n_sub!r}")
        if not (fs > 0 and math.isfinite(fs)):
            raise NanoposError(f"loop rate must be positive [Hz], got {fs!r}")
        if not (seed is None or (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0)):
            raise NanoposError(f"seed must be a non-negative integer or None, got {seed!r}")
        if not (math.isfinite(float(floor_rms)) and floor_rms >= 0):
            raise NanoposError(f"floor_vibration_rms must be >= 0 [m], got {floor_rms!r}")
        if not (math.isfinite(float(thermal_delta_t)) and abs(thermal_delta_t) < 1000):
            raise NanoposError(f"thermal_delta_t must be a finite temperature change [K] below 1000, got {thermal_delta_t!r}")
        self.system = system
        self.fs = float(fs)
        self.dt = 1.0 / self.fs
        self.plant = plant
        self.amp = amp
        self.seed = seed
        self.noise = bool(noise)
        self.delay = bool(delay)
        self.n_sub = int(n_sub)
        self.on_limit = on_limit
        self.floor_rms = float(floor_rms)
        self.thermal_delta_t = float(thermal_delta_t)
        self.nonlinear = bool(nonlinear)
        self.controller = controller
        self.prefilter = prefilter
        # discrete matrices
        Ap, Bp, Cp, _ = zoh_matrices(plant.sys, self.dt / self.n_sub)
        self._Ap, self._Bp, self._Cp, _ = modal_form(Ap, Bp, Cp)
        self._rlo, self._rhi = row_ranges(self._Ap)
        mimo = getattr(controller, "ninputs", 1) > 1 or getattr(controller, "noutputs", 1) > 1
        if mimo:  # one nch x nch controller (errors -> commands), e.g. a decoupled K = D diag(C)
            if (controller.ninputs, controller.noutputs) != (self.nch, self.nch):
                raise NanoposError(f"a MIMO controller must be {self.nch}x{self.nch} (errors -> commands), "
                                   f"got {controller.noutputs}x{controller.ninputs}")
            self._Ac, self._Bc, self._Cc, self._Dc = discrete_controller(controller, self.dt)
        else:
            ctrls = list(controller) if isinstance(controller, (list, tuple)) else [controller] * self.nch
            if len(ctrls) != self.nch:
                raise NanoposError(f"need one controller per axis ({self.nch}), got {len(ctrls)}")
            mats = [discrete_controller(c, self.dt) for c in ctrls]
            self._Ac, self._Bc, self._Cc, self._Dc = block_diag_ss(mats) if self.nch > 1 else mats[0]
        if prefilter is not None:
            Fd = sample_checked(prefilter, self.dt, "tustin", "feedforward pre-filter")
            self._F = (np.asarray(Fd.num[0][0], float), np.asarray(Fd.den[0][0], float))
        else:
            self._F = None
        el = system.electronics
        bits = int(el["dac_bits"])
        fsr = el["dac_range"]
        self.dac_step = 2 * fsr / 2 ** bits
        self.dac_limits = (-fsr, fsr - self.dac_step)
        self.encoder_step = el["sensor_quantization"]
        from nanopos.electronics.sensors import jitter_for_reading_noise

        self.jitter_rms = (jitter_for_reading_noise(el["sensor_noise_rms"], self.encoder_step)
                           if self.noise else 0.0)
        self.expansion = float(expansion)
        self._probe = (0.0, 1.0, 0.0, -1.0, 1.0)  # kappa, q2, noise rms, lo, hi
        self._init_disturbances(system)
        self.reset()

    def _init_disturbances(self, system: System) -> None:
        """Disturbance settings of ``system.disturbances`` (:mod:`nanopos.sim.disturbances`).

        The floor-vibration *shape* always comes from the system (its level is ``floor_rms``);
        with ``noise=False`` the 1/f, power-dependent and drift terms are off as well.
        """
        from dataclasses import replace

        dm = dist.DisturbanceModel.from_section(system.disturbances)
        if not self.noise:
            dm = replace(dm, flicker_corner=0.0, power_exponent=0.0, drift_rate=0.0)
        if self.floor_rms > 0:      # validate the spectrum once, with a one-line message
            dist.floor_vibration_psd(np.array([1.0]), self.floor_rms, self.fs, dm.floor_corner,
                                     dm.floor_highpass, dm.floor_order)
        self._dist = dm
        self._iresp: tuple | None = None

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Return to rest (zero states, zero time) and restart the random streams from the seed."""
        self._xc = np.zeros(self._Ac.shape[0])
        self._xp = np.zeros(self._Ap.shape[0])
        self._uprev = np.zeros(self.nch)
        self._k = 0
        self._rng = np.random.default_rng(self.seed)
        if self._F is not None:
            zi = signal.lfilter_zi(*self._F)
            self._Fzi = [zi * 0.0 for _ in range(self.nch)]

    def get_state(self) -> dict[str, np.ndarray]:
        """Everything needed to continue identically, as plain arrays (no pickle).

        Controller state ``xc``, plant state ``xp`` (modal coordinates), the delayed command
        ``u_prev``, the sample counter ``k``, the pre-filter states ``f_zi`` (channels x order,
        empty without F(s)) and the noise generator (PCG64: ``rng_words`` = state and increment
        as four 64-bit words, ``rng_extra`` = has_uint32, uinteger).  Restore with :meth:`set_state`.
        """
        st = self._rng.bit_generator.state
        if st.get("bit_generator") != "PCG64":  # pragma: no cover - default_rng is PCG64
            raise NanoposError(f"cannot save a {st.get('bit_generator')} noise generator (PCG64 expected)")
        mask = (1 << 64) - 1
        s, inc = int(st["state"]["state"]), int(st["state"]["inc"])
        words = np.array([s >> 64, s & mask, inc >> 64, inc & mask], dtype=np.uint64)
        f_zi = np.array(self._Fzi, float) if self._F is not None else np.zeros((0, 0))
        return {"xc": self._xc.copy(), "xp": self._xp.copy(), "u_prev": self._uprev.copy(),
                "k": np.array([self._k], dtype=np.int64), "f_zi": f_zi, "rng_words": words,
                "rng_extra": np.array([int(st["has_uint32"]), int(st["uinteger"])], dtype=np.uint64)}

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state` (of a twin built with the same settings)."""
        if not isinstance(state, dict):
            raise NanoposError(f"twin state must be the dict of arrays from get_state(), got {type(state).__name__}")
        keys = ("xc", "xp", "u_prev", "k", "f_zi", "rng_words", "rng_extra")
        missing = [k for k in keys if k not in state]
        if missing:
            raise NanoposError(f"twin state lacks {', '.join(missing)}")
        arr = {k: np.asarray(state[k]) for k in keys}
        f_shape = np.array(self._Fzi, float).shape if self._F is not None else (0, 0)
        for name, want in (("xc", self._xc.shape), ("xp", self._xp.shape), ("u_prev", self._uprev.shape),
                           ("k", (1,)), ("f_zi", f_shape), ("rng_words", (4,)), ("rng_extra", (2,))):
            if arr[name].shape != want:
                raise NanoposError(f"twin state '{name}' has shape {arr[name].shape}, this twin needs {want} "
                                   "(saved from a twin with other settings?)")
        w = [int(x) for x in arr["rng_words"].astype(np.uint64)]
        rng = np.random.default_rng()
        rng.bit_generator.state = {"bit_generator": "PCG64",
                                   "state": {"state": (w[0] << 64) | w[1], "inc": (w[2] << 64) | w[3]},
                                   "has_uint32": int(arr["rng_extra"][0]), "uinteger": int(arr["rng_extra"][1])}
        self._xc = np.array(arr["xc"], dtype=float)
        self._xp = np.array(arr["xp"], dtype=float)
        self._uprev = np.array(arr["u_prev"], dtype=float)
        self._k = int(arr["k"][0])
        self._rng = rng
        if self._F is not None:
            self._Fzi = [np.array(z, dtype=float) for z in arr["f_zi"]]

    @property
    def time(self) -> float:
        """Simulated time so far [s]."""
        return self._k * self.dt

    # ------------------------------------------------------------------ helpers
    def _as2d(self, a, name: str, n: int | None = None) -> np.ndarray:
        a = np.asarray(a, dtype=float)
        if self.nch == 1:
            if a.ndim != 1:
                raise NanoposError(f"{name} must be a 1-D array of samples [SI], got shape {a.shape}")
            a = a[:, None]
        elif a.ndim != 2 or a.shape[1] != 2:
            raise NanoposError(f"{name} must be an (N, 2) array (columns X, Y) [SI], got shape {a.shape}")
        if n is not None and a.shape[0] != n:
            raise NanoposError(f"{name} must have {n} samples like the reference, got {a.shape[0]}")
        if a.shape[0] == 0:
            raise NanoposError(f"{name} is empty; give at least one sample at {self.fs:g} Hz")
        check_samples(a.shape[0], name, self.fs)
        if not np.all(np.isfinite(a)):
            raise NanoposError(f"{name} contains NaN or infinite values")
        return np.ascontiguousarray(a)

    def _shape_out(self, a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a[:, 0]) if self.nch == 1 else a

    def _prefilter(self, r: np.ndarray, use_ff: bool) -> np.ndarray:
        if self._F is None or not use_ff:
            return r.copy()
        out = np.empty_like(r)
        for c in range(self.nch):
            out[:, c], self._Fzi[c] = signal.lfilter(self._F[0], self._F[1], r[:, c], zi=self._Fzi[c])
        return out

    def _noises(self, n: int, rf: np.ndarray | None = None, u_ol: np.ndarray | None = None, k0: int | None = None):
        """Noise streams of one run: amplifier (input-referred), encoder, probe, output disturbance.

        Drawn in a fixed order from the twin's generator: white amplifier noise, encoder jitter,
        probe noise, floor vibration, then the 1/f amplifier part.  The power-dependent amplifier
        level is set from the run's *expected* mean coil power (:meth:`_expected_power`: the
        current the open-loop plant needs to follow the loop reference ``rf``, plus the current
        of an open-loop command ``u_ol``), not from the run's own power (that would need the loop
        state).  The thermal drift uses ``rf`` as the position and the time of sample ``k0``
        (default: the twin's clock; run_batch: 0, each run starts from rest).
        """
        rng, dm, nch = self._rng, self._dist, self.nch
        z = np.zeros((n, nch))
        sig = self.amp.input_noise_rms
        n_amp = rng.standard_normal((n, nch)) * sig if self.noise else z
        n_s1 = dist.sensor_jitter(n, self.jitter_rms, rng, nch) if self.jitter_rms > 0 else z
        kappa, q2, s2, lo, hi = self._probe
        n_s2 = rng.standard_normal((n, nch)) * s2 if (kappa and s2 > 0) else z
        d = (dist.floor_vibration(n, self.fs, self.floor_rms, rng, corner=dm.floor_corner, highpass=dm.floor_highpass,
                                  order=dm.floor_order, channels=nch) if self.floor_rms > 0 else z)
        if self.noise and sig > 0 and dm.flicker_corner > 0:
            n_amp = n_amp + dist.flicker_noise(n, self.fs, sig, dm.flicker_corner, rng, nch)
        if self.noise and sig > 0 and dm.power_exponent != 0:
            p = self._expected_power(n, rf, u_ol)
            n_amp = n_amp * dist.amplifier_noise_power_factor(p, dm.power_exponent, dm.power_scale, dm.power_ref)
        if dm.drift_rate != 0 and self.expansion != 0 and rf is not None:
            t = ((self._k if k0 is None else k0) + np.arange(n)) * self.dt
            n_s1 = n_s1 + (1.0 - kappa) * dist.scale_expansion_drift(rf, t, self.expansion, self.thermal_delta_t,
                                                                     dm.drift_rate)
        return (np.ascontiguousarray(n_amp), np.ascontiguousarray(n_s1), np.ascontiguousarray(n_s2),
                np.ascontiguousarray(d))

    def _current_response(self):
        """|coil current per metre of position| and |per volt of command| of each channel vs f.

        From the plant's own outputs (position and current per amplifier command, channel c from
        input c), on a log grid up to fs/2; cached per plant.
        """
        sys_ = self.plant.sys
        if self._iresp is not None and self._iresp[0] is sys_:
            return self._iresp[1:]
        nch = self.nch
        f = np.concatenate([[0.0], np.logspace(-2, math.log10(self.fs / 2), 400)])
        A, B, C, D = (np.asarray(m, float) for m in (sys_.A, sys_.B, sys_.C, sys_.D))
        s = 2j * np.pi * f
        X = np.linalg.solve(s[:, None, None] * np.eye(A.shape[0]) - A, np.broadcast_to(B, (f.size, *B.shape)))
        H = C @ X + D                                     # (nf, outputs, inputs)
        idx = np.arange(nch)
        hx, hi = H[:, idx, idx], H[:, nch + idx, idx]
        with np.errstate(divide="ignore", invalid="ignore"):
            per_m = np.nan_to_num(np.abs(hi / hx), nan=0.0, posinf=0.0)
        self._iresp = (sys_, f, per_m, np.abs(hi))
        return self._iresp[1:]

    def _expected_power(self, n: int, rf: np.ndarray | None, u_ol: np.ndarray | None) -> np.ndarray:
        """Expected mean coil power [W] per channel of a run (see :meth:`_noises`)."""
        f, per_m, per_v = self._current_response()
        R = np.broadcast_to(np.asarray(self.plant.coil_resistance, float), (self.nch,))
        p = np.zeros(self.nch)
        for sig, mag in ((rf, per_m), (u_ol, per_v)):
            if sig is not None and np.any(sig):
                def resp(ff, mag=mag):
                    return np.column_stack([np.interp(ff, f, mag[:, c]) for c in range(self.nch)])
                p = p + dist.expected_drive_power(sig, self.fs, resp, R)
        return p

    def _run(self, rf: np.ndarray, u_ol: np.ndarray, closed: bool):
        n = rf.shape[0]
        nch = self.nch
        n_amp, n_s1, n_s2, d = self._noises(n, rf, u_ol)
        y = np.empty((n, nch))
        yt = np.empty((n, nch))
        u = np.empty((n, nch))
        aux = np.empty((n, self._Cp.shape[0]))
        pl = self.plant
        kappa, q2, _, lo, hi = self._probe
        nl = self.nonlinear and pl.kt_poly.any() or (self.nonlinear and pl.fr_poly.any())
        dist2 = np.full(nch, self.amp.c2)
        dist3 = np.full(nch, self.amp.c3)
        scale = 1.0 / (1.0 + self.expansion * self.thermal_delta_t)
        counts = loop_kernel(rf, u_ol, n_amp, n_s1, n_s2, d,
                             self._Ac, self._Bc, self._Cc, self._Dc, self._xc,
                             self._Ap, self._Bp, self._Cp, self._xp, self.n_sub, self._rlo, self._rhi,
                             closed, self.delay, self._uprev,
                             self.dac_step, self.dac_limits[0], self.dac_limits[1],
                             dist2, dist3, self._rail(), bool(nl), pl.kt0.astype(float),
                             np.ascontiguousarray(pl.kt_poly, float),
                             np.ascontiguousarray(pl.fr_poly, float),
                             self.encoder_step, q2, kappa, lo, hi, scale,
                             y, yt, u, aux)
        t = (self._k + np.arange(n)) * self.dt
        self._k += n
        cur, vel, volt, power = self._electrical(aux, n)
        self._last_position = yt
        limits = self._limits(u, volt, power, int(counts[0]), int(counts[1]), cur, int(counts[2]))
        return t, y, yt, u, cur, volt, power, limits

    power_rating: float | None = None
    current_limit: float | None = None
    _last_position: np.ndarray | None = None
    check_voltage: bool = True

    def _rail(self) -> np.ndarray:
        """Supply rail referred to the amplifier input [V] per channel (voltage mode; inf otherwise).

        The amplifier output cannot leave its supply: the command is clipped at V_supply / G, so
        the first-order voltage-mode output stays within +-V_supply (§2.3.1: 25 V)."""
        vs = self.amp.voltage_limit
        on = self.check_voltage and self.plant.drive == "voltage" and math.isfinite(vs)
        return np.full(self.nch, vs / self.amp.gain if on else np.inf)

    def _limits(self, u, volt, power, n_dac, n_probe, cur=None, n_rail: int = 0) -> dict:
        lim = {"dac_saturated_samples": n_dac, "dac_range_v": self.dac_limits[1] + self.dac_step,
               "peak_command_v": float(np.max(np.abs(u))),
               "peak_voltage_v": float(np.max(np.abs(volt))),
               "voltage_limit_v": self.amp.voltage_limit if self.check_voltage else None,
               "peak_power_w": float(np.max(power)),
               # whole-run mean coil power of the most loaded axis (what the continuous rating limits)
               "run_mean_power_w": float(np.max(np.mean(power, axis=0))),
               "power_rating_w": self.power_rating, "current_limit_a": self.current_limit,
               "probe_out_of_range_samples": n_probe, "checks_off": self.system.checks_off()}
        problems = []
        if n_dac:
            problems.append(f"DAC saturated on {n_dac} samples (range +-{lim['dac_range_v']:g} V)")
        lim["supply_saturated_samples"] = n_rail
        if n_rail:
            problems.append(f"amplifier saturated at its {self.amp.voltage_limit:g} V supply on {n_rail} samples")
        if self.check_voltage and lim["peak_voltage_v"] > self.amp.voltage_limit * (1 + 1e-9):
            problems.append(f"drive voltage peaked at {lim['peak_voltage_v']:.3g} V > {self.amp.voltage_limit:g} V limit")
        peak_i = float(np.max(np.abs(cur))) if cur is not None else 0.0
        lim["peak_current_a"] = peak_i
        if self.current_limit is not None and peak_i > self.current_limit:
            problems.append(f"coil current peaked at {peak_i:.3g} A > {self.current_limit:g} A "
                            "(actuator peak force rating)")
        stroke = self.system.limits["stroke"]
        lim["stroke_m"] = stroke
        lim["peak_position_m"] = float(np.max(np.abs(self._last_position))) if self._last_position is not None else 0.0
        if lim["peak_position_m"] > stroke:
            problems.append(f"stage position reached {lim['peak_position_m'] * 1e3:.4g} mm, beyond the "
                            f"+-{stroke * 1e3:g} mm stroke")
        peak_rating = self.system.limits.get("peak_power") or None
        lim["peak_power_rating_w"] = peak_rating
        if peak_rating is not None and lim["peak_power_w"] > peak_rating:
            problems.append(f"peak coil power {lim['peak_power_w']:.3g} W > {peak_rating:g} W peak rating")
        if self.power_rating is not None and lim["run_mean_power_w"] > self.power_rating:
            problems.append(f"mean coil power {lim['run_mean_power_w']:.3g} W > {self.power_rating:g} W "
                            "continuous rating of the driver")
        if n_probe:
            problems.append(f"capacitance probe out of its range on {n_probe} samples")
        lim["exceeded"] = problems
        lim["warnings"] = self._advisories(lim)
        if problems:
            msg = "experiment exceeds actuator limits: " + "; ".join(problems)
            if self.on_limit == "raise":
                raise ActuatorLimitError(f"{msg} ({ActuatorLimitError.PYTHON_HINT})")
            if self.on_limit == "warn":
                warnings.warn(msg, RuntimeWarning, stacklevel=4)
        return lim

    def _advisories(self, lim: dict) -> list[str]:
        """Advisory ratings exceeded (``limits.rated_power``): warned about unless on_limit='ignore'."""
        rated = self.system.limits.get("rated_power") or None
        lim["advisory_power_rating_w"] = rated
        notes = []
        if rated is not None and lim["run_mean_power_w"] > rated:
            notes.append(f"mean coil power {lim['run_mean_power_w']:.3g} W per axis > {rated:g} W advisory rating "
                         "(limits.rated_power): expect more amplifier noise and distortion")
        if notes and self.on_limit != "ignore" and not (lim["exceeded"] and self.on_limit == "raise"):
            warnings.warn("; ".join(notes), RuntimeWarning, stacklevel=5)
        return notes

    # ------------------------------------------------------------------ public API
    def run_closed_loop(self, reference, ilc_input=None, feedforward: bool | None = None) -> SimRecord:
        """Closed-loop run: reference [m] (and optional serial ILC input [m]) -> record.

        The loop reference is F(s) r + ilc_input (Fig. 3.10, serial ILC); F is applied when
        the twin has one and ``feedforward`` is not False.  Continues from the current state.
        """
        r = self._as2d(reference, "reference")
        use_ff = self.use_feedforward if feedforward is None else bool(feedforward)
        rf = self._prefilter(r, use_ff)
        if ilc_input is not None:
            rf = rf + self._as2d(ilc_input, "ilc_input", r.shape[0])
        t, y, yt, u, cur, volt, power, lim = self._run(np.ascontiguousarray(rf), np.zeros_like(r), True)
        so = self._shape_out
        return SimRecord(t, so(r), so(rf), so(u), so(y), so(yt), so(cur), so(volt), so(power), self.fs, lim)

    def run_iteration(self, reference, ilc_input=None) -> np.ndarray:
        """One ILC iteration: returns the measured position [m] (length N), state continues."""
        return self.run_closed_loop(reference, ilc_input).y

    def run_open_loop(self, u_volts, record: bool = False):
        """Open loop: amplifier command [V] -> measured position [m] (or the full record)."""
        u = self._as2d(u_volts, "u_volts")
        t, y, yt, ud, cur, volt, power, lim = self._run(np.zeros_like(u), u, False)
        so = self._shape_out
        if record:
            return SimRecord(t, np.zeros_like(so(y)), np.zeros_like(so(y)), so(ud), so(y), so(yt), so(cur),
                             so(volt), so(power), self.fs, lim)
        return so(y)

    def run_batch(self, references, ilc_inputs=None, seeds=None) -> list[SimRecord]:
        """Run several independent closed-loop experiments from rest, in parallel.

        The compiled loops of the experiments run concurrently on ``numba.get_num_threads()``
        threads (1: one after the other); each record is bit-identical to a single run from rest
        with the same seed.

        references: sequence of equally long references [m] (or an array with a leading batch
        axis); ilc_inputs: same shape or None; seeds: one per experiment (default: seed + index).
        The twin's own state is left untouched.  Limits are checked per experiment.
        """
        refs = [self._as2d(r, f"references[{j}]") for j, r in enumerate(references)]
        if not refs:
            raise NanoposError("run_batch needs at least one reference")
        n = refs[0].shape[0]
        if any(r.shape[0] != n for r in refs):
            raise NanoposError("all batch references must have the same number of samples")
        B, nch = len(refs), self.nch
        check_samples(B * n, f"a batch of {B} runs of {n} samples", self.fs)
        if seeds is None:
            seeds = [None if self.seed is None else int(self.seed) + j for j in range(B)]
        if len(seeds) != B:
            raise NanoposError(f"need one seed per experiment ({B}), got {len(seeds)}")
        # Each experiment is one call of the compiled loop (it releases the GIL).  This thread
        # prepares the experiments' inputs in order (pre-filter, noise streams: they use the twin's
        # generator and filter state) and hands each to a pool of worker threads as soon as it is
        # ready, then post-processes the finished runs in order while the others still run; so the
        # Python work of one run overlaps the loops of the others instead of adding to them.
        run = self._batch_job(n)
        workers = max(1, min(B, int(numba.get_num_threads())))
        pool = ThreadPoolExecutor(workers, thread_name_prefix="nanopos-batch") if workers > 1 else None
        jobs, rfs = [], []
        saved_rng = self._rng
        saved_zi = [z.copy() for z in self._Fzi] if self._F is not None else None
        try:
            try:
                for j, r in enumerate(refs):
                    if self._F is not None:
                        self._Fzi = [z * 0.0 for z in self._Fzi]
                    x = self._prefilter(r, self.use_feedforward)
                    if ilc_inputs is not None:
                        x = x + self._as2d(ilc_inputs[j], f"ilc_inputs[{j}]", n)
                    x = np.ascontiguousarray(x)
                    rfs.append(x)
                    self._rng = np.random.default_rng(seeds[j])
                    noises = self._noises(n, x, None, 0)
                    jobs.append(pool.submit(run, x, noises) if pool is not None else (x, noises))
            finally:
                self._rng = saved_rng
                if saved_zi is not None:
                    self._Fzi = saved_zi
            t = np.arange(n) * self.dt
            so = self._shape_out
            out = []
            for j in range(B):
                job, jobs[j] = jobs[j], None          # let the finished run's buffers go with its record
                y, yt, u, aux, counts = job.result() if pool is not None else run(*job)
                cur, vel, volt, power = self._electrical(aux, n)
                self._last_position = yt
                lim = self._limits(u, volt, power, int(counts[0]), int(counts[1]), cur, int(counts[2]))
                out.append(SimRecord(t.copy(), so(refs[j]), so(rfs[j]), so(u), so(y), so(yt), so(cur), so(volt),
                                     so(power), self.fs, lim))
            return out
        finally:
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)

    def _batch_job(self, n: int):
        """A function running one experiment of :meth:`run_batch` from rest: (loop reference, noise
        streams) -> (y, y_true, u, aux, counts), the same kernel call as :meth:`_run` makes.  The
        twin's matrices and settings are bound now, so it may run on a worker thread."""
        nch, pl = self.nch, self.plant
        kappa, q2, _, lo, hi = self._probe
        nl = bool(self.nonlinear and (pl.kt_poly.any() or pl.fr_poly.any()))
        scale = 1.0 / (1.0 + self.expansion * self.thermal_delta_t)
        Ac, Bc, Cc, Dc = self._Ac, self._Bc, self._Cc, self._Dc
        Ap, Bp, Cp, rlo, rhi, n_sub, delay = self._Ap, self._Bp, self._Cp, self._rlo, self._rhi, self.n_sub, self.delay
        dac = (self.dac_step, self.dac_limits[0], self.dac_limits[1])
        amp = (np.full(nch, self.amp.c2), np.full(nch, self.amp.c3), self._rail())
        act = (nl, pl.kt0.astype(float), np.ascontiguousarray(pl.kt_poly, float),
               np.ascontiguousarray(pl.fr_poly, float))
        sens = (self.encoder_step, q2, kappa, lo, hi, scale)

        def run(rf, noises):
            y, yt, u = np.empty((n, nch)), np.empty((n, nch)), np.empty((n, nch))
            aux = np.empty((n, Cp.shape[0]))
            counts = loop_kernel(rf, np.zeros_like(rf), *noises, Ac, Bc, Cc, Dc, np.zeros(Ac.shape[0]),
                                 Ap, Bp, Cp, np.zeros(Ap.shape[0]), n_sub, rlo, rhi, True, delay, np.zeros(nch),
                                 *dac, *amp, *act, *sens, y, yt, u, aux)
            return y, yt, u, aux, counts

        return run

    def _electrical(self, aux: np.ndarray, n: int):
        nch, pl = self.nch, self.plant
        cur = aux[:, nch:2 * nch]
        vel = aux[:, 2 * nch:3 * nch]
        if pl.drive == "voltage":
            volt = aux[:, 3 * nch:4 * nch].copy()
            return cur, vel, volt, cur ** 2 * pl.coil_resistance
        # current drive: the driver supplies R i + L di/dt + K_e v (one compiled pass)
        per_ch = [np.ascontiguousarray(np.broadcast_to(np.asarray(v, float), (nch,)))
                  for v in (pl.coil_resistance, pl.coil_inductance, pl.back_emf)]
        volt, power = np.empty_like(cur), np.empty_like(cur)
        current_drive_electrical(cur, vel, *per_ch, self.dt, volt, power)
        return cur, vel, volt, power

    def loop_tf(self):
        """Sampled loop gain L(z) = P_zoh(z) C(z) [-] for channel 0 (direct term)."""
        P = self.plant.position_tf()
        Pd = control.sample_system(P, self.dt, method="zoh")
        Cd = control.sample_system(self.controller, self.dt, method="tustin")
        return Pd * Cd


class SingleAxisTwin(_Twin):
    """The single-axis rig of Chapter III (10 kHz loop, voltage-mode drive).

    seed: int or None (noise streams); fidelity: "linear" (Eq. (3.1) plant, no nonlinearity)
    or "full" (physical plant with K_t(x), reluctance force and amplifier distortion);
    eddy: add the explicit aluminium-bobbin shorted turn (Fig. 2.20; full only); noise: amplifier noise + encoder jitter;
    feedforward: apply F(s) of Eq. (3.4) to the reference; delay: one-sample computation
    delay; thd: amplifier THD calibration "appendix_b" (-87 dB at 19 V pp) or "ch3" (-90 dB at
    15 V); floor_vibration_rms [m], thermal_delta_t [K] (encoder scale expansion): None takes the
    system file's ``[disturbances]`` (floor vibration only with noise); mma: K_t(x)
    and reluctance-force shape, "parametric" (twin.toml) or "thesis"/"fe" (nanopos.actuator curves).

    Parameters
    ----------
    seed : int or None, default 0
        Seed of the noise streams (a non-negative integer); None: fresh entropy.
    fidelity : {"full", "linear"}
        ``"linear"``: the Eq. (3.1) plant, no nonlinearity, no amplifier distortion; ``"full"``
        (default): the physical plant with K_t(x), reluctance force and amplifier distortion.
    eddy : bool, default False
        Add the explicit aluminium-bobbin shorted turn (Fig. 2.20); ``fidelity="full"`` only.
    noise : bool, default True
        Amplifier noise and encoder jitter (and the system's floor vibration and 1/f,
        power-dependent and drift terms); False: noise-free.
    feedforward : bool, default False
        Apply the system's pre-filter F(s) (Eq. (3.4)) to the reference.
    delay : bool, default False
        One-sample computation delay.
    n_sub : int, default 1
        Exact ZOH sub-steps of the plant per sample, 1..100.
    thd : {"appendix_b", "ch3"}
        Amplifier THD calibration: -87 dB at 19 V pp (default) or -90 dB at 15 V.
    on_limit : {"raise", "warn", "ignore"}
        What an actuator-limit violation does: raise :class:`~nanopos.errors.ActuatorLimitError`
        (default), warn, or only report it in the record.
    floor_vibration_rms : float or None, default None
        Floor-vibration output disturbance RMS [m], >= 0; None: the system's ``[disturbances]``
        value (applied with ``noise`` only).
    thermal_delta_t : float or None, default None
        Temperature change of the encoder scale [K], |value| < 1000; None: the system's.
    controller : control.TransferFunction or control.StateSpace, optional
        Feedback controller, continuous (discretised by Tustin) or discrete at the loop rate;
        default: the system's controller (C(s) of Eq. (3.2) for the bundled stage).
    mma : {"parametric", "thesis", "fe"}
        K_t(x) and reluctance-force shape (``fidelity="full"`` only).
    system : System or str or path, optional
        System description (loop rate, DAC, sensors, limits, disturbances, controller); default
        the bundled ``"single-axis"``.
    ps : ParameterSet, optional
        Twin parameter set (default: the bundled ``twin``): the plant's twin parameters (force
        constant, bearing stiffness, secondary modes, damping, force non-uniformity, ...) and
        the encoder scale's expansion coefficient [1/K].

    Raises
    ------
    NanoposError
        If an option is not allowed (unknown ``fidelity``/``on_limit``/``thd``, ``eddy`` or
        ``mma`` with ``fidelity="linear"``, ``n_sub`` or ``seed`` out of range, ...).
    """

    def __init__(self, seed: int | None = 0, fidelity: str = "full", *, eddy: bool = False,
                 noise: bool = True, feedforward: bool = False, delay: bool = False, n_sub: int = 1,
                 thd: str = "appendix_b", on_limit: str = "raise", floor_vibration_rms: float | None = None,
                 thermal_delta_t: float | None = None, controller=None, mma: str = "parametric", system=None,
                 ps=None):
        if fidelity not in FIDELITIES:
            raise NanoposError(f"fidelity must be one of {', '.join(FIDELITIES)}, got {fidelity!r}")
        if fidelity == "linear" and (eddy or mma != "parametric"):
            raise NanoposError("eddy and mma shape the physical plant: they need fidelity='full' "
                               "(the linear twin is Eq. (3.1) as printed)")
        s = load_system("single-axis" if system is None else system)
        tw = params.resolve(ps, "twin")
        plant = (physical.single_axis_linear(twin=tw) if fidelity == "linear"
                 else physical.single_axis_physical(eddy, mma=mma, twin=tw))
        amp = ServoAmplifier.from_params("voltage", thd, noise=noise, distortion=(fidelity == "full"))
        self.fidelity = fidelity
        self.use_feedforward = bool(feedforward)
        _apply_system_limits(self, s)
        super().__init__(plant, controller if controller is not None else compose.controller(s), amp,
                         s.rate_hz, compose.feedforward(s), seed, noise, delay, n_sub, on_limit,
                         *_system_disturbances(s, noise, floor_vibration_rms, thermal_delta_t),
                         nonlinear=(fidelity == "full"), system=s,
                         expansion=tw.value("encoder_scale_expansion"))


class XYTwin(_Twin):
    """The XY rig of Chapter V: per-axis plants + cross coupling, C_yy per axis, current drive.

    Arrays are (N, 2) with columns X, Y.  fidelity:

    * ``"linear"``: G_yy(s) of Eq. (5.2) on both axes, cross-axis coupling ``coupling`` (an
      assumed misalignment, twin.toml), plain encoder, no amplifier distortion;
    * ``"full"`` (default): the same plant with the current-mode distortion (-76 dB) and the
      encoder + capacitance-probe sensor sum (§4.1.2);
    * ``"physics"``: the plant composed from the physics (:mod:`nanopos.plant.xy_physical`: the
      13-stage XY mechanism of nanopos.flexure, the two voice coils, the current-mode amplifier),
      with the sensors, distortion and noise of "full" and C_yy on each axis.  Cross-axis coupling
      and its dependence on both axes' positions come from the mechanism (``coupling`` is refused).
      The dynamics are linearised at a scheduling point: ``schedule="mean"`` (default) takes the
      mean of each call's trajectory snapped to ``schedule_step`` [m] (state carried across a
      change), a pair (X, Y) [m] fixes it; the static nonlinearity about it enters as an actuator
      force along the call's trajectory (the loop reference; in open loop, a first pass).
      ``run_batch`` linearises at (0, 0), where each of its runs starts.

    Parameters
    ----------
    seed : int or None, default 0
        Seed of the noise streams (a non-negative integer); None: fresh entropy.
    fidelity : {"full", "linear", "physics"}
        Plant and sensor model (see above); default ``"full"``.
    noise : bool, default True
        Amplifier noise, encoder jitter and probe noise (and the system's floor vibration and
        1/f, power-dependent and drift terms); False: noise-free.
    delay : bool, default False
        One-sample computation delay.
    coupling : float or None, default None
        Cross-axis coupling (misalignment) [rad] of fidelity ``"linear"``/``"full"``; None: the
        twin set's ``cross_axis_coupling``.  Refused with ``"physics"``.
    on_limit : {"raise", "warn", "ignore"}
        What an actuator-limit violation does: raise :class:`~nanopos.errors.ActuatorLimitError`
        (default), warn, or only report it in the record.
    floor_vibration_rms : float or None, default None
        Floor-vibration output disturbance RMS [m], >= 0; None: the system's ``[disturbances]``
        value (applied with ``noise`` only).
    thermal_delta_t : float or None, default None
        Temperature change of the encoder scale [K], |value| < 1000; None: the system's.
    controller : control LTI or list of control LTI, optional
        One SISO controller (used on both axes), one per axis, or one 2x2 MIMO controller
        (errors -> commands); continuous (discretised by Tustin) or discrete at the loop rate.
        Default: the system's controller(s) (C_yy(s) of Eq. (5.3) for the bundled stage).
    system : System or str or path, optional
        System description; default the bundled ``"xy"``.
    ps : ParameterSet, optional
        Twin parameter set (default: the bundled ``twin``); supplies the plant's default
        cross-axis coupling and voice-coil resistance [ohm] and inductance [H] (fidelities
        ``"linear"``/``"full"``), the encoder scale's expansion coefficient [1/K] and, for
        fidelities other than ``"linear"``, the
        capacitance probe's range [m], resolution [m] and bits (``dac_bits``) and the
        intermediate-stage fraction [-].
    schedule : "mean" or (float, float)
        Scheduling point of fidelity ``"physics"``: ``"mean"`` (default) or a fixed point (X, Y)
        [m] within +-10 mm.
    schedule_step : float or None, default None
        Grid the mean is snapped to [m], 0..5e-3 (0: not snapped); None:
        :data:`nanopos.plant.xy_physical.SCHEDULE_STEP` (0.5 mm).  Fidelity ``"physics"`` only.

    Raises
    ------
    NanoposError
        If an option is not allowed or applies to another fidelity (``coupling`` with
        ``"physics"``, ``schedule``/``schedule_step`` without it).
    """

    nch = 2
    FIDELITIES = ("linear", "full", "physics")

    def __init__(self, seed: int | None = 0, fidelity: str = "full", *, noise: bool = True, delay: bool = False,
                 coupling: float | None = None, on_limit: str = "raise", floor_vibration_rms: float | None = None,
                 thermal_delta_t: float | None = None, controller=None, system=None, ps=None,
                 schedule="mean", schedule_step: float | None = None):
        if fidelity not in self.FIDELITIES:
            raise NanoposError(f"fidelity must be one of {', '.join(self.FIDELITIES)}, got {fidelity!r}")
        s = load_system("xy" if system is None else system)
        tw = params.resolve(ps, "twin")
        self._xyp = None
        if fidelity == "physics":
            from nanopos.plant import xy_physical as XP

            if coupling is not None:
                raise NanoposError("coupling is the assumed misalignment of fidelity 'linear'/'full'; with "
                                   "fidelity='physics' the cross-axis coupling comes from the mechanism")
            step = XP.SCHEDULE_STEP if schedule_step is None else schedule_step
            if not (isinstance(step, (int, float, np.floating)) and math.isfinite(step) and 0 <= step <= 5e-3):
                raise NanoposError(f"schedule_step must be a grid step in 0..5e-3 m, got {schedule_step!r}")
            if isinstance(schedule, str):
                if schedule != "mean":
                    raise NanoposError(f"schedule must be 'mean' or a point (X, Y) [m], got {schedule!r}")
                start = (0.0, 0.0)
            else:
                try:
                    start = XP.snap(schedule, 0.0)
                except (TypeError, ValueError):
                    raise NanoposError(f"schedule must be 'mean' or a point (X, Y) [m], got {schedule!r}") from None
                if not all(math.isfinite(v) and abs(v) <= 1e-2 for v in start):
                    raise NanoposError(f"schedule point must be finite and within +-10 mm, got {schedule!r}")
            self._xyp = XP.XYPhysics(s)
            self._schedule, self._schedule_step, self._start = schedule, float(step), start
            self._disc: dict = {}
            self._per_point: dict = {}
            self._radius: dict = {}
            self._inject: list = []
            self._cur_add: list = []
            self._lin = self._xyp.linearise(start)
            plant = self._lin.plant
            ctrl = controller if controller is not None else [compose.controller(s, 0), compose.controller(s, 1)]
        else:
            if not (isinstance(schedule, str) and schedule == "mean") or schedule_step is not None:
                raise NanoposError("schedule and schedule_step apply to fidelity='physics' only")
            plant = physical.xy_plant(coupling, twin=tw)
            ctrl = controller if controller is not None else compose.controller(s)
        amp = ServoAmplifier.from_params("current", noise=noise, distortion=(fidelity != "linear"))
        self.fidelity = fidelity
        self.use_feedforward = False
        # limits from the system file: 25 V supply, 10 A coil current (peak force), 20 W advisory
        _apply_system_limits(self, s)
        super().__init__(plant, ctrl, amp, s.rate_hz, None, seed, noise, delay, 1, on_limit,
                         *_system_disturbances(s, noise, floor_vibration_rms, thermal_delta_t),
                         nonlinear=False, system=s, expansion=tw.value("encoder_scale_expansion"))
        if fidelity != "linear":
            span = tw.value("capacitance_probe_range")
            q2 = span / 2 ** int(tw.value("dac_bits"))
            s2 = tw.value("capacitance_probe_resolution") if noise else 0.0
            self._probe = (tw.value("intermediate_stage_fraction"), q2, s2, -span / 2, span / 2 - q2)
        if self._xyp is not None:
            self.reset()

    # ------------------------------------------------------------------ physics: scheduling
    def _use(self, lin) -> None:
        """Switch the plant matrices to the linearisation ``lin`` (state untouched)."""
        key = (float(lin.point[0]), float(lin.point[1]))
        if key not in self._disc:
            Ap, Bp, Cp, _ = zoh_matrices(lin.plant.sys, self.dt / self.n_sub)
            J, Bm, Cm, T = modal_form(Ap, Bp, Cp)
            self._disc[key] = (J, Bm, Cm, T, np.linalg.inv(T), *row_ranges(J))
        # what the twin caches for one plant (the noise model's current response) is kept per
        # point, so that a trajectory re-scheduled back and forth does not recompute it per call
        old, resp = getattr(self, "_lin", None), getattr(self, "_iresp", None)
        if old is not None and resp is not None:
            self._per_point[(float(old.point[0]), float(old.point[1]))] = resp
        if hasattr(self, "_iresp"):
            self._iresp = self._per_point.get(key)
        self._Ap, self._Bp, self._Cp, self._T, self._Ti, self._rlo, self._rhi = self._disc[key]
        self._lin = lin
        self.plant = lin.plant

    def _reschedule(self, point) -> None:
        """Move the scheduling point, carrying the plant state over through absolute coordinates."""
        if (float(self._lin.point[0]), float(self._lin.point[1])) == tuple(point):
            return
        old = self._lin
        x = self._T @ self._xp
        self._use(self._xyp.linearise(point))
        self._xp = self._Ti @ self._xyp.map_state(x, old, self._lin)

    def _offsets(self, traj: np.ndarray):
        """(amplifier-input offset [V], output offset [m], coil-current offset [A]) per sample along ``traj``."""
        amp, cur = self._xyp.drive_offsets(traj, self._lin)
        return amp, np.broadcast_to(self._lin.point, traj.shape), cur

    # ------------------------------------------------------------------ physics: loop stability
    def loop_radius(self, point) -> tuple[float, float]:
        """Spectral radius of this twin's sampled loop with the plant linearised at ``point`` (X, Y)
        [m], and the frequency [Hz] of its largest pole (< 1: stable; physics fidelity; cached).

        The twin's own discretisation: ZOH plant, its controller(s) and computation delay; the
        measured position is the true position (the sensors' sum, noise aside).
        """
        key = (float(point[0]) + 0.0, float(point[1]) + 0.0)
        if key not in self._radius:
            lin = self._xyp.linearise(key)
            Ap, Bp, Cp, _ = zoh_matrices(lin.plant.sys, self.dt)   # = n_sub ZOH sub-steps of a held command
            self._radius[key] = closed_loop_spectral_radius(Ap, Bp, Cp, self._Ac, self._Bc, self._Cc, self._Dc,
                                                            self.nch, int(bool(self.delay)), self.fs)
        return self._radius[key]

    def _check_stability(self, traj: np.ndarray) -> dict:
        """Loop stability of a closed-loop run along ``traj`` (N, 2) [m] (physics fidelity).

        At the scheduling point an unstable loop makes the simulated motion grow until the
        actuators saturate: refused with a one-line :class:`NanoposError` (``on_limit="raise"``),
        else warned about.  The trajectory's extreme points (along the axes and diagonals; those
        within the stroke and the mechanism model's range) are checked too, rounded away from the
        centre to 0.1 mm: where the loop linearised there is unstable but the scheduled model is
        not, the twin cannot show it; that is warned about (unless ``on_limit="ignore"``).  Returns the report that goes into the record's ``limits``.
        """
        pt = (float(self._lin.point[0]), float(self._lin.point[1]))
        rad, f = self.loop_radius(pt)
        mm = "({:.3g}, {:.3g}) mm".format
        out = {"schedule_point_m": list(pt), "loop_spectral_radius": rad, "loop_pole_hz": f,
               "unstable_points_m": []}
        if rad >= 1.0:
            msg = (f"the sampled C_yy loop is unstable with the physics plant linearised at {mm(pt[0] * 1e3, pt[1] * 1e3)}, "
                   f"where this run is scheduled (spectral radius {rad:.5f}, pole at {f:.0f} Hz): the motion grows "
                   "until the actuators saturate; keep the trajectory's mean nearer the centre (docs/twin.md, "
                   "'Loop stability off-centre')")
            if self.on_limit == "raise":
                raise NanoposError(msg)
            warnings.warn(msg, RuntimeWarning, stacklevel=4)
            return out
        d = np.array([[1, 0], [0, 1], [-1, 0], [0, -1], [1, 1], [1, -1], [-1, 1], [-1, -1]], float).T
        ext = traj[np.argmax(traj @ d, axis=0)]
        stroke = self.system.limits["stroke"]      # beyond it the stroke check reports the run
        ext = ext[np.all(np.abs(ext) <= stroke, axis=1)]
        # rounded away from the centre to 0.1 mm (cached per point): conservative, a peak of
        # 2.86 mm is checked at 2.9 mm
        cand = {tuple(float(v) + 0.0 for v in np.sign(p) * np.ceil(np.round(np.abs(p) / 1e-4, 6)) * 1e-4) for p in ext}
        bad = []
        for p in sorted(cand - {pt}):
            try:
                r_p, f_p = self.loop_radius(p)
            except NanoposError:                   # outside the mechanism model's range
                continue
            if r_p >= 1.0:
                bad.append((p, r_p, f_p))
        out["unstable_points_m"] = [list(p) for p, _, _ in bad]
        if bad and self.on_limit != "ignore":
            p, r_p, f_p = max(bad, key=lambda b: b[1])
            warnings.warn(f"this trajectory reaches {mm(p[0] * 1e3, p[1] * 1e3)} (its extreme point rounded outwards to "
                          "0.1 mm), where the sampled C_yy loop with the "
                          f"physics plant linearised there is unstable (spectral radius {r_p:.5f}, pole at {f_p:.0f} Hz); "
                          f"the twin, linearised at the run's mean {mm(pt[0] * 1e3, pt[1] * 1e3)}, does not show it "
                          "(a stage held there would oscillate; docs/twin.md, 'Loop stability off-centre')",
                          RuntimeWarning, stacklevel=4)
        return out

    @property
    def schedule_point(self) -> tuple[float, float] | None:
        """The point (X, Y) [m] the plant is linearised at now (physics fidelity; None otherwise)."""
        return None if self._xyp is None else (float(self._lin.point[0]), float(self._lin.point[1]))

    def reset(self) -> None:
        super().reset()
        if getattr(self, "_xyp", None) is None or not hasattr(self, "_disc"):
            return
        self._use(self._xyp.linearise(self._start))
        self._xp = self._Ti @ self._xyp.rest_state(self._lin)
        self._inject, self._cur_add = [], []

    def get_state(self) -> dict[str, np.ndarray]:
        """As :meth:`_Twin.get_state`; the physics fidelity adds ``op_point``, the scheduling point [m]."""
        st = super().get_state()
        if self._xyp is not None:
            st["op_point"] = np.array(self._lin.point, float)
        return st

    def set_state(self, state: dict) -> None:
        if self._xyp is None:
            return super().set_state(state)
        if isinstance(state, dict) and "op_point" not in state:
            raise NanoposError("twin state lacks op_point (saved from an XYTwin of another fidelity?)")
        super().set_state(state)
        op = np.asarray(state["op_point"], float)
        if op.shape != (2,) or not np.all(np.isfinite(op)):
            raise NanoposError(f"twin state 'op_point' must be a finite (X, Y) pair [m], got shape {op.shape}")
        self._use(self._xyp.linearise((float(op[0]), float(op[1]))))

    def _noises(self, n: int, rf=None, u_ol=None, k0=None):
        out = super()._noises(n, rf, u_ol, k0)
        if self._xyp is not None and self._inject:
            a, d = self._inject.pop(0)
            out = (np.ascontiguousarray(out[0] + a), out[1], out[2], np.ascontiguousarray(out[3] + d))
        return out

    def _electrical(self, aux: np.ndarray, n: int):
        if self._xyp is not None and self._cur_add:
            aux[:, self.nch:2 * self.nch] += self._cur_add.pop(0)     # aux is this run's own buffer
        return super()._electrical(aux, n)

    def _run(self, rf: np.ndarray, u_ol: np.ndarray, closed: bool):
        if self._xyp is None:
            return super()._run(rf, u_ol, closed)
        traj = rf if closed else self._open_loop_trajectory(u_ol)
        if isinstance(self._schedule, str):
            from nanopos.plant.xy_physical import snap

            mean = snap(np.mean(traj, axis=0), self._schedule_step)
            if max(abs(mean[0]), abs(mean[1])) > self.system.limits["stroke"]:
                raise NanoposError(f"the run's mean position ({mean[0] * 1e3:.4g}, {mean[1] * 1e3:.4g}) mm is beyond "
                                   f"the +-{self.system.limits['stroke'] * 1e3:g} mm stroke, where the physics twin "
                                   "cannot be linearised (a diverging ILC input?)")
            self._reschedule(mean)
        stab = self._check_stability(traj) if closed else None
        a, d, c = self._offsets(traj)
        self._inject, self._cur_add = [(a, d)], [c]
        try:
            out = super()._run(rf, u_ol, closed)
        finally:
            self._inject, self._cur_add = [], []
        if stab is not None:
            out[-1]["loop_stability"] = stab
        return out

    def _open_loop_trajectory(self, u_ol: np.ndarray) -> np.ndarray:
        """Open loop: the true position of a first pass without the static correction (state restored)."""
        st = self.get_state()
        saved = self.on_limit
        self.on_limit = "ignore"
        a, d, c = self._offsets(np.broadcast_to(self._lin.point, u_ol.shape))
        self._inject, self._cur_add = [(a, d)], [c]
        try:
            yt = super()._run(np.zeros_like(u_ol), u_ol, False)[2]
        finally:
            self.on_limit = saved
            self._inject, self._cur_add = [], []
            self.set_state(st)
        return yt

    def run_batch(self, references, ilc_inputs=None, seeds=None) -> list[SimRecord]:
        """Run several independent closed-loop experiments from rest, in parallel.

        As the single-axis twin's ``run_batch`` (each record bit-identical to a single run from
        rest with the same seed; the twin's own state untouched).  With fidelity ``"physics"``
        every run is linearised at (0, 0), where it starts, and the loop stability along each
        reference is checked and added to its record's ``limits["loop_stability"]``.

        Parameters
        ----------
        references : sequence of array_like, each shape (N, 2)
            Equally long references [m] (columns X, Y), or an array with a leading batch axis.
        ilc_inputs : sequence of array_like, each shape (N, 2), optional
            Serial ILC inputs [m], one per reference; None: none.
        seeds : sequence of int, optional
            One seed per experiment; default: the twin's seed + index.

        Returns
        -------
        list of SimRecord
            One record per experiment, in order.

        Raises
        ------
        NanoposError
            If the references are empty or of unequal length, the seeds do not match them, or
            (physics) the twin has a fixed scheduling point other than (0, 0).
        """
        if self._xyp is None:
            return super().run_batch(references, ilc_inputs, seeds)
        if not isinstance(self._schedule, str) and self._start != (0.0, 0.0):
            raise NanoposError("run_batch starts every run from rest at (0, 0); with a fixed schedule point "
                               "elsewhere run the experiments one by one (run_closed_loop)")
        references = list(references)
        refs = [self._as2d(r, f"references[{j}]") for j, r in enumerate(references)]
        if ilc_inputs is not None:
            ilc_inputs = list(ilc_inputs)
            refs = [r + self._as2d(ilc_inputs[j], f"ilc_inputs[{j}]", r.shape[0]) for j, r in enumerate(refs)]
        saved = self._lin
        self._use(self._xyp.linearise((0.0, 0.0)))
        try:
            stab = [self._check_stability(r) for r in refs]
            offs = [self._offsets(r) for r in refs]
            self._inject, self._cur_add = [(a, d) for a, d, _ in offs], [c for _, _, c in offs]
            recs = super().run_batch(references, ilc_inputs, seeds)
        finally:
            self._inject, self._cur_add = [], []
            self._use(saved)
        for rec, st in zip(recs, stab):
            rec.limits["loop_stability"] = st
        return recs


def _system_disturbances(s: System, noise: bool, floor_rms, delta_t) -> tuple[float, float]:
    """(floor vibration RMS [m], scale temperature change [K]): the arguments, else the system's.

    The system's floor vibration applies to a noisy twin only (``noise=False`` is noise-free);
    an explicit ``floor_rms`` always applies.
    """
    d = s.disturbances
    floor = (d.get("floor_vibration_rms", 0.0) if noise else 0.0) if floor_rms is None else floor_rms
    return floor, d.get("thermal_delta_t", 0.0) if delta_t is None else delta_t


def _apply_system_limits(twin: _Twin, s: System) -> None:
    """Set the twin's limit checks from ``s.limits`` and the actuators' peak force (0: off)."""
    twin.power_rating = s.limits.get("power") or None
    twin.check_voltage = bool(s.limits.get("voltage"))
    twin.current_limit = s.current_limit_a()


def _amplifier(s: System, noise: bool, distortion: bool) -> ServoAmplifier:
    """The system's amplifier: SNR and THD referred to a full-scale sine (DAC range x gain)."""
    from nanopos.electronics.driver import distortion_coefficients, test_noise_rms

    el = s.electronics
    g, fsr = el["amplifier_gain"], el["dac_range"]
    sigma = test_noise_rms(g * fsr / math.sqrt(2), el["amplifier_snr"]) if noise else 0.0
    c2, c3 = distortion_coefficients(el["amplifier_thd"], fsr) if distortion else (0.0, 0.0)
    return ServoAmplifier(s.amplifier_mode, g, el["amplifier_bandwidth"], sigma, c2, c3,
                          s.limits.get("power") or math.inf, s.limits.get("voltage") or math.inf)


class StageTwin(_Twin):
    """The twin of any stage described by a :class:`~nanopos.system.System`.

    The plant is composed by :func:`nanopos.plant.compose.plant_model` (``plant="auto"``: the
    system's identified model where it gives one, else the physics; ``"physics"``, ``"identified"``);
    per-axis controllers and the pre-filter of axis 0 come from the system; DAC, sensor, loop
    rate, delay, amplifier noise/distortion, disturbances and limits likewise.  Arrays are (N,)
    for one axis, (N, k) for k axes.

    Parameters
    ----------
    system : System or str or path
        The system description (a :class:`~nanopos.system.System`, a bundled name or a TOML
        file).
    seed : int or None, default 0
        Seed of the noise streams (a non-negative integer); None: fresh entropy.
    plant : {"auto", "physics", "identified"}
        Which plant :func:`nanopos.plant.compose.plant_model` composes (default ``"auto"``).
    noise : bool, default True
        Amplifier noise, sensor reading noise and the system's floor vibration, 1/f,
        power-dependent and drift terms; False: noise-free (the scale's temperature change
        ``thermal_delta_t`` still applies).
    distortion : bool, default True
        Apply the amplifier's distortion (``electronics.amplifier_thd``).
    feedforward : bool, default True
        Apply the system's pre-filter (axis 0's feedforward) where it has one.
    on_limit : {"raise", "warn", "ignore"}
        What an actuator-limit violation does: raise :class:`~nanopos.errors.ActuatorLimitError`
        (default), warn, or only report it in the record.
    controller : control LTI or list of control LTI, optional
        Feedback controller(s) in place of the system's: one per axis, one SISO used on every
        axis, or one k x k MIMO controller; continuous (Tustin) or discrete at the loop rate.

    Raises
    ------
    NanoposError
        If the system, the plant choice or an option is invalid.
    """

    def __init__(self, system, seed: int | None = 0, *, plant: str = "auto", noise: bool = True,
                 distortion: bool = True, feedforward: bool = True, on_limit: str = "raise", controller=None):
        s = load_system(system)
        pm = compose.plant_model(s, plant)
        self.nch = pm.nch
        self.fidelity = plant
        ff = compose.feedforward(s)
        self.use_feedforward = bool(feedforward) and ff is not None
        ctrls = controller if controller is not None else [compose.controller(s, j) for j in range(pm.nch)]
        _apply_system_limits(self, s)
        super().__init__(pm, ctrls, _amplifier(s, noise, distortion), s.rate_hz, ff, seed, noise,
                         bool(s.loop["delay_samples"]), 1, on_limit, *_system_disturbances(s, noise, None, None),
                         nonlinear=False, system=s, expansion=s.disturbances.get("sensor_scale_expansion", 0.0))
