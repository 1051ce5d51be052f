"""Case specs: loading, validation, overrides and error messages."""

import dataclasses

import pytest

from cases.spec import SpecError, all_keys, builtin_cases, load_case, parse_override

CONTRACT_KEYS = [
    "cloud.radius", "cloud.mass", "cloud.omega", "cloud.amplitude", "eos.kind", "eos.cs",
    "eos.tau", "time.t_end", "time.t_ff_quoted", "sph.n_particles", "sph.n_neigh",
    "sph.softening", "sph.epsilon", "sph.h_min", "grid.base_cells", "grid.levels", "grid.box",
    "grid.heating", "grid.heating_eta", "grid.viscosity", "grid.ambient_density", "output.every",
]


def test_contract_keys_exist():
    keys = set(all_keys())
    assert [k for k in CONTRACT_KEYS if k not in keys] == []


@pytest.mark.parametrize("name", sorted(builtin_cases()))
def test_builtin_cases_load(name):
    spec = load_case(name)
    assert spec.name == name
    assert spec.cloud.radius > 0


def test_bb93_values_match_physics_brief():
    s = load_case("bb93")
    assert (s.cloud.radius, s.cloud.mass, s.cloud.omega, s.cloud.amplitude) == (
        5e16, 1.0, 7.2e-13, 0.10)
    assert s.eos.cs == 1.66e4 and s.time.t_ff_quoted == 1.0774e12
    assert (s.grid.base_cells, s.grid.levels, s.grid.sub_nx, s.grid.sub_nz) == (64, 4, 128, 64)
    assert s.sph.n_neigh == 50 and s.sph.h_min == 1e14 and s.epsilon_is_h


def test_spec_is_frozen():
    s = load_case("bb93")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.cloud.radius = 1.0


def test_overrides_apply_and_coerce():
    s = load_case("bb93", ["sph.n_particles=1e4", "eos.kind=barotropic", "sph.epsilon=2e14",
                           "grid.heating=false"])
    assert s.sph.n_particles == 10000 and isinstance(s.sph.n_particles, int)
    assert s.eos.kind == "barotropic"
    assert s.sph.epsilon == 2e14 and not s.epsilon_is_h
    assert s.grid.heating is False


def test_replace_revalidates():
    s = load_case("bb93")
    assert s.replace(**{"sph.n_particles": 1000}).sph.n_particles == 1000
    with pytest.raises(SpecError, match="cloud.amplitude"):
        s.replace(**{"cloud.amplitude": 1.5})


