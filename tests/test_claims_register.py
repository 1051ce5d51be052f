"""The claims register (compare/data/bb97_claims.toml), the robustness sweep and the
spatial rho_crit measures (compare.containment)."""

import re
from pathlib import Path

import numpy as np
import pytest
from synthetic_runs import write_run

from cases.runfolder import read_run
from compare import claims as cl
from compare.containment import (
    centre_fraction_above,
    containment,
    fragment_labels,
    segment_fraction_above,
)
from compare.fields import Window
from compare.fragments import find_fragments

PAPER = Path("/work/shared/reference/000_92adedfbe0b62bda.txt")
REGISTER = cl.load_register("bb97")


def _norm(text: str) -> str:
    return re.sub(r"\s+", " ", text).strip()


@pytest.mark.skipif(not PAPER.exists(), reason="the paper's text is not on this machine")
@pytest.mark.parametrize("defn", REGISTER, ids=[d.id for d in REGISTER])
def test_every_quote_is_the_papers_text(defn):
    assert _norm(defn.quote) in _norm(PAPER.read_text())


def test_register_is_complete_and_consistent():
    ids = [d.id for d in REGISTER]
    assert len(ids) == len(set(ids))
    for d in REGISTER:
        assert d.evaluator in cl.EVALUATORS, d.id
        assert d.quote and d.section and d.rule and d.quantity and d.time
        for p in d.params.values():
            assert p.nominal in p.values, (d.id, p.name)
            assert p.why, (d.id, p.name)
        if d.evaluator in cl.FRAGMENT_EVALUATORS:
            assert {"window", "threshold", "contrast", "min_mass"} <= set(d.params)


def test_first_definitions_are_in_the_ranges():
    """The definitions the history moved (a88391e: drop 0.9 -> 0.95; 2eef2e1/e75d656:
    13 AU -> 3.3 AU cells) are both settings of the range, so both verdicts are shown."""
    peak = cl.claim_def("grid-peak").params["drop"]
    assert peak.nominal == 0.9 and 0.95 in peak.values
    window = cl.claim_def("fig9-tau1").params["window"]
    assert window.nominal == (0.125, 256) and (0.25, 128) in window.values


def test_settings_vary_one_parameter_at_a_time():
    d = cl.claim_def("grid-peak")
    s = cl.settings(d)
    assert s[0][0] == "nominal"
    # drop has 4 values, tolerance 3: 1 + 3 + 2 settings
    assert len(s) == 6 and len({lab for lab, _ in s}) == 6
    for _, p in s[1:]:
        assert sum(p[k] != v for k, v in d.nominal().items()) == 1


def _dip_run(tmp_path, dip):
    """A run with a rho_max peak at 1.12 t_ff that falls to ``dip`` of it."""
    def extra(t):
        t = round(t, 6)
        base = 1e-16 * 10 ** (20 * max(t - 1.0, 0) / 4)
        if 1.12 < t < 1.16:
            base = 1e-16 * 10 ** (20 * 0.12 / 4) * dip
        return {"rho_max": base}
    return read_run(write_run(tmp_path, "grid", extra=extra))


def test_a_verdict_that_flips_inside_the_range_is_fragile(tmp_path):
    """A 0.903 dip: no peak for drop 0.85 and 0.9, a peak for 0.95 and 0.97."""
    row = cl.claims_with("grid-peak", {"grid": _dip_run(tmp_path / "a", 0.903)})[0]
    assert row.verdict == "disagree"
    assert row.robustness.startswith("fragile")
    assert set(row.flips) == {"drop=0.95", "drop=0.97"}
    deep = cl.claims_with("grid-peak", {"grid": _dip_run(tmp_path / "b", 0.5)})[0]
    assert deep.verdict == "agree" and deep.robustness == "robust agree"


