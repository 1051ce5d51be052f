"""The command line: outputs, JSON contract, exit codes and one-line errors."""

import json
import subprocess
import sys

import pytest

from compare.cli import main


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cases_lists_builtins(capsys):
    code, out, _ = run_cli(capsys, "cases")
    assert code == 0
    names = [line.split()[0] for line in out.strip().splitlines()]
    assert {"bb93", "bb79", "bb93_bar", "uniform_collapse"} <= set(names)


def test_show_json_contract(capsys):
    code, out, _ = run_cli(capsys, "show", "bb93", "--json")
    assert code == 0
    d = json.loads(out)
    for k in ("name", "t_ff", "t_ff_quoted", "alpha", "beta", "n_particles", "n_neigh",
              "rho_crit", "jeans_mass_initial"):
        assert k in d
    # the bounds of tests/test_derived.py: the paper's constants, the quoted digits
    assert d["name"] == "bb93" and abs(d["t_ff"] / 1.0774e12 - 1) < 1e-3


def test_show_with_override_gives_paper_rho_crit(capsys):
    code, out, _ = run_cli(capsys, "show", "bb93", "--set", "sph.n_particles=10000", "--json")
    d = json.loads(out)
    assert d["n_particles"] == 10000
    assert abs(d["rho_crit"] / 6.6e-16 - 1) < 0.05 / 6.6


def test_plan_json(capsys):
    code, out, _ = run_cli(capsys, "plan", "bb93", "--rho", "1e-13", "--json")
    d = json.loads(out)
    assert code == 0 and d["grid_levels"] == 4 and 1.19e5 < d["n_particles"] < 1.24e5
    assert d["sph_memory_bytes"] > 0 and d["grid_memory_bytes"] > 0


def test_human_outputs(capsys):
    assert run_cli(capsys, "show", "bb79")[0] == 0
    code, out, _ = run_cli(capsys, "plan", "bb93", "--rho", "1e-14")
    assert code == 0 and "SPH" in out and "grid" in out
    code, out, _ = run_cli(capsys, "keys")
    assert code == 0 and "sph.n_particles" in out


@pytest.mark.parametrize("argv, word", [
    (["show", "nosuchcase"], "unknown case"),
    (["show", "bb93", "--set", "sph.n_neihg=3"], "did you mean 'sph.n_neigh'"),
    (["show", "bb93", "--set", "cloud.mass=-1"], "cloud.mass"),
    (["plan", "bb93", "--rho", "abc"], "--rho"),
    (["plan", "bb93"], "--rho"),
    (["run", "bb93", "--solver", "fluid"], "--solver"),
    (["frobnicate"], "frobnicate"),
    (["run", "bb93", "--solver", "sph", "--set", "sph.n_particles=3e10"], "GiB"),
])
def test_user_errors_exit_2_with_one_line(capsys, argv, word):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    assert err.count("\n") == 1 and word in err, err


def test_console_script_exit_status():
    r = subprocess.run([sys.executable, "-m", "compare.cli", "show", "bb93", "--set",
                        "eos.kind=ideal"], capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and "eos.kind" in r.stderr
