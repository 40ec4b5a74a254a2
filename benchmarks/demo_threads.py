"""
``make demo``'s training (``aacher-demo``) on a quiet machine and beside one busy 2-thread torch process, with the
default of one torch thread per process and with 2 threads (what ``aacher-demo`` set before), in one run.

Each case runs ``aacher-demo`` as a whole process and times it; the busy neighbour is a separate process doing 2-thread
matrix products for as long as the case runs. A case that runs past ``--cap`` times the quiet 1-thread time is
stopped and reported as "> cap". Prints the table and writes it to ``<out>/demo_threads.md`` (``runs/demo_threads``),
with ``--write-docs`` also to ``docs/results/demo_threads.md``.

    python benchmarks/demo_threads.py --write-docs
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine_description  # noqa: E402
from _page import add_page_arguments, write_pages  # noqa: E402

BUSY = "import torch\ntorch.set_num_threads(2)\na = torch.randn(1024, 1024)\nwhile True:\n    a = torch.tanh(a @ a)\n"


def run_demo(threads: int, busy: bool, timeout: float | None, extra: list[str]) -> float | None:
    """Seconds of one ``aacher-demo`` with ``threads`` torch threads (``None``: stopped after ``timeout``)."""
    neighbour = subprocess.Popen([sys.executable, "-c", BUSY]) if busy else None
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    command = [sys.executable, "-m", "sb3_aacher.demo", "--num-threads", str(threads), *extra]
    try:
        with tempfile.TemporaryDirectory() as out:
            start = time.perf_counter()
            try:
                subprocess.run([*command, "--out", out], env=env, check=True, timeout=timeout, capture_output=True)
            except subprocess.TimeoutExpired:
                return None
            return time.perf_counter() - start
    finally:
        if neighbour is not None:
            neighbour.kill()
            neighbour.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cap", type=float, default=4.0, help="stop a case after this many quiet 1-thread times")
    add_page_arguments(parser, "demo_threads")
    parser.add_argument("demo_args", nargs="*", help="extra aacher-demo arguments after --, e.g. -- --steps 1000")
    args = parser.parse_args()

    quiet = run_demo(1, busy=False, timeout=None, extra=args.demo_args)
    cap = args.cap * quiet
    cases = [("1 (default)", "quiet", quiet)]
    cases.append(("1 (default)", "beside a busy 2-thread process", run_demo(1, True, cap, args.demo_args)))
    cases.append(("2 (before)", "quiet", run_demo(2, False, cap, args.demo_args)))
    cases.append(("2 (before)", "beside a busy 2-thread process", run_demo(2, True, cap, args.demo_args)))

    def cell(seconds: float | None) -> tuple[str, str]:
        if seconds is None:
            return f"> {cap:.0f} (stopped)", f"> {args.cap:.1f}"
        return f"{seconds:.0f}", f"{seconds / quiet:.2f}"

    rows = [f"| {threads} | {load} | {' | '.join(cell(seconds))} |" for threads, load, seconds in cases]
    demo = "aacher-demo " + " ".join(args.demo_args) if args.demo_args else "aacher-demo (make demo's default: 3,000 steps)"
    text = "\n".join(
        [
            f"Machine: {machine_description()}. Command: `python benchmarks/demo_threads.py "
            f"{' '.join(sys.argv[1:])}`; each case is one whole `{demo}` process.",
            "",
            "| torch threads | machine | seconds | / quiet 1-thread |",
            "| --- | --- | --- | --- |",
            *rows,
        ]
    )
    print(text)
    write_pages(args, "demo_threads", "make demo: torch threads and a busy neighbour", text)


if __name__ == "__main__":
    main()
