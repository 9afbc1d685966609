"""Provenance stamps: a result file is reused only when intact and made by the same job."""

import dataclasses
import json

import numpy as np
import pytest

from gfm_env.provenance import (
    ProvenanceError,
    content_hash,
    make_stamp,
    sidecar,
    status,
    up_to_date,
    verified,
    write_text,
)


def test_stamp_round_trip_and_what_invalidates_it(tmp_path):
    path = tmp_path / "rows.csv"
    stamp = make_stamp("job", budget={"events": 100}, config_hash="abc")
    assert status(path, stamp) == "missing"
    write_text(path, "a,b\n1,2\n3,4\n", stamp)
    assert status(path, stamp) == "ok"
    assert up_to_date(path, make_stamp("job", budget={"events": 100}, config_hash="abc"))  # a later stamp, same key
    assert status(path, make_stamp("job", budget={"events": 200}, config_hash="abc")) == "stale"
    assert status(path, make_stamp("other", budget={"events": 100}, config_hash="abc")) == "stale"
    record = json.loads(sidecar(path).read_text())
    assert record["stamp"]["gfm_env_version"] and record["stamp"]["commit"]
    # truncated mid-row
    path.write_text("a,b\n1,2\n3,")
    assert status(path, stamp) == "corrupt"
    with pytest.raises(ProvenanceError, match="rows.csv is truncated or corrupted"):
        verified(path, stamp)


def test_missing_or_broken_sidecar_is_corrupt(tmp_path):
    path = tmp_path / "budget.json"
    path.write_text("{}")
    assert status(path) == "corrupt"  # no sidecar: never trusted
    write_text(path, "{}", make_stamp("job"))
    sidecar(path).write_text("{not json")
    assert status(path) == "corrupt"
    with pytest.raises(ProvenanceError, match="budget.json"):
        verified(path)
    with pytest.raises(ProvenanceError, match="does not exist"):
        verified(tmp_path / "nothing.csv")


def test_content_hash_is_exact_and_order_free():
    assert content_hash({"a": 1, "b": 0.1}) == content_hash({"b": 0.1, "a": 1})
    assert content_hash(0.1) != content_hash(float(np.nextafter(0.1, 1.0)))  # floats compare exactly
    assert content_hash((1, 2)) == content_hash([1, 2])


def _copy_sources(dst):
    import shutil
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    for pkg in ("gfm_env", "agents"):
        shutil.copytree(root / pkg, dst / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(root / "README.md", dst / "README.md")
    return dst


def test_an_edited_metric_constant_makes_the_benchmark_redo_its_oracle(tmp_path, monkeypatch, caplog):
    """The constants step's stamp and the oracle's cache key hold the hash of the code they
    reach: an edited metric constant stales both (the step is redone, naming the file, and the
    cache file is another); an edited README stales neither."""
    import logging

    from gfm_env import provenance
    from gfm_env.experiments.benchmark import QUICK, Benchmark, scenario_config
    from gfm_env.experiments.oracle import scoring_hash

    src = _copy_sources(tmp_path / "src")
    out = tmp_path / "bench"
    out.mkdir()
    bench = Benchmark(out, dataclasses.replace(QUICK, scenarios=("case1",)))
    step = next(s for s in bench.steps() if s.name == "constants")
    (out / "constants.csv").write_text("name\n")
    provenance.seal(out / "constants.csv", bench.stamp(step))
    key = scoring_hash(scenario_config("random", 12))

    def with_root(edit):
        edit()
        monkeypatch.setattr(provenance, "source_root", lambda: src)
        try:
            stamp = bench.stamp(step)
            return status(out / "constants.csv", stamp), scoring_hash(scenario_config("random", 12)), stamp
        finally:
            monkeypatch.undo()

    state, new_key, _ = with_root(lambda: (src / "README.md").write_text("edited\n"))
    assert (state, new_key) == ("ok", key)
    metrics = src / "gfm_env" / "metrics.py"
    state, new_key, stamp = with_root(lambda: metrics.write_text(metrics.read_text().replace(
        "ROCOF_WINDOW_S = 0.5", "ROCOF_WINDOW_S = 0.4")))
    assert state == "stale" and new_key != key
    with caplog.at_level(logging.INFO, logger="gfm_env.provenance"):
        assert not provenance.up_to_date(out / "constants.csv", stamp)
    assert "code changed in gfm_env/metrics.py" in caplog.text


def test_result_frames_read_back_exactly_and_write_back_the_same_bytes(tmp_path):
    """read_frame types the columns of a write_csv file without losing a bit (floats read
    back from their repr), and its records write back the same bytes."""
    from gfm_env.results import read_frame, records, write_csv

    rows = [{"agent": "NA", "seed": 3, "final": True, "J": 0.1 + 0.2, "lag": float("nan"), "big": 1e300,
             "tiny": 5e-324, "neg": -0.0, "area": "None"},
            {"agent": "ppo", "seed": -1, "final": False, "J": 1 / 3, "lag": 2.5, "big": float("inf"),
             "tiny": 2.2250738585072014e-308, "neg": -1.5, "area": "AREA1"}]
    write_csv(tmp_path / "a.csv", rows)
    frame = read_frame(tmp_path / "a.csv")
    assert [frame[c].dtype.kind for c in ("seed", "final", "J")] == ["i", "b", "f"]
    back = records(frame)
    assert back[0]["agent"] == "NA" and back[0]["area"] == "None"  # strings stay strings
    for r, s in zip(rows, back):
        for k, v in r.items():
            assert type(s[k]) is type(v) and (s[k] == v or (v != v and s[k] != s[k])), k
    write_csv(tmp_path / "b.csv", back)
    assert (tmp_path / "b.csv").read_bytes() == (tmp_path / "a.csv").read_bytes()
    x = np.exp(np.random.default_rng(0).uniform(-700.0, 700.0, 20_000))
    write_csv(tmp_path / "c.csv", [{"x": float(v)} for v in x])
    assert np.array_equal(read_frame(tmp_path / "c.csv")["x"].to_numpy(), x)  # every float, bit for bit


def test_every_compiled_module_is_in_the_oracles_code():
    """A change of a compiled module (the model's hooks, say) re-makes what simulations made."""
    from gfm_env.devices import COMPILED_MODULES
    from gfm_env.experiments.oracle import charged_chunk
    from gfm_env.provenance import code_record

    _, parts = code_record([charged_chunk])
    assert {f"gfm_env/{name}" for name in COMPILED_MODULES} <= set(parts)
