"""The IEEE 16-machine 68-bus case: tables loaded into frozen arrays.

The numbers come from ``gfm_env/data/`` (IEEE PES Task-Force numbering, 100 MVA base,
60 Hz); see that folder's README for sources and caveats. Everything here is data: the
physics lives in :mod:`gfm_env.network`, :mod:`gfm_env.devices` and
:mod:`gfm_env.simulator`.
"""

from __future__ import annotations

import csv
import functools
from dataclasses import dataclass
from importlib import resources

import numpy as np

S_BASE_MVA = 100.0
F_NOM_HZ = 60.0
OMEGA_B = 2.0 * np.pi * F_NOM_HZ  # [rad/s]

SLACK, PV, PQ = 1, 2, 3


@dataclass(frozen=True, eq=False)
class Case:
    """The 68-bus tables as arrays (all per unit on the 100 MVA system base).

    Buses are addressed by their Task-Force number (1..68); ``bus_index`` maps a number to
    its row. Branches keep the file order; ``branch_id`` names each as ``"from-to"``.

    Attributes:
        bus: Bus numbers, shape (68,).
        bus_type: 1 slack, 2 PV, 3 PQ.
        v_set: Voltage set-point of PV/slack buses [pu].
        p_load, q_load: Bus load [pu].
        f_bus, t_bus: Branch end buses (numbers); the tap sits at ``f_bus``.
        r, x, b: Branch series resistance, reactance and total charging [pu].
        tap: Off-nominal ratio at ``f_bus`` (1.0 for lines).
        gen_bus: Bus of each of the 16 generators.
        gen_mva: Machine MVA base (200 for G13 and G16).
        H: Inertia constant on the system base [s].
        D: Damping on the system base [pu power / pu speed].
        xd_p: Transient reactance x'd on the system base [pu].
        pg: Scheduled generation [pu].
        gs, bs: Bus shunt conductance and susceptance [pu] (None: no shunts, as in the tables).
        ckt: Branch circuit ids (None: one circuit per bus pair, as in the tables).
        transformer: Which branches are transformers (None: those with a tap or no charging).
        gen_id: Generator ids (PSS/E's machine id; None: one machine per bus).
        gen_ra: Armature resistance of each machine on its own base [pu] (PSS/E's ZSORCE R:
            the detailed machines' stator resistance; None: 0). Classical machines ignore it.
    """

    bus: np.ndarray
    bus_type: np.ndarray
    v_set: np.ndarray
    p_load: np.ndarray
    q_load: np.ndarray
    f_bus: np.ndarray
    t_bus: np.ndarray
    r: np.ndarray
    x: np.ndarray
    b: np.ndarray
    tap: np.ndarray
    gen_bus: np.ndarray
    gen_mva: np.ndarray
    H: np.ndarray
    D: np.ndarray
    xd_p: np.ndarray
    pg: np.ndarray
    gs: np.ndarray | None = None
    bs: np.ndarray | None = None
    ckt: tuple[str, ...] | None = None
    transformer: np.ndarray | None = None
    gen_id: tuple[str, ...] | None = None
    gen_ra: np.ndarray | None = None

    @property
    def n_bus(self) -> int:
        return len(self.bus)

    @property
    def n_gen(self) -> int:
        return len(self.gen_bus)

    @functools.cached_property
    def bus_index(self) -> dict[int, int]:
        return {int(n): i for i, n in enumerate(self.bus)}

    @functools.cached_property
    def load_buses(self) -> tuple[int, ...]:
        """The 35 buses with a non-zero load, in ascending order (they host the GFMs)."""
        return tuple(int(n) for n in self.bus[self.p_load != 0.0])

    @functools.cached_property
    def branch_ids(self) -> tuple[str, ...]:
        """``"from-to"`` per branch; a second (third, ...) circuit between the same buses is
        ``"from-to#2"`` (``#3``, ...), in file order."""
        seen: dict[tuple[int, int], int] = {}
        out = []
        for f, t in zip(self.f_bus, self.t_bus):
            key = (min(int(f), int(t)), max(int(f), int(t)))
            seen[key] = seen.get(key, 0) + 1
            out.append(f"{f}-{t}" + (f"#{seen[key]}" if seen[key] > 1 else ""))
        return tuple(out)

    @property
    def name(self) -> str:
        return f"{self.n_bus}-bus case"

    def branch_index(self, branch: str | tuple[int, int]) -> int:
        """Row of a branch given as ``"26-28"`` or ``(26, 28)`` (either orientation); the
        k-th circuit between the same buses as ``"26-28#k"``.

        Raises:
            ValueError: The branch is not in the case.
        """
        circuit = 1
        if isinstance(branch, str):
            text, _, k = branch.partition("#")
            try:
                a, b = (int(s) for s in text.split("-"))
                circuit = int(k) if k else 1
            except ValueError:
                raise ValueError(f"branch {branch!r} must be written 'from-to', e.g. '26-28' (a second circuit: "
                                 "'26-28#2')") from None
        else:
            a, b = (int(v) for v in branch)
        hits = np.flatnonzero(
            ((self.f_bus == a) & (self.t_bus == b)) | ((self.f_bus == b) & (self.t_bus == a))
        )
        if len(hits) < circuit or circuit < 1:
            raise ValueError(f"branch {a}-{b}{'#' + str(circuit) if circuit > 1 else ''} is not in the "
                             f"{self.name} ({len(self.f_bus)} branches, e.g. {self.branch_ids[0]!r})")
        return int(hits[circuit - 1])

    def check_bus(self, bus: int, name: str = "bus") -> int:
        """Row of bus number ``bus``; raises ValueError naming ``name`` if unknown."""
        try:
            return self.bus_index[int(bus)]
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"{name}={bus!r} is not a bus of the {self.name} "
                             f"({int(self.bus.min())}..{int(self.bus.max())})") from None


