"""Evaluation: physics success test, metrics, object datasets and the benchmark."""
