"""The cantilever of the refinement study as a 1-D chain of rigid links, minimised by scipy.

An implementation apart from the cloth crate: a strip clamped by two rows (the clamp edge at
the origin, the row behind it fixed), N rigid links of length e = l/N, gravity lumped at the
vertices (half at the tip: for rigid links that is exactly the links' own potential), and the
bending energy of the crate's stencils, k/2·|x₀ − 2x₁ + x₂|² with k = B/e³ (twice that at the
clamp's ghost-mirrored stencil). Units: c = 1, so B = w·g = 1.

It reproduces the crate's static chord-angle errors (+1.636° / +0.443° / +0.117° at
e = 0.4c / 0.2c / 0.1c for l/c = 2; the crate: +1.632° / +0.443° / +0.117°), so the 0.4c error
is the discretisation's. `--angle` uses the hinge energy B/(2e)·Δθ² instead: +1.235° at 0.4c,
still above 1°.

`--linear` gives the small-deflection limit of the same stencils (a banded solve, exact to
rounding): the tip deflects too far by exactly (e/l)² under self-weight and (e/l)²/2 under a
tip load (so 4 % at 0.4c for l = 2c, where the chord angle is 3.9 % high). Under a tip load the
stencils give every curvature exactly; the whole error is the first free vertex, which misses
the κ′(0)·e³/6 of the clamp's Taylor series: a clamp rotation of V·e²/(6B), V the shear force
at the clamp. The clamp stiffness that would cancel it, 2/(1 − e·V/(3M)), depends on the
load's ratio V/M there (2.31 for self-weight at e = l/5), so no fixed stiffness does; the
clamp law (`--clamp-law` below) makes the tip-loaded chain exact to rounding and leaves
−0.8 % under self-weight at five links, tending to the interior stencils' own −(e/l)²/3 on
finer grids.

`--clamp-law` raises the clamp stencil's factor from 2 to the crate's clamp law f = 3 − ρ/2
(ρ = v_next·v/|v|², bounded to [0, 2]; `ClothModel::clamp_compliance_scale`), iterated to its
fixed point: −0.159 / −0.095 / −0.039° at 0.4c for l/c = 1.5 / 2 / 3 (the crate's static
solve, 5 mm strip: −0.164 / −0.102 / −0.041°), and within 0.06° from 0.2c down.

    python3 crates/cloth/scripts/cantilever_chain.py [--angle | --linear | --clamp-law]
"""
import sys

import numpy as np
from scipy.optimize import minimize

EXACT_DEG = {1.5: 22.176, 2.0: 41.487, 3.0: 66.959}


def chord_angle_deg(n, l_over_c=2.0, angle_energy=False, clamp_law=False):
    e = l_over_c / n

    def positions(theta):
        x = np.zeros((n + 2, 2))
        x[0] = (-e, 0.0)
        for k in range(n):
            x[k + 2] = x[k + 1] + e * np.array([np.cos(theta[k]), -np.sin(theta[k])])
        return x

    def energy(theta, clamp_factor):
        x = positions(theta)
        bend = 0.0
        for k in range(n):
            clamp = clamp_factor if k == 0 else 1.0
            if angle_energy:
                d_theta = theta[k] - (0.0 if k == 0 else theta[k - 1])
                bend += 0.5 * clamp / e * d_theta**2
            else:
                d = x[k] - 2 * x[k + 1] + x[k + 2]
                bend += 0.5 * clamp / e**3 * d @ d
        mass = np.full(n, e)
        mass[-1] *= 0.5
        return bend + np.sum(mass * x[2:, 1])

    theta, f = np.linspace(0.1, 0.8, n), 2.0
    # The clamp law, iterated to its fixed point: f = 3 − ρ/2 from the two first stencils.
    for _ in range(50 if clamp_law and n >= 2 else 1):
        theta = minimize(
            energy, theta, args=(f,), method="BFGS", options={"gtol": 1e-12}
        ).x
        x = positions(theta)
        v, v_next = x[0] - 2 * x[1] + x[2], x[1] - 2 * x[2] + x[3]
        f_new = 3.0 - 0.5 * np.clip(v_next @ v / (v @ v), 0.0, 2.0)
        if abs(f_new - f) < 1e-10:
            break
        f = f_new
    d = positions(theta)[-1] - positions(theta)[1]
    return np.degrees(np.arctan2(-d[1], d[0]))


def linear_tip_error(n, tip_load=False, clamp_law=False):
    """Relative tip-deflection error of the small-deflection chain (l = B = 1, load 1), with
    the mirrored clamp (f = 2) or the clamp law iterated to its fixed point."""
    e = 1.0 / n
    m = n + 2  # the row behind the clamp, the clamp, n free vertices
    stencils = np.zeros((n, m))
    for k in range(n):
        stencils[k, k : k + 3] = (1.0, -2.0, 1.0)
    load = np.zeros(m)
    if tip_load:
        load[-1] = 1.0
    else:
        load[2:] = e
        load[-1] = e / 2
    f = 2.0
    for _ in range(100 if clamp_law else 1):
        weights = np.ones(n)
        weights[0] = f
        stiffness = stencils.T @ (weights[:, None] / e**3 * stencils)
        w = np.zeros(m)
        w[2:] = np.linalg.solve(stiffness[2:, 2:], load[2:])
        v = stencils @ w
        f_new = 3.0 - 0.5 * np.clip(v[1] / v[0], 0.0, 2.0) if n >= 2 else 2.0
        if abs(f_new - f) < 1e-14:
            break
        f = f_new
    exact = 1.0 / 3.0 if tip_load else 1.0 / 8.0
    return w[-1] / exact - 1.0


if __name__ == "__main__":
    if "--linear" in sys.argv:
        for n in [2, 3, 5, 10, 20]:
            print(
                f"{n} links: tip deflection {linear_tip_error(n):+.6f} (self-weight), "
                f"{linear_tip_error(n, True):+.6f} (tip load); (e/l)² = {1 / n**2:.6f}; "
                f"with the clamp law {linear_tip_error(n, False, True):+.6f} and "
                f"{linear_tip_error(n, True, True):+.1e}"
            )
        sys.exit()
    angle = "--angle" in sys.argv
    law = "--clamp-law" in sys.argv
    for l_over_c, exact in EXACT_DEG.items():
        for edge in [0.4, 0.2, 0.1, 0.05]:
            n = max(1, round(l_over_c / edge))
            err = chord_angle_deg(n, l_over_c, angle, law) - exact
            print(f"l/c {l_over_c}: e = {l_over_c / n:.3f} c, {n} links: {err:+.3f}°")
