"""The cross-machine side of the reproducibility contract, checked on this one machine.

numba compiles the engine for the host's instruction set (with fastmath), so a stored
number recorded on one CPU comes out different in its last bits on another. The stored-
reference tests hold them to :data:`gfm_env.provenance.CROSS_MACHINE_RTOL` instead of bit
for bit. Here numba compiles for another target (baseline x86-64, ``NUMBA_CPU_NAME=generic``:
no AVX, no FMA; numba caches it apart from the host's build), a foreign CPU emulated: the
tests pass at the stated tolerance and fail when it is tightened below what the two builds
differ by (up to 9e-11 on these rewards, measured by scripts/cross_target.py).
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
STORED = ["tests/test_env.py::test_v0_and_v1_rewards_are_those_published_before_v2",
          "tests/test_reference.py::test_engine_holds_to_the_stored_trajectory"]


def run_stored_tests(**env: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *STORED], cwd=ROOT,
                          env={**os.environ, "NUMBA_CPU_NAME": "generic", **env}, capture_output=True, text=True,
                          timeout=1800)


@pytest.mark.slow
def test_stored_references_hold_on_another_target_and_fail_when_tightened():
    ok = run_stored_tests()
    assert ok.returncode == 0, ok.stdout[-3000:]
    tight = run_stored_tests(GFM_ENV_CROSS_MACHINE_RTOL="1e-12")
    assert tight.returncode != 0 and "Not equal to tolerance" in tight.stdout, tight.stdout[-3000:]
    assert "test_v0_and_v1_rewards_are_those_published_before_v2 FAILED" in tight.stdout or \
        "FAILED tests/test_env.py::test_v0_and_v1_rewards_are_those_published_before_v2" in tight.stdout
