#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Speed against accuracy (`make bench`, docs/accuracy.md "Speed against accuracy").

Whole bakes through the CLI at many settings (angular grid, --tolerance, --interp-tolerance,
float and double, a scene-driven domain), each one point: the bake time (the wall time of
`sparkle bake -q -o FILE`, process start to the file written, warm caches: one untimed run first
fills the PoCL kernel cache and the visible-fraction cache; then RUNS timed runs: median, min,
max) against the lookup error (`sparkle check FILE --reference-tolerance REF`: 30000 random
(light, view, level) points, the reference consumer against the model at those exact directions,
the model prepared with --tolerance REF whatever the LUT's, so that the error counts the grid's
interpolation, the float storage and the LUT's own law of the sum; the largest of the 99th
percentiles of N, mean.RGB, var.RGB and the quantiles up to 85 degrees from the normal, and the
largest error there).

Writes OUT/speed_accuracy.csv, OUT/speed_accuracy.md and, with Debian's python3-matplotlib,
OUT/speed_accuracy.png: error against bake time, the Pareto front (no other setting both faster
and more accurate) drawn, the default marked.

Usage: benchmarks/speed_accuracy.py SPARKLE OUT_DIR
       benchmarks/speed_accuracy.py --replot OUT_DIR   (the chart and table again from the CSV)
