"""Executor settings and the command-line options that choose an executor (no scheduler
needed; the study through a real Slurm is tests/test_slurm_study.py)."""

import pytest

from compare.cli import main
from runner.executors import LocalExecutor, SlurmExecutor, executor_from_args
from runner.slurm_config import (
    ExecutorConfigError,
    SlurmConfig,
    config_from_mapping,
    load_config,
    parse_memory,
    parse_time_limit,
)
from runner.slurm_job import job_threads


@pytest.mark.parametrize("text, minutes", [
    (90, 90), ("90", 90), ("1:30", 2), ("2:00:00", 120), ("1-0", 1440), ("1-2:30", 1590),
    ("0-0:0:59", 1), ("10:00", 10)])
def test_time_limits_in_slurm_formats(text, minutes):
    assert parse_time_limit(text) == minutes


@pytest.mark.parametrize("text, mib", [
    (2000, 2000), ("2000", 2000), ("4G", 4096), ("4GB", 4096), ("500M", 500), ("1.5G", 1536),
    ("1T", 1024 ** 2), ("512k", 1)])
def test_memory_sizes_in_slurm_units(text, mib):
    assert parse_memory(text) == mib


@pytest.mark.parametrize("values, words", [
    ({"partition": "a b"}, "not a Slurm name"),
    ({"cpus_per_run": 0}, "cpus_per_run"),
    ({"cpus_per_run": 1.5}, "cpus_per_run"),
    ({"time_limit": "soon"}, "time_limit"),
    ({"time_limit": 0}, "time_limit"),
    ({"mem_per_run": "lots"}, "mem_per_run"),
    ({"max_resubmissions": -1}, "max_resubmissions"),
    ({"poll_interval": 0}, "poll_interval"),
    ({"signal_delay_s": 600, "time_limit": 10}, "shorter than the time limit"),
    ({"setup": "module load x"}, "setup"),
    ({"nodes": 2}, "unknown key"),
])
def test_bad_settings_are_named(values, words):
    with pytest.raises(ExecutorConfigError, match=words):
        config_from_mapping(values)


def test_toml_file_and_sbatch_parameters(tmp_path):
    f = tmp_path / "cluster.toml"
    f.write_text('[slurm]\npartition = "compute"\ntime_limit = "4:00:00"\ncpus_per_run = 8\n'
                 'mem_per_run = "16G"\nmax_resubmissions = 5\npoll_interval = 30\n'
                 'account = "astro"\nsetup = ["module load python/3.11"]\n')
    cfg = load_config(f)
    assert cfg == SlurmConfig(partition="compute", time_limit_min=240, cpus_per_run=8,
                              mem_per_run_mb=16384, max_resubmissions=5, poll_interval_s=30,
                              account="astro", setup=("module load python/3.11",))
    p = cfg.sbatch_parameters()
    assert p["partition"] == "compute" and p["time"] == 240 and p["cpus_per_task"] == 8
    assert p["mem"] == "16384M" and p["account"] == "astro" and p["nodes"] == 1
    assert p["setup"] == ["module load python/3.11"] and "qos" not in p


@pytest.mark.parametrize("text, words", [
    ("[slurm\n", "not valid TOML"), ("[pbs]\nqueue = 'x'\n", r"expected one \[slurm\] table"),
    ("[slurm]\ncpus = 4\n", "unknown key")])
def test_bad_toml_files(tmp_path, text, words):
    f = tmp_path / "c.toml"
    f.write_text(text)
    with pytest.raises(ExecutorConfigError, match=words):
        load_config(f)


@pytest.mark.parametrize("args, words", [
    (["--partition", "x"], "--partition: only for --executor slurm"),
    (["--executor", "slurm", "--cpus-per-run", "two"], "not a number"),
    (["--executor", "slurm", "--cpus-per-run", "1.5"], "not an integer"),
    (["--executor", "slurm", "--time-limit", "1:xx"], "time_limit"),
    (["--executor", "slurm", "--mem-per-run=-4G"], "mem_per_run"),
    (["--executor", "slurm", "--cluster-config", "/nonexistent.toml"], "cannot read"),
    (["--executor", "pbs"], "invalid choice"),
])
def test_bad_executor_options_are_user_errors(tmp_path, capsys, args, words):
    code = main(["converge", "bb93", "--sph-n", "2000", "--out", str(tmp_path / "s"), *args])
    err = capsys.readouterr().err
    assert code == 2 and words in err and err.count("\n") == 1, err
    assert not (tmp_path / "s").exists()  # refused before anything ran


def test_options_override_the_file(tmp_path):
    from compare.cli import build_parser

    f = tmp_path / "c.toml"
    f.write_text('[slurm]\npartition = "long"\ncpus_per_run = 4\ntime_limit = 600\n')
    args = build_parser().parse_args([
        "converge", "bb93", "--sph-n", "2000", "--executor", "slurm", "--cluster-config",
        str(f), "--cpus-per-run", "2", "--mem-per-run", "3G", "--poll-interval", "2.5"])
    ex = executor_from_args(args)
    assert isinstance(ex, SlurmExecutor)
    assert ex.config == SlurmConfig(partition="long", cpus_per_run=2, time_limit_min=600,
                                    mem_per_run_mb=3072, poll_interval_s=2.5)
    args = build_parser().parse_args(["reproduce", "bb97", "--workers", "2"])
    ex = executor_from_args(args)
    assert isinstance(ex, LocalExecutor) and ex.workers == 2


def test_threads_follow_the_jobs_cores():
    import os

    usable = len(os.sched_getaffinity(0))
    assert job_threads({"SLURM_CPUS_PER_TASK": "1"}) == 1
    assert job_threads({"SLURM_CPUS_PER_TASK": "999"}) == usable
    assert job_threads({}) == usable
    assert job_threads({"SLURM_CPUS_PER_TASK": "x"}) == usable
