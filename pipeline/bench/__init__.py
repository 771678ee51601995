"""Benchmarks: the whole repro stage by stage, do-mpc and the published MATLAB-style formulation."""
