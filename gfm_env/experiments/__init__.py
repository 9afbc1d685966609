"""The project's jobs as plain functions: sweeps, calibration, training, benchmark, reproduction.

Each module has the job's functions and a ``main(argv)`` that parses its command line;
the ``gfm-env`` command (:mod:`gfm_env.experiments.cli`) and the thin files under
``scripts/`` call those, so an installed wheel runs every job without the repository.

- :mod:`~gfm_env.experiments.sweep`: J vs mp in S1-S4 (paper Fig. 3).
- :mod:`~gfm_env.experiments.calibrate`: which model knobs move the optimum.
- :mod:`~gfm_env.experiments.training`: SB3 baselines (zoo-style YAML, stamped, safe resume).
- :mod:`~gfm_env.experiments.benchmark`: every agent on the same seeded event lists, per-event
  oracle, multi-seed training, learning curves, the README's table.
- :mod:`~gfm_env.experiments.statistics`: IQM, median, stratified bootstrap CIs, P(improvement).
- :mod:`~gfm_env.experiments.spatial`: zonal, P+Q and per-GFM gains on localised events
  (multi-dimensional oracles, multivariable ESC, RL).
- :mod:`~gfm_env.experiments.tune`: Ray Tune (ASHA) search of the SB3 hyperparameters.
- :mod:`~gfm_env.experiments.bench_sim`: simulator speed and accuracy.
- :mod:`~gfm_env.experiments.bench_scale`: executor throughput, Ray overhead, a projection.
- :mod:`~gfm_env.experiments.reproduce`: all of the paper's figures and ``report.md``.

Jobs hand their independent tasks to an executor (:mod:`gfm_env.executor`: this process,
local processes or Ray). Nothing here is imported by ``import gfm_env``.
"""
