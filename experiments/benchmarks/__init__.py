"""The benchmarks behind ``experiments/bench.py``, one module per subject; each ``bench_<name>(args)`` prints one
table and returns its rows."""
