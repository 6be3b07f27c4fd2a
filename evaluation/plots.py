"""The eval's figures: success by category as grouped bars (Figs. 4 and 5)."""

from __future__ import annotations

from pathlib import Path


def plot_categories(summary: dict, key: str, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cats = sorted({c for s in summary.values() for c in s[key]})
    fig, ax = plt.subplots(figsize=(max(6, 1.4 * len(cats)), 4))
    width = 0.8 / max(1, len(summary))
    for i, (system, s) in enumerate(summary.items()):
        ax.bar([j + i * width for j in range(len(cats))], [s[key].get(c) or 0 for c in cats], width,
               label=system)
    ax.set_xticks([j + width * (len(summary) - 1) / 2 for j in range(len(cats))], cats, rotation=20)
    ax.set(ylabel="success (%)", ylim=(0, 105), title=title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
