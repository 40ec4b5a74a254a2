"""Torch threads per process: one, unless the user asks for more.

The networks here are small, so torch's default of one intra-op thread per core buys nothing and, beside any other
busy process, oversubscribes the cores: on a 2-core machine a 600-step A3C3 run took 7.2 s with 1 thread and 69 s with
2 next to one busy process. Every entry point and worker calls :func:`set_torch_threads`.
"""

from __future__ import annotations

import os


def torch_threads(num_threads: int | None = None) -> int:
    """The thread count to use: ``num_threads`` if given, else a positive ``OMP_NUM_THREADS``, else 1.

    :param num_threads: the user's request (``--num-threads``), ``None`` for none
    """
    if num_threads is None:
        env = os.environ.get("OMP_NUM_THREADS", "").strip()
        num_threads = int(env) if env.isdigit() and int(env) > 0 else 1
    if isinstance(num_threads, bool) or not isinstance(num_threads, int) or num_threads < 1:
        raise ValueError(f"{num_threads=} must be an integer >= 1")
    return num_threads


def set_torch_threads(num_threads: int | None = None) -> int:
    """Set torch's intra-op threads to :func:`torch_threads` of ``num_threads`` and return the count."""
    import torch

    count = torch_threads(num_threads)
    torch.set_num_threads(count)
    return count
