"""Fuzzed case files and --set values: a valid spec or a one-line error, never a traceback."""

import contextlib
import io
import string

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from cases.spec import CaseSpec, SpecError, all_keys, load_case
from compare.cli import main

KEYS = all_keys()
toml_scalars = st.one_of(
    st.integers(min_value=-10**20, max_value=10**20).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(
        lambda f: "nan" if f != f else {float("inf"): "inf", float("-inf"): "-inf"}.get(
            f, repr(f))),
    st.sampled_from(["true", "false", '"h"', "h", '"kernel"', "plummer", '"barotropic"', "[]",
                     "[1, 2]", "{}", '{a = 1}', '"', "1e400", "-0.0", "0", "1e-300", "''",
                     "2026-01-01", "0x10", "1_000", "nan", "+inf"]),
    st.text(alphabet=string.printable, max_size=12),
)
keys = st.one_of(st.sampled_from(KEYS), st.text(alphabet=string.ascii_lowercase + "._",
                                                min_size=1, max_size=20))


def one_line_error(exc: SpecError) -> bool:
    return "\n" not in str(exc) and len(str(exc)) > 0


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(keys, toml_scalars), max_size=4))
@example([("cloud.radius", "5.643803094122362e+102")])  # R^3 overflowed in the sinks check
def test_set_overrides_fuzz(pairs):
    overrides = [f"{k}={v}" for k, v in pairs]
    try:
        spec = load_case("bb93", overrides)
    except SpecError as exc:
        assert one_line_error(exc)
        named = [k for k, _ in pairs]
        assert any(k.split(".")[0] in str(exc) or k in str(exc) for k in named) or \
            "section.key" in str(exc) or "n_particles" in str(exc) or "grid." in str(exc) \
            or "sph." in str(exc) or "output." in str(exc), str(exc)
    else:
        assert isinstance(spec, CaseSpec)


@settings(max_examples=200, deadline=None)
@given(st.text(alphabet=string.printable, max_size=200))
def test_case_file_fuzz(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "case.toml"
    path.write_text('name = "fuzz"\n' + text)
    try:
        load_case(path)
    except SpecError as exc:
        assert one_line_error(exc)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(KEYS), toml_scalars), min_size=1, max_size=3))
def test_cli_never_tracebacks(pairs):
    argv = ["show", "bb93", "--json"]
    for k, v in pairs:
        argv += ["--set", f"{k}={v}"]
    out, errs = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(errs):
        code = main(argv)
    err = errs.getvalue()
    assert code in (0, 2)
    if code == 2:
        assert err.count("\n") == 1 and "Traceback" not in err
