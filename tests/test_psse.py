"""The PSS/E reader (gfm_env.psse) and the per-unit rules that make a grid of it (gfm_env.grid):
every version we read, field by field against ANDES 2.0.0's parser on the cases ANDES loads,
the export read back, and bad input named by file, line and field."""

from __future__ import annotations

import dataclasses
import logging
import re
from pathlib import Path

import numpy as np
import pytest

from gfm_env.grid import GRIDS, from_psse, get_grid, psse_case
from gfm_env.psse import PsseError, read_dyr, read_raw, tokens

DATA = Path(__file__).resolve().parent / "data" / "psse"
GRIDS_DIR = Path(__file__).resolve().parents[1] / "gfm_env" / "grids"
SHIPPED = {"ieee68_tf": GRIDS_DIR / "ieee68_tf" / "ieee68_tf", "ieee39": GRIDS_DIR / "ieee39" / "ieee39",
           "kundur": GRIDS_DIR / "kundur" / "kundur"}


def test_tokens_follow_pss_e_field_rules():
    assert tokens("    1,'BUS 1   ',  20,2,   1 / a comment, with commas") == ["1", "BUS 1", "20", "2", "1"]  # stripped
    assert tokens("  1     'GENROU' 1    8    0.03 /") == ["1", "GENROU", "1", "8", "0.03"]
    assert tokens("1 , 2,, 3,") == ["1", "2", "", "3", ""]  # blanks around a comma are one separator
    assert tokens("7,'a/b',1") == ["7", "a/b", "1"]  # a slash inside quotes is no comment


@pytest.mark.parametrize("path, version, counts", [
    (DATA / "kundur_rlgc_v30.raw", 30, (11, 2, 0, 4, 8, 4)),
    (DATA / "ieee39_rlgc_v30.raw", 30, (39, 19, 0, 10, 34, 12)),
    (DATA / "TVC_System_32.raw", 32, (4, 1, 1, 2, 2, 2)),
    (GRIDS_DIR / "ieee68_tf" / "ieee68_tf.raw", 33, (68, 36, 0, 16, 64, 19)),
    (GRIDS_DIR / "ieee39" / "ieee39.raw", 33, (39, 31, 2, 10, 34, 12)),
    (DATA / "kundur_v34.raw", 34, (11, 2, 2, 4, 8, 4)),
])
def test_every_version_reads(path, version, counts):
    raw = read_raw(path)
    assert raw.version == version and raw.sbase == 100.0
    got = (len(raw.buses), len(raw.loads), len(raw.shunts), len(raw.generators), len(raw.branches),
           len(raw.transformers))
    assert got == counts


def test_the_v34_layout_reads_as_the_v33_file_it_was_written_from():
    """NREG in the generator record, a branch's name and twelve ratings, the system-wide and
    switching-device blocks: the same records as the v33 file (tests/data/psse/README.md)."""
    a, b = read_raw(GRIDS_DIR / "kundur" / "kundur.raw"), read_raw(DATA / "kundur_v34.raw")
    for block in ("buses", "loads", "shunts", "generators", "branches", "transformers", "areas"):
        assert [dataclasses.replace(r, line=0) for r in getattr(a, block)] == \
               [dataclasses.replace(r, line=0) for r in getattr(b, block)], block


def test_the_task_force_raw_gives_its_published_voltage_at_bus_64():
    """ieee68_tf as published: its taps sit on the other side from branch.csv, and bus 64
    comes out at 0.837 pu (Singh & Pal 2013; TOPS, GUILDA), where the tables give 0.99-1.11."""
    from gfm_env.grid import base_power_flow

    c = get_grid("ieee68_tf").case
    assert abs(base_power_flow(c)[c.bus_index[64]]) == pytest.approx(0.8367, abs=1e-4)
    tables = get_grid().case
    assert abs(base_power_flow(tables)[tables.bus_index[64]]) > 0.95


