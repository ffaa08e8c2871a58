"""Benchmarks of hardprobe: the harness ``python -m benchmarks.run`` and standalone scripts."""
