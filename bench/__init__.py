"""Benchmarks (not tests). Each ``bench/bench_<area>.py`` runs as ``python -m bench.bench_<area>``
and prints the figures recorded in bench/RESULTS.md."""
