"""Running a study's jobs: on local processes or as jobs of a cluster scheduler.

:mod:`runner.executors` holds the executor interface and its two kinds,
:mod:`runner.slurm_config` the cluster settings a user writes, and
:mod:`runner.slurm_job` what runs inside one scheduler job.
"""