def test_the_per_unit_rules_on_a_transformer_of_every_code(tmp_path):
    """CW = 2 (kV ratios), CZ = 2 (winding base) and CM = 2 (losses) against the numbers worked by hand."""
    raw = (GRIDS_DIR / "kundur" / "kundur.raw").read_text().splitlines()
    k = next(i for i, line in enumerate(raw) if line.lstrip().startswith("1,     5,     0,"))
    raw[k] = "     1,     5,     0,'1 ',2,2,2, 200000.0, 0.004,2,'T',1,   1,1.0000"
    raw[k + 1] = " 0.001, 0.15, 900.00"
    raw[k + 2] = "21.0,   0.000,   0.000,   900.00,     0.00,     0.00, 0,      0, 1.1, 0.9, 1.1, 0.9,  33, 0, 0, 0, 0"
    raw[k + 3] = "220.0,   0.000"
    (tmp_path / "t.raw").write_text("\n".join(raw) + "\n")
    case, _ = psse_case(read_raw(tmp_path / "t.raw"), read_dyr(GRIDS_DIR / "kundur" / "kundur.dyr"))
    row = case.branch_index("1-5")
    t1, t2 = 21.0 / 20.0, 220.0 / 230.0  # kV over the buses' base kV
    assert case.tap[row] == pytest.approx(t1 / t2, rel=1e-15)
    assert case.r[row] == pytest.approx(0.001 * 100 / 900 * t2 ** 2, rel=1e-14)  # SBASE / SBASE1-2, then t2^2
    assert case.x[row] == pytest.approx(0.15 * 100 / 900 * t2 ** 2, rel=1e-14)
    g = 200000.0 / 900e6  # no-load loss [W] on SBASE1-2
    assert case.gs[case.bus_index[1]] == pytest.approx(g * 900 / 100, rel=1e-14)
    assert case.bs[case.bus_index[1]] == pytest.approx(-np.sqrt(0.004 ** 2 - g ** 2) * 900 / 100, rel=1e-12)
    machine = list(case.gen_bus).index(1)  # GENROU on MBASE 900: H 6.5 s, X'd 0.3 pu
    assert case.H[machine] == pytest.approx(6.5 * 9.0) and case.xd_p[machine] == pytest.approx(0.3 / 9.0)


# -- against ANDES 2.0.0's parser -------------------------------------------------------------------
CASES_ANDES_LOADS = [*(SHIPPED[n].with_suffix(".raw") for n in SHIPPED), DATA / "TVC_System_32.raw",
                     DATA / "kundur_v34.raw"]