Environment: RUNS (timed runs per setting, default 5), REF (default 0.003), SAMPLES (default
30000), ONLY (a regular expression: only the settings whose name matches, for trying it out).
"""
import csv
import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

DEFAULT_GRID = (64, 16, 8)
SHOWROOM = ["--scene-distance-min", "0.5", "--scene-distance-max", "3",
            "--scene-light-angle-max", "70", "--scene-view-angle-max", "75"]
SHOWROOM_DOMAIN = ["--light-angle-max", "70", "--view-angle-max", "75"]


def grid(th, td, pd):
    return ["--theta-h-res", str(th), "--theta-d-res", str(td), "--phi-d-res", str(pd)]


# (name, group, bake options, check options). Groups: how the chart colours them; "scene" points
# are measured over their own domain and stand beside the hemisphere's front, not on it.
SETTINGS = [
    ("default", "default", [], []),
    ("grid 32x8x4", "grid", grid(32, 8, 4), []),
    ("grid 48x12x6", "grid", grid(48, 12, 6), []),
    ("grid 96x24x12", "grid", grid(96, 24, 12), []),
    ("grid 128x32x16", "grid", grid(128, 32, 16), []),
    ("tolerance 0.05", "tolerance", ["--tolerance", "0.05"], []),
    ("tolerance 0.02", "tolerance", ["--tolerance", "0.02"], []),
    ("tolerance 0.005", "tolerance", ["--tolerance", "0.005"], []),
    ("tolerance 0.003", "tolerance", ["--tolerance", "0.003"], []),
    ("interp-tolerance 0.04", "interp-tolerance", ["--interp-tolerance", "0.04"], []),
    ("interp-tolerance 0.02", "interp-tolerance", ["--interp-tolerance", "0.02"], []),
    ("interp-tolerance 0.01", "interp-tolerance", ["--interp-tolerance", "0.01"], []),
    ("double", "double", ["--precision", "double"], []),
    ("double 128x32x16", "double", ["--precision", "double"] + grid(128, 32, 16), []),
    ("default, showroom domain", "scene", [], SHOWROOM_DOMAIN),
    ("showroom, interp-tolerance 0.01", "scene", SHOWROOM + ["--interp-tolerance", "0.01"], []),
]


def run(cmd, **kw):
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)
    if p.returncode != 0:
        sys.exit(f"speed_accuracy.py: failed (exit {p.returncode}): {' '.join(cmd)}\n{p.stderr}")
    return p.stdout


def measure(sparkle, name, group, bake_opts, check_opts, folder, runs, ref, samples):
    lut = os.path.join(folder, "lut.exr")
    bake = [sparkle, "bake", "-q", "-o", lut] + bake_opts
    report = json.loads(run([sparkle, "bake", "-q", "--json", "-o", lut] + bake_opts))  # fills the caches
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        run(bake)
        times.append(time.perf_counter() - t0)
    check = json.loads(run([sparkle, "check", lut, "--json", "--samples", str(samples),
                            "--reference-tolerance", str(ref)] + check_opts))
    c = report["configuration"]
    res = (c["theta-h-res"], c["theta-d-res"], c["phi-d-res"])
    p99, mx = check["p99_below_85_deg"], check["max_below_85_deg"]
    row = {
        "name": name, "group": group, "options": " ".join(bake_opts), "check_options": " ".join(check_opts),
        "grid": "x".join(map(str, res)), "levels": c["levels"], "precision": c["precision"],
        "tolerance": c["tolerance"], "file_bytes": os.path.getsize(lut), "runs": runs,
        "time_median": statistics.median(times), "time_min": min(times), "time_max": max(times),
        "p99": p99["worst"], "max": mx["worst"],
        "domain": f"light <= {check['domain']['light_angle_max']:g}, view <= {check['domain']['view_angle_max']:g}",
    }
    for q, v in p99["error"].items():
        row["p99_" + q] = v
    print(f"  {name}: {row['grid']} x {row['levels']}, {row['time_median']:.3f} s "
          f"({row['time_min']:.3f}..{row['time_max']:.3f}), p99 {row['p99']:.4f}, max {row['max']:.4f}",
          file=sys.stderr)
    return row, res


def pareto(rows):
    """Marks the rows over the whole hemisphere that no other such row beats on both time and p99."""
    pool = [r for r in rows if r["group"] != "scene"]
    for r in rows:
        r["pareto"] = r in pool and not any(
            q is not r and q["time_median"] <= r["time_median"] and q["p99"] <= r["p99"]
            and (q["time_median"] < r["time_median"] or q["p99"] < r["p99"]) for q in pool)


COLOURS = {"default": "#000000", "grid": "#1b9e77", "tolerance": "#d95f02", "interp-tolerance": "#7570b3",
           "interp-tolerance, re-baked": "#e7298a", "double": "#66a61e", "scene": "#a6761d"}
MARKERS = {"default": "*", "grid": "o", "tolerance": "s", "interp-tolerance": "D",
           "interp-tolerance, re-baked": "d", "double": "^", "scene": "P"}


def plot(rows, path, ref, samples, machine):
    try:
        import matplotlib
    except ImportError:
        print("speed_accuracy.py: no matplotlib (Debian: python3-matplotlib): no chart drawn", file=sys.stderr)
        return False
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 6.2))
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.17, top=0.9, wspace=0.2)
    for ax, key, title in ((axes[0], "p99", "99th percentile of the lookup error up to 85°"),
                           (axes[1], "max", "largest lookup error up to 85°")):
        placed = []
        for group in COLOURS:
            g = [r for r in rows if r["group"] == group]
            if not g:
                continue
            x = [r["time_median"] for r in g]
            y = [r[key] for r in g]
            err = [[r["time_median"] - r["time_min"] for r in g], [r["time_max"] - r["time_median"] for r in g]]
            ax.errorbar(x, y, xerr=err, fmt=MARKERS[group], color=COLOURS[group], ms=13 if group == "default" else 7,
                        capsize=3, lw=1, label=group if group != "scene" else "scene (its own domain)")
            for r in g:
                # A label close to one already placed (in log axes) goes below its point instead.
                here = (math.log10(r["time_median"]), math.log10(max(r[key], 1e-12)))
                near = any(abs(here[0] - x) < 0.12 and abs(here[1] - y) < 0.04 for x, y in placed)
                placed.append(here)
                ax.annotate(r["name"].replace("interp-tolerance", "interp"), (r["time_median"], r[key]),
                            textcoords="offset points", xytext=(5, -11 if near else 4), fontsize=7)
        if key == "p99":
            front = sorted((r for r in rows if r["pareto"]), key=lambda r: r["time_median"])
            xs, ys = [], []
            for r in front:  # the staircase of the front
                if xs:
                    xs.append(r["time_median"])
                    ys.append(ys[-1])
                xs.append(r["time_median"])
                ys.append(r["p99"])
            ax.plot(xs, ys, "-", color="#999999", lw=1.5, zorder=0, label="Pareto front (hemisphere)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        times = [r["time_median"] for r in rows]
        ax.set_xlim(min(times) / 1.3, max(times) * 2.2)  # room for the labels right of the slowest
        ax.set_xlabel("bake time, s (whole CLI run, warm caches; median, bars min..max)")
        ax.set_ylabel(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.set_title(title, fontsize=10)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="lower center", ncol=len(labels))
    fig.suptitle(f"sparkle bake: speed against accuracy ({samples} check points, reference --tolerance {ref}; "
                 f"{machine})", fontsize=10)
    fig.savefig(path, dpi=110)
    return True


def markdown(rows, path, runs, ref, samples, machine, commit, drew, date):
    lines = [
        "# Speed against accuracy",
        "",
        f"- date: {date}",
        f"- commit: {commit}",
        f"- machine: {machine}",
        f"- bake time: wall time of `sparkle bake -q -o FILE` (the whole CLI run: process start, OpenCL set-up, "
        f"the shape table, the kernels, the EXR written), warm caches (one untimed run first), {runs} timed runs: "
        "median (min..max)",
        f"- error: `sparkle check FILE --reference-tolerance {ref}`, {samples} points; p99: the largest of the 99th "
        "percentiles of N, mean.RGB, var.RGB (relative) and the quantiles (fraction of the 0.1-0.9 spread) up to 85 "
        "degrees from the normal; max: the largest of any there. The reference is the model itself prepared at "
        f"--tolerance {ref}: a LUT baked at {ref} is measured on its interpolation alone, a looser one also on "
        "its law of the sum",
        "- Pareto: no other setting over the whole hemisphere both faster and lower in p99; the scene rows are "
        "measured over their own domain and are not on it",
        "",
        "| setting | grid x levels | precision | tolerance | file | bake time | p99 (N / mean / var / quantiles) "
        "| max | domain | Pareto |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        parts = " / ".join(f"{r['p99_' + q]:.4f}" for q in ("N", "mean.RGB", "var.RGB", "quantiles"))
        lines.append(
            f"| {'**default**' if r['group'] == 'default' else r['name']} | {r['grid']} x {r['levels']} "
            f"| {r['precision']} | {r['tolerance']:g} | {r['file_bytes'] / 1e6:.1f} MB "
            f"| {r['time_median']:.3f} s ({r['time_min']:.3f}..{r['time_max']:.3f}) | {r['p99']:.4f} ({parts}) "
            f"| {r['max']:.4f} | {r['domain']} | {'yes' if r['pareto'] else ''} |")
    if drew:
        lines += ["", "![speed against accuracy](speed_accuracy.png)"]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def machine_name():
    model = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} CPUs, PoCL"


NUMERIC = {"levels": int, "tolerance": float, "file_bytes": int, "runs": int}


def replot(out):
    """The chart and the table again from OUT/speed_accuracy.csv (the context lines from its .md)."""
    with open(os.path.join(out, "speed_accuracy.csv")) as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k, v in r.items():
            if k in NUMERIC:
                r[k] = NUMERIC[k](v)
            elif k.startswith(("time_", "p99", "max")):
                r[k] = float(v)
        r["pareto"] = r["pareto"] == "True"
    context = {}
    with open(os.path.join(out, "speed_accuracy.md")) as f:
        for line in f:
            m = re.match(r"- (date|commit|machine): (.*)", line)
            if m:
                context[m.group(1)] = m.group(2)
            m = re.search(r"--reference-tolerance ([0-9.]+)`, ([0-9]+) points", line)
            if m:
                context["ref"], context["samples"] = float(m.group(1)), int(m.group(2))
    drew = plot(rows, os.path.join(out, "speed_accuracy.png"), context["ref"], context["samples"], context["machine"])
    markdown(rows, os.path.join(out, "speed_accuracy.md"), rows[0]["runs"], context["ref"], context["samples"],
             context["machine"], context["commit"], drew, context["date"])


def main():
    if len(sys.argv) == 3 and sys.argv[1] == "--replot":
        replot(sys.argv[2])
        return
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sparkle, out = sys.argv[1], sys.argv[2]
    runs = int(os.environ.get("RUNS", "5"))
    ref = float(os.environ.get("REF", "0.003"))
    samples = int(os.environ.get("SAMPLES", "30000"))
    only = re.compile(os.environ.get("ONLY", ""))
    os.makedirs(out, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory(prefix="sparkle-speed-accuracy.") as folder:
        for name, group, bake_opts, check_opts in SETTINGS:
            if not only.search(name):
                continue
            row, res = measure(sparkle, name, group, bake_opts, check_opts, folder, runs, ref, samples)
            rows.append(row)
            if group == "interp-tolerance" or (group == "scene" and "--interp-tolerance" in bake_opts):
                # The grid the search chose, baked again without the search (its LUT's own config).
                kept = [o for i, o in enumerate(bake_opts) if o != "--interp-tolerance" and
                        (i == 0 or bake_opts[i - 1] != "--interp-tolerance")]
                again, _ = measure(sparkle, f"{name}, re-baked ({'x'.join(map(str, res))})",
                                   group if group == "scene" else "interp-tolerance, re-baked",
                                   kept + grid(*res), check_opts, folder, runs, ref, samples)
                rows.append(again)
    pareto(rows)
    fields = list(rows[0].keys())
    with open(os.path.join(out, "speed_accuracy.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    machine = machine_name()
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                cwd=os.path.dirname(os.path.abspath(__file__))).stdout.strip() or "unknown"
    except OSError:
        commit = "unknown"
    drew = plot(rows, os.path.join(out, "speed_accuracy.png"), ref, samples, machine)
    markdown(rows, os.path.join(out, "speed_accuracy.md"), runs, ref, samples, machine, commit, drew,
             time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
    print(f"speed_accuracy.py: {len(rows)} settings written to {out}/speed_accuracy.{{csv,md" +
          (",png}" if drew else "}"), file=sys.stderr)


if __name__ == "__main__":
    main()
