"""PSS/E files: RAW (v30, v32, v33, v34) and DYR read into plain records, and written (RAW v33, DYR).

A reader of our own: no permissive, maintained library reads DYR, and ANDES (GPL-3) is a
test-time oracle here only (``tests/test_psse.py`` compares every field with ANDES 2.0.0's
parser on the cases it loads). What is read:

- RAW: the case identification (base MVA, version, frequency, titles), buses, loads,
  fixed shunts (v31 on; v30 holds them in the bus record), generators, branches,
  two-winding transformers, areas and switched shunts; every other block is skipped.
- DYR: every record by model name: bus, ``'MODEL'``, id and the numbers to its ``/``
  (records may span lines). :data:`MODELED` says which we use (:mod:`gfm_env.grid`).

Records keep PSS/E's own units (MW, Mvar, kV, pu on the base PSS/E states). The per-unit
rules that turn them into the system-base arrays of a :class:`~gfm_env.case68.Case` are
:func:`gfm_env.grid.psse_case`'s, written down there in one place.

Bad input is a :class:`PsseError` naming the file, the line and the field: a version we
do not read, a truncated file (a block without its ``0`` terminator), a record with too
few fields or a field that is not a number.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

logger = logging.getLogger(__name__)

#: RAW versions read.
VERSIONS = (30, 32, 33, 34)
#: DYR models the grid takes (GENROU, GENROE and GENSAL by their classical part: H, D, X'd).
MODELED = ("GENCLS", "GENROU", "GENSAL", "GENROE")


class PsseError(ValueError):
    """A PSS/E file that cannot be read as it is; the message names the file, line and field."""

    def __init__(self, path: Path | str, line: int | None, message: str):
        where = f"{path}" + (f", line {line}" if line else "")
        super().__init__(f"{where}: {message}")
        self.path, self.line = str(path), line


@dataclass(frozen=True)
class Bus:
    number: int
    name: str
    base_kv: float
    ide: int
    area: int
    zone: int
    vm: float
    va_deg: float
    gl_mw: float = 0.0  # v30 only: the bus's shunt (later versions hold it in the fixed shunts)
    bl_mvar: float = 0.0
    line: int = 0


@dataclass(frozen=True)
class Load:
    bus: int
    id: str
    status: int
    area: int
    pl: float
    ql: float
    ip: float
    iq: float
    yp: float
    yq: float
    line: int = 0


@dataclass(frozen=True)
class FixedShunt:
    bus: int
    id: str
    status: int
    gl: float
    bl: float
    line: int = 0


@dataclass(frozen=True)
class Generator:
    bus: int
    id: str
    pg: float
    qg: float
    qt: float
    qb: float
    vs: float
    ireg: int
    mbase: float
    zr: float
    zx: float
    rt: float
    xt: float
    gtap: float
    status: int
    line: int = 0


@dataclass(frozen=True)
class Branch:
    i: int
    j: int
    ckt: str
    r: float
    x: float
    b: float
    gi: float
    bi: float
    gj: float
    bj: float
    status: int
    line: int = 0


@dataclass(frozen=True)
class Transformer:
    """A two-winding transformer (its four records)."""

    i: int
    j: int
    ckt: str
    cw: int
    cz: int
    cm: int
    mag1: float
    mag2: float
    status: int
    r12: float
    x12: float
    sbase12: float
    windv1: float
    nomv1: float
    ang1: float
    windv2: float
    nomv2: float
    line: int = 0


@dataclass(frozen=True)
class SwitchedShunt:
    bus: int
    status: int
    binit: float
    line: int = 0


@dataclass(frozen=True)
class Area:
    number: int
    name: str
    line: int = 0


@dataclass(frozen=True)
class Raw:
    """A RAW file's records (PSS/E units)."""

    path: str
    version: int
    sbase: float
    frequency: float
    title: tuple[str, str]
    buses: tuple[Bus, ...]
    loads: tuple[Load, ...]
    shunts: tuple[FixedShunt, ...]
    generators: tuple[Generator, ...]
    branches: tuple[Branch, ...]
    transformers: tuple[Transformer, ...]
    switched_shunts: tuple[SwitchedShunt, ...]
    areas: tuple[Area, ...]