@pytest.mark.parametrize("override, words", [
    ("sph.n_partcles=3", ["sph.n_partcles", "did you mean 'sph.n_particles'"]),
    ("clod.mass=1", ["clod", "did you mean 'cloud'"]),
    ("eos.kind=barotropc", ["eos.kind", "barotropc", "isothermal | barotropic"]),
    ("cloud.mass=-1", ["cloud.mass", "-1", "> 0"]),
    ("cloud.amplitude=1.0", ["cloud.amplitude", "<="]),
    ("sph.epsilon=hh", ["sph.epsilon", "hh", '"h"']),
    ("sph.epsilon=-3", ["sph.epsilon", "> 0"]),
    ("grid.box=1.5", ["grid.box", "1.5", "diameter"]),
    ("sph.n_particles=60", ["sph.n_particles", "60", "2 * sph.n_neigh"]),
    ("sph.n_particles=1.5", ["sph.n_particles", "integer"]),
    ("grid.heating=yes", ["grid.heating", "true or false"]),
    ("grid.levels=-1", ["grid.levels", ">= 0"]),
    ("time.t_end=inf", ["time.t_end", "finite"]),
    ("nodot=1", ["section.key"]),
    ("sph.n_particles", ["section.key=value"]),
])
def test_bad_values_name_key_value_and_rule(override, words):
    with pytest.raises(SpecError) as exc:
        load_case("bb93", [override])
    msg = str(exc.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_unknown_case_suggests_nearest():
    with pytest.raises(SpecError, match="did you mean 'bb93'"):
        load_case("bb39")


def test_case_file_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[cloud]\nradus = 3\n')
    with pytest.raises(SpecError, match="did you mean 'cloud.radius'"):
        load_case(bad)
    bad.write_text('name = "x"\n[cloud\n')
    with pytest.raises(SpecError, match="not valid TOML"):
        load_case(bad)
    bad.write_text('name = "x"\nfoo = 1\n')
    with pytest.raises(SpecError, match="unknown key 'foo'"):
        load_case(bad)
    with pytest.raises(SpecError, match="does not exist"):
        load_case(tmp_path / "missing.toml")


def test_user_case_file_roundtrip(tmp_path):
    from cases.runfolder import toml_dumps
    s = load_case("bb79", ["sph.h_min=1.6e15"])
    f = tmp_path / "mine.toml"
    f.write_text(toml_dumps(s.to_dict()))
    assert load_case(f) == s


def test_parse_override_reads_toml_values():
    assert parse_override("sph.epsilon=h") == ("sph.epsilon", "h")
    assert parse_override("sph.epsilon=\"h\"") == ("sph.epsilon", "h")
    assert parse_override("grid.levels=2") == ("grid.levels", 2)


def test_a_stored_spec_without_a_newer_key_keeps_what_it_ran():
    """grid.poisson_guess defaults to quadratic for new runs; a run.toml written before
    the key existed (which does not name it) describes a run with the previous potential
    as guess, so a stored spec without the key reads as "previous"; one that names it
    keeps its value."""
    from cases.spec import stored_spec_from_dict

    spec = load_case("bb93")
    assert spec.grid.poisson_guess == "quadratic"
    old = spec.to_dict()
    del old["grid"]["poisson_guess"]
    assert stored_spec_from_dict(old).grid.poisson_guess == "previous"
    assert "poisson_guess" not in old["grid"]  # the caller's dict is not changed
    old_rtol = spec.to_dict()
    del old_rtol["grid"]["poisson_rtol"]  # before the key: the fixed 1e-8 of grid.poisson
    assert stored_spec_from_dict(old_rtol).grid.poisson_rtol == 1e-8
    assert spec.grid.poisson_rtol == 1e-6
    old_smoother = spec.to_dict()
    del old_smoother["grid"]["poisson_smoother"]  # before the key: SSOR sweeps
    assert stored_spec_from_dict(old_smoother).grid.poisson_smoother == "ssor"
    assert spec.grid.poisson_smoother == "red-black"
    old_operator = spec.to_dict()
    del old_operator["grid"]["poisson_operator"]  # before the key: assembled matrices
    assert stored_spec_from_dict(old_operator).grid.poisson_operator == "assembled"
    assert spec.grid.poisson_operator == "stencil"
    for key, stored, today in (("steps_to_stop", "clip", "even"),
                               ("interface_pressure", "restricted", "fine_layer")):
        before = spec.to_dict()
        del before["grid"][key]  # before the key: clipped steps; the restricted density
        assert getattr(stored_spec_from_dict(before).grid, key) == stored
        assert getattr(spec.grid, key) == today
    named = load_case("bb93", ["grid.poisson_guess=extrapolated"]).to_dict()
    assert stored_spec_from_dict(named).grid.poisson_guess == "extrapolated"


def test_an_old_run_folder_is_not_resumed_under_a_changed_default(tmp_path):
    """Resuming a run whose run.toml predates grid.poisson_guess with today's default
    would continue it with another guess: refused, naming the key; with the old value
    requested the resume is accepted."""
    import tomllib

    from cases.runfolder import SERIES_VARIABLES, RunFolderError, RunWriter, read_run, toml_dumps

    spec = load_case("bb93", ["grid.poisson_guess=previous"])
    w = RunWriter(tmp_path / "r", spec, "grid", "levels=0")
    w.append({k: 1.0 for k in SERIES_VARIABLES})
    w.close()
    meta = tomllib.loads((tmp_path / "r" / "run.toml").read_text())
    del meta["spec"]["grid"]["poisson_guess"]
    (tmp_path / "r" / "run.toml").write_text(toml_dumps(meta))
    assert read_run(tmp_path / "r").spec.grid.poisson_guess == "previous"
    with pytest.raises(RunFolderError, match="grid.poisson_guess"):
        RunWriter.resume(tmp_path / "r", load_case("bb93"), 0.0, 0)
    RunWriter.resume(tmp_path / "r", spec, 0.0, 0).close()
