"""The dissertation's tables and the beyond-the-paper runs: ``python -m benchmarks.reproduce.<table>``."""
