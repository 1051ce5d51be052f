"""The run layer: building a method's solver, its run folder, the run loop,
checkpoints and resume (:mod:`runner.session`, :mod:`runner.loop`), the studies of
many runs (:mod:`runner.study`) and where a study's runs go: local processes or the
jobs of a cluster scheduler (:mod:`runner.executors`, the cluster settings a user
writes in :mod:`runner.slurm_config`, what runs inside one job in
:mod:`runner.slurm_job`)."""
