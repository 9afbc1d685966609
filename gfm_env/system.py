"""System assembly: the 68-bus system in one topology, initialised at equilibrium.

:class:`System` holds what is built once per topology and model configuration: the power
flow, the devices at equilibrium with their packed parameters, and bounded caches of the
reduced network matrices (one per network configuration a disturbance creates) and of
validated disturbances. :func:`get_system` caches one System per (topology, config).
The equations are in :mod:`gfm_env.devices` and :mod:`gfm_env.interface`; the driver
that integrates events is :mod:`gfm_env.simulator`.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Hashable
from typing import Generic, TypeVar

import numpy as np

from gfm_env.case68 import OMEGA_B
from gfm_env.devices import GFM_STATES, REGFMA1, SG_STATES, ClassicalGenerator, StateLayout
from gfm_env.grid import Grid, as_grid
from gfm_env.interface import N_NET, NET_E, NET_LIMITED, NET_P, NET_Q, NET_V, omega_rows, rhs_rows
from gfm_env.machines import DetailedGenerators
from gfm_env.model import ANGLE_LIMIT, OMEGA_LIMIT, diverged_rows
from gfm_env.network import PowerFlow, build_ybus, is_connected, kron_reduce, newton_power_flow
from gfm_env.parameters import ModelConfig
from gfm_env.scenarios import Disturbance

#: Reduced matrices kept per System (51 x 51 complex, 42 KB each: at most 5.3 MB).
YRED_CACHE_SIZE = 128
#: Validated disturbances remembered per System.
VALIDATED_CACHE_SIZE = 4096
#: Systems kept by :func:`get_system`.
SYSTEM_CACHE_SIZE = 32

K = TypeVar("K", bound=Hashable)
V = TypeVar("V")


class LRUCache(Generic[K, V]):
    """A dict that keeps the ``maxsize`` most recently used entries."""

    def __init__(self, maxsize: int):
        if maxsize < 1:
            raise ValueError(f"maxsize must be >= 1, got {maxsize!r}")
        self.maxsize = maxsize
        self._data: OrderedDict[K, V] = OrderedDict()

    def __len__(self) -> int:
        return len(self._data)

    def __contains__(self, key: K) -> bool:
        return key in self._data

    def get(self, key: K) -> V | None:
        value = self._data.get(key)
        if value is not None:
            self._data.move_to_end(key)
        return value

    def put(self, key: K, value: V) -> None:
        self._data[key] = value
        self._data.move_to_end(key)
        while len(self._data) > self.maxsize:
            self._data.popitem(last=False)


class System:
    """A grid in one topology, initialised at equilibrium.

    Args:
        topology: A topology of the grid (the 68-bus: ``"S1"``..``"S4"``, branches out
            before the event, :data:`gfm_env.paper.TOPOLOGIES`).
        config: Model configuration (GFM parameters, sizing, SG inertia scaling).
        grid: The grid (a name or a :class:`~gfm_env.grid.Grid`; default the 68-bus of the tables).

    Attributes:
        pf: Power flow the dynamic model starts from.
        sg: Classical generators.
        gfm: REGFM_A1 inverters (one per GFM site of the grid, :attr:`gfm_buses`).
        x0: Equilibrium state, shape (n_states,).
    """

    def __init__(self, topology: str = "S1", config: ModelConfig | None = None, grid: str | Grid | None = None):
        self.grid = as_grid(grid)
        self.topology = self.grid.check_topology(topology)
        self.config = config if config is not None else ModelConfig()
        self.case = self.grid.case
        c, cfg = self.case, self.config
        self.out_branches = tuple(c.branch_index(b) for b in self.grid.topologies[topology])
        self.gfm_buses = self.grid.gfm_buses
        self.gen_rows = np.array([c.bus_index[b] for b in c.gen_bus])
        self.gfm_rows = np.array([c.bus_index[b] for b in self.gfm_buses])
        self.Y_bus = build_ybus(c, self.out_branches)

        rating = cfg.sizing.rating_factor * np.abs(c.p_load + 1j * c.q_load)[self.gfm_rows]
        p_gfm = cfg.sizing.dispatch * rating
        self.pf = self._power_flow(p_gfm)
        V = self.pf.V
        self.Y_load = (c.p_load - 1j * c.q_load) / np.abs(V) ** 2
        self.gfm, x_gfm = REGFMA1.init(cfg.gfm, rating, V[self.gfm_rows], p_gfm + 0j)
        extra = np.zeros(0)
        if cfg.machines == "detailed":
            if not self.grid.dyr:
                raise ValueError(f"machines='detailed' needs the grid's DYR models; grid {self.grid.name!r} has none "
                                 "(a PSS/E grid has them: ieee68_tf, ieee39, kundur, or Grid.from_psse)")
            offset = len(SG_STATES) * len(c.gen_bus) + len(GFM_STATES) * len(self.gfm_buses)
            self.sg = DetailedGenerators.from_records(self.grid.dyr, c.gen_bus, c.gen_id, c.gen_mva, c.xd_p, None,
                                                      V[self.gen_rows], self._machine_power(p_gfm), offset, OMEGA_B,
                                                      cfg.inertia_scale, cfg.damping_scale, ra=c.gen_ra)
            x_sg, extra = self.sg.x_sg, self.sg.x_extra
            #: Each machine's source impedance [pu, system base]: R + jX''d (GENCLS: its X'd).
            self.z_sg = self.sg.source_reactance()
        else:
            self.sg, x_sg = ClassicalGenerator.init(
                H=cfg.inertia_scale * c.H, D=cfg.damping_scale * c.D, xd_p=c.xd_p,
                V=V[self.gen_rows], S=self._machine_power(p_gfm),
            )
            self.z_sg = 1j * c.xd_p
        self.mp_default = np.broadcast_to(np.asarray(cfg.gfm.mp, float), (self.n_gfm,)).copy()
        self.x0 = np.concatenate([x_sg.ravel(), x_gfm.ravel(), extra])
        #: Where each device type's state blocks sit in a row state.
        self.layout = StateLayout(self.sg.n, self.gfm.n, len(extra))
        self.params = (self.sg.pack(), *self.gfm.pack())  # what the compiled equations read
        self._yred_cache: LRUCache[tuple, np.ndarray] = LRUCache(YRED_CACHE_SIZE)
        self._validated: LRUCache[Disturbance, bool] = LRUCache(VALIDATED_CACHE_SIZE)

    # -- sizes and layout --------------------------------------------------------------
    @property
    def n_sg(self) -> int:
        return self.sg.n

    @property
    def n_gfm(self) -> int:
        return len(self.gfm_buses)

    @property
    def n_states(self) -> int:
        return self.layout.n_states

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Views of a (B, n_states) array as SG (B, 2, n_sg) and GFM (B, 10, n_gfm) blocks."""
        B = x.shape[0]
        k = self.layout.block("gfm", GFM_STATES[0]).start
        return (x[:, :k].reshape(B, len(SG_STATES), self.n_sg),
                x[:, k:self.layout.extra_offset].reshape(B, len(GFM_STATES), self.n_gfm))

    # -- power flow and network --------------------------------------------------------
    def _power_flow(self, p_gfm: np.ndarray) -> PowerFlow:
        c = self.case
        pg_bus = np.zeros(c.n_bus)
        np.add.at(pg_bus, self.gen_rows, c.pg)  # several machines at a bus add up
        p_spec = pg_bus - c.p_load
        q_spec = -c.q_load.copy()
        if p_gfm.sum() > 0 and self.config.sizing.rebalance_sg:
            base = newton_power_flow(self.Y_bus, c.bus_type, c.v_set, p_spec, q_spec)
            sg_rows = np.array(list(dict.fromkeys(self.gen_rows.tolist())))  # each machine bus once, in order
            total_sg = base.S_inj.real[sg_rows].sum() + c.p_load[sg_rows].sum()
            p_spec[sg_rows] = (p_spec[sg_rows] + c.p_load[sg_rows]) * (1.0 - p_gfm.sum() / total_sg) \
                - c.p_load[sg_rows]
        p_spec[self.gfm_rows] += p_gfm
        return newton_power_flow(self.Y_bus, c.bus_type, c.v_set, p_spec, q_spec)

    def _machine_power(self, p_gfm: np.ndarray) -> np.ndarray:
        """Each machine's output at the power flow [pu]: its bus's net injection plus the
        bus's load, less a GFM's dispatch at the bus, split among the bus's machines in
        proportion to their scheduled P (equally when none is scheduled) and, for Q, to
        their MVA ratings."""
        c = self.case
        S = self.pf.S_inj[self.gen_rows]
        extra = (c.p_load + 1j * c.q_load)[self.gen_rows]
        gfm_at = np.zeros(c.n_bus, dtype=complex)
        np.add.at(gfm_at, self.gfm_rows, p_gfm)
        extra = extra - gfm_at[self.gen_rows]
        if np.any(extra != 0):  # a load or a GFM at a machine's bus (none on the 68-bus)
            S = S + extra
        rows, counts = np.unique(self.gen_rows, return_counts=True)
        if np.any(counts > 1):
            shared = np.isin(self.gen_rows, rows[counts > 1])
            p_sum, q_sum = np.zeros(c.n_bus), np.zeros(c.n_bus)
            np.add.at(p_sum, self.gen_rows, c.pg)
            np.add.at(q_sum, self.gen_rows, c.gen_mva)
            n_at = np.zeros(c.n_bus)
            np.add.at(n_at, self.gen_rows, 1.0)
            p_share = np.where(p_sum[self.gen_rows] != 0, c.pg / np.where(p_sum[self.gen_rows] != 0,
                                                                          p_sum[self.gen_rows], 1.0),
                               1.0 / n_at[self.gen_rows])
            q_share = c.gen_mva / q_sum[self.gen_rows]
            S = np.where(shared, S.real * p_share + 1j * S.imag * q_share, S)
        return S

    def validate(self, disturbance: Disturbance) -> None:
        """Raise ValueError if the event names an unknown bus or branch, makes a load
        negative, trips a branch that is already out, or islands the network."""
        if not isinstance(disturbance, Disturbance):
            raise ValueError(f"disturbance must be a Disturbance, got {type(disturbance).__name__}")
        if self._validated.get(disturbance):
            return
        for ld in disturbance.loads:
            ld.delta_pq(self.case)
        trips = [self.case.branch_index(tr.branch) for tr in disturbance.trips]
        already = set(trips) & set(self.out_branches)
        if already:
            names = [self.case.branch_ids[k] for k in already]
            raise ValueError(f"LineTrip branch {names} is already out in topology {self.topology}")
        if not is_connected(self.case, list(self.out_branches) + trips):
            names = [tr.branch for tr in disturbance.trips]
            raise ValueError(f"LineTrip branches {names} island the network in topology {self.topology}")
        self._validated.put(disturbance, True)

    def network_at(self, disturbance: Disturbance | None, t: float) -> np.ndarray:
        """Reduced admittance matrix (n_src, n_src) seen at time ``t`` of an event [pu].

        Source order: the SG internal nodes, then the GFM internal nodes (16 and 35 on the 68-bus).
        """
        trips, dY = self._configuration(disturbance, t)
        key = (trips, dY.tobytes())
        Y = self._yred_cache.get(key)
        if Y is None:
            Y = self._reduce(trips, dY)[0]
            Y.flags.writeable = False
            self._yred_cache.put(key, Y)
        return Y

    def _configuration(self, disturbance: Disturbance | None, t: float) -> tuple[tuple[int, ...], np.ndarray]:
        """Branches tripped and load admittance added by an event at time ``t``."""
        trips: tuple[int, ...] = ()
        dY = np.zeros(self.case.n_bus, dtype=complex)
        if disturbance is not None:
            trips = tuple(sorted(self.case.branch_index(tr.branch) for tr in disturbance.trips if tr.t <= t))
            absV2 = np.abs(self.pf.V) ** 2
            for ld in disturbance.loads:
                if ld.active(t):
                    dP, dQ = ld.delta_pq(self.case)
                    dY += (dP - 1j * dQ) / absV2
        return trips, dY

    def _reduce(self, trips: tuple[int, ...], dY: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = self.case
        Ybus = build_ybus(c, self.out_branches + trips) if trips else self.Y_bus
        n_b, n_s = c.n_bus, self.n_sg + self.n_gfm
        Y = np.zeros((n_b + n_s, n_b + n_s), dtype=complex)
        Y[:n_b, :n_b] = Ybus + np.diag(self.Y_load + dY)
        y_src = np.concatenate([1.0 / self.z_sg, 1.0 / self.gfm.Z])
        term = np.concatenate([self.gen_rows, self.gfm_rows])
        internal = n_b + np.arange(n_s)
        np.add.at(Y, (term, term), y_src)
        Y[internal, internal] += y_src
        Y[internal, term] -= y_src
        Y[term, internal] -= y_src
        return kron_reduce(Y, internal)

    def full_network_solve(self, E_src: np.ndarray, disturbance: Disturbance | None = None,
                           t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Source currents and bus voltages from the unreduced network (for checks).

        Args:
            E_src: Complex internal voltages of the sources (SGs, then GFMs) [pu].

        Returns:
            ``(I_src, V_bus)`` [pu].
        """
        trips, dY = self._configuration(disturbance, t)
        c = self.case
        Ybus = build_ybus(c, self.out_branches + trips) + np.diag(self.Y_load + dY)
        y_src = np.concatenate([1.0 / self.z_sg, 1.0 / self.gfm.Z])
        term = np.concatenate([self.gen_rows, self.gfm_rows])
        A = Ybus.copy()
        np.add.at(A, (term, term), y_src)
        inj = np.zeros(c.n_bus, dtype=complex)
        np.add.at(inj, term, y_src * E_src)
        V = np.linalg.solve(A, inj)
        return y_src * (E_src - V[term]), V

    # -- dynamics: the compiled equations, for a batch of states ------------------------
    def derivatives(self, x: np.ndarray, Y: np.ndarray, mp: np.ndarray) -> np.ndarray:
        """dx/dt for a batch of states (B, n_states) given the network and gains (B, n_gfm).

        Each row is evaluated with the limiter modes its own state implies
        (:func:`gfm_env.interface.rhs_rows`), the same equations the solver integrates.

        Args:
            x: States (B, n_states).
            Y: Reduced admittance, (n_src, n_src) shared or (B, n_src, n_src) per row.
            mp: Droop gains (B, n_gfm) [pu].
        """
        return self._evaluate(x, Y, mp)[0]

    def network(self, x: np.ndarray, Y: np.ndarray, mp: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Algebraic network solution for states ``x`` (B, n_states).

        Returns:
            Dict of (B, n_gfm) arrays: ``P``, ``Q`` [pu, inverter base], ``Vt`` [pu]
            (GFM terminal magnitude), ``E`` (the voltage controller's |E| [pu]) and
            ``limited`` (bool: in current limit).
        """
        mp = np.broadcast_to(self.mp_default, (len(x), self.n_gfm)) if mp is None else mp
        net = self._evaluate(x, Y, mp)[1]
        return {"P": net[:, NET_P], "Q": net[:, NET_Q], "Vt": net[:, NET_V], "E": net[:, NET_E],
                "limited": net[:, NET_LIMITED] > 0}

    def gfm_omega(self, x: np.ndarray, mp: np.ndarray | float) -> np.ndarray:
        """GFM frequency deviations Δω (B, n_gfm) [pu] of a batch of states (B, n_states)."""
        x = np.ascontiguousarray(x, dtype=float)
        mpb = np.ascontiguousarray(np.broadcast_to(mp, (len(x), self.n_gfm)), dtype=float)
        return omega_rows(x, mpb, *self.params)

    def is_bad(self, x: np.ndarray) -> np.ndarray:
        """Rows of a batch of states (B, n_states) that have lost synchronism: the solver's
        test (:func:`gfm_env.model.diverged_rows`, thresholds OMEGA_LIMIT and ANGLE_LIMIT)."""
        return diverged_rows(np.ascontiguousarray(x, dtype=float), self.n_gfm, self.params[0], OMEGA_LIMIT,
                             ANGLE_LIMIT)

    def _evaluate(self, x: np.ndarray, Y: np.ndarray, mp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.ascontiguousarray(x, dtype=float)
        B = len(x)
        Yb = np.ascontiguousarray(np.broadcast_to(Y, (B, *Y.shape[-2:])))
        mpb = np.ascontiguousarray(np.broadcast_to(mp, (B, self.n_gfm)), dtype=float)
        dx = np.empty_like(x)
        net = np.empty((B, N_NET, self.n_gfm))
        rhs_rows(x, Yb, mpb, *self.params, dx, net)
        return dx, net


_SYSTEMS: LRUCache[tuple, System] = LRUCache(SYSTEM_CACHE_SIZE)


def get_system(topology: str = "S1", config: ModelConfig | None = None, grid: str | Grid | None = None) -> System:
    """A cached :class:`System` per (grid, topology, config); build cost ~10 ms on the 68-bus otherwise."""
    g = as_grid(grid)
    key = (g.name, g.data_hash, topology, config)
    system = _SYSTEMS.get(key)
    if system is None:
        system = System(topology, config, g)
        _SYSTEMS.put(key, system)
    return system
