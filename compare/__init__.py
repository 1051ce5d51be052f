"""Comparison layer, diagnostics, plots and the sphgrid command line."""
