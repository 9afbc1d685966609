"""The v3 benchmark's paper cases on ieee68_tf, classical against detailed machines: does the
tuned relay ESC still beat the constant tuned on random events?

Each of the paper's three Switching cases (S1 -> S2 at event 30; S1 -> S4; S1 -> S2 -> S3 at
20 and 40; the repeatable +10 % load pulse, one deterministic list of 60 events) is run on
the Task-Force 68-bus (``ieee68_tf``) with ``machines="classical"`` and ``"detailed"`` by:
the constant the v3 benchmark tuned on random events (``benchmarks/v3/constants.csv``), the
v3 tuned relay ESC (``benchmarks/v3/tuned.json``), the paper's relay ESC, the midpoint
0.0125, and the static oracle (the best constant in hindsight on that list, over the gain
range at 0.0005 pu). The tuners are v3's as tuned on the tables' grid with classical
machines: nothing is re-tuned, so this asks whether v3's answer transfers. Usage::

    python scripts/detailed_cases.py

Prints the regret table (ΣJ minus the tuned constant's, per 60-event episode) and writes
``results/detailed_cases.json``.
"""

from __future__ import annotations

import csv
import json
import logging
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
V3 = ROOT / "benchmarks" / "v3"
ENV = "gfm_env/DroopTuningSwitching-v3"


def tuned_constant() -> float:
    """The v3 tuned constant (``constants.csv``, row ``tuned_constant``) [pu]."""
    with open(V3 / "constants.csv") as f:
        return float(next(r["mp"] for r in csv.DictReader(f) if r["name"] == "tuned_constant"))


def main() -> None:
    from agents import FixedGain, RelayESC
    from gfm_env.experiments.rollouts import run_policies
    from gfm_env.experiments.sweep import sweep_gains
    from gfm_env.paper import FIG5_DAMPED_MP, MP_RANGE, N_EVENTS

    logging.disable(logging.WARNING)
    constant = tuned_constant()
    relay = json.loads((V3 / "tuned.json").read_text())["tuned"]["relay_esc"]["config"]
    gains = [float(g) for g in sweep_gains(0.0005) if g <= MP_RANGE[1]]
    out = {"tuned_constant": constant, "relay_esc_tuned": relay, "cases": {}}
    print(f"tuned constant {constant:.5f} pu; tuned relay ESC {relay}")
    print(f"{'machines':9s} {'case':4s} {'tuned relay ESC':>16s} {'paper relay ESC':>16s} {'midpoint':>9s} "
          f"{'static oracle':>14s} {'at':>7s}")
    for machines in ("classical", "detailed"):
        for case in (1, 2, 3):
            kw = dict(case=case, grid="ieee68_tf", machines=machines)
            policies = {"constant": FixedGain(constant), "relay_tuned": RelayESC(**relay), "relay_paper": RelayESC(),
                        "midpoint": FixedGain(FIG5_DAMPED_MP)}
            runs = run_policies(policies, ENV, [0], N_EVENTS, **kw)
            sums = {k: float(v.J.sum()) for k, v in runs.items()}
            fixed = run_policies({f"{g:.4f}": FixedGain(g) for g in gains}, ENV, [0], N_EVENTS, **kw)
            totals = {g: float(v.J.sum()) for g, v in fixed.items()}
            best = min(totals, key=totals.get)
            regret = {k: sums[k] - sums["constant"] for k in sums}
            regret["static_oracle"] = totals[best] - sums["constant"]
            out["cases"][f"{machines} case{case}"] = {"sum_J": sums, "regret": regret, "static_oracle_mp": float(best),
                                                      "stable": bool(all(v.stable.all() for v in runs.values()))}
            print(f"{machines:9s} {case:4d} {regret['relay_tuned']:16.1f} {regret['relay_paper']:16.1f} "
                  f"{regret['midpoint']:9.1f} {regret['static_oracle']:14.1f} {float(best):7.4f}   "
                  f"(constant ΣJ {sums['constant']:.1f})")
    path = ROOT / "results" / "detailed_cases.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(out, indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
