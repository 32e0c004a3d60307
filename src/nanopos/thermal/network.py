"""Lumped thermal networks with latent-heat nodes, and the thesis' MMA/TMS/stage network.

A network has N nodes with heat capacities C_k [J/K] (or, for a phase-change node, a mass
[kg] with specific heats and a latent heat), conductances G_kl [W/K] between nodes,
conductances g_k [W/K] to the fixed ambient T_a, and heat inputs q_k [W].  The state is the
nodal enthalpy H [J]; energy balance (Fourier/Newton, lumped):

    dH_k/dt = q_k - sum_l G_kl (T_k - T_l) - g_k (T_k - T_a),

with T_k = T_ref + H_k / C_k for sensible nodes and, for a phase-change node of mass m at
melting temperature T_m (enthalpy zero = solid at T_m):
T = T_m + H/(m c_s) for H < 0, T_m for 0 <= H <= m L, T_m + (H - m L)/(m c_l) above.
Integrated with scipy's LSODA over the whole horizon (no per-sample Python loop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from nanopos import params as _params
from nanopos.errors import NanoposError

#: Shortest and longest transient [s]: below 1 s the LSODA step bound (duration/200) underflows
#: and the solver spins; 30 days is far beyond any thermal time constant of the network.
MIN_DURATION_S = 1.0
MAX_DURATION_S = 30 * 86400.0


@dataclass(frozen=True)
class PhaseChange:
    """A melting node: mass [kg], melting temperature [degC], latent heat [J/kg], specific heats.

    Attributes
    ----------
    mass : float
        Mass m of the phase-change material [kg].
    melt_temperature : float
        Melting temperature T_m [degC].
    latent_heat : float
        Latent heat of fusion L [J/kg].
    solid_specific_heat : float
        Specific heat of the solid c_s [J/(kg K)].
    liquid_specific_heat : float
        Specific heat of the liquid c_l [J/(kg K)].
    """

    mass: float
    melt_temperature: float
    latent_heat: float
    solid_specific_heat: float
    liquid_specific_heat: float

    def temperature(self, H):
        """Node temperature [degC] from its enthalpy H [J] (zero: solid at the melting point)."""
        H = np.asarray(H, dtype=float)
        m, L = self.mass, self.latent_heat
        return np.where(H < 0, self.melt_temperature + H / (m * self.solid_specific_heat),
                        np.where(H > m * L, self.melt_temperature + (H - m * L) / (m * self.liquid_specific_heat),
                                 self.melt_temperature))

    def melt_fraction(self, H):
        """Liquid fraction [-] from the enthalpy H [J]."""
        return np.clip(np.asarray(H, dtype=float) / (self.mass * self.latent_heat), 0.0, 1.0)


@dataclass
class ThermalNetwork:
    """Nodes, capacities [J/K], node-node conductances [W/K], ambient conductances [W/K], heat [W].

    Attributes
    ----------
    names : list of str
        Node names, length N.
    capacity : numpy.ndarray, shape (N,)
        Heat capacities C_k [J/K]; > 0 for every node that is not a phase-change node.
    conductance : numpy.ndarray, shape (N, N)
        Symmetric node-node conductances G_kl [W/K], >= 0 (the diagonal is ignored).
    ambient_conductance : numpy.ndarray, shape (N,)
        Conductances g_k to the ambient [W/K], >= 0.
    heat : numpy.ndarray, shape (N,)
        Heat inputs q_k [W].
    ambient_temperature : float
        Ambient temperature T_a [degC]; also the reference of the sensible enthalpies.
    phase_change : dict of int to PhaseChange
        Phase-change nodes by node index (their ``capacity`` is not used).

    Raises
    ------
    NanoposError
        If an array does not match the number of nodes, a conductance is negative, the
        conductance matrix is not symmetric, or a sensible node has no positive capacity.
    """

    names: list[str]
    capacity: np.ndarray
    conductance: np.ndarray        # symmetric N x N, zero diagonal
    ambient_conductance: np.ndarray
    heat: np.ndarray
    ambient_temperature: float
    phase_change: dict[int, PhaseChange] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.names)
        self.capacity = np.asarray(self.capacity, dtype=float)
        self.conductance = np.asarray(self.conductance, dtype=float)
        self.ambient_conductance = np.asarray(self.ambient_conductance, dtype=float)
        self.heat = np.asarray(self.heat, dtype=float)
        if self.capacity.shape != (n,) or self.conductance.shape != (n, n) or self.heat.shape != (n,) \
                or self.ambient_conductance.shape != (n,):
            raise NanoposError("thermal network arrays do not match the number of nodes")
        if np.any(self.conductance < 0) or np.any(self.ambient_conductance < 0):
            raise NanoposError("thermal conductances must be >= 0 W/K")
        if not np.allclose(self.conductance, self.conductance.T):
            raise NanoposError("the conductance matrix must be symmetric")
        for k in range(n):
            if k not in self.phase_change and not self.capacity[k] > 0:
                raise NanoposError(f"node '{self.names[k]}' needs a positive heat capacity (J/K)")

    def index(self, name: str) -> int:
        """Index of the node ``name``; raises :class:`NanoposError` if there is none."""
        try:
            return self.names.index(name)
        except ValueError:
            raise NanoposError(f"no thermal node '{name}'; nodes: {', '.join(self.names)}") from None

    def laplacian(self) -> np.ndarray:
        """The conduction matrix K [W/K]: K = diag(sum G + g) - G."""
        G = self.conductance.copy()
        np.fill_diagonal(G, 0.0)
        return np.diag(G.sum(axis=1) + self.ambient_conductance) - G

    def temperatures(self, H: np.ndarray) -> np.ndarray:
        """Node temperatures [degC] for enthalpies H [J], shape (N,) or (N, T)."""
        H = np.asarray(H, dtype=float)
        T = self.ambient_temperature + H / self.capacity.reshape((-1,) + (1,) * (H.ndim - 1)).clip(min=1e-300)
        for k, pc in self.phase_change.items():
            T[k] = pc.temperature(H[k])
        return T

    def enthalpy(self, T0: np.ndarray, melt_fraction: dict[int, float] | None = None) -> np.ndarray:
        """Enthalpies [J] for initial temperatures [degC] (phase nodes: at T_m with a melt fraction).

        Parameters
        ----------
        T0 : array_like, shape (N,)
            Node temperatures [degC]; ignored for the phase-change nodes.
        melt_fraction : dict of int to float, optional
            Liquid fraction [-] of phase-change nodes by node index (default 0: solid at T_m).

        Returns
        -------
        numpy.ndarray, shape (N,)
            Nodal enthalpies H [J].
        """
        H = (np.asarray(T0, dtype=float) - self.ambient_temperature) * self.capacity
        for k, pc in self.phase_change.items():
            f = (melt_fraction or {}).get(k, 0.0)
            H[k] = f * pc.mass * pc.latent_heat
        return H

    def steady_state(self) -> np.ndarray:
        """Steady temperatures [degC] (phase-change nodes held at their melting point)."""
        K = self.laplacian()
        rhs = self.heat + self.ambient_conductance * self.ambient_temperature
        fixed = list(self.phase_change)
        free = [k for k in range(len(self.names)) if k not in fixed]
        T = np.empty(len(self.names))
        for k in fixed:
            T[k] = self.phase_change[k].melt_temperature
        if free:
            Kff = K[np.ix_(free, free)]
            r = rhs[free] - K[np.ix_(free, fixed)] @ T[fixed] if fixed else rhs[free]
            T[free] = np.linalg.solve(Kff, r)
        return T

    def simulate(self, duration: float, T0: np.ndarray | None = None, n_out: int = 481,
                 melt_fraction: dict[int, float] | None = None) -> dict[str, np.ndarray]:
        """Transient from T0 [degC] (default: all at ambient) over ``duration`` [s].

        Returns ``t`` [s], ``T`` [degC] shape (N, n_out) and ``melt`` (phase nodes' liquid fraction).

        Parameters
        ----------
        duration : float
            Simulated time [s], in [``MIN_DURATION_S``, ``MAX_DURATION_S``] (1 s to 30 days).
        T0 : array_like, shape (N,), optional
            Initial node temperatures [degC]; default: all at ambient.
        n_out : int
            Number of output times, evenly spaced over [0, duration] (default 481).
        melt_fraction : dict of int to float, optional
            Initial liquid fraction [-] of phase-change nodes by node index (default 0).

        Returns
        -------
        dict
            ``t`` [s] shape (n_out,), ``T`` [degC] and ``H`` [J] shape (N, n_out), and ``melt``:
            liquid fraction [-] shape (n_out,) per phase-change node name.

        Raises
        ------
        NanoposError
            If ``duration`` is out of range or the integration fails.
        """
        from scipy.integrate import solve_ivp

        if not (math.isfinite(duration) and MIN_DURATION_S <= duration <= MAX_DURATION_S):
            raise NanoposError(f"duration must be in [{MIN_DURATION_S:g}, {MAX_DURATION_S:g}] s "
                               f"(1 s to 30 days), got {duration!r}")
        n = len(self.names)
        T0 = np.full(n, self.ambient_temperature) if T0 is None else np.asarray(T0, dtype=float)
        H0 = self.enthalpy(T0, melt_fraction)
        K = self.laplacian()
        src = self.heat + self.ambient_conductance * self.ambient_temperature

        def rhs(_t, H):
            return src - K @ self.temperatures(H)

        t = np.linspace(0.0, duration, n_out)
        sol = solve_ivp(rhs, (0.0, duration), H0, t_eval=t, method="LSODA", rtol=1e-7, atol=1e-3,
                        max_step=duration / 200)
        if not sol.success:
            raise NanoposError(f"thermal integration failed: {sol.message}")
        T = self.temperatures(sol.y)
        melt = {self.names[k]: pc.melt_fraction(sol.y[k]) for k, pc in self.phase_change.items()}
        return {"t": sol.t, "T": T, "H": sol.y, "melt": melt}


NODES = ("coil", "bobbin", "housing", "magnet", "frame", "stage", "ice")


def rated_power(driver_ps: "_params.ParameterSet | None" = None) -> float:
    """The driver's power rating [W] (``power_rating`` of ``driver_ps``, default the bundled ``driver``).

    The thesis runs the MMA at its rated 20 W, all of it heat (§2.3.2, §2.4.2), and sizes the
    TMS for it; the value has one home, the driver set.
    """
    return _params.resolve(driver_ps, "driver").value("power_rating")


def mma_network(with_tms: bool, ps: "_params.ParameterSet | None" = None, power: float | None = None,
                design_target: str | None = None,
                driver_ps: "_params.ParameterSet | None" = None) -> ThermalNetwork:
    """The MMA + stage network of §2.3.2 with (``with_tms``) or without the TMS.

    Without the TMS the housing loses heat to the room; with it, heat pipes join the
    housing to the ice packs and the housing sits in an insulating acrylic box.  The
    heat-pipe conductance is sized so that node ``design_target`` (default from the thermal
    set's [tms]: "bobbin", the thesis' stated rule) sits at room temperature in steady state
    at the rated power.

    Parameters
    ----------
    with_tms : bool
        With the thermal management system (heat pipes, ice packs, acrylic box).
    ps : ParameterSet, optional
        Thermal parameter set: capacities [J/K], conductances [W/K], areas [m^2] ... (default:
        the bundled thesis set ``thermal``).
    power : float, optional
        Heat into the coil [W]; default: the driver rating.
    design_target : str, optional
        Node held at room temperature by the heat-pipe sizing.
    driver_ps : ParameterSet, optional
        Driver parameter set whose ``power_rating`` [W] is the rated (design) power
        (default: the bundled thesis set ``driver``).

    Returns
    -------
    ThermalNetwork
    """
    ps = _params.resolve(ps, "thermal")
    v = ps.value
    P_rated = rated_power(driver_ps)
    P = P_rated if power is None else float(power)
    if not (math.isfinite(P) and P >= 0):
        raise NanoposError(f"power must be a non-negative number of watts, got {P!r}")
    names = list(NODES)
    n = len(names)
    idx = {k: i for i, k in enumerate(names)}
    G = np.zeros((n, n))

    def link(a, b, g):
        G[idx[a], idx[b]] += g
        G[idx[b], idx[a]] += g

    link("coil", "bobbin", v("g_coil_bobbin"))
    link("coil", "housing", v("g_coil_housing"))
    link("bobbin", "housing", v("g_bobbin_housing"))
    link("bobbin", "magnet", v("g_bobbin_magnet"))
    link("magnet", "stage", v("g_magnet_stage"))
    link("housing", "frame", v("g_housing_frame"))
    link("frame", "stage", v("g_frame_stage"))
    h = v("h_ambient")
    g_amb = np.zeros(n)
    g_amb[idx["housing"]] = h * v("housing_area") * (v("box_insulation_factor") if with_tms else 1.0)
    g_amb[idx["frame"]] = h * v("frame_area")
    g_amb[idx["stage"]] = h * v("stage_area")
    C = np.array([v("coil_capacity"), v("bobbin_capacity"), v("housing_capacity"), v("magnet_capacity"),
                  v("frame_capacity"), v("stage_capacity"), 1.0])
    heat = np.zeros(n)
    heat[idx["coil"]] = P
    Ta = v("room_temperature")
    Tm = v("melt_temperature")
    if not with_tms:
        C[idx["ice"]] = 1.0  # detached dummy node, stays at ambient
        return ThermalNetwork(names, C, G, g_amb, heat, Ta, {})
    if Ta <= Tm:
        raise NanoposError("room temperature must be above the ice melting point for the TMS to work")
    g_amb[idx["ice"]] = v("g_ice_ambient")
    pc = {idx["ice"]: PhaseChange(v("ice_mass"), Tm, v("latent_heat"), v("ice_specific_heat"),
                                  v("water_specific_heat"))}
    target = design_target or str(ps.raw.get("tms", {}).get("design_target", "bobbin"))
    if target not in names or target == "ice":
        raise NanoposError(f"TMS design target must be one of {', '.join(names[:-1])}, got '{target}'")
    rated = np.zeros(n)
    rated[idx["coil"]] = P_rated  # the TMS is designed at the rated power, whatever P is run
    g_hp = v("g_heat_pipes_design_margin") * heat_pipe_design_conductance(
        ThermalNetwork(names, C, G.copy(), g_amb, rated, Ta, pc), "housing", "ice", target)
    link("housing", "ice", g_hp)
    return ThermalNetwork(names, C, G, g_amb, heat, Ta, pc)


def heat_pipe_design_conductance(net: ThermalNetwork, hot: str, cold: str, target: str) -> float:
    """Conductance [W/K] from ``hot`` to ``cold`` that puts ``target`` at ambient in steady state.

    The thesis' TMS design rule (§2.3.2): the steady-state coil bobbin temperature stays at
    room temperature at the rated power.  Solved by bracketing on the linear steady state.

    Parameters
    ----------
    net : ThermalNetwork
        Network without the heat-pipe link (its ``heat`` is the design heat input [W]).
    hot : str
        Name of the node the heat pipes start at.
    cold : str
        Name of the node the heat pipes end at.
    target : str
        Name of the node to bring to ambient temperature.

    Returns
    -------
    float
        Added conductance [W/K]; 0 if ``target`` is already at or below ambient.

    Raises
    ------
    NanoposError
        If a node name is unknown or no conductance up to 1e6 W/K is enough.
    """
    from scipy.optimize import brentq

    ih, ic, it = net.index(hot), net.index(cold), net.index(target)

    def excess(g):
        G = net.conductance.copy()
        G[ih, ic] += g
        G[ic, ih] += g
        T = ThermalNetwork(net.names, net.capacity, G, net.ambient_conductance, net.heat,
                           net.ambient_temperature, net.phase_change).steady_state()
        return T[it] - net.ambient_temperature

    if excess(1e-9) <= 0:
        return 0.0
    hi = 1.0
    while excess(hi) > 0:
        hi *= 10
        if hi > 1e6:
            raise NanoposError(f"no heat-pipe conductance brings the {target} down to room temperature")
    return float(brentq(excess, 0.0, hi, xtol=1e-10))


def tms_run(with_tms: bool, duration: float | None = None, power: float | None = None,
            ps: "_params.ParameterSet | None" = None, n_out: int = 481,
            design_target: str | None = None,
            driver_ps: "_params.ParameterSet | None" = None) -> dict[str, np.ndarray]:
    """A transient from room temperature: returns t [s], rises [K] per node, melt fraction.

    Defaults: ``duration`` [s] from the thermal set ``ps`` (4 h), ``power`` [W] the rating of
    the driver set ``driver_ps`` (20 W); both sets default to the bundled thesis ones.  See
    :func:`mma_network` for the other arguments.

    Parameters
    ----------
    with_tms : bool
        With the thermal management system (heat pipes, ice packs, acrylic box).
    duration : float, optional
        Simulated time [s]; default: ``duration`` of ``ps``.
    power : float, optional
        Heat into the coil [W]; default: the driver rating.
    ps : ParameterSet, optional
        Thermal parameter set (default: the bundled thesis set ``thermal``).
    n_out : int
        Number of output times (default 481).
    design_target : str, optional
        Node held at room temperature by the heat-pipe sizing (see :func:`mma_network`).
    driver_ps : ParameterSet, optional
        Driver parameter set (default: the bundled thesis set ``driver``).

    Returns
    -------
    dict
        ``t`` [s] shape (n_out,), ``names`` (the node names), ``rise`` [K] shape
        (N, n_out) above ambient, ``melt`` (liquid fraction [-] of the ice, shape (n_out,),
        or None without the TMS) and ``network`` (the :class:`ThermalNetwork`).
    """
    ps = _params.resolve(ps, "thermal")
    net = mma_network(with_tms, ps, power, design_target, driver_ps)
    dur = ps.value("duration") if duration is None else float(duration)
    T0 = np.full(len(net.names), net.ambient_temperature)
    mf = {}
    if with_tms:
        k = net.index("ice")
        T0[k] = ps.value("melt_temperature")
        mf[k] = ps.value("ice_initial_melt_fraction")
    res = net.simulate(dur, T0, n_out=n_out, melt_fraction=mf)
    rise = res["T"] - net.ambient_temperature
    return {"t": res["t"], "names": net.names, "rise": rise, "melt": res["melt"].get("ice"),
            "network": net}


def encoder_expansion(temperature_rise, length: float | None = None, cte: float | None = None,
                      ps: "_params.ParameterSet | None" = None):
    """Thermal expansion [m] of an encoder scale: dL = alpha L dT (§2.3.2).

    Parameters
    ----------
    temperature_rise : array_like
        dT [K].
    length, cte : float, optional
        Scale length L [m] and expansion coefficient alpha [1/K]; default: ``encoder_length``
        and ``encoder_cte`` of the thermal set ``ps`` (default: the bundled ``thermal``).
    ps : ParameterSet, optional
        Thermal parameter set read for a missing ``length`` or ``cte`` (default: the bundled
        thesis set ``thermal``).

    Returns
    -------
    numpy.ndarray
        Expansion dL [m], shape of ``temperature_rise``.

    Raises
    ------
    NanoposError
        If the length is not positive.
    """
    if length is None or cte is None:
        ps = _params.resolve(ps, "thermal")
        length = ps.value("encoder_length") if length is None else length
        cte = ps.value("encoder_cte") if cte is None else cte
    if length <= 0:
        raise NanoposError("encoder length must be positive (m)")
    return cte * length * np.asarray(temperature_rise, dtype=float)
