"""Heat maps of the network study (examples/network_study.toml): for each metric, a panel
per receiver policy × drift compensation, over jitter std and loss rate.

    teleop sweep examples/network_study.toml --out network_study.parquet
    python examples/network_study_maps.py network_study.parquet docs/ [--prefix network_study]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import sysdesc  # noqa: E402
from sysdesc.tools.sweep import DESCRIPTIONS, UNITS  # noqa: E402

RECEIVERS = {0: "newest packet", 1: "playout buffer"}
COMPENSATION = {0: "no compensation", 1: "tank-paid compensation"}


def maps(table, metric: str, out: Path) -> Path:
    fig, axes = plt.subplots(2, 2, figsize=(10, 8), constrained_layout=True)
    values = table[metric].astype(float)
    norm = matplotlib.colors.LogNorm(vmin=max(values[values > 0].min(), 1e-9), vmax=values.max()) \
        if (values > 0).all() and values.max() / values[values > 0].min() > 100 else None
    for (r, c), a in zip([(r, c) for r in RECEIVERS for c in COMPENSATION], axes.flat):
        sub = table[(table["receiver"] == r) & (table["compensation"] == c)]
        grid = sub.pivot_table(index="loss", columns="jitter", values=metric, aggfunc="mean")
        im = a.imshow(grid.values, origin="lower", aspect="auto", cmap="viridis", norm=norm,
                      vmin=None if norm else values.min(), vmax=None if norm else values.max())
        a.set_xticks(range(len(grid.columns)), [f"{v:g}" for v in grid.columns])
        a.set_yticks(range(len(grid.index)), [f"{v:g}" for v in grid.index])
        a.set(xlabel="jitter std (AR(1), τ_c = 50 ms) [s]", ylabel="loss probability",
              title=f"{RECEIVERS[r]}, {COMPENSATION[c]}")
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                # three digits: at two, force_rmse's 4.512–4.550 N read 4.5 and 4.6
                a.text(j, i, f"{grid.values[i, j]:.3g}", ha="center", va="center", fontsize=8,
                       color="white" if (im.norm(grid.values[i, j]) < 0.6) else "black")
    fig.colorbar(im, ax=axes, label=f"{metric} [{UNITS.get(metric, '')}]")
    fig.suptitle(f"{DESCRIPTIONS.get(metric, metric)} — free_space, 10 s, averaged wave sampling")
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    ap.add_argument("results")
    ap.add_argument("folder")
    ap.add_argument("--prefix", default="network_study")
    args = ap.parse_args()
    if not Path(args.results).is_file():
        ap.error(f"no such file {args.results!r} (run `teleop sweep examples/network_study.toml --out FILE` first)")
    try:
        table = sysdesc.tools.sweep.load_results(args.results, advice="")
    except sysdesc.TeleopError as e:
        ap.error(str(e))
    missing = [c for c in ("drift", "jitter", "loss", "receiver", "compensation") if c not in table]
    if missing:
        ap.error(f"{args.results}: not the network study's table (no column {missing[0]!r}; "
                 "it is `teleop sweep examples/network_study.toml`'s)")
    folder = Path(args.folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        ap.error(f"folder {args.folder!r} cannot be made ({e.strerror or e})")
    for metric in ("drift", "pos_rmse", "force_rmse"):
        print("wrote", maps(table, metric, folder / f"{args.prefix}_{metric}.png"))


if __name__ == "__main__":
    main()
