"""Figures drawn from result files (CSV/JSON); nothing here simulates."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib
import numpy as np

from gfm_env.paper import MP_RANGE, OPTIMA
from gfm_env.results import read_frame, records

if TYPE_CHECKING:
    import pandas as pd

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

#: The paper's reported optimum per topology (section V).
PAPER_OPTIMA = OPTIMA


def plot_sweep(csv_path: Path, png_path: Path, paper: bool = True, title: str = "") -> None:
    """J vs mp, one curve per scenario, our minimum and (``paper``: a 68-bus grid) the paper's
    optimum marked, and the gains beyond the critical gain (linearly unstable) shaded."""
    rows = read_frame(csv_path)
    scenarios = sorted(rows["scenario"].unique())
    fig, axes = plt.subplots(1, len(scenarios), figsize=(3.2 * len(scenarios), 3.2), sharey=True)
    axes = [axes] if len(scenarios) == 1 else axes
    for ax, sc in zip(axes, scenarios):
        on = rows[rows["scenario"] == sc]
        pts = sorted(zip(on["mp"], on["J"], on["stable"]))
        mp = [p[0] for p in pts]
        J = [p[1] for p in pts]
        ax.plot(mp, J, "o-", ms=3, color="C0")
        unstable = [(m, j) for m, j, ok in pts if not ok]
        if unstable:
            ax.plot(*zip(*unstable), "x", color="C3", label="unstable")
        inside = [(j, m) for m, j, _ in pts if m <= MP_RANGE[1]]
        j_min, m_min = min(inside)
        ax.axvline(m_min, color="C0", ls=":", lw=1)
        if paper:
            ax.axvline(PAPER_OPTIMA.get(sc, float("nan")), color="C1", ls="--", lw=1, label="paper optimum")
        critical = on["mp_critical"].dropna().unique() if "mp_critical" in on else []
        c = float(critical[0]) if len(critical) else float("inf")
        if c < mp[-1]:
            ax.axvspan(c, mp[-1], color="C3", alpha=0.12, lw=0, label="linearly unstable")
        ax.set_title(f"{sc}: min at {m_min:.4f}" + (f", critical {c:.4f}" if np.isfinite(c) else ""), fontsize=9)
        ax.set_xlabel("droop gain mp [pu]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("cost J")
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    png_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png_path, dpi=120)
    plt.close(fig)


def render_event(traj: object | None, gains: list[float], mp_range: tuple[float, float]) -> np.ndarray:
    """RGB image of the last event's frequencies and the gain history (env rendering)."""

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(8, 3), dpi=80)
    if traj is not None:
        t = traj.t
        ax1.plot(t, 60 * traj.dw_gfm[-1], color="C0", lw=0.5, alpha=0.4)
        ax1.plot(t, 60 * traj.dw_coi[-1], color="k", lw=1.5, label="SG COI")
        ax1.legend(fontsize=7)
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("Δf [Hz]")
    ax1.set_title("last event (GFMs thin)")
    ax2.plot(range(1, len(gains) + 1), gains, "o-", ms=3)
    ax2.set_ylim(*mp_range)
    ax2.set_xlabel("event")
    ax2.set_ylabel("mp [pu]")
    ax2.set_title("droop gain")
    fig.tight_layout()
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return image


def _curve_band(ax: Any, rows: pd.DataFrame, color: str, label: str) -> None:
    """One learning curve of ``rows`` (a curve CSV's rows of one agent and scenario): its IQM
    against training events, with the 95 % CI as a band."""
    sel = rows.sort_values("train_events", kind="stable")
    x = list(sel["train_events"])
    ax.plot(x, list(sel["iqm"]), "-o", ms=3, color=color, label=label)
    ax.fill_between(x, list(sel["ci_low"]), list(sel["ci_high"]), color=color, alpha=0.2)


