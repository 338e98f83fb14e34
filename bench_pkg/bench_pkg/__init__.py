"""The benchmarks of the project: each figure beside a floor measured in the same run."""