@dataclass(frozen=True)
class DyrRecord:
    """One DYR record: a model at a machine (bus, id), its numbers in PSS/E's order."""

    bus: int
    model: str
    id: str
    params: tuple[float, ...]
    path: str = ""
    line: int = 0

    def where(self) -> str:
        return f"{self.path}, line {self.line}: {self.model} at bus {self.bus} id {self.id!r}"


# -- tokens --------------------------------------------------------------------------------------
def tokens(text: str) -> list[str]:
    """The fields of a RAW or DYR line: separated by a comma or by blanks (blanks around a
    comma are one separator), quoted strings kept whole without their quotes, everything
    from a ``/`` outside quotes a comment. An empty field (two commas) is ``""``, which a
    reader takes as PSS/E's default."""
    fields: list[str] = []
    cur: str | None = None
    after_comma = False
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c in "'\"":
            end = text.find(c, i + 1)
            end = n if end < 0 else end
            cur = (cur or "") + text[i + 1:end]
            i = end + 1
        elif c == "/":
            break
        elif c == ",":
            fields.append("" if cur is None else cur.strip())
            cur, after_comma, i = None, True, i + 1
        elif c in " \t\r\n":
            j = i
            while j < n and text[j] in " \t\r\n":
                j += 1
            if cur is not None:
                fields.append(cur.strip())
                cur, after_comma = None, False
                if j < n and text[j] == ",":  # "a , b": the blanks and the comma are one separator
                    j, after_comma = j + 1, True
            i = j
        else:
            cur, after_comma, i = (cur or "") + c, False, i + 1
    if cur is not None:
        fields.append(cur.strip())
    elif after_comma:
        fields.append("")
    return fields


def _slash(text: str) -> bool:
    """Whether ``text`` holds a ``/`` outside quotes (the end of a DYR record)."""
    quote = None
    for c in text:
        if quote:
            quote = None if c == quote else quote
        elif c in "'\"":
            quote = c
        elif c == "/":
            return True
    return False


class _Lines:
    """A file's lines with their numbers, read one record at a time."""

    def __init__(self, path: Path):
        self.path = Path(path)
        try:
            self.lines = self.path.read_text(errors="replace").splitlines()
        except OSError as err:
            raise PsseError(path, None, f"cannot be read ({err.strerror or err})") from None
        self.k = 0

    def next(self, what: str) -> tuple[int, str]:
        while self.k < len(self.lines):
            self.k += 1
            text = self.lines[self.k - 1]
            if text.strip().startswith("@!"):  # a v34 column header
                continue
            return self.k, text
        raise PsseError(self.path, len(self.lines), f"ends inside the {what} (truncated: no '0' ends that block)")


def _num(path: Path, line: int, fields: list[str], k: int, name: str, default: float | None = None) -> float:
    if k >= len(fields) or fields[k] == "":
        if default is None:
            raise PsseError(path, line, f"field {name} (number {k + 1}) is missing")
        return float(default)
    try:
        return float(fields[k])
    except ValueError:
        raise PsseError(path, line, f"field {name} (number {k + 1}) must be a number, got {fields[k]!r}") from None


def _int(path: Path, line: int, fields: list[str], k: int, name: str, default: int | None = None) -> int:
    value = _num(path, line, fields, k, name, default)
    if value != int(value):
        raise PsseError(path, line, f"field {name} (number {k + 1}) must be an integer, got {fields[k]!r}")
    return int(value)


def _str(fields: list[str], k: int, default: str = "") -> str:
    return fields[k].strip() if k < len(fields) and fields[k] != "" else default


def _end(fields: list[str]) -> bool:
    """A block's terminator: the record ``0`` (``Q`` ends the file)."""
    return len(fields) >= 1 and fields[0] in ("0", "Q") and (len(fields) == 1 or fields[0] == "Q")


