"""The app: the one CLI, console output, the demo and the benchmark dispatcher. The only
place that composes stages (ingest, train and the core)."""