def plot_regret_curves(curve_csv: Path, summary_csv: Path, png_path: Path) -> None:
    """The benchmark's answer in one figure: regret against the tuned constant (IQM, 95 % CI)
    per scenario; the SB3 algorithms against their training events (0: untrained), the
    tuned hand-written tuners and the per-topology constant as horizontal lines, the
    constant itself at 0."""
    curve, summary = read_frame(curve_csv), read_frame(summary_csv)
    scenarios = list(curve["scenario"].unique()) or list(summary["scenario"].unique())
    algos = list(curve["agent"].unique())
    flat = [k for k in ("relay_esc_tuned", "adaptive_relay_esc_tuned", "perturbation_esc_tuned", "bayes_opt_tuned",
                        "topology_constant", "relay_esc") if (summary["row"] == k).any()]
    fig, axes = plt.subplots(1, len(scenarios), figsize=(3.6 * len(scenarios), 3.9), squeeze=False)
    for c, sc in enumerate(scenarios):
        ax = axes[0, c]
        for a, algo in enumerate(algos):
            _curve_band(ax, curve[(curve["agent"] == algo) & (curve["scenario"] == sc)], f"C{a}", algo.upper())
        for f, key in enumerate(flat):
            level = summary.loc[(summary["row"] == key) & (summary["scenario"] == sc)
                                & (summary["metric"] == "vs_tuned_constant"), "iqm"]
            if len(level):
                ax.axhline(float(level.iloc[0]), color=f"C{len(algos) + f}", ls="--", lw=1,
                           label=key.replace("_", " "))
        ax.axhline(0.0, color="k", lw=1.2, label="tuned constant")
        ax.set_yscale("symlog", linthresh=10.0)
        ax.set_title(sc)
        ax.set_xlabel("training events")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("ΣJ - ΣJ(tuned constant) per episode")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(6, len(labels)), fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    png_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png_path, dpi=110)
    plt.close(fig)


def plot_benchmark_cases(csv_path: Path, png_path: Path) -> None:
    """Gain and cost per event on the paper cases' lists: the tuned constant, the paper's
    relay ESC, the tuned tuners and the first seed of each SB3 algorithm, the per-event
    oracle's cost dashed."""
    rows = read_frame(csv_path)
    scenarios = list(rows["scenario"].unique())
    agents = [a for a in rows["agent"].unique() if a != "midpoint"
              and not (a in ("adaptive_relay_esc", "perturbation_esc", "bayes_opt") and
                       (rows["cold"] & (rows["agent"] == a)).any())]
    fig, axes = plt.subplots(2, max(1, len(scenarios)), figsize=(4.2 * max(1, len(scenarios)), 5.6), sharex=True,
                             squeeze=False)
    for c, sc in enumerate(scenarios):
        on = rows[rows["scenario"] == sc]
        for a, agent in enumerate(agents):
            sel = on[on["agent"] == agent].sort_values("event", kind="stable")
            color = plt.cm.tab20(a % 20)
            axes[0, c].plot(list(sel["event"]), list(sel["mp"]), lw=1, color=color, label=agent)
            axes[1, c].plot(list(sel["event"]), list(sel["J"]), lw=1, color=color)
        sel = on[on["agent"] == agents[0]].sort_values("event", kind="stable")
        axes[1, c].plot(list(sel["event"]), list(sel["J_star"]), "k--", lw=1, label="per-event oracle")
        axes[0, c].set_title(sc)
        axes[1, c].set_xlabel("event")
    axes[0, 0].set_ylabel("mp [pu]")
    axes[1, 0].set_ylabel("cost J")
    axes[0, 0].legend(fontsize=6, ncol=2)
    axes[1, 0].legend(fontsize=6)
    fig.tight_layout()
    png_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png_path, dpi=110)
    plt.close(fig)


def plot_esc_tracking(csv_path: Path, png_path: Path) -> None:
    """Paper Fig. 4: relay ESC gain (left axis) and cost (right axis) per iteration, cases 1-3."""
    rows = read_frame(csv_path)
    cases = sorted(int(c) for c in rows["case"].unique())
    fig, axes = plt.subplots(len(cases), 1, figsize=(7, 2.4 * len(cases)), sharex=True, squeeze=False)
    for ax, case in zip(axes[:, 0], cases):
        sel = rows[rows["case"] == case]
        it, topology = list(sel["iteration"]), list(sel["topology"])
        ax.step(it, list(sel["mp"]), where="post", color="C0", label="ESC droop")
        ax.step(it, list(sel["mp_oracle"]), where="post", color="k", ls="--", lw=1, label="optimum")
        ax.set_ylabel("mp [pu]")
        for k in range(1, len(sel)):
            if topology[k] != topology[k - 1]:
                ax.axvline(k, color="grey", lw=0.8)
                ax.text(k + 0.5, ax.get_ylim()[1], topology[k], va="top", fontsize=8)
        twin = ax.twinx()
        twin.plot(it, list(sel["J"]), color="C3", lw=1, label="cost")
        twin.set_ylabel("J", color="C3")
        ax.set_title(f"case {case}: {topology[0]} → ... → {topology[-1]}", fontsize=9)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("ESC iteration (event)")
    fig.tight_layout()
    fig.savefig(png_path, dpi=120)
    plt.close(fig)


