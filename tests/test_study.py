"""The study runner (gfm_env.experiments.study) on a two-step toy study: freshness, resume,
a change upstream redoing what follows, the ``intact`` hook, and the run record."""

from __future__ import annotations

import json

import pytest

from gfm_env.experiments.study import Step, Study, read_run_record, sealed_as
from gfm_env.provenance import read_sidecar, seal, status
from gfm_env.results import read_csv


class Toy(Study):
    """``numbers.csv`` (n rows), then ``total.csv`` (their sum) and a model-like ``extra.bin``
    that the second step makes but does not list as an output."""

    def __init__(self, out, n=3, extra_ok=None):
        super().__init__(out, executor=None)
        self.kind, self.n, self.calls = "toy", n, []
        self.extra_ok = extra_ok

    def steps(self):
        return [Step("numbers", ("numbers.csv",), self.numbers, lambda: {"n": self.n}, code=()),
                Step("total", ("total.csv",), self.total, dict, reads=("numbers.csv",), code=(),
                     intact=self.extra_ok or (lambda: True))]

    def numbers(self):
        self.calls.append("numbers")
        self.write_csv("numbers.csv", [{"i": i} for i in range(self.n)])

    def total(self):
        self.calls.append("total")
        self.write_csv("total.csv", [{"sum": sum(int(r["i"]) for r in read_csv(self.path("numbers.csv")))}])
        (self.out / "extra.bin").write_bytes(b"model")
        seal(self.out / "extra.bin", {"kind": "toy-extra"})


def test_a_rerun_reuses_fresh_steps_and_a_change_upstream_redoes_what_reads_it(tmp_path):
    toy = Toy(tmp_path)
    record = toy.run()
    assert toy.calls == ["numbers", "total"] and record["kind"] == "toy"
    assert status(tmp_path / "numbers.csv") == "ok" and read_csv(tmp_path / "total.csv") == [{"sum": "3"}]
    toy = Toy(tmp_path)
    toy.run()
    assert toy.calls == []
    bigger = Toy(tmp_path, n=4)  # another field of the first step: it and its reader are redone
    bigger.run()
    assert bigger.calls == ["numbers", "total"] and read_csv(tmp_path / "total.csv") == [{"sum": "6"}]
    with open(tmp_path / "total.csv", "a") as f:  # a damaged output: only its step is redone
        f.write("9\n")
    again = Toy(tmp_path, n=4)
    again.run()
    assert again.calls == ["total"]


def test_a_step_is_redone_when_what_its_outputs_record_is_gone(tmp_path):
    Toy(tmp_path).run()
    sha = read_sidecar(tmp_path / "extra.bin")["sha256"]
    assert sealed_as(tmp_path / "extra.bin", sha) and not sealed_as(tmp_path / "extra.bin", "0" * 64)

    def extra_ok():
        return sealed_as(tmp_path / "extra.bin", sha)

    (tmp_path / "extra.bin").unlink()
    assert not sealed_as(tmp_path / "extra.bin", sha)
    toy = Toy(tmp_path, extra_ok=extra_ok)
    toy.run()
    assert toy.calls == ["total"] and extra_ok()
    toy = Toy(tmp_path, extra_ok=extra_ok)
    toy.run()
    assert toy.calls == []


def test_a_step_that_does_not_write_its_output_is_named(tmp_path):
    class Broken(Toy):
        def total(self):
            self.calls.append("total")

    with pytest.raises(RuntimeError, match="toy step 'total' did not write total.csv"):
        Broken(tmp_path).run()
    assert status(tmp_path / "numbers.csv") == "ok"  # the step before it stays done


def test_the_run_record_sums_every_invocation(tmp_path):
    Toy(tmp_path).run()
    Toy(tmp_path).run()
    record = read_run_record(tmp_path / "run.json")
    assert len(record["invocations"]) == 2
    assert record["invocations"][1]["steps_s"] == {"numbers": "reused", "total": "reused"}
    assert record["wall_time_s"] == pytest.approx(sum(i["wall_time_s"] for i in record["invocations"]), abs=0.11)
    (tmp_path / "run.json").write_text(json.dumps({"kind": "edited"}))
    Toy(tmp_path).run()  # a damaged record is set aside and a new one begun
    assert (tmp_path / "run.json.damaged").exists()
    assert len(read_run_record(tmp_path / "run.json")["invocations"]) == 1


SLOW_TOY = """
import sys, time
from pathlib import Path
from gfm_env.experiments.study import Step, Study

class Slow(Study):
    def steps(self):
        return [Step("quick", ("quick.txt",), lambda: self.path("quick.txt").write_text("1")),
                Step("slow", ("slow.txt",), self.slow)]

    def slow(self):
        (self.out / "started").write_text("")
        if not (self.out / "let_finish").exists():
            time.sleep(60)
        self.path("slow.txt").write_text("2")

Slow(Path(sys.argv[1])).run()
"""


def test_an_invocation_ended_by_sigterm_is_counted_with_its_time(tmp_path):
    """SIGTERM in the middle of a step: the invocation is recorded (wall time, the step it was
    in, that step's seconds so far), and two reruns make four invocations whose times add up."""
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "slow.py"
    script.write_text(SLOW_TOY)
    out = tmp_path / "out"
    for _ in range(2):  # two interrupted invocations
        (out / "started").unlink(missing_ok=True)
        proc = subprocess.Popen([sys.executable, str(script), str(out)])
        deadline = time.time() + 60
        while not (out / "started").exists() and time.time() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 143
    (out / "let_finish").write_text("")
    for _ in range(2):  # the finishing run, then one that reuses everything
        subprocess.run([sys.executable, str(script), str(out)], check=True, timeout=60)
    record = read_run_record(out / "run.json")
    invocations = record["invocations"]
    assert len(invocations) == 4
    assert [i.get("interrupted") for i in invocations] == ["slow", "slow", None, None]
    assert all(i["steps_s"]["slow"] >= 0.5 for i in invocations[:2])
    assert invocations[3]["steps_s"] == {"quick": "reused", "slow": "reused"}
    assert record["step_time_s"]["slow"] >= 1.0
    assert record["wall_time_s"] == pytest.approx(sum(i["wall_time_s"] for i in invocations), abs=0.21)
