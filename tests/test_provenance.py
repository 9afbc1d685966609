"""Provenance stamps: a result file is reused only when intact and made by the same job."""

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