def _blobs(window, centres, sigma, peak, floor=1e-18):
    x, y, z = np.meshgrid(*(window.centres(a) for a in range(3)), indexing="ij")
    rho = np.full(x.shape, floor)
    for c in centres:
        rho += peak * np.exp(-((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2)
                             / (2 * sigma**2))
    return rho


WINDOW = Window((1e16, 1e16, 5e15), (64, 64, 32))


def test_fragment_regions_hold_their_peaks_and_are_disjoint():
    # 10 sigma apart: the blobs never meet above the threshold (isolated: the saddle is
    # the threshold); 5 sigma apart: they meet at ~2 exp(-25/8) = 0.09 of the peak
    for sep, isolated in ((4e15, True), (2e15, False)):
        rho = _blobs(WINDOW, [(-sep, 0, 0), (sep, 0, 0)], 8e14, 1e-13)
        frag = find_fragments(rho, WINDOW, threshold=1e-16, contrast=3, min_mass=0)
        assert frag.count == 2
        labels = fragment_labels(rho, WINDOW, frag)
        assert set(np.unique(labels)) == {0, 1, 2}
        for i in range(2):
            assert np.all(rho[labels == i + 1] > frag.saddle[i])
            if isolated:
                assert frag.saddle[i] == 1e-16
            else:
                assert 1e-16 < frag.saddle[i] <= frag.peak_density[i] / 3


def test_containment_splits_the_mass_above_rho_crit():
    """Particles at the two peaks are inside; one between them is in the window
    outside the fragments; one beyond the window is beyond."""
    rho = _blobs(WINDOW, [(-4e15, 0, 0), (4e15, 0, 0)], 8e14, 1e-13)
    frag = find_fragments(rho, WINDOW, threshold=1e-16, contrast=3, min_mass=0)
    labels = fragment_labels(rho, WINDOW, frag)
    parts = {"pos": np.array([[-4e15, 0, 0], [4e15, 0, 0], [0, 0, 0], [3e16, 0, 0],
                              [0, 5e15, 0]]),
             "mass": np.array([1.0, 1.0, 1.0, 1.0, 5.0]),
             "rho": np.array([1e-13, 1e-13, 1e-14, 1e-14, 1e-20])}
    c = containment(parts, 1e-15, WINDOW, labels, frag)
    assert c.mass_above == 4.0
    assert (c.inside, c.window_outside, c.beyond_window) == pytest.approx((0.5, 0.25, 0.25))
    # the two outside particles lie 4e15 and 2.6e16 cm from the nearest peak; the peaks
    # sit on cell centres, up to dx/2 = 1.6e14 cm off the blob centres (1% of the mean)
    assert c.median_distance_au == pytest.approx(0.5 * (4e15 + 2.6e16) / 1.495978707e13,
                                                 rel=0.01)


def test_segment_and_centre_fractions():
    rho = _blobs(WINDOW, [(-4e15, 0, 0), (4e15, 0, 0)], 8e14, 1e-13)
    a, b = np.array([-4e15, 0, 0]), np.array([4e15, 0, 0])
    # the Gaussians sum to >= 2 exp(-12.5) 1e-13 = 7.5e-19 between them: above 1e-19
    # everywhere; above 1e-14 within sqrt(2 ln 10) = 2.146 sigma of each peak, i.e.
    # 2 x 2.146 x 0.8 / 8 = 0.429 of the segment; nearest-cell sampling moves each of the
    # two crossings by up to dx/2 = 0.04 of the segment
    assert segment_fraction_above(rho, WINDOW, a, b, 1e-19) == 1.0
    f = segment_fraction_above(rho, WINDOW, a, b, 1e-14)
    assert f == pytest.approx(2 * np.sqrt(2 * np.log(10)) * 0.8 / 8.0, abs=0.085)
    parts = {"pos": np.array([[0.0, 0, 0], [1e15, 0, 0], [1e17, 0, 0]]),
             "mass": np.array([1.0, 3.0, 10.0]), "rho": np.array([2.0, 0.5, 5.0])}
    assert centre_fraction_above(parts, 1.0, 5e16) == pytest.approx(0.25)
