#!/usr/bin/env python3
"""Reference fit of the paper's woven BTDF to real Klems files with scipy, for lacelab's
real-data test (crates/btdf/tests/klems_real.rs) to be held to.

For each Klems BSDF XML file (plain or gzipped; default: every *.xml.gz in ../shared/data/klems
relative to the repository root) the Visible Transmission Front matrix is fitted with the
paper's model evaluated at the patch centres, without a direct term:

    f = I_D + a_d·HG(g_diff; θ) + a_s·HG(g_spec; θ),
    HG = (1−g)(1+g) / (4π ((1−g)² + 2g(1−cosθ))^1.5),  1 − cosθ = |wi + wo|²/2,

with wi the incident patch centre (azimuth φ + 180°, light side) and wo the outgoing patch
centre (azimuth φ, the other side), as lacelab's Klems reader maps them.

Residual: r = (f − y)/max(y, 10⁻³·max y), over the entries with y > 10⁻³·max y ("excluded",
lacelab's `--below-floor excluded`; the objective of the reference table) or over every entry
("floored", lacelab's default; the two differ only on files with values below the floor).
Solver: scipy.optimize.least_squares(method="trf", x_scale="jac"), bounds I_D, a_d, a_s ∈ [0, 1],
g_diff, g_spec ∈ [−0.99, 0.999], from four starts g_spec ∈ {0.5, 0.8, 0.95, 0.99} (g_diff = 0,
amplitudes by linear least squares at those g, clipped into [10⁻⁶, 1]); the lowest RSS wins.

Metric ("floored relative RMS"): the RMS of r over the entries with y > 10⁻³·max y.

Prints one row per file: the metric, RSS, parameters, and the wall time of the four fits.
"""

import argparse
import glob
import gzip
import math
import os
import sys
import time
import xml.etree.ElementTree as ET

try:
    import numpy as np
    from scipy.optimize import least_squares
except ImportError:  # the comparison is optional
    print("scipy/numpy not installed (pip install scipy); skipping", file=sys.stderr)
    sys.exit(0)

FLOOR = 1e-3
G_LO, G_HI = -0.99, 0.999
G_SPEC_STARTS = (0.5, 0.8, 0.95, 0.99)


def local(tag):
    return tag.rsplit("}", 1)[-1]


def find_all(node, name):
    return [e for e in node.iter() if local(e.tag) == name]


def text_of(node, name):
    for e in node.iter():
        if local(e.tag) == name:
            return (e.text or "").strip()
    return None


def basis_patches(basis):
    """(θ, φ) centres in degrees of the patches of an <AngleBasis>, matrix order."""
    out = []
    for ring in find_all(basis, "AngleBasisBlock"):
        theta = text_of(ring, "Theta")
        lo = float(text_of(ring, "LowerTheta"))
        hi = float(text_of(ring, "UpperTheta"))
        theta = float(theta) if theta not in (None, "") else (0.0 if lo == 0 else 0.5 * (lo + hi))
        n = int(text_of(ring, "nPhis"))
        out += [(theta, 360.0 * k / n) for k in range(n)]
    return out


def read_transmission_front(path):
    raw = open(path, "rb").read()
    if raw[:2] == b"\x1f\x8b":
        raw = gzip.decompress(raw)
    root = ET.fromstring(raw)
    bases = {text_of(b, "AngleBasisName"): b for b in find_all(root, "AngleBasis")}
    for wd in find_all(root, "WavelengthData"):
        if text_of(wd, "Wavelength").lower() != "visible":
            continue
        for block in find_all(wd, "WavelengthDataBlock"):
            if text_of(block, "WavelengthDataDirection") != "Transmission Front":
                continue
            cols = basis_patches(bases[text_of(block, "ColumnAngleBasis")])
            rows = basis_patches(bases[text_of(block, "RowAngleBasis")])
            vals = np.array(
                [float(t) for t in text_of(block, "ScatteringData").replace(",", " ").split()]
            )
            layout = text_of(block, "IncidentDataStructure") or "Columns"
            if layout == "Columns":  # row = outgoing, column = incident
                m = vals.reshape(len(rows), len(cols))
            else:
                m = vals.reshape(len(cols), len(rows)).T
            return cols, rows, m
    raise ValueError(f"{path}: no Visible Transmission Front block")


