"""Case specs, units, EOS, initial conditions and the run-folder contract."""