def plot_fig5(csv_path: Path, png_path: Path) -> None:
    """Paper Fig. 5: GFM frequency band and COI frequency at the ESC gain and at 0.0235."""
    rows = read_frame(csv_path)
    gains = sorted(float(m) for m in rows["mp"].unique())
    fig, axes = plt.subplots(1, len(gains), figsize=(4.5 * len(gains), 3.2), sharey=True, squeeze=False)
    for ax, mp in zip(axes[0], gains):
        sel = rows[rows["mp"] == mp]
        t = list(sel["t"])
        ax.fill_between(t, list(sel["gfm_min_hz"]), list(sel["gfm_max_hz"]), color="C0", alpha=0.3,
                        label="35 GFMs (range)")
        ax.plot(t, list(sel["coi_hz"]), color="k", lw=1.2, label="SG COI")
        ax.set_title(f"mp = {mp}")
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("Δf [Hz]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("line 26-28 trip + 20 % load step at t = 0", fontsize=9)
    fig.tight_layout()
    fig.savefig(png_path, dpi=120)
    plt.close(fig)


def plot_learning_curves(csv_path: Path, png_path: Path) -> None:
    """Dynamic regret (IQM, 95 % CI band over training seeds) against training events, per
    scenario, with relay ESC's level (it does not train) as a dashed line."""
    rows = read_frame(csv_path)
    scenarios = list(rows["scenario"].unique())
    agents = [a for a in rows["agent"].unique() if rows.loc[rows["agent"] == a, "train_events"].iloc[0] > 0]
    fig, axes = plt.subplots(1, len(scenarios), figsize=(4 * len(scenarios), 3.4), squeeze=False)
    for c, sc in enumerate(scenarios):
        ax = axes[0, c]
        for a, agent in enumerate(agents):
            _curve_band(ax, rows[(rows["agent"] == agent) & (rows["scenario"] == sc)], f"C{a}", agent)
        for r in records(rows[(rows["scenario"] == sc) & (rows["train_events"] == 0)]):
            ax.axhline(r["iqm"], color="k", ls="--", lw=1, label=r["agent"])
        ax.set_title(sc)
        ax.set_xlabel("training events")
        ax.set_yscale("log")
    axes[0, 0].set_ylabel("dynamic regret (IQM, 95 % CI)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png_path, dpi=110)
    plt.close(fig)


def network_layout() -> dict[int, tuple[float, float]]:
    """2-D positions of the 68 buses: a spectral layout of the network graph (the two
    smallest non-trivial eigenvectors of its Laplacian, weighted by 1/x per branch), the
    case having no geographic coordinates."""
    from scipy.linalg import eigh

    from gfm_env.case68 import load_case68

    case = load_case68()
    n = case.n_bus
    L = np.zeros((n, n))
    for f, t, x in zip(case.f_bus, case.t_bus, case.x):
        i, j = case.bus_index[int(f)], case.bus_index[int(t)]
        w = 1.0 / max(abs(float(x)), 1e-3)
        w = np.log1p(w)  # keep short transformer branches from collapsing their buses together
        L[i, j] -= w
        L[j, i] -= w
        L[i, i] += w
        L[j, j] += w
    _, vec = eigh(L)
    return {int(b): (float(vec[k, 1]), float(vec[k, 2])) for k, b in enumerate(case.bus)}


def plot_zonal_network(oracle_csv: Path, png_path: Path) -> None:
    """The 68-bus network with its five areas; each GFM coloured by its area's gain in the
    zonal per-event oracle (median over the events), one panel per disturbed area."""
    from matplotlib.colors import Normalize

    from gfm_env.areas import AREAS, bus_areas
    from gfm_env.case68 import load_case68

    oracle = read_frame(oracle_csv)
    rows = records(oracle[oracle["mode"] == "zonal"])
    case, areas, pos = load_case68(), bus_areas(), network_layout()
    lo, hi = MP_RANGE
    disturbed = [a for a in AREAS if any(r["area"] == a for r in rows)]
    if not disturbed:
        return
    fig, axes = plt.subplots(1, len(disturbed), figsize=(3.3 * len(disturbed), 3.6), squeeze=False)
    norm = Normalize(lo, hi)
    markers = dict(zip(AREAS, "osD^v"))
    for ax, area in zip(axes[0], disturbed):
        sel = [np.array(json.loads(r["action"])) for r in rows if r["area"] == area]
        gains = lo + 0.5 * (np.median(np.array(sel), axis=0) + 1.0) * (hi - lo)
        for f, t in zip(case.f_bus, case.t_bus):
            (x1, y1), (x2, y2) = pos[int(f)], pos[int(t)]
            ax.plot([x1, x2], [y1, y2], color="0.8", lw=0.6, zorder=1)
        for g in case.gen_bus:
            x, y = pos[int(g)]
            ax.plot(x, y, "s", color="k", ms=3, zorder=2)
        sc = None
        for a in AREAS:
            buses = [b for b in case.load_buses if areas[b] == a]
            xy = np.array([pos[b] for b in buses])
            sc = ax.scatter(xy[:, 0], xy[:, 1], c=np.full(len(buses), gains[AREAS.index(a)]), cmap="viridis",
                            norm=norm, marker=markers[a], s=40 if a == area else 22,
                            edgecolors="r" if a == area else "none", zorder=3, label=a)
        ax.set_title(f"event in {area} ({len(sel)} events)", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    axes[0, 0].legend(fontsize=6, loc="lower left", markerscale=0.7)
    fig.colorbar(sc, ax=axes[0].tolist(), shrink=0.8, label="zonal optimal mp [pu] (median)")
    fig.savefig(png_path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_weights(pareto_csv: Path, samples_csv: Path, png_path: Path, relay_step: float) -> None:
    """Per topology: the four normalised terms against the gain with the Pareto front shaded
    and the reference weights' optimum marked (top), and where the optimum goes under the
    drawn weights, with the relay step either side of it (bottom)."""
    from gfm_env.metrics import TERMS

    pareto, samples = read_frame(pareto_csv), read_frame(samples_csv)
    topologies = list(pareto["topology"].unique())
    fig, axes = plt.subplots(2, len(topologies), figsize=(3.4 * len(topologies), 5.6), squeeze=False,
                             sharex="col")
    for c, t in enumerate(topologies):
        rows = pareto[pareto["topology"] == t]
        mp = rows["mp"].to_numpy(float)
        ax = axes[0, c]
        for k, term in enumerate(TERMS):
            ax.plot(mp, list(rows[term]), color=f"C{k}", lw=1.2, label=term)
        front = list(rows.loc[rows["on_front"], "mp"])
        ax.axvspan(min(front), max(front), color="0.85", lw=0, label="Pareto front")
        sel = samples[samples["topology"] == t]
        m0 = float(sel["mp_star_reference"].iloc[0])
        ax.axvline(m0, color="k", lw=1, ls="--", label="optimum, these weights")
        ax.set_yscale("log")
        ax.set_title(t, fontsize=9)
        ax.grid(alpha=0.3)
        ax2 = axes[1, c]
        m = sel["mp_star"].to_numpy(float)
        ax2.hist(m, bins=40, color="C0", alpha=0.8)
        ax2.axvline(m0, color="k", lw=1, ls="--")
        ax2.axvspan(m0 - relay_step, m0 + relay_step, color="C1", alpha=0.15, lw=0, label="± relay step K")
        ax2.set_xlabel("droop gain mp [pu]")
        ax2.set_xlim(mp.min(), mp.max())
    axes[0, 0].set_ylabel("normalised term")
    axes[1, 0].set_ylabel("optimum under drawn weights")
    axes[0, 0].legend(fontsize=6)
    axes[1, 0].legend(fontsize=6)
    fig.tight_layout()
    png_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png_path, dpi=110)
    plt.close(fig)