def _read(name: str) -> list[dict[str, str]]:
    text = resources.files("gfm_env.data").joinpath(name).read_text()
    return list(csv.DictReader(text.splitlines()))


def _col(rows: list[dict[str, str]], key: str, dtype: type = float) -> np.ndarray:
    return np.array([dtype(float(r[key])) for r in rows])


@functools.cache
def load_case68() -> Case:
    """Load the packaged 68-bus tables (cached; the arrays are read-only)."""
    bus = _read("bus.csv")
    br = _read("branch.csv")
    gen = _read("gen.csv")
    case = Case(
        bus=_col(bus, "bus", int),
        bus_type=_col(bus, "type", int),
        v_set=_col(bus, "V_pu"),
        p_load=_col(bus, "Pl_pu"),
        q_load=_col(bus, "Ql_pu"),
        f_bus=_col(br, "from_bus", int),
        t_bus=_col(br, "to_bus", int),
        r=_col(br, "r_pu"),
        x=_col(br, "x_pu"),
        b=_col(br, "b_pu"),
        tap=_col(br, "tap"),
        gen_bus=_col(gen, "bus", int),
        gen_mva=_col(gen, "mva_base"),
        H=_col(gen, "H_sys_s"),
        D=_col(gen, "D_sys_pu"),
        xd_p=_col(gen, "xd_p_sys_pu"),
        pg=_col(gen, "Pg_pu"),
    )
    for value in vars(case).values():
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
    return case


def reference_power_flow() -> dict[str, np.ndarray]:
    """The packaged Newton power-flow solution (constant-power loads, no GFM dispatch).

    Returns:
        ``V`` [pu], ``angle_deg`` [deg], ``Pg`` and ``Qg`` [pu] per bus, in bus order.
    """
    rows = _read("pf_solution_computed.csv")
    return {
        "V": _col(rows, "V_pu"),
        "angle_deg": _col(rows, "angle_deg"),
        "Pg": _col(rows, "Pg_pu"),
        "Qg": _col(rows, "Qg_pu"),
    }
