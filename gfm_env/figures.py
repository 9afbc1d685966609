"""Figures drawn from result files (CSV/JSON); nothing here simulates."""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

#: The paper's reported optimum per topology (section V).
PAPER_OPTIMA = {"S1": 0.011, "S2": 0.012, "S3": 0.015, "S4": 0.014}


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def plot_sweep(csv_path: Path, png_path: Path) -> None:
    """J vs mp, one curve per scenario, our minimum and the paper's optimum marked."""
    rows = read_csv(csv_path)
    scenarios = sorted({r["scenario"] for r in rows})
    fig, axes = plt.subplots(1, len(scenarios), figsize=(3.2 * len(scenarios), 3.2), sharey=True)
    axes = [axes] if len(scenarios) == 1 else axes
    for ax, sc in zip(axes, scenarios):
        pts = sorted((float(r["mp"]), float(r["J"]), r["stable"] == "True") for r in rows if r["scenario"] == sc)
        mp = [p[0] for p in pts]
        J = [p[1] for p in pts]
        ax.plot(mp, J, "o-", ms=3, color="C0")
        unstable = [(m, j) for m, j, ok in pts if not ok]
        if unstable:
            ax.plot(*zip(*unstable), "x", color="C3", label="unstable")
        inside = [(j, m) for m, j, _ in pts if m <= 0.022]
        j_min, m_min = min(inside)
        ax.axvline(m_min, color="C0", ls=":", lw=1)
        ax.axvline(PAPER_OPTIMA.get(sc, float("nan")), color="C1", ls="--", lw=1, label="paper optimum")
        ax.set_title(f"{sc}: min at {m_min:.4f}")
        ax.set_xlabel("droop gain mp [pu]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("cost J")
    axes[0].legend(fontsize=7)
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
