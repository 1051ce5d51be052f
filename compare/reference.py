"""Independent references from resolution sequences: Richardson extrapolation with the
observed order, Roache's grid convergence index (GCI), and the combination of two
methods' extrapolations into one reference.

For a quantity f measured at resolution lengths h_1 < h_2 < h_3 (finest first), with
ratios r_21 = h_2/h_1, r_32 = h_3/h_2 and differences e_21 = f_2 - f_1,
e_32 = f_3 - f_2, the observed order p solves (Celik et al. 2008, J. Fluids Eng. 130,
078001, for unequal ratios)

    p = |ln|e_32 / e_21| + q(p)| / ln r_21,   q(p) = ln((r_21^p - s) / (r_32^p - s)),

s = sign(e_32 / e_21); the extrapolated value is f_ext = (r_21^p f_1 - f_2)/(r_21^p - 1)
and Roache's fine-grid index GCI = F_s |e_21| / (r_21^p - 1) (absolute here), with the
safety factor F_s = 1.25 for an order observed on three or more resolutions (Roache
1998, "Verification and Validation in Computational Science and Engineering").

A sequence is taken to be in its asymptotic range only when (all must hold; otherwise
no estimate is made and the reason is given):

- the differences are monotone (s > 0): an oscillating sequence has no single order;
- the observed order lies in [P_MIN, P_MAX]: below 0.5 the error falls too slowly to be
  a power law of h resolved by the sequence, above 4 (twice the formal second order of
  either method) the coarse member is not in the same regime as the fine ones;
- with four or more members, the orders of the finest and the next triplet agree within
  ORDER_SPREAD (relative): the hallmark of the asymptotic range is a constant order.

A sequence whose two finest members agree to within ``atol`` is converged: its value is
the finest member's, its uncertainty ``atol``.

SPH is measured by h = R N^(-1/3) (a particle's share of the cloud's length scale; the
SPH smoothing length at fixed density scales the same way); the grid by its finest cell.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import brentq

#: Safety factor of the GCI with an observed order (three or more resolutions).
SAFETY = 1.25
#: Range of observed orders accepted as asymptotic.
P_MIN, P_MAX = 0.5, 4.0
#: Largest relative difference of the observed orders of two successive triplets.
ORDER_SPREAD = 0.5


@dataclass(frozen=True)
class Estimate:
    """One method's extrapolation of one quantity; ``value`` None when the sequence does
    not allow one (``reason`` says why)."""

    quantity: str
    method: str
    h: tuple[float, ...]
    f: tuple[float, ...]
    value: float | None
    uncertainty: float | None
    order: float | None
    reason: str = ""

    def to_dict(self) -> dict:
        """Plain dict (JSON)."""
        return asdict(self)


def observed_order(h: tuple[float, float, float], f: tuple[float, float, float]
                   ) -> tuple[float | None, str]:
    """Observed order p of a triplet (finest first) and '' or why there is none.

    With f = f_0 + C h^p, e_32 / e_21 = r_21^p (r_32^p - 1) / (r_21^p - 1), which rises
    monotonically from ln r_32 / ln r_21 (p -> 0) without bound; p is its root.
    """
    r21, r32 = h[1] / h[0], h[2] / h[1]
    e21, e32 = f[1] - f[0], f[2] - f[1]
    if e21 == 0.0 or e32 == 0.0:
        return None, "two members are equal: no order"
    ratio = e32 / e21
    if ratio < 0:
        return None, "oscillating differences (not monotone)"

    def gap(p):
        return (p * math.log(r21) + math.log(math.expm1(p * math.log(r32)))
                - math.log(math.expm1(p * math.log(r21))) - math.log(ratio))

    lo, hi = 1e-6, 50.0
    if gap(lo) >= 0:
        return None, "differences do not shrink towards fine resolution (order <= 0)"
    if gap(hi) <= 0:
        return None, "order above 50"
    return float(brentq(gap, lo, hi, xtol=1e-12)), ""


def richardson(h, f, quantity: str = "", method: str = "", atol: float = 0.0,
               safety: float = SAFETY) -> Estimate:
    """The extrapolated value and its GCI uncertainty from a sequence (any order of
    members; at least three).  ``h`` [any length unit], ``f`` the quantity."""
    pairs = sorted((float(a), float(b)) for a, b in zip(h, f) if b is not None
                   and np.isfinite(b))
    hs = tuple(a for a, _ in pairs)
    fs = tuple(b for _, b in pairs)

    def none(reason):
        return Estimate(quantity, method, hs, fs, None, None, None, reason)

    if len(pairs) >= 2 and abs(fs[1] - fs[0]) <= atol:
        return Estimate(quantity, method, hs, fs, fs[0], max(atol, abs(fs[1] - fs[0])), None,
                        "converged: the two finest agree within the tolerance")
    if len(pairs) < 3:
        return none(f"{len(pairs)} member(s): three are needed")
    p, why = observed_order(hs[:3], fs[:3])
    if p is None:
        return none(why)
    if not P_MIN <= p <= P_MAX:
        return none(f"observed order {p:.2f} outside [{P_MIN}, {P_MAX}]: not asymptotic")
    if len(pairs) >= 4:
        p2, why2 = observed_order(hs[1:4], fs[1:4])
        if p2 is None or abs(p2 - p) > ORDER_SPREAD * p:
            return none(f"orders of successive triplets differ ({p:.2f} vs "
                        f"{'-' if p2 is None else f'{p2:.2f}'}): not asymptotic")
    rp = (hs[1] / hs[0]) ** p
    value = (rp * fs[0] - fs[1]) / (rp - 1.0)
    gci = safety * abs(fs[1] - fs[0]) / (rp - 1.0)
    return Estimate(quantity, method, hs, fs, float(value), float(gci), float(p))


@dataclass(frozen=True)
class Reference:
    """The reference of one quantity from two methods' estimates.

    ``value`` is the uncertainty-weighted mean when the two agree within their
    uncertainties, the midpoint of the span of both intervals when they do not
    (``method_difference`` True: the difference is one of method, not of resolution);
    with one estimate it is that one's; None without any."""

    quantity: str
    value: float | None
    uncertainty: float | None
    method_difference: bool
    sources: tuple[str, ...]
    note: str = ""

    def to_dict(self) -> dict:
        """Plain dict (JSON)."""
        return asdict(self)