@pytest.mark.parametrize("raw_path", CASES_ANDES_LOADS, ids=[p.name for p in CASES_ANDES_LOADS])
def test_the_reader_agrees_with_andes_field_by_field(raw_path, tmp_path):
    """Every bus, load, shunt, machine and branch, in ANDES's per-unit values. ANDES reads v34
    generator records with its v33 columns (its own comment: "NREG at 8" in v34.5), so on
    v34 the generators are checked against the v33 file they were written from instead."""
    pytest.importorskip("andes")
    from andes_oracle import parsed

    dyr = {"kundur_v34.raw": GRIDS_DIR / "kundur" / "kundur.dyr",
           "TVC_System_32.raw": DATA / "TVC_System.dyr"}.get(raw_path.name, raw_path.with_suffix(".dyr"))
    machines = tmp_path / "machines.dyr"  # the machine records alone: ANDES has no DC4B, and drops what it lacks
    machines.write_text("".join(f"{r.bus} '{r.model}' '{r.id}' " + " ".join(map(repr, r.params)) + " /\n"
                                for r in read_dyr(dyr) if r.model in ("GENCLS", "GENROU")))
    ref = parsed(raw_path, machines)
    raw = read_raw(raw_path)
    sb = raw.sbase
    assert list(ref["Bus"]["idx"]) == [b.number for b in raw.buses]
    np.testing.assert_array_equal(ref["Bus"]["Vn"], [b.base_kv for b in raw.buses])
    np.testing.assert_array_equal(ref["Bus"]["v0"], [b.vm for b in raw.buses])
    np.testing.assert_allclose(ref["Bus"]["a0"], [np.deg2rad(b.va_deg) for b in raw.buses], rtol=1e-15, atol=0)
    np.testing.assert_array_equal(ref["Bus"]["area"], [b.area for b in raw.buses])
    np.testing.assert_allclose(ref["PQ"]["p0"], [d.pl / sb for d in raw.loads], rtol=1e-15)  # in service or not
    np.testing.assert_allclose(ref["PQ"]["q0"], [d.ql / sb for d in raw.loads], rtol=1e-15)
    np.testing.assert_array_equal(ref["PQ"]["u"], [d.status for d in raw.loads])
    if "Shunt" in ref:
        shunts = [s for s in raw.shunts if s.status]
        np.testing.assert_allclose(ref["Shunt"]["g"], [s.gl / sb for s in shunts], rtol=1e-15)
        np.testing.assert_allclose(ref["Shunt"]["b"], [s.bl / sb for s in shunts], rtol=1e-15)
    gens = read_raw(GRIDS_DIR / "kundur" / "kundur.raw").generators if raw.version == 34 else raw.generators
    gens = [g for g in gens if g.status]
    static = {int(b): (p, v, s, ra, xs) for model in ("PV", "Slack") if model in ref
              for b, p, v, s, ra, xs in zip(*(ref[model][k] for k in ("bus", "p0", "v0", "Sn", "ra", "xs")))}
    if raw.version != 34:
        for g in gens:
            assert static[g.bus][0] == pytest.approx(g.pg / sb, rel=1e-15)
            assert static[g.bus][1:] == (g.vs, g.mbase, g.zr, g.zx)
    # branches and the per-unit rules: our case against ANDES's lines, in its order. ANDES
    # takes a transformer's ratio as WINDV1 alone; ours is WINDV1 / WINDV2 with the impedance
    # referred by WINDV2^2 (the same admittances as PSS/E's two ratios), so where WINDV2 != 1
    # ours is ANDES's with that factor.
    case, _ = psse_case(raw, read_dyr(dyr))
    t2 = {(t.i, t.j): t.windv2 or 1.0 for t in raw.transformers}
    lines = ref["Line"]
    for b1, b2, r, x, b, tap in zip(*(lines[k] for k in ("bus1", "bus2", "r", "x", "b", "tap"))):
        w2 = t2.get((int(b1), int(b2)), 1.0)
        rows = [k for k in range(len(case.f_bus)) if (case.f_bus[k], case.t_bus[k]) == (b1, b2)]
        assert any(case.r[k] == pytest.approx(r * w2 ** 2, rel=1e-14, abs=1e-15)
                   and case.x[k] == pytest.approx(x * w2 ** 2, rel=1e-14)
                   and case.b[k] == pytest.approx(b, rel=1e-14, abs=1e-15)
                   and case.tap[k] == pytest.approx(tap / w2, rel=1e-14) for k in rows), (b1, b2)
    assert len(lines["r"]) == len(case.f_bus)
    for model in ("GENCLS", "GENROU"):
        if model not in ref or raw.version == 34:  # ANDES's v34 generator columns: MBASE misread
            continue
        infinite = {r.bus for r in read_dyr(dyr) if r.model == "GENCLS" and r.params[0] == 0.0}
        for bus, M, D, xd1 in zip(*(ref[model][k] for k in ("bus", "M", "D", "xd1"))):
            if int(bus) in infinite:  # PSS/E's infinite bus (H = 0): ours INFINITE_BUS_H, ANDES's its own
                continue
            k = list(case.gen_bus).index(int(bus))
            assert case.H[k] == pytest.approx(M / 2, rel=1e-14)  # both on the system base
            assert case.D[k] == pytest.approx(D, rel=1e-14, abs=1e-15)
            assert case.xd_p[k] == pytest.approx(xd1, rel=1e-14)


# -- export -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["ieee68_tf", "ieee39", "kundur"])
def test_a_shipped_grid_written_to_pss_e_reads_back_as_the_same_grid(name, tmp_path):
    grid = get_grid(name)
    raw, dyr = grid.to_psse(tmp_path / f"{name}.raw", tmp_path / f"{name}.dyr")
    back = from_psse(raw, dyr, name=name)
    assert back.data_hash == grid.data_hash
    assert back.gfm_buses == grid.gfm_buses and back.topologies == grid.topologies and back.areas == grid.areas
    text = dyr.read_text()
    assert text.count("'REGFMA1'") == grid.n_gfm
    record = next(line for line in text.splitlines() if "'REGFMA1'" in line).split()
    assert len(record) == 3 + 2 + 18 + 1  # bus, model, id; Vflag, QVflag; the 18 CONs; '/'


