"""The figures of docs/detailed.md, from the files the study wrote (no simulation):

- ``docs/detailed_fig3.png``: J against mp in S1-S4 on ieee68_tf for each machine variant of
  ``scripts/detailed_study.py`` (``results/detailed_study.csv``);
- ``docs/detailed_fig5.png``: Fig. 5 (the 26-28 trip with +20 % load) at 0.0125 and 0.0235,
  classical against detailed (``results/study/tf_{classical,detailed}/fig5.csv``, made by
  ``gfm-env reproduce --grid ieee68_tf --machines classical|detailed --out results/study/tf_...``).

Usage::

    python scripts/detailed_figures.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from gfm_env.paper import FIG5_DAMPED_MP, MP_RANGE, REFERENCE_MP  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LABELS = {"classical": "classical (E' behind X'd)", "genrou": "GENROU, constant Efd",
          "genrou+avr": "GENROU + exciters", "detailed": "GENROU + exciters + IEEEST (the DYR)"}


def fig3() -> Path:
    rows = pd.read_csv(ROOT / "results" / "detailed_study.csv")
    topologies = sorted(rows["scenario"].unique())
    fig, axes = plt.subplots(1, len(topologies), figsize=(3.3 * len(topologies), 3.4), sharey=True, squeeze=False)
    for ax, topology in zip(axes[0], topologies):
        for k, (variant, label) in enumerate(LABELS.items()):
            on = rows[(rows["scenario"] == topology) & (rows["variant"] == variant) & (rows["mp"] <= MP_RANGE[1])]
            on = on.sort_values("mp")
            ax.plot(on["mp"], on["J"], "o-", ms=2.5, lw=1.2, color=f"C{k}", label=label)
            best = on.loc[on["J"].idxmin()]
            ax.plot([best["mp"]], [best["J"]], "*", ms=9, color=f"C{k}")
        ax.set_title(f"{topology} (ieee68_tf)", fontsize=9)
        ax.set_xlabel("droop gain mp [pu]")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel(f"cost J (each model's reference at {REFERENCE_MP})")
    axes[0, 0].legend(fontsize=6.5)
    fig.suptitle("Fig. 3 with detailed machines: the minimum (stars) moves to the lowest gain as the machines' "
                 "damping arrives", fontsize=9)
    fig.tight_layout()
    path = ROOT / "docs" / "detailed_fig3.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def fig5() -> Path:
    fig, axes = plt.subplots(2, 2, figsize=(9, 5.4), sharex=True, sharey=True)
    for r, machines in enumerate(("classical", "detailed")):
        rows = pd.read_csv(ROOT / "results" / "study" / f"tf_{machines}" / "fig5.csv")
        for c, mp in enumerate((FIG5_DAMPED_MP, REFERENCE_MP)):
            sel = rows[abs(rows["mp"] - mp) < 1e-9]
            ax = axes[r, c]
            ax.fill_between(sel["t"], sel["gfm_min_hz"], sel["gfm_max_hz"], color="C0", alpha=0.3, label="35 GFMs")
            ax.plot(sel["t"], sel["coi_hz"], color="k", lw=1.1, label="SG COI")
            ax.set_title(f"{machines} machines, mp = {mp}", fontsize=9)
            ax.grid(alpha=0.3)
        axes[r, 0].set_ylabel("Δf [Hz]")
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Fig. 5 on ieee68_tf: line 26-28 trip + 20 % load at t = 0", fontsize=9)
    fig.tight_layout()
    path = ROOT / "docs" / "detailed_fig5.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


if __name__ == "__main__":
    for path in (fig3(), fig5()):
        print(f"wrote {path}")