def samples(path):
    """1 − cosθ and the value of every entry, incident-major (lacelab's sample order)."""
    pin, pout, m = read_transmission_front(path)
    ti = np.radians([p[0] for p in pin])
    fi = np.radians([p[1] + 180.0 for p in pin])
    to = np.radians([p[0] for p in pout])
    fo = np.radians([p[1] for p in pout])
    wi = np.stack([np.sin(ti) * np.cos(fi), np.sin(ti) * np.sin(fi), np.cos(ti)], 1)
    wo = np.stack([np.sin(to) * np.cos(fo), np.sin(to) * np.sin(fo), -np.cos(to)], 1)
    s = wi[:, None, :] + wo[None, :, :]
    omc = np.clip(0.5 * np.sum(s * s, 2), 0.0, 2.0).ravel()
    y = m.T.ravel()  # m[o, i] → (i, o)
    return omc, y


def hg(g, omc):
    d = (1 - g) ** 2 + 2 * g * omc
    return (1 - g) * (1 + g) / (4 * math.pi * d * np.sqrt(d))


def dhg(g, omc):
    d = (1 - g) ** 2 + 2 * g * omc
    return (-2 * g * d - 1.5 * (1 - g * g) * (-2 * (1 - g) + 2 * omc)) / (4 * math.pi * d ** 2.5)


def fit(omc, y, exclude):
    keep = y > FLOOR * y.max()
    metric_keep = keep
    if exclude:
        omc, y = omc[keep], y[keep]
        metric_keep = np.ones(len(y), bool)
    w = 1.0 / np.maximum(y, FLOOR * y.max())

    def res(x):
        return w * (x[0] + x[1] * hg(x[3], omc) + x[2] * hg(x[4], omc) - y)

    def jac(x):
        cols = [np.ones_like(omc), hg(x[3], omc), hg(x[4], omc),
                x[1] * dhg(x[3], omc), x[2] * dhg(x[4], omc)]
        return w[:, None] * np.stack(cols, 1)

    lo = [0, 0, 0, G_LO, G_LO]
    hi = [1, 1, 1, G_HI, G_HI]
    best = None
    for g_s in G_SPEC_STARTS:
        g_d = 0.0
        a = np.stack([w, w * hg(g_d, omc), w * hg(g_s, omc)], 1)
        amp, *_ = np.linalg.lstsq(a, w * y, rcond=None)
        x0 = list(np.clip(amp, 1e-6, 1.0)) + [g_d, g_s]
        r = least_squares(res, x0, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac")
        rss = float(np.sum(r.fun ** 2))
        if best is None or rss < best[0]:
            best = (rss, r.x, r)
    rss, x, _ = best
    metric = float(np.sqrt(np.mean(res(x)[metric_keep] ** 2)))
    return metric, rss, x


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    default = os.path.join(here, "..", "..", "..", "..", "shared", "data", "klems")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*")
    ap.add_argument("--folder", default=default)
    args = ap.parse_args()
    files = args.files or sorted(glob.glob(os.path.join(args.folder, "*.xml.gz")))
    if not files:
        print(f"no Klems files in {args.folder}", file=sys.stderr)
        sys.exit(1)
    print(f"{'file':<46} {'below floor':<11} {'metric':>8} {'RSS':>12} {'time s':>7}  "
          "I_D a_d a_s g_diff g_spec")
    for path in files:
        omc, y = samples(path)
        name = os.path.basename(path).removesuffix(".gz").removesuffix(".xml")
        for exclude in (True, False):
            t = time.perf_counter()
            metric, rss, x = fit(omc, y, exclude)
            dt = time.perf_counter() - t
            xs = " ".join(f"{v:.6g}" for v in x)
            label = "excluded" if exclude else "floored"
            print(f"{name:<46} {label:<11} {metric:>8.4f} {rss:>12.6g} {dt:>7.2f}  {xs}")


if __name__ == "__main__":
    main()