#: Block order after the bus data, per version. A name that is not one of ``read_raw``'s
#: record kinds is a section read past (bookkeeping: zones, owners, transfers, line
#: groupings, impedance tables); one with a leading "-" carries power or changes the topology
#: (DC links, FACTS, switching devices), so a record in it is an error, not a silent drop.
_BLOCKS = {
    32: ("load", "fshunt", "gen", "branch", "transf", "area", "-two-terminal DC", "-VSC DC", "impedance correction",
         "-multi-terminal DC", "multi-section line", "zone", "inter-area transfer", "owner", "-FACTS device",
         "swshunt"),
    34: ("load", "fshunt", "gen", "branch", "-system switching device", "transf", "area", "-two-terminal DC",
         "-VSC DC", "impedance correction", "-multi-terminal DC", "multi-section line", "zone", "inter-area transfer",
         "owner", "-FACTS device", "swshunt"),
}
_BLOCKS[33] = _BLOCKS[32]
_BLOCKS[30] = ("load", "gen", "branch", "transf", "area", "-two-terminal DC", "-VSC DC", "swshunt")


def read_raw(path: Path | str) -> Raw:
    """The records of a RAW file (v30, v32, v33 or v34).

    Raises:
        PsseError: An unread version, a truncated file, a missing or malformed field.
    """
    path = Path(path)
    src = _Lines(path)
    line, text = src.next("case identification")
    head = tokens(text)
    sbase = _num(path, line, head, 1, "SBASE")
    version = _int(path, line, head, 2, "REV", 33) if len(head) > 2 and head[2] != "" else 33
    if version not in VERSIONS:
        raise PsseError(path, line, f"RAW version {version} is not read (we read {', '.join(map(str, VERSIONS))})")
    frequency = _num(path, line, head, 5, "BASFRQ", 60.0)
    if not sbase > 0:
        raise PsseError(path, line, f"field SBASE must be > 0 MVA, got {sbase!r}")
    title = (src.next("title")[1].strip(), src.next("title")[1].strip())
    if version == 34:  # system-wide data, ended by its own 0 record
        while not _end(tokens(src.next("system-wide data")[1])):
            pass
    records: dict[str, list] = {k: [] for k in ("bus", "load", "fshunt", "gen", "branch", "transf", "area",
                                                "swshunt")}
    for block in ("bus", *_BLOCKS[version]):
        what = f"{block.lstrip('-')} data"
        while True:
            line, text = src.next(what)
            f = tokens(text)
            if _end(f):
                break
            if not f:
                continue
            if block == "transf":
                rows = [(line, f)] + [_next_tokens(src, what) for _ in range(3)]
                if _int(path, line, f, 2, "K", 0) != 0:
                    raise PsseError(path, line, "three-winding transformers are not read (convert it to a star of "
                                                "two-winding ones)")
                records["transf"].append(_transformer(path, version, rows))
            elif block in records:
                records[block].append(_RECORD[block](path, version, line, f))
            elif block.startswith("-"):
                raise PsseError(path, line, f"{block[1:]} data are not read (they change the power flow); take the "
                                            f"records out, or model them as loads or generators at their buses")
    return Raw(str(path), version, sbase, frequency, title, tuple(records["bus"]), tuple(records["load"]),
               tuple(records["fshunt"]), tuple(records["gen"]), tuple(records["branch"]), tuple(records["transf"]),
               tuple(records["swshunt"]), tuple(records["area"]))


def _next_tokens(src: _Lines, what: str) -> tuple[int, list[str]]:
    line, text = src.next(what)
    return line, tokens(text)


def _bus(path: Path, version: int, line: int, f: list[str]) -> Bus:
    if version == 30:  # I, 'NAME', BASKV, IDE, GL, BL, AREA, ZONE, VM, VA, OWNER
        return Bus(_int(path, line, f, 0, "I"), _str(f, 1), _num(path, line, f, 2, "BASKV"),
                   _int(path, line, f, 3, "IDE"), _int(path, line, f, 6, "AREA", 1), _int(path, line, f, 7, "ZONE", 1),
                   _num(path, line, f, 8, "VM", 1.0), _num(path, line, f, 9, "VA", 0.0),
                   _num(path, line, f, 4, "GL", 0.0), _num(path, line, f, 5, "BL", 0.0), line)
    # I, 'NAME', BASKV, IDE, AREA, ZONE, OWNER, VM, VA, ...
    return Bus(_int(path, line, f, 0, "I"), _str(f, 1), _num(path, line, f, 2, "BASKV"), _int(path, line, f, 3, "IDE"),
               _int(path, line, f, 4, "AREA", 1), _int(path, line, f, 5, "ZONE", 1), _num(path, line, f, 7, "VM", 1.0),
               _num(path, line, f, 8, "VA", 0.0), line=line)


