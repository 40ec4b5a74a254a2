"""Speed and quality benchmarks (``python benchmarks/<name>.py``) and the reproduction scripts
(``python -m benchmarks.reproduce.<name>``, from the repository root)."""
