"""The run layer: building a method's solver, its run folder, the run loop,
checkpoints and resume (:mod:`runner.session`, :mod:`runner.loop`) and the studies
of many runs (:mod:`runner.study`)."""
