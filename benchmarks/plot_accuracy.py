#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Draws docs/accuracy.png from the CSV tables of build/benchmarks/accuracy_map.
Usage: benchmarks/plot_accuracy.py CSV_DIR OUTPUT_PNG   (Debian's python3-matplotlib)"""
import csv
import math
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.colors import LogNorm
import numpy as np

METHODS = ["exact-table", "cornish-fisher", "gaussian", "panjer", "monte-carlo"]
TITLES = {
    "exact-table": "exact table (bake's FFT, interpolated in ln N)",
    "cornish-fisher": "Cornish–Fisher (skew + kurtosis)",
    "gaussian": "Gaussian (mean + variance)",
    "panjer": "Panjer recursion (lattice ≤ 8192)",
    "monte-carlo": "Monte Carlo, per-pixel algorithm (4096 sums)",
}
COLOURS = ["#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e"]
FLOOR = 1e-7  # errors below this are drawn at it (log axes)


def read(folder, name):
    with open(f"{folder}/{name}") as f:
        return list(csv.DictReader(f))


def number(text):
    try:
        return float(text)
    except ValueError:
        return math.nan


def grid(rows, xkey, ykey, zkey, select=lambda r: True):
    rows = [r for r in rows if select(r)]
    xs = sorted({float(r[xkey]) for r in rows})
    ys = sorted({float(r[ykey]) for r in rows})
    z = np.full((len(ys), len(xs)), np.nan)
    for r in rows:
        z[ys.index(float(r[ykey])), xs.index(float(r[xkey]))] = abs(float(r[zkey]))
    return np.array(xs), np.array(ys), z


def tolerance_line(ax, label=True):
    ax.axhline(0.01, color="black", linestyle="--", linewidth=1, label="0.01 (default --tolerance)" if label else None)


def error_panel(ax, law, switch, method, depths):
    for colour, depth in zip(COLOURS, depths):
        for precision, style in [("double", dict(marker="o", markersize=3, linestyle="-", linewidth=1.3)),
                                 ("float", dict(marker="x", markersize=5, linestyle="none"))]:
            pts = sorted((float(r["count"]), number(r["error"])) for r in law
                         if r["method"] == method and r["precision"] == precision and float(r["optical_depth"]) == depth)
            pts = [(n, e) for n, e in pts if not math.isnan(e)]
            if not pts:
                continue
            n, e = zip(*pts)
            ax.plot(n, np.maximum(e, FLOOR), color=colour, **style,
                    label=f"Hκ = {depth:g}" if precision == "double" else None)
        s = [r for r in switch if float(r["optical_depth"]) == depth]
        if s and method in ("exact-table", "cornish-fisher"):
            ax.axvline(float(s[0]["table_last_row"]), color=colour, linestyle=":", linewidth=1)
        if s and method == "gaussian" and math.isfinite(float(s[0]["gaussian_from"])):
            ax.axvline(float(s[0]["gaussian_from"]), color=colour, linestyle=":", linewidth=1)
    tolerance_line(ax)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(5e-7, 2e6)
    ax.set_ylim(FLOOR / 2, 200)
    ax.set_xlabel("mean sparkle count N")
    ax.set_ylabel("worst quantile error / (q0.9 − q0.1)")
    ax.set_title(TITLES[method], fontsize=10)
    ax.grid(True, which="major", alpha=0.3)


def main():
    folder, out = sys.argv[1], sys.argv[2]
    law = read(folder, "sum_law.csv")
    switch = read(folder, "bake_switch.csv")
    fd = read(folder, "float_double.csv")
    mc = read(folder, "mc_samples.csv")
    small = read(folder, "small_source.csv")
    line = read(folder, "grazing_line.csv")
    bake = read(folder, "grazing_bake.csv")
    reference = read(folder, "reference_check.csv")
    occlusion = read(folder, "occlusion_shape.csv")
    depths = sorted({float(r["optical_depth"]) for r in law})
    default_depth = depths[3] if len(depths) > 3 else depths[0]

    fig, axes = plt.subplots(5, 3, figsize=(16, 23.5), constrained_layout=True)
    fig.suptitle("Where each method breaks (build/benchmarks/accuracy_map; 2-core Xeon, PoCL 3.1 CPU)", fontsize=13)

    # Rows 1–2: the five laws of the sum against the ground truth; dotted verticals: where the
    # default bake ends the exact table (table, Cornish–Fisher) and starts the Gaussian.
    for ax, method in zip([axes[0, 0], axes[0, 1], axes[0, 2], axes[1, 0], axes[1, 1]], METHODS):
        error_panel(ax, law, switch, method, depths)
    # The ground truth's own error: the FFT against Panjer's recursion with a 0.0025 lattice.
    ax = axes[0, 0]
    for colour, depth in zip(COLOURS, depths):
        pts = [(float(r["count"]), float(r["error_vs_fft"])) for r in reference
               if float(r["optical_depth"]) == depth and float(r["panjer_step"]) == 0.0025]
        if pts:
            n, e = zip(*pts)
            ax.plot(n, np.maximum(e, FLOOR), "*", color=colour, markersize=10, markeredgecolor="black",
                    markeredgewidth=0.5, label="ground truth vs finer Panjer" if depth == depths[-1] else None)
        pts = [(float(r["count"]), float(r["table_vs_panjer"])) for r in reference
               if float(r["optical_depth"]) == depth and float(r["panjer_step"]) == 0.0025]
        if pts:
            n, e = zip(*pts)
            ax.plot(n, np.maximum(e, FLOOR), "D", markerfacecolor="none", color=colour, markersize=7,
                    label="exact table vs finer Panjer" if depth == depths[-1] else None)
    axes[0, 0].legend(fontsize=7, loc="upper right", ncol=2, title="line: double, ×: float", title_fontsize=7)

    # Cost per point.
    ax = axes[1, 2]
    for colour, method in zip(COLOURS, METHODS):
        for precision, style in [("float", "-"), ("double", "--")]:
            pts = sorted((float(r["count"]), number(r["seconds_per_point"])) for r in law
                         if r["method"] == method and r["precision"] == precision
                         and float(r["optical_depth"]) == default_depth)
            pts = [(n, s) for n, s in pts if not math.isnan(s)]
            if pts:
                n, s = zip(*pts)
                ax.plot(n, s, style, color=colour, marker="o", markersize=2.5,
                        label=f"{method} ({precision})")
    ax.set_xscale("log"); ax.set_yscale("log")
    ax.set_xlabel("mean sparkle count N")
    ax.set_ylabel("kernel seconds per point (one CPU thread)")
    ax.set_title(f"cost per point at Hκ = {default_depth:.3g}", fontsize=10)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(True, which="major", alpha=0.3)

    # Float against double, worst over the optical depths.
    ax = axes[2, 0]
    for colour, method in zip(COLOURS, METHODS):
        counts = sorted({float(r["count"]) for r in fd if r["method"] == method})
        worst = [max(number(r["difference"]) for r in fd if r["method"] == method and float(r["count"]) == n)
                 for n in counts]
        if counts:
            ax.plot(counts, np.maximum(worst, 1e-9), "-o", markersize=2.5, color=colour, label=method)
    tolerance_line(ax)
    ax.set_xscale("log"); ax.set_yscale("log")
    ax.set_xlabel("mean sparkle count N")
    ax.set_ylabel("float vs double kernels, worst over Hκ (0 drawn at 1e-9)")
    ax.set_title("float kernels against the same kernels in double", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, which="major", alpha=0.3)

    # Monte Carlo against its number of sums.
    ax = axes[2, 1]
    for colour, n in zip(COLOURS, sorted({float(r["count"]) for r in mc})):
        samples = sorted({int(r["samples"]) for r in mc})
        med = [np.median([float(r["error"]) for r in mc if r["precision"] == "double"
                          and float(r["count"]) == n and int(r["samples"]) == s]) for s in samples]
        ax.plot(samples, med, "-o", color=colour, markersize=3, label=f"N = {n:g} (median of 8)")
        ax.plot(samples, med[0] * np.sqrt(samples[0] / np.array(samples, float)), ":", color=colour, linewidth=1)
    tolerance_line(ax)
    ax.set_xscale("log", base=2); ax.set_yscale("log")
    ax.set_xlabel("sums drawn per point")
    ax.set_ylabel("worst quantile error / spread")
    ax.set_title(f"Monte Carlo at Hκ = {default_depth:.3g} (dotted: ∝ 1/√samples)", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, which="major", alpha=0.3)

    # Grazing: the default LUT baked in float and in double, against the distance from the horizon.
    ax = axes[2, 2]
    rows = [r for r in bake if r["axis"] == "grazing"]
    uppers = [float(r["angle_deg"]) for r in rows]
    lowers = [0.0] + uppers[:-1]
    centres = [90 - 0.5 * (lo + hi) for lo, hi in zip(lowers, uppers)]
    for key, colour, label in [("N", COLOURS[0], "N (relative)"), ("mean.G", COLOURS[1], "mean.G (relative)"),
                               ("quantiles", COLOURS[2], "quantiles (/ spread)")]:
        ax.plot(centres, [max(float(r[key]), 1e-9) for r in rows], "-o", markersize=3, color=colour,
                label=f"bake, per bin: {label}")
    for key, colour in [("host_float_N_level0", COLOURS[0]), ("host_float_mean.G_level0", COLOURS[1])]:
        pts = [(90 - float(r["theta_d_deg"]), number(r["value"])) for r in line if r["quantity"] == key]
        pts = [(t, v) for t, v in pts if not math.isnan(v) and t > 0]
        t, v = zip(*pts)
        ax.plot(t, np.maximum(v, 1e-9), ":", color=colour, linewidth=1.2,
                label=f"host formulas, peak: {key.split('_')[2]}")
    ax.set_xscale("log"); ax.set_yscale("log")
    ax.set_xlim(100, 0.08)
    ax.set_xlabel("90° − max(θ_l, θ_v), degrees (dotted: 90° − θ_d at the peak)")
    ax.set_ylabel("largest float vs double difference")
    ax.set_title("float vs double toward grazing (default LUT, 81920 texels)", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(True, which="major", alpha=0.3)

    # Row 4: the small-source formula.
    norm = LogNorm(vmin=1e-5, vmax=1)
    for ax, where in zip(axes[3, :2], ["peak", "flank"]):
        x, y, z = grid(small, "source_diameter_deg", "tilt_spread_deg", "relative_error",
                       lambda r, w=where: r["where"] == w)
        m = ax.pcolormesh(x, y, np.maximum(z, 1e-6), norm=norm, cmap="magma_r", shading="nearest")
        _, _, baked = grid(small, "source_diameter_deg", "tilt_spread_deg", "bake_integrates",
                           lambda r, w=where: r["where"] == w)
        ax.contour(x, y, baked, levels=[0.5], colors="cyan", linewidths=1.5)
        ax.set_xscale("log"); ax.set_yscale("log")
        ax.set_xlabel("source diameter (degrees)"); ax.set_ylabel("tilt spread σ (degrees)")
        ax.axvline(0.533, color="white", linestyle=":", linewidth=1)
        ax.set_title(f"small-source formula: |N error| vs the disk integral ({where}, θ = 45°)", fontsize=10)
    fig.colorbar(m, ax=axes[3, 1], label="|relative error of N| (cyan: the bake integrates the disk right of it)")

    ax = axes[3, 2]
    for key, colour, style in [("small_source_peak_0.533deg", COLOURS[0], "-"), ("small_source_flank_0.533deg", COLOURS[0], ":"),
                               ("small_source_peak_2deg", COLOURS[1], "-"), ("small_source_flank_2deg", COLOURS[1], ":")]:
        pts = [(90 - float(r["theta_d_deg"]), abs(number(r["value"]))) for r in line if r["quantity"] == key]
        pts = [(t, v) for t, v in pts if not math.isnan(v) and t > 0]
        if pts:
            t, v = zip(*pts)
            parts = key.split("_")
            ax.plot(t, np.maximum(v, 1e-7), style, marker="o", markersize=2.5, color=colour,
                    label=f"{parts[3].replace('deg', '°')} source, {parts[2]}")
        est = [(90 - float(r["theta_d_deg"]), number(r["value"])) for r in line
               if r["quantity"] == key.replace("small_source", "texel_estimate")]
        est = [(t, v) for t, v in est if not math.isnan(v) and t > 0]
        if est and "peak" in key:
            t, v = zip(*est)
            ax.plot(t, np.maximum(v, 1e-7), "--", color=colour, linewidth=0.9,
                    label=f"  its per-texel estimate (bake integrates above 1e-3)")
    ax.axhline(1e-3, color="cyan", linestyle="-", linewidth=1, label="1e-3 (the bake's threshold)")
    tolerance_line(ax)
    ax.set_xscale("log"); ax.set_yscale("log")
    ax.set_xlim(100, 0.08)
    ax.set_xlabel("90° − θ_d (degrees); σ = 12°")
    ax.set_ylabel("|relative error of N|")
    ax.set_title("small-source formula toward grazing (flank: β = σ, φ_d = 90°)", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(True, which="major", alpha=0.3)

    # Row 5: shared occlusion, one visible sparkle's law (the random visible fraction φ): the bake's
    # simulated columns and the former equivalent-depth law against a 4× larger simulation.
    separations = sorted({float(r["separation"]) for r in occlusion})
    shown = [separations[0], separations[len(separations) // 2], separations[-1]]
    for ax, paint in zip(axes[4, :2], ["default", "coarse"]):
        for colour, delta in zip(COLOURS, shown):
            rows = [r for r in occlusion if r["paint"] == paint and float(r["separation"]) == delta]
            n = [float(r["count"]) for r in rows]
            ax.plot(n, [float(r["table_error"]) for r in rows], "-o", markersize=3, color=colour,
                    label=f"bake's table ({rows[0]['flakes']} flakes), Δ = {delta:.2f}")
            ax.plot(n, [float(r["equivalent_depth_error"]) for r in rows], "--", color=colour, linewidth=1,
                    label=f"former equivalent depth, Δ = {delta:.2f}")
            ax.plot(n, [float(r["noise"]) for r in rows], ":", color=colour, linewidth=1,
                    label=f"reference's own noise, Δ = {delta:.2f}")
        tolerance_line(ax)
        ax.set_xscale("log"); ax.set_yscale("log")
        ax.set_ylim(1e-4, 2)
        ax.set_xlabel("mean visible-sparkle count N")
        ax.set_ylabel("worst quantile error / (q0.9 − q0.1)")
        flakes = int(next(r["flakes"] for r in occlusion if r["paint"] == paint))
        ax.set_title(f"shared occlusion, {paint} paint: one sparkle's visible-fraction law\n"
                     f"against {4 * flakes} simulated flakes (the same Boolean model)", fontsize=10)
        ax.legend(fontsize=6.5, ncol=1)
        ax.grid(True, which="major", alpha=0.3)
    ax = axes[4, 2]
    for colour, paint in zip(COLOURS, ["default", "coarse"]):
        rows = [r for r in occlusion if r["paint"] == paint and float(r["count"]) == 1.0]
        ax.plot([float(r["separation"]) for r in rows], [float(r["hidden"]) for r in rows], "-o", markersize=3,
                color=colour, label=f"{paint} paint")
    ax.set_xlabel("separation Δ of the ways in and out per unit depth")
    ax.set_ylabel("share h of aligned flakes wholly hidden")
    ax.set_title("shared occlusion: hidden share (N counts the visible, N(1 − h))", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)

    fig.savefig(out, dpi=90)


if __name__ == "__main__":
    main()