def _load(path: Path, version: int, line: int, f: list[str]) -> Load:
    # I, ID, STATUS, AREA, ZONE, PL, QL, IP, IQ, YP, YQ, OWNER, ... (the same first 12 in every version)
    return Load(_int(path, line, f, 0, "I"), _str(f, 1, "1"), _int(path, line, f, 2, "STATUS", 1),
                _int(path, line, f, 3, "AREA", 1), *(_num(path, line, f, k, n, 0.0) for k, n in
                                                    zip(range(5, 11), ("PL", "QL", "IP", "IQ", "YP", "YQ"))), line)


def _fshunt(path: Path, version: int, line: int, f: list[str]) -> FixedShunt:
    # I, ID, STATUS, GL, BL
    return FixedShunt(_int(path, line, f, 0, "I"), _str(f, 1, "1"), _int(path, line, f, 2, "STATUS", 1),
                      _num(path, line, f, 3, "GL", 0.0), _num(path, line, f, 4, "BL", 0.0), line)


def _gen(path: Path, version: int, line: int, f: list[str]) -> Generator:
    # I, ID, PG, QG, QT, QB, VS, IREG, [NREG (v34)], MBASE, ZR, ZX, RT, XT, GTAP, STAT, ...
    s = 1 if version == 34 else 0
    n = _num
    return Generator(_int(path, line, f, 0, "I"), _str(f, 1, "1"), n(path, line, f, 2, "PG", 0.0),
                     n(path, line, f, 3, "QG", 0.0), n(path, line, f, 4, "QT", 9999.0),
                     n(path, line, f, 5, "QB", -9999.0),
                     n(path, line, f, 6, "VS", 1.0), _int(path, line, f, 7, "IREG", 0),
                     n(path, line, f, 8 + s, "MBASE", 100.0), n(path, line, f, 9 + s, "ZR", 0.0),
                     n(path, line, f, 10 + s, "ZX", 1.0), n(path, line, f, 11 + s, "RT", 0.0),
                     n(path, line, f, 12 + s, "XT", 0.0), n(path, line, f, 13 + s, "GTAP", 1.0),
                     _int(path, line, f, 14 + s, "STAT", 1), line)


def _branch(path: Path, version: int, line: int, f: list[str]) -> Branch:
    # I, J, CKT, R, X, B, RATEA, RATEB, RATEC, GI, BI, GJ, BJ, ST, ...;
    # v34: I, J, CKT, R, X, B, 'NAME', RATE1..RATE12, GI, BI, GJ, BJ, ST, ...
    s = 10 if version == 34 else 0
    return Branch(_int(path, line, f, 0, "I"), abs(_int(path, line, f, 1, "J")), _str(f, 2, "1"),
                  _num(path, line, f, 3, "R", 0.0), _num(path, line, f, 4, "X"), _num(path, line, f, 5, "B", 0.0),
                  *(_num(path, line, f, k + s, n, 0.0) for k, n in zip(range(9, 13), ("GI", "BI", "GJ", "BJ"))),
                  _int(path, line, f, 13 + s, "ST", 1), line)


def _transformer(path: Path, version: int, rows: list[tuple[int, list[str]]]) -> Transformer:
    (l1, f1), (l2, f2), (l3, f3), (l4, f4) = rows
    # 1: I, J, K, CKT, CW, CZ, CM, MAG1, MAG2, NMETR, 'NAME', STAT, ...; 2: R1-2, X1-2, SBASE1-2;
    # 3: WINDV1, NOMV1, ANG1, ...; 4: WINDV2, NOMV2
    return Transformer(_int(path, l1, f1, 0, "I"), _int(path, l1, f1, 1, "J"), _str(f1, 3, "1"),
                       _int(path, l1, f1, 4, "CW", 1), _int(path, l1, f1, 5, "CZ", 1), _int(path, l1, f1, 6, "CM", 1),
                       _num(path, l1, f1, 7, "MAG1", 0.0), _num(path, l1, f1, 8, "MAG2", 0.0),
                       _int(path, l1, f1, 11, "STAT", 1), _num(path, l2, f2, 0, "R1-2", 0.0),
                       _num(path, l2, f2, 1, "X1-2"), _num(path, l2, f2, 2, "SBASE1-2", 100.0),
                       _num(path, l3, f3, 0, "WINDV1", 1.0), _num(path, l3, f3, 1, "NOMV1", 0.0),
                       _num(path, l3, f3, 2, "ANG1", 0.0), _num(path, l4, f4, 0, "WINDV2", 1.0),
                       _num(path, l4, f4, 1, "NOMV2", 0.0), l1)


