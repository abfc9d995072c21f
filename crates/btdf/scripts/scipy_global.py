#!/usr/bin/env python3
"""The global search of lacelab's BTDF fit against scipy.optimize.least_squares from a grid of
starts, on the same data and residuals.

`cargo bench -p lacelab-btdf --bench fit -- btdf_global` writes global_ogm3_2400.csv and
global_klems_full_21025.csv (a backward-diffuse-lobe truth, I_D = 0.012, a_d = 0.25, a_s = 0.40,
g_diff = -0.09, g_spec = 0.87, 2 % noise) into target/tmp/btdf-fit/ and prints the RSS and
parameters lacelab finds (data weights). This script fits the same model with scipy's bounded
trust-region solver ('trf') from a grid of starts and prints time, best RSS and parameters.

Model (baseline, products form, τ = 0, ρ = 1):
    f = I_D + a_d·HG(g_diff; θ) + a_s·HG(g_spec; θ)  for transmission pairs,
    HG = (1−g)(1+g) / (4π ((1−g)² + 2g(1−cosθ))^1.5),  1 − cosθ = |wi + wo|²/2.
Residuals: (f − y)/max(|y|, 1e-3·max|y|).  RSS = Σ r².
Bounds as lacelab's: amplitudes ≥ 0, g ∈ [−0.9995, 0.9995].
"""

import argparse
import csv
import itertools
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

G_BOUND = 0.9995


def load(path):
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("kind", "transmission") != "reflection"]
    a = {k: np.radians([float(r[k]) for r in rows]) for k in
         ("theta_i_deg", "phi_i_deg", "theta_o_deg", "phi_o_deg")}
    y = np.array([float(r["value"]) for r in rows])
    ti, pi, to, po = a["theta_i_deg"], a["phi_i_deg"], a["theta_o_deg"], a["phi_o_deg"]
    wi = np.stack([np.sin(ti) * np.cos(pi), np.sin(ti) * np.sin(pi), np.cos(ti)], 1)
    wo = np.stack([np.sin(to) * np.cos(po), np.sin(to) * np.sin(po), -np.cos(to)], 1)
    omc = np.clip(0.5 * np.sum((wi + wo) ** 2, 1), 0.0, 2.0)
    w = 1.0 / np.maximum(np.abs(y), 1e-3 * np.max(np.abs(y)))
    return omc, y, w


def hg(g, omc):
    d = np.maximum((1 - g) ** 2 + 2 * g * omc, 0.0)
    return (1 - g) * (1 + g) / (4 * math.pi * d * np.sqrt(d))


def residuals(x, omc, y, w):
    i_d, a_d, a_s, g_d, g_s = x
    return w * (i_d + a_d * hg(g_d, omc) + a_s * hg(g_s, omc) - y)


def starts(omc, y, w):
    """A 4 × 4 grid of (g_diff, g_spec), amplitudes by linear least squares (floored)."""
    out = []
    for g_d, g_s in itertools.product([-0.5, 0.0, 0.3, 0.6], [0.5, 0.8, 0.95, 0.99]):
        a = np.stack([w, w * hg(g_d, omc), w * hg(g_s, omc)], 1)
        amp, *_ = np.linalg.lstsq(a, w * y, rcond=None)
        amp = np.maximum(amp, 1e-6 * np.mean(y))
        out.append([amp[0], amp[1], amp[2], g_d, g_s])
    return out


def main():
    root = os.environ.get("CARGO_TARGET_DIR", os.path.join(os.path.dirname(__file__), "..", "..", "..", "target"))
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", nargs="?", default=os.path.join(root, "tmp", "btdf-fit"))
    args = ap.parse_args()
    lo = [0, 0, 0, -G_BOUND, -G_BOUND]
    hi = [np.inf, np.inf, np.inf, G_BOUND, G_BOUND]
    for name in ("global_ogm3_2400.csv", "global_klems_full_21025.csv"):
        path = os.path.join(args.folder, name)
        if not os.path.exists(path):
            print(f"{path} missing: run the bench first", file=sys.stderr)
            continue
        omc, y, w = load(path)
        t0 = time.perf_counter()
        best = None
        for x0 in starts(omc, y, w):
            r = least_squares(residuals, x0, bounds=(lo, hi), method="trf", args=(omc, y, w),
                              xtol=1e-10, ftol=1e-10, gtol=1e-10)
            rss = float(np.sum(r.fun ** 2))
            if best is None or rss < best[0]:
                best = (rss, r.x)
        dt = time.perf_counter() - t0
        print(f"{name}: {len(y)} samples, scipy trf from 16 starts: {dt * 1e3:.1f} ms, "
              f"best RSS {best[0]:.9e}, x = {[round(float(v), 6) for v in best[1]]}")


if __name__ == "__main__":
    main()
