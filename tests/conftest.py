import os

# Batched numpy on 2-core machines: one BLAS thread (the compiled engine has its own threads).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
