"""Benchmark side: scene simulator, evaluation harness, baselines, plots and scaling benchmark."""
