"""Calibration study: which physically meaningful knobs move the cost optimum (issue 3).

For each variant (model knobs, event, window, cost signal) it sweeps the droop gain over
S1-S4 and records the optimum per topology, the cost level, whether the optimum is
interior, and how the paper's Fig. 5 event (line 26-28 trip + large load step) behaves at
mp = 0.0125 and 0.0235 (peak-to-peak GFM frequency over the last 5 s of 20 s, and the
damping of the least damped GFM mode at equilibrium), and the critical gain per topology
(:func:`gfm_env.linear.critical_gain`). Writes
``results/calibration.csv``. Command line (``gfm-env calibrate`` or ``python scripts/calibrate.py``)::

    gfm-env calibrate [--step 0.001] [--base default|limited|v1] [--only NAME ...]
                      [--grid KNOB=V1,V2 ...] [--executor local|ray] [--jobs N] [--ray-address HOST:PORT]

``--grid`` replaces the list of variants by every combination of the given model knobs
(fields of ModelConfig, REGFMA1Params or GFMSizing; ``none`` for None), e.g.
``--grid inertia_scale=0.33,0.35,0.37 Xe=0.065,0.07 TPf=0.05,0.06``. Each row also says how
far the optima lie from the paper's (``optima_abs_dev``, summed over S1-S4) and whether the
Fig. 5 response is reproduced (``fig5_met``, :data:`gfm_env.experiments.fig5.FIG5_OSCILLATING_PP_HZ`).

Each variant is one task (:func:`study_task`), so the variants run in parallel on any
executor (:mod:`gfm_env.executor`) with the same rows.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gfm_env import executor as executors
from gfm_env.experiments.study import Step, Study
from gfm_env.paper import FIG5_DAMPED_MP, MP_RANGE, OPTIMA, REFERENCE_MP, TOPOLOGIES


@dataclass(frozen=True)
class Variant:
    """One point of the study: changes to the model, the event, the window, the signal."""

    name: str
    model: dict = field(default_factory=dict)
    size: float = 0.1
    t_off: float | None = 5.0
    t_end: float = 10.0
    signal: str = "coi"
    trip: str | None = None
    buses: tuple[int, ...] | None = None
    preset: str = "default"


VARIANTS = [
    Variant("base"),
    Variant("v1 model (preset)", preset="v1"),
    Variant("no P delay (REGFM_A1 as specified)", model={"p_avg_cycles": None}),
    Variant("P average 2 cycles", model={"p_avg_cycles": 2}),
    Variant("P delay 5 ms", model={"p_avg_cycles": None, "p_delay": 0.005}),
    Variant("P delay 10 ms", model={"p_avg_cycles": None, "p_delay": 0.010}),
    Variant("TPf 0.05", model={"TPf": 0.05}),
    Variant("Xe 0.065", model={"Xe": 0.065}),
    Variant("Xe 0.075", model={"Xe": 0.075}),
    Variant("H x 0.35", model={"inertia_scale": 0.35}),
    Variant("bare preset (paper eqs 2a-2d)", preset="bare"),
    Variant("bare, sustained step", preset="bare", t_off=None),
    Variant("sustained step", t_off=None),
    Variant("pulse off at 7 s, 20-s window", t_off=7.0, t_end=20.0),
    Variant("20-s window", t_end=20.0),
    Variant("H x 0.2", model={"inertia_scale": 0.2}),
    Variant("H x 0.3", model={"inertia_scale": 0.3}),
    Variant("H x 0.4", model={"inertia_scale": 0.4}),
    Variant("H x 0.5", model={"inertia_scale": 0.5}),
    Variant("D x 0", model={"damping_scale": 0.0}),
    Variant("TPf 0.01", model={"TPf": 0.01}),
    Variant("TPf 0.1", model={"TPf": 0.1}),
    Variant("Xe 0.15", model={"Xe": 0.15}),
    Variant("Xe 0.05", model={"Xe": 0.05}),
    Variant("no P limiter", model={"p_limiter": False}),
    Variant("no current limit", model={"current_limiter": False}),
    Variant("Imax 1.5", model={"Imax": 1.5}),
    Variant("rating 1.0 x load, dispatch 0.3", model={"rating_factor": 1.0, "dispatch": 0.3}),
    Variant("rating 0.3 x load, dispatch 0.7", model={"rating_factor": 0.3, "dispatch": 0.7}),
    Variant("rating 0.1 x load", model={"rating_factor": 0.1}),
    Variant("dispatch 0.5", model={"dispatch": 0.5}),
    Variant("load pulse 5 %", size=0.05),
    Variant("load pulse 20 %", size=0.2),
    Variant("GFM frequencies in the cost", signal="gfm"),
    Variant("pulse + trip 26-28", trip=TOPOLOGIES["S2"][0]),
    Variant("pulse at buses 25-29 (near 26-28)", buses=(25, 26, 27, 28, 29), size=0.3),
    Variant("pulse at buses 41, 42 (near 41-42)", buses=(41, 42), size=0.2),
]


#: The presets the variants may modify (``--base``).
BASES = ("default", "limited", "v1")


def build(v: Variant, base: str = "default"):
    from gfm_env.devices import GFMSizing, preset
    from gfm_env.scenarios import Disturbance, LineTrip, LoadChange

    cfg = preset(base if v.preset == "default" else v.preset)
    sizing = {k: v.model[k] for k in ("rating_factor", "dispatch") if k in v.model}
    rest = {k: val for k, val in v.model.items() if k not in sizing}
    if sizing:
        cfg = cfg.replace(sizing=GFMSizing(**{**vars(cfg.sizing), **sizing}))
    cfg = cfg.replace(**rest) if rest else cfg
    trips = (LineTrip(v.trip),) if v.trip else ()
    event = Disturbance(loads=(LoadChange(v.size, buses=v.buses, t_off=v.t_off),), trips=trips, name=v.name)
    return cfg, event


def study(v: Variant, gains: np.ndarray, base: str = "default") -> dict:
    from gfm_env.evaluate import score
    from gfm_env.experiments.fig5 import FIG5_DAMPED_PP_HZ, FIG5_OSCILLATING_PP_HZ, fig5_response
    from gfm_env.linear import critical_gain, modes
    from gfm_env.metrics import CostSpec
    from gfm_env.simulator import System, get_system

    cfg, event = build(v, base)
    spec = CostSpec(signal=v.signal)
    row: dict = {"variant": v.name}
    for topology in TOPOLOGIES:
        if v.trip and v.trip in TOPOLOGIES[topology]:
            row[f"{topology}_opt"] = row[f"{topology}_Jmin"] = row[f"{topology}_interior"] = ""
            continue
        sc = score(get_system(topology, cfg), event, gains, spec=spec, t_end=v.t_end)
        inside = gains <= MP_RANGE[1]
        J = np.where(sc.stable, sc.J, np.inf)[inside]
        k = int(np.argmin(J))
        row[f"{topology}_opt"] = float(gains[inside][k])
        row[f"{topology}_Jmin"] = float(J[k])
        row[f"{topology}_interior"] = bool(0 < k < inside.sum() - 1)
        row[f"{topology}_unstable"] = int((~sc.stable).sum())
        # Local minima other than the global one (non-convexity).
        loc = [i for i in range(1, len(J) - 1) if J[i] < J[i - 1] and J[i] < J[i + 1]]
        row[f"{topology}_n_local_min"] = len(loc)
        row[f"{topology}_Jrange"] = f"{J.min():.1f}-{J[np.isfinite(J)].max():.1f}"
        row[f"{topology}_mp_critical"] = critical_gain(get_system(topology, cfg))
    fig5, pp = fig5_response(get_system("S1", cfg), [FIG5_DAMPED_MP, REFERENCE_MP])
    row[f"fig5_pp_hz_{FIG5_DAMPED_MP}"], row[f"fig5_pp_hz_{REFERENCE_MP}"] = float(pp[0]), float(pp[1])
    row["fig5_stable"] = "/".join(str(bool(s)) for s in fig5.stable)
    row["fig5_met"] = bool(pp[0] <= FIG5_DAMPED_PP_HZ and pp[1] >= FIG5_OSCILLATING_PP_HZ)
    if all(isinstance(row.get(f"{t}_opt"), float) for t in OPTIMA):
        row["optima_abs_dev"] = float(sum(abs(row[f"{t}_opt"] - OPTIMA[t]) for t in OPTIMA))
    system = System("S1", cfg)
    for mp in (FIG5_DAMPED_MP, REFERENCE_MP):
        m = modes(system, mp, gfm_only=True)
        row[f"zeta_gfm_{mp}"] = float(m["damping"][0])
        row[f"f_gfm_{mp}"] = float(m["freq_hz"][0])
    return row


def study_task(task: tuple[Variant, np.ndarray, str]) -> dict:
    """:func:`study` of ``(variant, gains, base)``; an infeasible variant gives a row with its error."""
    v, gains, base = task
    try:
        return study(v, gains, base)
    except ValueError as err:  # e.g. a GFM starting beyond Emax: the variant is infeasible
        return {"variant": v.name, "error": str(err)}


def parse_grid(items: list[str]) -> list[Variant]:
    """Variants for every combination of ``KNOB=V1,V2,...`` items (``none`` is None; a
    value without a point or exponent is an int)."""
    import itertools

    def value(text: str) -> float | int | None:
        if text.lower() == "none":
            return None
        return int(text) if text.lstrip("-").isdigit() else float(text)

    knobs = {}
    for item in items:
        name, sep, values = item.partition("=")
        if not sep or not name or not values:
            raise ValueError(f"grid item {item!r} is not KNOB=V1,V2,...")
        knobs[name] = [value(v) for v in values.split(",")]
    return [Variant(" ".join(f"{k}={v}" for k, v in zip(knobs, combo)), model=dict(zip(knobs, combo)))
            for combo in itertools.product(*knobs.values())]


class Calibration(Study):
    """The calibration as a study of one stamped step (the variants' CSV), keyed on the
    variants, the gains, the base preset and the code."""

    def __init__(self, out: Path, variants: list[Variant], gains: np.ndarray, base: str = "default",
                 executor: Any = None, force: bool = False):
        super().__init__(Path(out).parent, force=force, executor=executor)
        self.kind, self.file, self.variants, self.gains, self.base = "calibrate", Path(out).name, variants, gains, base
        self.record_name = f"{Path(out).stem}_run.json"

    def steps(self) -> list[Step]:
        from gfm_env.results import write_csv

        def run() -> None:
            write_csv(self.path(self.file), self.executor.map(study_task, [(v, self.gains, self.base)
                                                                            for v in self.variants]))

        def fields() -> dict[str, Any]:
            return {"variants": [dataclasses.asdict(v) for v in self.variants], "gains": self.gains.tolist(),
                    "base": self.base}

        return [Step("variants", (self.file,), run, fields)]


def _parse(value: str) -> Any:
    """A CSV cell back as the number or flag it was written from."""
    if value in ("True", "False"):
        return value == "True"
    try:
        return float(value)
    except ValueError:
        return value


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="gfm-env calibrate", description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=0.001, help="gain step [pu]")
    parser.add_argument("--only", nargs="*", help="run only the variants with these names")
    parser.add_argument("--base", default="default", help="preset the variants modify: default, limited or v1")
    parser.add_argument("--grid", nargs="+", metavar="KNOB=V1,V2", help="every combination of these model knobs "
                        "instead of the list of variants")
    parser.add_argument("--out", type=Path, default=Path("results/calibration.csv"))
    parser.add_argument("--force", action="store_true", help="redo the variants even if their file is up to date")
    executors.add_arguments(parser)
    args = parser.parse_args(argv)
    from gfm_env.experiments.flags import check_out, locked
    from gfm_env.experiments.sweep import sweep_gains

    check_out(parser, args.out, folder=False)
    if args.base not in BASES:
        parser.error(f"--base must be one of {', '.join(BASES)}, got {args.base!r}")
    if args.only is not None:
        unknown = sorted(set(args.only) - {v.name for v in VARIANTS})
        if unknown or not args.only:
            parser.error(f"--only takes variant names among {[v.name for v in VARIANTS]}, got "
                         f"{unknown or 'none'}")

    try:
        gains = sweep_gains(args.step)
    except ValueError as err:
        parser.error(f"--step: {err}")
    try:
        variants = parse_grid(args.grid) if args.grid else [v for v in VARIANTS if not args.only or v.name in args.only]
        for v in variants:
            build(v, args.base)  # an unknown knob or a bad value fails here, before any work
    except (TypeError, ValueError) as err:
        parser.error(f"--grid: {err}" if args.grid else str(err))
    t0 = time.perf_counter()
    with locked(parser, args.out.parent), executors.from_args(parser, args) as executor:
        Calibration(args.out, variants, gains, args.base, executor, force=args.force).run()
    from gfm_env.results import read_csv

    rows = [{k: _parse(v) for k, v in r.items() if v != ""} for r in read_csv(args.out)]
    print(f"{len(rows)} variants in {time.perf_counter() - t0:.0f} s -> {args.out}")
    w = max(len(r["variant"]) for r in rows)
    for r in rows:
        if "error" in r:
            print(f"{r['variant']:{w}} infeasible: {r['error']}")
            continue
        opts = " ".join(f"{t}:{r.get(t + '_opt', '')!s:>6}{'' if r.get(t + '_interior') else '*'}" for t in
                        ("S1", "S2", "S3", "S4"))
        print(f"{r['variant']:{w}} {opts}  Jmin S1 {r.get('S1_Jmin', float('nan')):6.2f}  "
              f"fig5 p-p {r[f'fig5_pp_hz_{FIG5_DAMPED_MP}']:.3f}/{r[f'fig5_pp_hz_{REFERENCE_MP}']:.3f} Hz  "
              f"zeta {r[f'zeta_gfm_{FIG5_DAMPED_MP}']:.2f}/{r[f'zeta_gfm_{REFERENCE_MP}']:.2f}  "
              f"critical S1 {r.get('S1_mp_critical', float('nan')):.4f}  "
              f"dev {r.get('optima_abs_dev', float('nan')):.4f}  fig5 {'met' if r['fig5_met'] else 'not met'}")
