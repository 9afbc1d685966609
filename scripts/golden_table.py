"""The detailed machines against PSS/E's own traces: the table of docs/detailed.md.

Runs every golden case of ``tests/test_detailed.py`` (the same table of cases, events and
comparisons) at a converged step (SciPy DOP853, rtol 1e-9) and, for the rotor angles, with
PSS/E's own method and step (modified Euler, half a cycle), and prints one row per compared
signal: our largest error, the bound the test holds it to, PowerSimulationsDynamics.jl's
tolerance. Usage::

    python scripts/golden_table.py

Writes ``results/golden_table.json`` as well.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from test_detailed import CASES, T_EVENT, errors, load  # noqa: E402


def main() -> None:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, (_, _, _, _, (a, b), checks) in CASES.items():
            case, _ = load(name, Path(tmp))
            event = [(T_EVENT, [case.branch(a, b)])]
            t0 = time.perf_counter()
            ours = errors(name, case, case.simulate(20.0, event))
            seconds = time.perf_counter() - t0
            at_psse_step = errors(name, case, case.simulate(20.0, event, method="psse", dt=1 / 120))
            for what, _, _, bound, theirs in checks:
                rows.append({"case": name, "signal": what, "ours": ours[what], "ours_at_psse_step": at_psse_step[what],
                             "bound": bound, "psid_tolerance": theirs, "seconds": seconds})
    print(f"{'case':24s} {'signal':10s} {'ours':>9s} {'PSS/E step':>10s} {'bound':>7s} {'PSID':>6s}")
    for r in rows:
        psid = "-" if r["psid_tolerance"] is None else f"{r['psid_tolerance']:g}"
        print(f"{r['case']:24s} {r['signal']:10s} {r['ours']:9.2e} {r['ours_at_psse_step']:10.2e} {r['bound']:7g} "
              f"{psid:>6s}")
    out = ROOT / "results" / "golden_table.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
