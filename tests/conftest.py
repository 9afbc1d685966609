import os

import pytest

# Batched numpy on 2-core machines: one BLAS thread (the compiled engine has its own threads).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def cross_machine_rtol() -> float:
    """The relative tolerance stored numbers hold to on any x86-64 CPU
    (:data:`gfm_env.provenance.CROSS_MACHINE_RTOL`); ``GFM_ENV_CROSS_MACHINE_RTOL`` overrides
    it, so tests/test_reproducibility.py can show the stored-reference tests fail when it is
    tightened below what two CPUs differ by."""
    from gfm_env.provenance import CROSS_MACHINE_RTOL

    return float(os.environ.get("GFM_ENV_CROSS_MACHINE_RTOL", CROSS_MACHINE_RTOL))
