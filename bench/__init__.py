"""Benchmarks, one ``bench_<name>.py`` each with ``run() -> dict``; ``python -m bench`` runs them."""
