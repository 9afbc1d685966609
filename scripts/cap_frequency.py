"""How often the v1 penalty's cap binds: the benchmark's random lists (10 x 60 events) at three gains
(the range's ends and middle).

    python scripts/cap_frequency.py

Prints the evaluations, how many were unstable, how many stable ones had a normalised
term above TERM_CAP (their J is capped in the v1 ids), and the largest uncapped stable J
(what v0's constant penalty of 100 is undercut by).
"""
import dataclasses
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from gfm_env.evaluate import TERM_CAP, score  # noqa: E402
from gfm_env.experiments.benchmark import FULL, evaluation_lists  # noqa: E402
from gfm_env.paper import MP_RANGE  # noqa: E402
from gfm_env.simulator import get_system  # noqa: E402

lists = evaluation_lists(dataclasses.replace(FULL, scenarios=("random",)))["random"]
events = [e for plan in lists.values() for e in plan]
gains = (MP_RANGE[0], sum(MP_RANGE) / 2, MP_RANGE[1])
n = capped = unstable = 0
worst = 0.0
for topo in sorted({e.topology for e in events}):
    sel = [e for e in events if e.topology == topo]
    for mp in gains:
        sc = score(get_system(topo), [e.disturbance for e in sel], np.full(len(sel), mp), refs=[e.refs for e in sel])
        top = np.max([sc.normalised[k] for k in sc.normalised], axis=0)
        n += len(sel)
        unstable += int((~sc.stable).sum())
        capped += int((sc.stable & (top > TERM_CAP)).sum())
        if sc.stable.any():
            worst = max(worst, float(sc.J[sc.stable].max()))
print(f"{n} evaluations: {unstable} unstable, {capped} stable with a term above {TERM_CAP} (capped); "
      f"largest uncapped stable J {worst:.1f}")