def _area(path: Path, version: int, line: int, f: list[str]) -> Area:
    # I, ISW, PDES, PTOL, 'ARNAME'
    return Area(_int(path, line, f, 0, "I"), _str(f, 4, f"AREA{_str(f, 0)}"), line)


def _swshunt(path: Path, version: int, line: int, f: list[str]) -> SwitchedShunt:
    # v30: I, MODSW, VSWHI, VSWLO, SWREM, RMPCT, 'RMIDNT', BINIT, ...
    # v32/v33: I, MODSW, ADJM, STAT, VSWHI, VSWLO, SWREM, RMPCT, 'RMIDNT', BINIT, ...
    # v34: I, 'ID', MODSW, ADJM, STAT, VSWHI, VSWLO, SWREG, NREG, RMPCT, 'RMIDNT', BINIT, ...
    if version == 30:
        return SwitchedShunt(_int(path, line, f, 0, "I"), 1, _num(path, line, f, 7, "BINIT", 0.0), line)
    if version == 34:
        return SwitchedShunt(_int(path, line, f, 0, "I"), _int(path, line, f, 4, "STAT", 1),
                             _num(path, line, f, 11, "BINIT", 0.0), line)
    return SwitchedShunt(_int(path, line, f, 0, "I"), _int(path, line, f, 3, "STAT", 1),
                         _num(path, line, f, 9, "BINIT", 0.0), line)


_RECORD = {"bus": _bus, "load": _load, "fshunt": _fshunt, "gen": _gen, "branch": _branch, "area": _area,
           "swshunt": _swshunt}


# -- DYR ------------------------------------------------------------------------------------------
def read_dyr(path: Path | str) -> tuple[DyrRecord, ...]:
    """Every record of a DYR file, in file order.

    Raises:
        PsseError: A record without its ``/``, or a field that is not a number.
    """
    path = Path(path)
    src = _Lines(path)
    out: list[DyrRecord] = []
    text, start = "", 0
    for k, line in enumerate(src.lines, start=1):
        if not text and not line.strip():
            continue
        if not text:
            start = k
        text += " " + line
        if _slash(line):
            out.append(_dyr_record(path, start, tokens(text)))
            text = ""
    if text.strip():
        f = tokens(text)
        raise PsseError(path, start, f"the {f[1] if len(f) > 1 else ''} record that starts here has no '/' (the file "
                                     "is truncated)")
    return tuple(out)


def _dyr_record(path: Path, line: int, f: list[str]) -> DyrRecord:
    if len(f) < 3:
        raise PsseError(path, line, f"a DYR record needs a bus, a model name and an id, got {f}")
    bus = _int(path, line, f, 0, "IBUS")
    model = f[1].strip().upper()
    params = tuple(_num(path, line, f, k, f"{model} parameter {k - 2}") for k in range(3, len(f)))
    return DyrRecord(bus, model, f[2].strip(), params, str(path), line)


# -- writing ---------------------------------------------------------------------------------------
def _q(text: str) -> str:
    return "'" + text.replace("'", "") + "'"


def _f(value: float) -> str:
    """A number as it reads back exactly (``repr`` of the float)."""
    return repr(float(value))


def _row(*fields: object) -> str:
    """One RAW record: floats as ``repr`` (they read back exactly), ints as they are, strings quoted."""
    return ", ".join(_q(v) if isinstance(v, str) else str(v) if isinstance(v, (int, np.integer)) and not
                     isinstance(v, bool) else _f(v) for v in fields)