def test_the_tables_grid_written_to_pss_e_is_the_same_network(tmp_path):
    """The 68-bus of the tables has no RAW of its own: written out, its branches come back in
    RAW order (lines, then transformers) and its machines as GENCLS records, so its hash
    differs; the network and the simulation are the same."""
    from gfm_env.scenarios import default_disturbance
    from gfm_env.simulator import System, simulate

    grid = get_grid("ieee68")
    back = from_psse(*grid.to_psse(tmp_path / "g.raw", tmp_path / "g.dyr"), name="ieee68_written")
    a, b = System("S1", None, grid), System("S1", None, back)
    np.testing.assert_allclose(b.pf.V, a.pf.V, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.x0, a.x0, rtol=0, atol=1e-10)
    Ja = simulate(a, default_disturbance(), 0.011).dw_coi
    Jb = simulate(b, default_disturbance(), 0.011).dw_coi
    np.testing.assert_allclose(Jb, Ja, rtol=0, atol=1e-9)


# -- bad input ----------------------------------------------------------------------------------------
def _edited(tmp_path: Path, name: str, edit) -> Path:
    lines = (GRIDS_DIR / "kundur" / "kundur.raw").read_text().splitlines()
    path = tmp_path / name
    path.write_text("\n".join(edit(lines)) + "\n")
    return path


def _replace(lines: list[str], start: str, new: str) -> list[str]:
    k = next(i for i, line in enumerate(lines) if line.lstrip().startswith(start))
    return lines[:k] + [new] + lines[k + 1:]


KUNDUR_DYR = GRIDS_DIR / "kundur" / "kundur.dyr"


#: Branch records of the bad-input cases (bus I, bus J, R, X, B).
_LINE = "     {}, {},'{}', {}, {}, {}, 0,0,0, 0,0,0,0,{},1"


@pytest.mark.parametrize("name, edit, match", [
    ("version.raw", lambda ls: [ls[0].replace(" 33,", " 31,", 1)] + ls[1:],
     r"version.raw, line 1: RAW version 31 is not read \(we read 30, 32, 33, 34\)"),
    ("truncated.raw", lambda ls: ls[:30], r"truncated.raw, line 30: ends inside the branch data \(truncated"),
    ("nobus.raw", lambda ls: _replace(ls, "5,     6,'1 '", _LINE.format(5, 66, 1, 2.5e-3, 2.5e-2, 0.04, 1)),
     r"nobus.raw, line 27: branch to bus 66 is not a bus of the file"),
    ("zero_x.raw", lambda ls: _replace(ls, "5,     6,'1 '", _LINE.format(5, 6, 1, 2.5e-3, 0.0, 0.04, 1)),
     r"zero_x.raw, line 27: branch 5-6 ckt '1': field X must be > 0 pu, got 0.0"),
    ("negative_x.raw", lambda ls: _replace(ls, "6,     7,'1 '", _LINE.format(6, 7, 1, 1e-3, -1e-2, 0.0175, 1)),
     r"negative_x.raw, line 28: branch 6-7 ckt '1': field X must be > 0 pu, got -0.01"),
    ("notnumber.raw", lambda ls: _replace(ls, "7,'1 ',1,   1,   1,   967", "     7,'1 ',1, 1, 1, 967x, 100, 0,0,0,0,1"),
     r"notnumber.raw, line 16: field PL \(number 6\) must be a number, got '967x'"),
    ("island.raw", lambda ls: _replace(_replace(ls, "7,     8,'1 '", _LINE.format(7, 8, 1, 1.1e-2, 0.11, 0.19, 0)),
                                       "7,     8,'2 '", _LINE.format(7, 8, 2, 1.1e-2, 0.11, 0.19, 0)),
     r"island.raw: the network is not one piece: it has an island"),
    ("hvdc.raw", lambda ls: ls[:53] + ["'DC1', 1, 5.0, 500.0, 400.0, 0, 0, 0, 'I', 0, 20, 1.0"] + ls[53:],
     r"hvdc.raw, line 54: two-terminal DC data are not read \(they change the power flow\)"),
    ("facts.raw", lambda ls: ls[:61] + ["'F1', 7, 0, 1, 0.0, 0.0, 1.0"] + ls[61:],
     r"facts.raw, line 62: FACTS device data are not read"),
    ("zone.raw", lambda ls: ls[:58] + ["1, 'ZONE1'"] + ls[58:], None),  # bookkeeping: read past
    ("diverges.raw", lambda ls: _replace(ls, "9,'1 ',1,   2,   1,  1767", "9,'1 ',1,2,1, 17670.0, 1000.0, 0,0,0,0,1"),
     r"diverges.raw: the power flow does not converge"),
])
def test_bad_raw_files_are_named_by_file_line_and_field(tmp_path, name, edit, match):
    if match is None:  # a section we read past: the same grid as the file without it
        assert from_psse(_edited(tmp_path, name, edit), KUNDUR_DYR).data_hash == get_grid("kundur").data_hash
        return
    with pytest.raises(PsseError, match=match):
        from_psse(_edited(tmp_path, name, edit), KUNDUR_DYR)


