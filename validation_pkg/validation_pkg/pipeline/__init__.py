"""The pipeline: its nodes as data, the supervisor, the graph monitor and run_pipeline."""
