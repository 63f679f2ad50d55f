#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Draw `lodestone eval`'s figures from its plot data (DIR/eval-data.json), as PNG and SVG.

  fig7_variation      field direction change vs distance, 50th and 95th percentile (Fig. 7b/c)
  fig9a_location      CDF of the 3-D location error per site (Fig. 9a)
  fig9b_heading       CDF of the orientation-acquisition error per map kind, per site (Fig. 9b)
  fig10_map_SITE      the 30 cm map's mean direction and standard deviation (Fig. 10)
  time_to_fix         CDF of the time from a fresh start to a fix

usage: plots.py DATA.json OUTDIR [--quiet]        (needs python3-matplotlib)
"""
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
matplotlib.rcParams["svg.hashsalt"] = "lodestone"  # the same SVG bytes for the same data
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

COLORS = {"cafe": "tab:orange", "office": "tab:blue", "large": "tab:green"}
KINDS = [("grid30", "Magnetic: 30 cm grid map"), ("grid300", "Magnetic: 3 m grid map"),
         ("constant", "Magnetic: constant field map")]


def color(name):
    return COLORS.get(name, "tab:gray")


def cdf(ax, values, label, **kw):
    v = sorted(values)
    if not v:
        return
    n = len(v)
    ax.step(v, [(i + 1) / n for i in range(n)], where="post", label=label, **kw)


def p80(values):
    v = sorted(values)
    if not v:
        return float("nan")
    f = 0.8 * (len(v) - 1)
    i = int(f)
    return v[i] if i + 1 >= len(v) else v[i] + (f - i) * (v[i + 1] - v[i])


def save(fig, out, name, written):
    for ext in ("png", "svg"):
        path = os.path.join(out, name + "." + ext)
        fig.savefig(path, dpi=110, bbox_inches="tight", metadata={"Date": None} if ext == "svg"
                    else None)
        written.append(path)
    plt.close(fig)


def floor_plan(ax, s):
    x0, y0, x1, y1 = s["floor"]
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=1.2, ec="black"))
    for w in s["walls"]:
        full = w[4] >= 2.0
        ax.plot([w[0], w[2]], [w[1], w[3]], color="black" if full else "gray",
                lw=1.6 if full else 0.8)
    for p in s["pillars"]:
        ax.add_patch(Circle((p[0], p[1]), p[2], color="black"))
    if s["beacons"]:
        ax.plot([b[0] for b in s["beacons"]], [b[1] for b in s["beacons"]], "^", color="red",
                ms=7, label="beacon")
    ax.set_xlim(x0 - 0.5, x1 + 0.5)
    ax.set_ylim(y0 - 0.5, y1 + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    quiet = "--quiet" in sys.argv
    if len(args) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    with open(args[0]) as f:
        data = json.load(f)
    out = args[1]
    os.makedirs(out, exist_ok=True)
    sites = data["sites"]
    tag = "%s level, %d seed%s" % (data["fidelity"], data["seeds"], "" if data["seeds"] == 1
                                    else "s")
    written = []

    # Fig. 7b/c
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharex=True)
    for ax, key, title in ((axes[0], "p50_deg", "50% spatial variation (Fig. 7b)"),
                           (axes[1], "p95_deg", "95% spatial variation (Fig. 7c)")):
        for s in sites:
            v = s["variation"]
            ax.plot(v["dist_m"], v[key], "o-", ms=3, color=color(s["name"]), label=s["name"])
        ax.axvline(0.3, color="gray", ls=":", lw=0.8)
        ax.set_title(title)
        ax.set_xlabel("distance between locations [m]")
        ax.set_ylabel("field direction change [deg]")
        ax.grid(alpha=0.3)
    axes[0].axhspan(0, 3, xmin=0, xmax=0.06, color="tab:green", alpha=0.25,
                    label="paper, 30 cm: <= 3°")
    axes[1].axhspan(3, 12, xmin=0, xmax=0.06, color="tab:green", alpha=0.25,
                    label="paper, 30 cm: 3-12°")
    for ax in axes:
        ax.legend(fontsize=8)
    fig.suptitle("Magnetic field spatial variation, simulated (%s)" % tag)
    save(fig, out, "fig7_variation", written)

    # Fig. 9a
    fig, ax = plt.subplots(figsize=(6, 4))
    for s in sites:
        cdf(ax, s["location_err_m"], "%s (p80 %.2f m)" % (s["name"], p80(s["location_err_m"])),
            color=color(s["name"]))
        pp = s["paper"]["location_p80_m"]
        if pp is not None:
            ax.plot([pp], [0.8], "x", color=color(s["name"]), ms=9,
                    label="paper p80, %s: %.2f m" % (s["name"], pp))
    ax.axhline(0.8, color="gray", ls=":", lw=0.8)
    ax.set_xlabel("3-D location error [m]")
    ax.set_ylabel("CDF")
    ax.set_xlim(left=0)
    ax.set_title("Localization accuracy (Fig. 9a, %s)" % tag)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, out, "fig9a_location", written)

    # Fig. 9b
    fig, axes = plt.subplots(1, len(sites), figsize=(5 * len(sites), 4), squeeze=False)
    for ax, s in zip(axes[0], sites):
        for (k, label), ls in zip(KINDS, ("-", "--", ":")):
            vals = s["heading_err_deg_" + k]
            cdf(ax, vals, "%s (p80 %.1f°)" % (label, p80(vals)), color=color(s["name"]), ls=ls)
        for key, mk in (("heading_p80_deg_grid30", "x"), ("heading_p80_deg_constant", "+")):
            pp = s["paper"][key]
            if pp is not None:
                ax.plot([pp], [0.8], mk, color="black", ms=9,
                        label="paper p80, %s: %.1f°" % (key.split("_")[-1], pp))
        ax.axhline(0.8, color="gray", ls=":", lw=0.8)
        ax.set_xlim(0, 90)
        ax.set_xlabel("orientation acquisition error [deg]")
        ax.set_ylabel("CDF")
        ax.set_title(s["name"])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle("Orientation acquisition from the magnetic map (Fig. 9b, %s)" % tag)
    save(fig, out, "fig9b_heading", written)

    # Fig. 10
    for s in sites:
        cells = s["map_cells"]
        fig, axes = plt.subplots(1, 2, figsize=(12, 5))
        if cells:
            xs = [c[0] for c in cells]
            ys = [c[1] for c in cells]
            mean = [c[2] for c in cells]
            std = [c[3] for c in cells]
            sc0 = axes[0].scatter(xs, ys, c=mean, cmap="hsv", vmin=-180, vmax=180, s=9,
                                  marker="s", linewidths=0)
            step = max(1, len(cells) // 600)
            axes[0].quiver(xs[::step], ys[::step],
                           [math.cos(math.radians(m)) for m in mean[::step]],
                           [math.sin(math.radians(m)) for m in mean[::step]],
                           scale=60, width=0.002, color="black", alpha=0.6)
            fig.colorbar(sc0, ax=axes[0], label="mean field direction [deg]")
            sc1 = axes[1].scatter(xs, ys, c=std, cmap="viridis", vmin=0, vmax=20, s=9,
                                  marker="s", linewidths=0)
            fig.colorbar(sc1, ax=axes[1], label="circular std [deg]")
        for ax, title in ((axes[0], "mean"), (axes[1], "standard deviation")):
            floor_plan(ax, s)
            ax.set_title("%s: 30 cm map, %s" % (s["name"], title))
        fig.suptitle("Magnetic field map (Fig. 10), first seed")
        save(fig, out, "fig10_map_" + s["name"], written)

    # time to fix
    fig, ax = plt.subplots(figsize=(6, 4))
    for s in sites:
        cdf(ax, s["time_to_fix_s"], "%s (p80 %.2f s)" % (s["name"], p80(s["time_to_fix_s"])),
            color=color(s["name"]))
    ax.axvline(2.0, color="gray", ls=":", lw=0.8, label="goal: p80 <= 2 s")
    ax.axhline(0.8, color="gray", ls=":", lw=0.8)
    ax.set_xlabel("time from a fresh start to 0.5 m and 10° [s]")
    ax.set_ylabel("CDF")
    ax.set_xlim(left=0)
    ax.set_title("Time to fix, 30 cm map (%s)" % tag)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, out, "time_to_fix", written)

    if not quiet:
        print("plots: %d files in %s" % (len(written), out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