def test_a_gfm_site_that_is_not_a_bus_is_named():
    with pytest.raises(ValueError, match=r"gfm_sites: bus 99 is not a bus of .*kundur.raw"):
        from_psse(SHIPPED["kundur"].with_suffix(".raw"), KUNDUR_DYR, gfm_sites=[7, 99])


def test_dyr_records_we_do_not_model_get_one_message_each_and_strict_refuses(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="gfm_env.grid"):
        from_psse(SHIPPED["kundur"].with_suffix(".raw"), KUNDUR_DYR)
    notes = [r.getMessage() for r in caplog.records if "is not modelled" in r.getMessage()]
    assert len(notes) == 8  # SEXS and TGOV1 at each of the four machines
    assert re.search(r"kundur.dyr, line 5: SEXS at bus 1 id '1' is not modelled: ignored \(the machine runs on "
                     r"constant field voltage and mechanical power\)", notes[0])
    with pytest.raises(PsseError, match=r"kundur.dyr, line 5: SEXS at bus 1 id '1' is not modelled.*strict=True"):
        from_psse(SHIPPED["kundur"].with_suffix(".raw"), KUNDUR_DYR, strict=True)
    short = tmp_path / "short.dyr"
    short.write_text(KUNDUR_DYR.read_text().replace("0.55  0.25    0.2  0.0      0.0 /", "0.55 /", 1))
    with pytest.raises(PsseError, match=r"short.dyr, line 1: GENROU at bus 1 id '1' has 10 parameters, needs 14"):
        from_psse(SHIPPED["kundur"].with_suffix(".raw"), short)
    cut = tmp_path / "cut.dyr"
    cut.write_text(KUNDUR_DYR.read_text().rstrip().rstrip("/") + "\n")
    with pytest.raises(PsseError, match=r"cut.dyr, line 12: the TGOV1 record that starts here has no '/'"):
        read_dyr(cut)
    none = tmp_path / "none.dyr"
    none.write_text("\n".join(KUNDUR_DYR.read_text().splitlines()[1:]) + "\n")
    with pytest.raises(PsseError, match=r"generator at bus 1 id '1' has no machine record \(GENCLS or GENROU or "
                                        r"GENSAL or GENROE\) in the DYR"):
        from_psse(SHIPPED["kundur"].with_suffix(".raw"), none)


def test_the_shipped_grids_are_the_package_data_they_say(tmp_path):
    for name, stem in SHIPPED.items():
        assert (stem.parent / "LICENSE.txt").is_file()
        assert get_grid(name).source.startswith(f"gfm_env/grids/{name}/")
    assert set(GRIDS) == {"ieee68", *SHIPPED}
