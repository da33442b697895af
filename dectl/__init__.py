"""DecTL's ground floor (docs/ARCHITECTURE.md "Layers"): config schemas, statistics, run-directory outputs, plots,
checkpoints and the run context through which every procedure writes. Nothing here imports the environments, the
algorithms or the runtime."""