def combine(*estimates: Estimate) -> Reference:
    """One reference from several methods' estimates of the same quantity.

    Estimates that agree pairwise within the sum of their uncertainties give their
    inverse-variance mean, with an uncertainty no smaller than half the largest
    difference; otherwise the reference is the envelope of the estimates and is flagged
    as a difference of method."""
    have = [e for e in estimates if e.value is not None]
    q = next((e.quantity for e in estimates if e.quantity), "")
    if not have:
        return Reference(q, None, None, False, (), "no method gives an estimate")
    if len(have) == 1:
        e = have[0]
        return Reference(q, e.value, e.uncertainty, False, (e.method,),
                         f"from {e.method} only")
    u = [max(e.uncertainty, 1e-150) for e in have]  # 1/u^2 stays finite
    v = [e.value for e in have]
    pairs = [(i, j) for i in range(len(have)) for j in range(i + 1, len(have))]
    methods = tuple(e.method for e in have)
    if all(abs(v[i] - v[j]) <= u[i] + u[j] for i, j in pairs):
        w = np.array([1 / x**2 for x in u])
        value = float(np.dot(w, v) / w.sum())
        spread = max(abs(v[i] - v[j]) for i, j in pairs) / 2
        return Reference(q, value, max(float(w.sum() ** -0.5), spread), False, methods)
    lo = min(x - y for x, y in zip(v, u))
    hi = max(x + y for x, y in zip(v, u))
    i, j = next((i, j) for i, j in pairs if abs(v[i] - v[j]) > u[i] + u[j])
    return Reference(q, 0.5 * (lo + hi), 0.5 * (hi - lo), True, methods,
                     f"{have[i].method} {v[i]:.4g} +- {u[i]:.2g} and {have[j].method} "
                     f"{v[j]:.4g} +- {u[j]:.2g} differ beyond their uncertainties")
