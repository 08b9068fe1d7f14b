#!/usr/bin/python3
"""Draws docs/accuracy.png from the CSV tables of build/benchmarks/accuracy_map.
Usage: benchmarks/plot_accuracy.py CSV_DIR OUTPUT_PNG   (Debian's python3-matplotlib)"""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.colors import LogNorm
import numpy as np


def grid(rows, xkey, ykey, zkey, select=lambda r: True):
    rows = [r for r in rows if select(r)]
    xs = sorted({float(r[xkey]) for r in rows})
    ys = sorted({float(r[ykey]) for r in rows})
    z = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        z[ys.index(float(r[ykey])), xs.index(float(r[xkey]))] = abs(float(r[zkey]))
    return np.array(xs), np.array(ys), z


def main():
    folder, out = sys.argv[1], sys.argv[2]
    small = list(csv.DictReader(open(folder + "/small_source.csv")))
    law = list(csv.DictReader(open(folder + "/sum_law.csv")))
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5), constrained_layout=True)
    norm = LogNorm(vmin=1e-5, vmax=1)
    for ax, where in zip(axes[0], ["peak", "flank"]):
        x, y, z = grid(small, "source_diameter_deg", "tilt_spread_deg", "relative_error",
                       lambda r, w=where: r["where"] == w)
        m = ax.pcolormesh(x, y, np.maximum(z, 1e-6), norm=norm, cmap="magma_r", shading="nearest")
        _, _, est = grid(small, "source_diameter_deg", "tilt_spread_deg", "estimate",
                         lambda r, w=where: r["where"] == w)
        ax.contour(x, y, est, levels=[1e-3], colors="cyan", linewidths=1.5)
        ax.set_xscale("log"); ax.set_yscale("log")
        ax.set_xlabel("source diameter (degrees)"); ax.set_ylabel("tilt spread σ (degrees)")
        ax.axvline(0.533, color="white", linestyle=":", linewidth=1)
        ax.set_title(f"small-source formula: |N error| vs the disk integral ({where})")
    fig.colorbar(m, ax=axes[0], label="relative error (cyan: estimate = 1e-3, integrate right of it)")
    for ax, key, title in zip(axes[1], ["gaussian_error", "cornish_fisher_error"],
                              ["Gaussian", "Cornish–Fisher (skew + kurtosis)"]):
        x, y, z = grid(law, "count", "optical_depth", key)
        m2 = ax.pcolormesh(x, np.maximum(y, 1e-3), np.clip(z, 1e-5, 1), norm=norm, cmap="magma_r",
                           shading="nearest")
        ax.contour(x, np.maximum(y, 1e-3), z, levels=[0.01], colors="cyan", linewidths=1.5)
        ax.set_xscale("log"); ax.set_yscale("log")
        ax.set_xlabel("mean sparkle count N"); ax.set_ylabel("optical depth Hκ")
        ax.set_title(f"{title} law of the sum: worst quantile error")
    fig.colorbar(m2, ax=axes[1], label="fraction of the 0.1–0.9 spread (cyan: 1 %, the default --tolerance)")
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main()
