#!/usr/bin/env python3
"""Fit the paper's woven BTDF with scipy's least_squares(method='lm') (MINPACK) on the same data,
residuals and start as the Rust benchmark `cargo bench -p lacelab-btdf --bench fit`, and report
time and final RSS side by side with it.

The benchmark writes all.csv, subset40.csv and start.json into
target/tmp/btdf-fit/ (its CARGO_TARGET_TMPDIR); pass that folder (default: the workspace's
target/tmp/btdf-fit, or $CARGO_TARGET_DIR/tmp/btdf-fit).

Model (baseline, products form, as lacelab's BtdfProblem with τ = 0, ρ = 1):
    f = I_D + a_d·HG(g_diff; θ) + a_s·HG(g_spec; θ)  for transmission pairs,
    HG = (1−g)(1+g) / (4π ((1−g)² + 2g(1−cosθ))^1.5),  1 − cosθ = |wi + wo|²/2, g clamped to ±(1−1e-9).
Residuals: (f − y)/max(|y|, 1e-3·max|y|).  RSS = Σ r² (= 2·scipy's cost).
"""

import argparse
import csv
import json
import math
import os
import sys
import time

try:
    import numpy as np
    from scipy.optimize import least_squares
except ImportError:  # the comparison is optional
    print("scipy/numpy not installed (pip install scipy); skipping", file=sys.stderr)
    sys.exit(0)

G_MAX = 1.0 - 1e-9


def load(path):
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("kind", "transmission") != "reflection"]
    ti = np.radians([float(r["theta_i_deg"]) for r in rows])
    pi = np.radians([float(r["phi_i_deg"]) for r in rows])
    to = np.radians([float(r["theta_o_deg"]) for r in rows])
    po = np.radians([float(r["phi_o_deg"]) for r in rows])
    y = np.array([float(r["value"]) for r in rows])
    wi = np.stack([np.sin(ti) * np.cos(pi), np.sin(ti) * np.sin(pi), np.cos(ti)], axis=1)
    wo = np.stack([np.sin(to) * np.cos(po), np.sin(to) * np.sin(po), -np.cos(to)], axis=1)
    omc = 0.5 * np.sum((wi + wo) ** 2, axis=1)
    w = 1.0 / np.maximum(np.abs(y), 1e-3 * np.max(np.abs(y)))
    return omc, y, w


def hg_and_dg(g, omc):
    g = min(max(g, -G_MAX), G_MAX)
    d = (1 - g) ** 2 + 2 * g * omc
    p = (1 - g) * (1 + g) / (4 * math.pi * d ** 1.5)
    # dp/dg = [-2g d − 1.5 (1−g²)(−2(1−g) + 2 omc)] / (4π d^2.5)
    dp = (-2 * g * d - 1.5 * (1 - g * g) * (-2 * (1 - g) + 2 * omc)) / (4 * math.pi * d ** 2.5)
    return p, dp


def make(omc, y, w):
    def residuals(x):
        i_d, a_d, a_s, g_d, g_s = x
        p_d, _ = hg_and_dg(g_d, omc)
        p_s, _ = hg_and_dg(g_s, omc)
        return w * (i_d + a_d * p_d + a_s * p_s - y)

    def jac(x):
        i_d, a_d, a_s, g_d, g_s = x
        p_d, dp_d = hg_and_dg(g_d, omc)
        p_s, dp_s = hg_and_dg(g_s, omc)
        cols = [np.ones_like(omc), p_d, p_s, a_d * dp_d, a_s * dp_s]
        return w[:, None] * np.stack(cols, axis=1)

    return residuals, jac


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(here, "..", "..", "..", "target"))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", nargs="?", default=os.path.join(target, "tmp", "btdf-fit"))
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    x0 = np.array(json.load(open(os.path.join(args.folder, "start.json"))))
    print(f"start {list(x0)}")
    for name in ["subset40.csv", "all.csv"]:
        omc, y, w = load(os.path.join(args.folder, name))
        res, jac = make(omc, y, w)
        times = []
        for _ in range(args.repeats):
            t = time.perf_counter()
            sol = least_squares(res, x0, jac=jac, method="lm", xtol=1e-10, ftol=1e-10, gtol=1e-10)
            times.append(time.perf_counter() - t)
        times.sort()
        rss = float(np.sum(sol.fun ** 2))
        print(
            f"{len(y):>5} points: scipy lm median {1e3 * times[len(times) // 2]:.3f} ms, "
            f"RSS {rss:.9e}, nfev {sol.nfev}, status {sol.status} ({sol.message}), x = {list(sol.x)}"
        )


if __name__ == "__main__":
    main()