def write_raw(raw: Raw, path: Path | str) -> Path:
    """Write ``raw`` as a RAW v33 file (fixed shunts in their own block)."""
    path = Path(path)
    lines = [f"0, {raw.sbase:.2f}, 33, 0, 1, {raw.frequency:.2f}     / written by gfm_env", raw.title[0], raw.title[1]]
    lines += [_row(b.number, b.name, b.base_kv, b.ide, b.area, b.zone, 1, b.vm, b.va_deg, 1.1, 0.9, 1.1, 0.9)
              for b in raw.buses]
    lines.append("0 / END OF BUS DATA, BEGIN LOAD DATA")
    lines += [_row(d.bus, d.id, d.status, d.area, 1, d.pl, d.ql, d.ip, d.iq, d.yp, d.yq, 1, 1, 0) for d in raw.loads]
    lines.append("0 / END OF LOAD DATA, BEGIN FIXED SHUNT DATA")
    shunts = list(raw.shunts) + [FixedShunt(b.number, "1", 1, b.gl_mw, b.bl_mvar) for b in raw.buses
                                 if b.gl_mw or b.bl_mvar]
    lines += [_row(s.bus, s.id, s.status, s.gl, s.bl) for s in shunts]
    lines.append("0 / END OF FIXED SHUNT DATA, BEGIN GENERATOR DATA")
    lines += [_row(g.bus, g.id, g.pg, g.qg, g.qt, g.qb, g.vs, g.ireg, g.mbase, g.zr, g.zx, g.rt, g.xt, g.gtap,
                   g.status, 100.0, 9999.0, -9999.0, 1, 1.0) for g in raw.generators]
    lines.append("0 / END OF GENERATOR DATA, BEGIN BRANCH DATA")
    lines += [_row(r.i, r.j, r.ckt, r.r, r.x, r.b, 0.0, 0.0, 0.0, r.gi, r.bi, r.gj, r.bj, r.status, 1, 0.0, 1, 1.0)
              for r in raw.branches]
    lines.append("0 / END OF BRANCH DATA, BEGIN TRANSFORMER DATA")
    for t in raw.transformers:
        lines += [_row(t.i, t.j, 0, t.ckt, t.cw, t.cz, t.cm, t.mag1, t.mag2, 2, "", t.status, 1, 1.0, 0, 1.0, 0, 1.0,
                       0, 1.0, ""),
                  _row(t.r12, t.x12, t.sbase12),
                  _row(t.windv1, t.nomv1, t.ang1, 0.0, 0.0, 0.0, 0, 0, 1.1, 0.9, 1.1, 0.9, 33, 0, 0.0, 0.0, 0.0),
                  _row(t.windv2, t.nomv2)]
    lines.append("0 / END OF TRANSFORMER DATA, BEGIN AREA DATA")
    lines += [_row(a.number, 0, 0.0, 10.0, a.name) for a in raw.areas]
    lines.append("0 / END OF AREA DATA, BEGIN TWO-TERMINAL DC DATA")
    for block in ("TWO-TERMINAL DC", "VOLTAGE SOURCE CONVERTER", "IMPEDANCE CORRECTION", "MULTI-TERMINAL DC",
                  "MULTI-SECTION LINE", "ZONE", "INTER-AREA TRANSFER", "OWNER", "FACTS CONTROL DEVICE"):
        lines.append(f"0 / END OF {block} DATA")
    lines += [_row(s.bus, 0, 0, s.status, 1.1, 0.9, 0, 100.0, "", s.binit, 1, s.binit) for s in raw.switched_shunts]
    lines += ["0 / END OF SWITCHED SHUNT DATA", "0 / END OF GNE DEVICE DATA", "0 / END OF INDUCTION MACHINE DATA",
              "Q"]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_dyr(records: list[DyrRecord] | tuple[DyrRecord, ...], path: Path | str) -> Path:
    """Write DYR records (each on one line, numbers as ``repr`` so they read back exactly)."""
    path = Path(path)
    path.write_text("".join(f"{r.bus} {_q(r.model)} {_q(r.id)} " + " ".join(repr(float(v)) for v in r.params)
                            + " /\n" for r in records))
    return path


__all__ = ["VERSIONS", "MODELED", "PsseError", "Raw", "Bus", "Load", "FixedShunt", "Generator", "Branch",
           "Transformer", "SwitchedShunt", "Area", "DyrRecord", "read_raw", "read_dyr", "write_raw", "write_dyr",
           "tokens"]
