"""A grid: one case's network, machines and GFM sites, its named topologies, areas and events.

Everything above the physics takes its sizes and names from a :class:`Grid`: the action
spaces (one gain per GFM, one per area), the observation's one-hots (topologies, areas),
the event sampler (the buses a load event may hit, the lines a trip may take), the
Switching envs' schedules, and the keys of every cache and stamp (its data hash). The
68-bus of the project's tables is the default (``"ieee68"``); grids are also read from
PSS/E files (:func:`from_psse`), and four are shipped as package data (:data:`GRIDS`,
``docs/grids.md``):

- ``ieee68``: the 68-bus tables of ``gfm_env/data`` (the paper's grid, the default);
- ``ieee68_tf``: the IEEE PES Task-Force 68-bus RAW v33 + DYR as PNNL distributes them;
- ``ieee39``: the New England 39-bus (RAW v33 + DYR, PowerDynamicsParsers.jl's set);
- ``kundur``: Kundur's two-area system (RAW v33 + DYR, PowerSimulationsDynamics.jl's set).

The stated rules (the same for a user's own files):

- **GFM sites**: every bus with load (``gfm_sites="load_buses"``), or an explicit list;
  each rated ``ModelConfig.sizing.rating_factor`` times its bus's load |S|, as on the 68-bus.
- **Topologies**: ``S1`` every branch in service; ``S2`` and ``S4`` the most and second
  most loaded lines (by |P| in the ``S1`` power flow) whose loss keeps the network in one
  piece and the power flow converging; ``S3`` ``S2`` plus the next such line (the paper's
  S1-S4 on the 68-bus grids). Or an explicit mapping.
- **Schedules**: those of the paper's cases 1-3 (S1 -> S2, S1 -> S4, S1 -> S2 -> S3) whose
  topologies the grid has.
- **Areas**: the RAW's areas that hold a GFM (the 68-bus tables: the areas of the
  generators, each bus in that of the generator nearest by series reactance).
- **Events**: load changes at the GFM buses; trips of the lines (not transformers) whose
  loss alone keeps the network in one piece.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import heapq
import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from gfm_env import paper
from gfm_env.case68 import PQ, PV, SLACK, Case, load_case68
from gfm_env.network import PowerFlowError, build_ybus, is_connected, newton_power_flow
from gfm_env.psse import MODELED, DyrRecord, PsseError, Raw, read_dyr, read_raw

logger = logging.getLogger(__name__)

#: The default grid: the paper's 68-bus from the project's tables.
DEFAULT_GRID = "ieee68"
#: The inertia [s, machine base] of a GENCLS record with H = 0, PSS/E's infinite bus: large
#: enough that its speed does not move (1e-9 pu over a 20-s event on the 3-bus cases).
INFINITE_BUS_H = 1e9
#: The paper's topology schedules (cases 1-3): (first event, topology) pairs.
PAPER_CASES: dict[int, tuple[tuple[int, str], ...]] = {
    1: ((0, "S1"), (30, "S2")),
    2: ((0, "S1"), (30, "S4")),
    3: ((0, "S1"), (20, "S2"), (40, "S3")),
}


@dataclass(frozen=True, eq=False)
class Grid:
    """One grid's data and the names the layers above the physics use (module docstring).

    Attributes:
        name: The grid's name (a shipped one's, or the user's).
        case: Buses, branches, loads, shunts and machines on the system base.
        gfm_buses: The GFM sites (bus numbers), in the order of per-GFM actions.
        topologies: Name -> branches out of service, in the order of the topology one-hot.
        areas: Area names, in the order of zonal actions and of the area one-hot.
        bus_area: The area of every bus.
        cases: The Switching envs' schedules: case number -> (first event, topology) pairs.
        trippable: Lines a random trip may take.
        dyr: The machines' DYR records (PSS/E grids), for the detailed models.
        source: Where the data came from (files, or the project's tables).
    """

    name: str
    case: Case
    gfm_buses: tuple[int, ...]
    topologies: dict[str, tuple[str, ...]]
    areas: tuple[str, ...]
    bus_area: dict[int, str]
    cases: dict[int, tuple[tuple[int, str], ...]]
    trippable: tuple[str, ...]
    dyr: tuple[DyrRecord, ...] = ()
    source: str = ""
    _hash: str = field(default="", repr=False)

    def __post_init__(self) -> None:
        if not self.gfm_buses:
            raise ValueError(f"grid {self.name!r}: no GFM site")
        for b in self.gfm_buses:
            k = self.case.check_bus(b, "gfm_sites")
            if self.case.p_load[k] == 0 and self.case.q_load[k] == 0:
                raise ValueError(f"gfm_sites: bus {b} of grid {self.name!r} has no load, and a GFM is rated "
                                 "ModelConfig.sizing.rating_factor times its bus's load |S|: choose buses with load")
        for name, out in self.topologies.items():
            rows = [self.case.branch_index(b) for b in out]
            if not is_connected(self.case, rows):
                raise ValueError(f"grid {self.name!r}: topology {name} ({', '.join(out)} out) islands the network")
        if not self.topologies:
            raise ValueError(f"grid {self.name!r}: no topology")
        for schedule in self.cases.values():
            for _, topology in schedule:
                self.check_topology(topology)
        object.__setattr__(self, "_hash", self._data_hash())

    # -- identity ------------------------------------------------------------------------------
    def _data_hash(self) -> str:
        """The numbers that shape a simulation and the names above it (labels such as circuit
        and machine ids aside, absent shunts as zeros), so a grid written to PSS/E files and
        read back hashes as it did."""
        c, h = self.case, hashlib.sha256()
        zero = np.zeros(c.n_bus)
        labels = ("ckt", "gen_id", "gen_ra")
        arrays = {f.name: getattr(c, f.name) for f in dataclasses.fields(c) if f.name not in labels}
        if c.gen_ra is not None and np.any(c.gen_ra):  # hashed where it holds something: zeros as before it existed
            arrays["gen_ra"] = c.gen_ra
        arrays["gs"] = zero if c.gs is None else c.gs
        arrays["bs"] = zero if c.bs is None else c.bs
        arrays["transformer"] = transformer_flags(c)
        for name, value in arrays.items():
            h.update(name.encode() + b"\0" + np.ascontiguousarray(value, dtype=float).tobytes())
        h.update(repr((self.gfm_buses, sorted(self.topologies.items()), self.areas, sorted(self.bus_area.items()),
                       sorted(self.cases.items()), self.trippable,
                       sorted((r.bus, r.model, r.params) for r in self.dyr))).encode())
        return h.hexdigest()[:16]

    @property
    def data_hash(self) -> str:
        """A hash of everything the grid holds (what enters every cache key and stamp)."""
        return self._hash

    def _canonical_fields(self) -> dict[str, Any]:
        return {"name": self.name, "data_hash": self.data_hash}

    def __repr__(self) -> str:
        return (f"Grid({self.name!r}: {self.case.n_bus} buses, {len(self.case.f_bus)} branches, "
                f"{self.case.n_gen} machines, {self.n_gfm} GFMs, topologies {list(self.topologies)})")

    # -- sizes and names -------------------------------------------------------------------------
    @property
    def n_gfm(self) -> int:
        return len(self.gfm_buses)

    @property
    def topology_names(self) -> tuple[str, ...]:
        return tuple(self.topologies)

    def check_topology(self, name: str) -> str:
        """``name`` if it is a topology of the grid, else ValueError listing them."""
        if name not in self.topologies:
            raise ValueError(f"topology must be one of {list(self.topologies)} (grid {self.name}), got {name!r}")
        return name

    def check_area(self, name: str) -> str:
        if name not in self.areas:
            raise ValueError(f"area must be one of {list(self.areas)} (grid {self.name}), got {name!r}")
        return name

    def schedule(self, case: int, n_events: int) -> tuple[str, ...]:
        """Topology of each event of Switching case ``case``.

        Raises:
            ValueError: A case the grid has no schedule for, or a non-positive ``n_events``.
        """
        if case not in self.cases:
            raise ValueError(f"case must be one of {sorted(self.cases)} (grid {self.name}), got {case!r}")
        if not (isinstance(n_events, (int, np.integer)) and n_events > 0):
            raise ValueError(f"n_events must be a positive integer, got {n_events!r}")
        return tuple([name for start, name in self.cases[case] if start <= k][-1] for k in range(n_events))

    @functools.cached_property
    def gfm_area_index(self) -> np.ndarray:
        """Area index (into :attr:`areas`) of each GFM, in site order."""
        return np.array([self.areas.index(self.bus_area[b]) for b in self.gfm_buses], dtype=np.int64)

    def gfm_buses_of(self, area: str) -> tuple[int, ...]:
        """The GFM buses of ``area`` (the buses a load event confined to it may hit), ascending."""
        self.check_area(area)
        return tuple(sorted(b for b in self.gfm_buses if self.bus_area[b] == area))

    def branches_within(self, area: str) -> tuple[str, ...]:
        """Branches with both ends in ``area``."""
        self.check_area(area)
        c = self.case
        return tuple(bid for bid, f, t in zip(c.branch_ids, c.f_bus, c.t_bus)
                     if self.bus_area[int(f)] == area and self.bus_area[int(t)] == area)

    def tie_lines(self) -> tuple[str, ...]:
        """Branches whose ends lie in different areas."""
        c = self.case
        return tuple(bid for bid, f, t in zip(c.branch_ids, c.f_bus, c.t_bus)
                     if self.bus_area[int(f)] != self.bus_area[int(t)])

    def fig5_branch(self) -> str:
        """The line of the Fig. 5 event: the first one out in S2 (the paper's 26-28), else the
        first trippable line."""
        out = self.topologies.get("S2", ())
        return out[0] if out else self.trippable[0]

    @classmethod
    def from_psse(cls, raw: Path | str, dyr: Path | str | None = None, **kwargs: Any) -> Grid:
        """A grid from a RAW file and its DYR (:func:`from_psse`: the same arguments)."""
        return from_psse(raw, dyr, **kwargs)

    def to_psse(self, raw: Path | str, dyr: Path | str, config: Any = None, gfms: bool = True,
                classical: bool = False) -> tuple[Path, Path]:
        """Write the grid as RAW v33 and DYR, its GFMs as PSS/E 36 ``REGFMA1`` records (:func:`write_psse`)."""
        return write_psse(self, raw, dyr, config, gfms, classical)

    def replace(self, **changes: Any) -> Grid:
        """A copy with some fields changed (checked again)."""
        return dataclasses.replace(self, **{k: v for k, v in changes.items()}, _hash="")


# -- the 68-bus of the tables ------------------------------------------------------------------------
def _tables_areas(case: Case) -> tuple[tuple[str, ...], dict[int, str]]:
    """The 68-bus's five areas: the generators' (``gen.csv``), each bus in the area of the
    generator nearest by summed series reactance (:mod:`gfm_env.areas`)."""
    from gfm_env.areas import AREAS as names
    from gfm_env.case68 import _col, _read

    gen_area = [names[a - 1] for a in _col(_read("gen.csv"), "area", int)]
    return names, nearest_generator_areas(case, gen_area)


def nearest_generator_areas(case: Case, gen_area: Sequence[str]) -> dict[int, str]:
    """Each bus's area: that of the generator nearest by summed series reactance."""
    adj: dict[int, list[tuple[int, float]]] = {int(b): [] for b in case.bus}
    for f, t, x in zip(case.f_bus, case.t_bus, case.x):
        adj[int(f)].append((int(t), abs(float(x))))
        adj[int(t)].append((int(f), abs(float(x))))
    owner: dict[int, str] = {}
    heap = [(0.0, int(bus), area) for bus, area in zip(case.gen_bus, gen_area)]
    heapq.heapify(heap)
    while heap:
        d, bus, area = heapq.heappop(heap)
        if bus in owner:
            continue
        owner[bus] = area
        for nxt, x in adj[bus]:
            if nxt not in owner:
                heapq.heappush(heap, (d + x, nxt, area))
    return owner


def transformer_flags(case: Case) -> np.ndarray:
    """Which branches are transformers: as the case says (PSS/E), else (the tables) those with
    an off-nominal tap or no line charging."""
    if case.transformer is not None:
        return np.asarray(case.transformer, dtype=bool)
    return ~((case.tap == 1.0) & (case.b > 0))


def trippable_lines(case: Case) -> tuple[str, ...]:
    """Lines (not transformers) whose loss alone leaves the all-in-service network connected."""
    transformer = transformer_flags(case)
    return tuple(bid for k, bid in enumerate(case.branch_ids) if not transformer[k] and is_connected(case, [k]))


def ieee68() -> Grid:
    """The paper's 68-bus from the project's tables (the default grid)."""
    case = load_case68()
    areas, bus_area = _tables_areas(case)
    return Grid("ieee68", case, case.load_buses, dict(paper.TOPOLOGIES), areas, bus_area, dict(PAPER_CASES),
                trippable_lines(case), source="gfm_env/data (the project's 68-bus tables)")


# -- PSS/E files ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Notices:
    """What reading a case did besides taking its data (one line per record)."""

    lines: tuple[str, ...] = ()


def psse_case(raw: Raw, dyr: Sequence[DyrRecord] = (), strict: bool = False, notices: int = logging.WARNING
              ) -> tuple[Case, tuple[DyrRecord, ...]]:
    """A :class:`~gfm_env.case68.Case` from RAW and DYR records: the per-unit rules, in one place.

    On the system base ``SBASE`` (MVA), at each bus's base voltage:

    - **Loads**: P = (PL + IP·VM + YP·VM²) / SBASE, Q alike (constant current and constant
      admittance parts taken at the RAW's voltage VM; the dynamic model holds every load
      as a constant admittance from its power flow anyway).
    - **Shunts** (bus ``gs + j bs``): fixed shunts (GL, BL in MW, Mvar at 1 pu; v30: the bus
      record's), switched shunts at BINIT, the lines' end shunts (GI, BI, GJ, BJ, pu) and the
      transformers' magnetising admittance (CM = 1: MAG1, MAG2 pu on the system base, at bus I).
    - **Lines**: R, X, B already pu on the system base; B split half at each end.
    - **Two-winding transformers**: winding ratios t1, t2 in pu of the bus base voltages
      (CW = 1: WINDV1, WINDV2; CW = 2: WINDV in kV over the bus base kV; CW = 3: WINDV times
      NOMV over the bus base kV, NOMV = 0 meaning the bus base); impedance Z on the system
      base (CZ = 1: R1-2, X1-2; CZ = 2: R1-2, X1-2 times SBASE / SBASE1-2; CZ = 3: R = load
      loss [W] / (SBASE1-2 [VA]) and X = sqrt(|Z|² - R²) on SBASE1-2, then as CZ = 2). The
      network's branch holds the ratio at bus I: tap t = t1 / t2 and impedance Z·t2² (the
      same admittances as t1 : 1, Z, 1 : t2). No phase shift (ANG1 = 0).
    - **Machines** (in service): P = PG / SBASE; from the DYR record on the machine base
      MBASE: H·(MBASE/SBASE) [s], D·(MBASE/SBASE) [pu power / pu speed], X'd·(SBASE/MBASE) [pu]
      (GENCLS: X'd is the source reactance ZX of the RAW; GENROU and GENSAL: their X'd). A
      GENCLS record with H = 0 is PSS/E's infinite bus: H = :data:`INFINITE_BUS_H`.
    - **Bus types**: PSS/E 1 PQ, 2 PV, 3 swing; a PV bus without a machine in service is PQ;
      PV and swing buses hold the machines' VS.

    Returns:
        The case, and the DYR records of the machines (the detailed models read them).

    Raises:
        PsseError: A branch to a bus that is not in the file, a zero or negative reactance, a
            phase shifter, a machine without a DYR record, a bus type 4 with equipment, or
            (``strict``) a DYR record we do not model; without ``strict`` each such record
            gets one log message at ``notices``, naming the file, the line, the model and
            what is done with it.
    """
    sbase = raw.sbase
    buses = [b for b in raw.buses if b.ide != 4]
    known = {b.number: b for b in buses}
    index = {b.number: k for k, b in enumerate(buses)}

    def bus_of(number: int, line: int, what: str) -> int:
        if number not in known:
            isolated = any(b.number == number for b in raw.buses)
            state = "isolated (type 4)" if isolated else "not a bus of the file"
            raise PsseError(raw.path, line, f"{what} bus {number} is {state}")
        return index[number]

    n = len(buses)
    p_load, q_load, gs, bs = (np.zeros(n) for _ in range(4))
    for d in raw.loads:
        if d.status:
            k = bus_of(d.bus, d.line, "load")
            vm = known[d.bus].vm
            if d.ip or d.iq or d.yp or d.yq:
                logger.info("%s, line %d: load at bus %d has constant-current or constant-admittance parts; taken "
                            "as power at VM = %.4f pu", raw.path, d.line, d.bus, vm)
            p_load[k] += (d.pl + d.ip * vm + d.yp * vm ** 2) / sbase
            q_load[k] += (d.ql + d.iq * vm + d.yq * vm ** 2) / sbase
    for b in buses:
        gs[index[b.number]] += b.gl_mw / sbase
        bs[index[b.number]] += b.bl_mvar / sbase
    for s in raw.shunts:
        if s.status:
            k = bus_of(s.bus, s.line, "fixed shunt")
            gs[k] += s.gl / sbase
            bs[k] += s.bl / sbase
    for s in raw.switched_shunts:
        if s.status:
            bs[bus_of(s.bus, s.line, "switched shunt")] += s.binit / sbase

    rows: list[tuple[int, int, float, float, float, float, str, bool]] = []  # from, to, r, x, b, tap, ckt, transformer
    for br in raw.branches:
        if not br.status:
            continue
        i, j = bus_of(br.i, br.line, "branch from"), bus_of(br.j, br.line, "branch to")
        if not br.x > 0:
            raise PsseError(raw.path, br.line, f"branch {br.i}-{br.j} ckt {br.ckt!r}: field X must be > 0 pu, got "
                                               f"{br.x!r} (zero-impedance and series-compensated lines are not "
                                               "modelled)")
        rows.append((br.i, br.j, br.r, br.x, br.b, 1.0, br.ckt, False))
        gs[i] += br.gi
        bs[i] += br.bi
        gs[j] += br.gj
        bs[j] += br.bj
    for t in raw.transformers:
        if not t.status:
            continue
        i, _ = bus_of(t.i, t.line, "transformer winding 1"), bus_of(t.j, t.line, "transformer winding 2")
        if t.ang1 != 0.0:
            raise PsseError(raw.path, t.line, f"transformer {t.i}-{t.j}: field ANG1 = {t.ang1} deg; phase shifters "
                                              "are not modelled")
        kv_i, kv_j = known[t.i].base_kv, known[t.j].base_kv
        if t.cw == 1:
            t1, t2 = t.windv1, t.windv2
        elif t.cw == 2:
            t1, t2 = t.windv1 / kv_i, t.windv2 / kv_j
        elif t.cw == 3:
            t1, t2 = t.windv1 * (t.nomv1 or kv_i) / kv_i, t.windv2 * (t.nomv2 or kv_j) / kv_j
        else:
            raise PsseError(raw.path, t.line, f"transformer {t.i}-{t.j}: field CW must be 1, 2 or 3, got {t.cw}")
        t1, t2 = t1 or 1.0, t2 or 1.0  # PSS/E: a zero ratio is the nominal one
        if t.cz == 1:
            rt, xt = t.r12, t.x12
        elif t.cz in (2, 3):
            if t.cz == 3:  # load loss [W] and |Z| on SBASE1-2
                rw = t.r12 / (t.sbase12 * 1e6)
                xw = float(np.sqrt(max(t.x12 ** 2 - rw ** 2, 0.0)))
            else:
                rw, xw = t.r12, t.x12
            rt, xt = rw * sbase / t.sbase12, xw * sbase / t.sbase12
        else:
            raise PsseError(raw.path, t.line, f"transformer {t.i}-{t.j}: field CZ must be 1, 2 or 3, got {t.cz}")
        if not xt > 0:
            raise PsseError(raw.path, t.line, f"transformer {t.i}-{t.j}: field X1-2 must be > 0, got {t.x12!r}")
        if t.cm == 1:
            gs[i] += t.mag1
            bs[i] += t.mag2
        elif t.cm == 2:  # no-load loss [W] and exciting current [pu of SBASE1-2]
            g = t.mag1 / (t.sbase12 * 1e6)
            gs[i] += g * t.sbase12 / sbase
            bs[i] -= float(np.sqrt(max(t.mag2 ** 2 - g ** 2, 0.0))) * t.sbase12 / sbase
        else:
            raise PsseError(raw.path, t.line, f"transformer {t.i}-{t.j}: field CM must be 1 or 2, got {t.cm}")
        rows.append((t.i, t.j, rt * t2 ** 2, xt * t2 ** 2, 0.0, t1 / t2, t.ckt, True))

    records = {}
    for rec in dyr:
        records.setdefault((rec.bus, rec.id), []).append(rec)
    gens = [g for g in raw.generators if g.status]
    machines_rows: list[tuple[int, float, float, float, float, float, str, float]] = []  # bus, MVA, H, D, x'd, P, id, R
    used: list[DyrRecord] = []
    for g in gens:
        bus_of(g.bus, g.line, "generator")
        mine = records.get((g.bus, g.id), [])
        machine = next((rec for rec in mine if rec.model in MODELED), None)
        if machine is None:
            raise PsseError(raw.path, g.line, f"generator at bus {g.bus} id {g.id!r} has no machine record "
                                              f"({' or '.join(MODELED)}) in the DYR")
        h, d, xdp = _classical(machine, g)
        machines_rows.append((g.bus, g.mbase, h * (g.mbase / sbase), d * (g.mbase / sbase), xdp * (sbase / g.mbase),
                              g.pg / sbase, g.id, g.zr))
        used += mine
    machines = {(g.bus, g.id) for g in gens}
    for rec in dyr:
        if (rec.bus, rec.id) not in machines:
            _notice(rec, strict, notices, "names no generator in service of the RAW: ignored")
        elif rec.model not in MODELED:
            _notice(rec, strict, notices, "is not modelled: ignored (the machine runs on constant field voltage "
                                          "and mechanical power)")
        elif rec.model != "GENCLS" and rec is next(r for r in records[(rec.bus, rec.id)] if r.model in MODELED):
            logger.info("%s: read as its classical part (H, D, X'd)", rec.where())
    with_machine = {g.bus for g in gens}
    bus_type = np.array([SLACK if bu.ide == 3 else PV if bu.ide == 2 and bu.number in with_machine else PQ
                         for bu in buses])
    v_set = np.array([next((g.vs for g in gens if g.bus == bu.number), bu.vm) for bu in buses])
    if not np.any(bus_type == SLACK):
        raise PsseError(raw.path, None, "the RAW has no swing bus (type 3)")
    f_bus, t_bus, r, x, b, tap, ckt, transformer = zip(*rows)
    gen_bus, gen_mva, H, D, xd_p, pg, gen_id, gen_ra = zip(*machines_rows)
    case = Case(bus=np.array([bu.number for bu in buses]), bus_type=bus_type, v_set=v_set, p_load=p_load,
                q_load=q_load, f_bus=np.array(f_bus, dtype=int), t_bus=np.array(t_bus, dtype=int), r=np.array(r),
                x=np.array(x), b=np.array(b), tap=np.array(tap), gen_bus=np.array(gen_bus, dtype=int),
                gen_mva=np.array(gen_mva), H=np.array(H), D=np.array(D), xd_p=np.array(xd_p), pg=np.array(pg),
                gs=gs if gs.any() else None, bs=bs if bs.any() else None, ckt=tuple(ckt),
                transformer=np.array(transformer), gen_id=tuple(gen_id), gen_ra=np.array(gen_ra, dtype=float))
    for value in vars(case).values():
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
    return case, tuple(used)


def _classical(rec: DyrRecord, gen: Any) -> tuple[float, float, float]:
    """H [s], D [pu] and X'd [pu] on the machine base from a GENCLS, GENROU, GENROE or GENSAL record."""
    names = {"GENCLS": ("H", "D"),
             "GENROU": ("T'do", "T''do", "T'qo", "T''qo", "H", "D", "Xd", "Xq", "X'd", "X'q", "X''d", "Xl", "S(1.0)",
                        "S(1.2)"),
             "GENSAL": ("T'do", "T''do", "T''qo", "H", "D", "Xd", "Xq", "X'd", "X''d", "Xl", "S(1.0)", "S(1.2)")}
    names["GENROE"] = names["GENROU"]  # GENROU with exponential saturation: the same fields
    need = names[rec.model]
    if len(rec.params) < len(need):
        raise PsseError(rec.path, rec.line, f"{rec.model} at bus {rec.bus} id {rec.id!r} has {len(rec.params)} "
                                            f"parameters, needs {len(need)} ({', '.join(need)})")
    p = dict(zip(need, rec.params))
    if rec.model == "GENCLS" and p["H"] == 0.0:  # PSS/E's infinite bus
        return INFINITE_BUS_H, p["D"], gen.zx
    if not p["H"] > 0:
        raise PsseError(rec.path, rec.line, f"{rec.model} at bus {rec.bus} id {rec.id!r}: field H must be > 0 s, "
                                            f"got {p['H']!r}")
    xdp = gen.zx if rec.model == "GENCLS" else p["X'd"]
    if not xdp > 0:
        field_name = "ZX (ZSORCE) of the generator" if rec.model == "GENCLS" else "X'd"
        raise PsseError(rec.path, rec.line, f"{rec.model} at bus {rec.bus} id {rec.id!r}: {field_name} must be > 0 "
                                            f"pu, got {xdp!r}")
    return p["H"], p["D"], xdp


def _notice(rec: DyrRecord, strict: bool, level: int, what: str) -> None:
    if strict:
        raise PsseError(rec.path, rec.line, f"{rec.model} at bus {rec.bus} id {rec.id!r} {what} (strict=True)")
    logger.log(level, "%s %s", rec.where(), what)


def from_psse(raw: Path | str, dyr: Path | str | None = None, *, name: str | None = None,
              gfm_sites: str | Sequence[int] = "load_buses", topologies: Mapping[str, Sequence[str]] | None = None,
              cases: Mapping[int, Sequence[tuple[int, str]]] | None = None, strict: bool = False,
              notices: int = logging.WARNING) -> Grid:
    """A grid from PSS/E files, by the stated rules (module docstring) where not given.

    Args:
        raw: The RAW file (v30, v32, v33 or v34).
        dyr: Its DYR file (a machine record, GENCLS, GENROU or GENSAL, for every generator
            in service); None: none (then every generator must have one: an error).
        name: The grid's name (default: the RAW's stem).
        gfm_sites: ``"load_buses"`` or bus numbers.
        topologies: Name -> branches out (``"from-to"``, ``"from-to#2"`` for a second circuit);
            default the N-1 rule, ``S1``..``S4``.
        cases: The Switching schedules; default those of the paper's whose topologies exist.
        strict: A DYR record we do not model is an error, not a warning.
        notices: The log level of the message each such record gets (the shipped grids' are INFO).

    Raises:
        PsseError: A file that cannot be read as a grid (the message names file, line, field).
        ValueError: A GFM site that is not a bus, an islanded network or topology, or a power
            flow that does not converge.
    """
    raw_rec = read_raw(raw)
    records = read_dyr(dyr) if dyr is not None else ()
    gfm_records = [r for r in records if r.model == "REGFMA1"]
    if gfm_records:  # GFMs written as generators with REGFMA1 records: sites, not machines
        sites_of = {(r.bus, r.id) for r in gfm_records}
        raw_rec = dataclasses.replace(raw_rec, generators=tuple(g for g in raw_rec.generators
                                                                if (g.bus, g.id) not in sites_of))
        records = tuple(r for r in records if (r.bus, r.id) not in sites_of)
        if isinstance(gfm_sites, str) and gfm_sites == "load_buses":
            gfm_sites = [r.bus for r in gfm_records]
    if topologies is None:
        topologies = _title_topologies(raw_rec)
    case, used = psse_case(raw_rec, records, strict=strict, notices=notices)
    if not is_connected(case, []):
        raise PsseError(raw_rec.path, None, "the network is not one piece: it has an island (every bus must be "
                                            "reached through branches in service)")
    base_power_flow(case, raw_rec.path)
    if isinstance(gfm_sites, str):
        if gfm_sites != "load_buses":
            raise ValueError(f"gfm_sites must be 'load_buses' or a list of bus numbers, got {gfm_sites!r}")
        sites = case.load_buses
    else:
        sites = tuple(int(b) for b in gfm_sites)
        for b in sites:
            if int(b) not in case.bus_index:
                raise ValueError(f"gfm_sites: bus {b} is not a bus of {raw_rec.path}")
    names = {a.number: a.name for a in raw_rec.areas}
    bus_area = {bu.number: names.get(bu.area, f"AREA{bu.area}") for bu in raw_rec.buses if bu.ide != 4}
    areas = tuple(dict.fromkeys(bus_area[b] for b in sorted(sites, key=lambda b: (bus_area[b], b))))
    areas = tuple(sorted(areas, key=lambda a: min(bu.area for bu in raw_rec.buses if bus_area.get(bu.number) == a)))
    trippable = trippable_lines(case)
    tops = dict(topologies) if topologies is not None else n1_topologies(case, trippable)
    tops = {k: tuple(v) for k, v in tops.items()}
    sched = ({k: tuple(v) for k, v in cases.items()} if cases is not None else
             {k: v for k, v in PAPER_CASES.items() if all(t in tops for _, t in v)})
    return Grid(name or Path(raw).stem, case, tuple(sites), tops, areas, bus_area, sched, trippable, used,
                source=f"{raw}" + (f" + {dyr}" if dyr is not None else ""))


def base_power_flow(case: Case, path: str = "", out: Sequence[int] = ()) -> np.ndarray:
    """The power flow of the case as given (generation as scheduled, no GFM; ``out``: branch
    rows out of service): its complex bus voltages [pu]; PsseError (naming ``path``) if it
    does not converge."""
    pg_bus = np.zeros(case.n_bus)
    np.add.at(pg_bus, [case.bus_index[b] for b in case.gen_bus], case.pg)
    try:
        pf = newton_power_flow(build_ybus(case, out), case.bus_type, case.v_set, pg_bus - case.p_load, -case.q_load)
    except PowerFlowError as err:
        raise PsseError(path, None, f"the power flow does not converge ({err})") from None
    return pf.V


def n1_topologies(case: Case, candidates: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """The stated rule: S1 all in service; S2 and S4 the most and second most loaded of the
    ``candidates`` (|P| in the S1 power flow) whose loss keeps the network connected and the
    power flow converging, each on a corridor of its own (a parallel circuit of a line
    already chosen is skipped); S3 S2 and the next such line, if that pair does too (else
    S2 and S4)."""
    V = base_power_flow(case, "")
    Y = build_ybus(case, [])
    flows = []
    for bid in candidates:
        k = case.branch_index(bid)
        f, t = case.bus_index[int(case.f_bus[k])], case.bus_index[int(case.t_bus[k])]
        flows.append((-abs((V[f] * np.conj(-Y[f, t] * (V[f] - V[t]))).real), bid))
    ok, corridors = [], set()
    for _, bid in sorted(flows):
        k = case.branch_index(bid)
        corridor = (min(int(case.f_bus[k]), int(case.t_bus[k])), max(int(case.f_bus[k]), int(case.t_bus[k])))
        if corridor in corridors:  # a parallel circuit of a line already chosen: the same outage again
            continue
        try:
            base_power_flow(case, "", [k])
        except PsseError:
            continue
        ok.append(bid)
        corridors.add(corridor)
        if len(ok) == 3:
            break
    tops: dict[str, tuple[str, ...]] = {"S1": ()}
    if ok:
        tops["S2"] = (ok[0],)
    for third in ok[2:3] + ok[1:2]:
        pair = [case.branch_index(ok[0]), case.branch_index(third)]
        if is_connected(case, pair):
            try:
                base_power_flow(case, "", pair)
            except PsseError:
                continue
            tops["S3"] = (ok[0], third)
            break
    if len(ok) >= 2:
        tops["S4"] = (ok[1],)
    return dict(sorted(tops.items()))


# -- export -------------------------------------------------------------------------------------------
#: The marker of the RAW title line that carries a written grid's topologies.
_TOPOLOGY_TITLE = "gfm_env topologies:"
#: REGFM_A1's DYR record in PSS/E 36 (``REGFMA1``): its ICONs, then its CONs, in order.
REGFMA1_ICONS = ("Vflag", "QVflag")
REGFMA1_CONS = ("TPf", "TQf", "TVf", "Imax", "Emax", "Emin", "Pmax", "Pmin", "Qmax", "Qmin", "mp", "mq", "kppmax",
                "kipmax", "kpqmax", "kiqmax", "kpv", "kiv")


def _exact(target: float, guess: float, reads: Callable[[float], float]) -> float:
    """A float ``v`` near ``guess`` with ``reads(v) == target`` exactly (``reads``: the reader's
    own per-unit rule), so that a written file reads back to the same numbers."""
    up = down = float(guess)
    for _ in range(64):
        for v in (up, down):
            if reads(v) == target:
                return v
        up, down = float(np.nextafter(up, np.inf)), float(np.nextafter(down, -np.inf))
    return float(guess)


def write_psse(grid: Grid, raw: Path | str, dyr: Path | str, config: Any = None, gfms: bool = True,
               classical: bool = False) -> tuple[Path, Path]:
    """Write ``grid`` as RAW v33 and DYR, so that a user with PSS/E can rerun its cases.

    The synchronous machines are written with their DYR records (the classical data as
    ``GENCLS``, with X'd as the source reactance, when the grid has none); every GFM is a
    generator at its site with MBASE its rating, ZSORCE Re + jXe on that base and PG its
    dispatch, and a PSS/E 36 ``REGFMA1`` record (``bus 'REGFMA1' id Vflag QVflag TPf TQf TVf
    Imax Emax Emin Pmax Pmin Qmax Qmin mp mq kppmax kipmax kpqmax kiqmax kpv kiv /``) of
    ``config`` (a :class:`~gfm_env.parameters.ModelConfig`; default the current one). The
    model's P-measurement delay (``p_avg_cycles``, ``p_delay``) has no REGFMA1 field and is
    not written. The topologies go in the second title line. :func:`from_psse` reads the
    files back into the same grid (the same data hash). ``gfms=False`` leaves the GFMs out
    (the synchronous grid alone, for a tool without REGFMA1); ``classical=True`` writes every
    machine as the classical model the simulator runs (``GENCLS``, X'd as ZSORCE, H and D of
    the grid, its other DYR records left out).
    """
    from gfm_env.parameters import ModelConfig
    from gfm_env.psse import (
        Area,
        Branch,
        Bus,
        DyrRecord,
        FixedShunt,
        Generator,
        Load,
        Raw,
        Transformer,
        write_dyr,
        write_raw,
    )

    cfg = config if config is not None else ModelConfig()
    c, sb = grid.case, 100.0
    numbers = {a: k + 1 for k, a in enumerate(dict.fromkeys([*grid.areas, *grid.bus_area.values()]))}
    ide = {SLACK: 3, PV: 2, PQ: 1}
    buses = tuple(Bus(int(n), str(n), 100.0, ide[int(t)], numbers[grid.bus_area[int(n)]], 1, float(v), 0.0)
                  for n, t, v in zip(c.bus, c.bus_type, c.v_set))
    def mw(value: float) -> float:  # a pu value as MW that reads back (the rule: MW / SBASE)
        return _exact(float(value), float(value) * sb, lambda v: (v + 0.0 + 0.0) / sb)

    loads = tuple(Load(int(n), "1", 1, numbers[grid.bus_area[int(n)]], mw(p), mw(q), 0.0, 0.0, 0.0, 0.0)
                  for n, p, q in zip(c.bus, c.p_load, c.q_load) if p != 0 or q != 0)
    gs = np.zeros(c.n_bus) if c.gs is None else c.gs
    bs = np.zeros(c.n_bus) if c.bs is None else c.bs
    shunts = tuple(FixedShunt(int(n), "1", 1, _exact(float(g), float(g) * sb, lambda v: 0.0 + v / sb),
                              _exact(float(b), float(b) * sb, lambda v: 0.0 + v / sb))
                   for n, g, b in zip(c.bus, gs, bs) if g != 0 or b != 0)
    transformer = transformer_flags(c)
    branches = tuple(Branch(int(f), int(t), "1", float(r), float(x), float(b), 0.0, 0.0, 0.0, 0.0, 1)
                     for f, t, r, x, b, tr in zip(c.f_bus, c.t_bus, c.r, c.x, c.b, transformer) if not tr)
    transformers = tuple(Transformer(int(f), int(t), "1", 1, 1, 1, 0.0, 0.0, 1, float(r), float(x), sb, float(tap),
                                     0.0, 0.0, 1.0, 0.0)
                         for f, t, r, x, b, tap, tr in zip(c.f_bus, c.t_bus, c.r, c.x, c.b, c.tap, transformer) if tr)
    records = {} if classical else {(r.bus, r.id): r for r in grid.dyr if r.model in MODELED}
    gens, dyr_out = [], []
    for k, (n, mva, H, D, xdp, pg) in enumerate(zip(c.gen_bus, c.gen_mva, c.H, c.D, c.xd_p, c.pg)):
        gid = c.gen_id[k] if c.gen_id is not None else "1"
        vs = float(c.v_set[c.bus_index[int(n)]])
        own = records.get((int(n), gid))
        mva = float(mva)
        if own is None or own.model == "GENCLS":  # X'd is the source reactance (the reader's rule: ZX SBASE / MBASE)
            zx = _exact(float(xdp), float(xdp) * mva / sb, lambda v, m=mva: v * (sb / m))
        else:  # ZSORCE is X''d (GENROU's and GENROE's 11th, GENSAL's 9th parameter)
            zx = own.params[10 if own.model in ("GENROU", "GENROE") else 8]
        zr = float(c.gen_ra[k]) if c.gen_ra is not None and not classical else 0.0  # a classical machine has no R
        gens.append(Generator(int(n), gid, mw(pg), 0.0, 9999.0, -9999.0, vs, 0, mva, zr, zx, 0.0, 0.0, 1.0, 1))
        if own is None:  # H and D on the machine base (the rule: H MBASE / SBASE)
            on_machine = tuple(_exact(float(v), float(v) * sb / mva, lambda x, m=mva: x * (m / sb)) for v in (H, D))
            own = DyrRecord(int(n), "GENCLS", gid, on_machine)
        dyr_out.append(own)
    dyr_out += [] if classical else [r for r in grid.dyr if r.model not in MODELED]
    g = cfg.gfm
    rating = cfg.sizing.rating_factor * np.abs(c.p_load + 1j * c.q_load)[[c.bus_index[b] for b in grid.gfm_buses]]
    mp = np.broadcast_to(np.asarray(g.mp, float), (grid.n_gfm,))
    for k, (n, s_rated) in enumerate(zip(grid.gfm_buses, rating) if gfms else ()):
        gens.append(Generator(int(n), "GF", float(cfg.sizing.dispatch * s_rated * sb), 0.0, g.Qmax * s_rated * sb,
                              g.Qmin * s_rated * sb, float(c.v_set[c.bus_index[n]]), 0, float(s_rated * sb), g.Re,
                              g.Xe, 0.0, 0.0, 1.0, 1))
        cons = {"TPf": g.TPf, "TQf": g.TQf, "TVf": g.TVf, "Imax": g.Imax, "Emax": g.Emax, "Emin": g.Emin,
                "Pmax": g.Pmax, "Pmin": g.Pmin, "Qmax": g.Qmax, "Qmin": g.Qmin, "mp": float(mp[k]), "mq": g.mq,
                "kppmax": g.kppmax, "kipmax": g.kipmax, "kpqmax": g.kpqmax, "kiqmax": g.kiqmax, "kpv": g.kpv,
                "kiv": g.kiv}
        dyr_out.append(DyrRecord(int(n), "REGFMA1", "GF", (1.0, 1.0, *(float(cons[k]) for k in REGFMA1_CONS))))
    topologies = "; ".join(f"{name}={','.join(out)}" for name, out in grid.topologies.items())
    areas = tuple(Area(k, a) for a, k in numbers.items())
    title = (f"{grid.name}: written by gfm_env from {grid.source or 'a Grid'}"[:80], f"{_TOPOLOGY_TITLE} {topologies}")
    case_raw = Raw(str(raw), 33, sb, 60.0, title, buses, loads, shunts, tuple(gens), branches, transformers, (), areas)
    return write_raw(case_raw, raw), write_dyr(dyr_out, dyr)


def _title_topologies(raw: Raw) -> dict[str, tuple[str, ...]] | None:
    """The topologies a RAW written by :func:`write_psse` carries in its title, or None."""
    for line in raw.title:
        if line.startswith(_TOPOLOGY_TITLE):
            out = {}
            for item in line[len(_TOPOLOGY_TITLE):].split(";"):
                name, _, branches = item.strip().partition("=")
                out[name] = tuple(b for b in branches.split(",") if b)
            return out
    return None


# -- shipped grids ----------------------------------------------------------------------------------
def _packaged(folder: str, raw: str, dyr: str, name: str, **kwargs: Any) -> Callable[[], Grid]:
    def load() -> Grid:
        base = resources.files("gfm_env.grids") / folder
        with resources.as_file(base / raw) as r, resources.as_file(base / dyr) as d:
            grid = from_psse(r, d, name=name, notices=logging.INFO, **kwargs)
        return dataclasses.replace(grid, source=f"gfm_env/grids/{folder}/{raw} + {dyr}", _hash="")
    return load


#: The shipped grids, by name (each a loader; :func:`get_grid` caches them).
GRIDS: dict[str, Callable[[], Grid]] = {
    "ieee68": ieee68,
    "ieee68_tf": _packaged("ieee68_tf", "ieee68_tf.raw", "ieee68_tf.dyr", "ieee68_tf",
                           topologies=dict(paper.TOPOLOGIES)),  # the Task-Force case has the 68-bus numbering
    "ieee39": _packaged("ieee39", "ieee39.raw", "ieee39.dyr", "ieee39"),
    "kundur": _packaged("kundur", "kundur.raw", "kundur.dyr", "kundur"),
}


def get_grid(name: str = DEFAULT_GRID) -> Grid:
    """A shipped grid by name (cached: one object per name).

    Raises:
        ValueError: An unknown name; the message lists the shipped ones.
    """
    if name not in GRIDS:
        raise ValueError(f"grid must be one of {sorted(GRIDS)} or a gfm_env.grid.Grid (Grid.from_psse reads your own "
                         f"files), got {name!r}")
    return _shipped(name)


@functools.cache
def _shipped(name: str) -> Grid:
    return GRIDS[name]()


def as_grid(grid: str | Grid | None) -> Grid:
    """The :class:`Grid` a configuration names (None: the default)."""
    if grid is None:
        return get_grid(DEFAULT_GRID)
    if isinstance(grid, Grid):
        return grid
    if isinstance(grid, str):
        return get_grid(grid)
    raise TypeError(f"grid must be a grid name {sorted(GRIDS)} or a gfm_env.grid.Grid, got {type(grid).__name__}")


def is_default(grid: str | Grid | None) -> bool:
    """Whether ``grid`` is the default 68-bus of the tables (so it leaves every hash as it was)."""
    if grid is None or grid == DEFAULT_GRID:
        return True
    return isinstance(grid, Grid) and grid.name == DEFAULT_GRID and grid.data_hash == get_grid().data_hash


__all__ = ["Grid", "GRIDS", "DEFAULT_GRID", "PAPER_CASES", "get_grid", "as_grid", "is_default", "from_psse",
           "psse_case", "ieee68", "n1_topologies", "trippable_lines", "nearest_generator_areas"]
