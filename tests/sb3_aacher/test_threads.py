"""One torch thread per process unless the user asks for more: the helper and aacher-demo (aacher-zoo: test_zoo.py)."""

from __future__ import annotations

import pytest
import torch as th

from sb3_aacher.common.threads import set_torch_threads, torch_threads
from sb3_aacher.demo import main as demo_main


@pytest.fixture
def restore_threads():
    before = th.get_num_threads()
    yield
    th.set_num_threads(before)


def test_default_is_one_thread_whatever_the_cores(monkeypatch, restore_threads):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    th.set_num_threads(2)
    assert set_torch_threads() == 1 and th.get_num_threads() == 1


def test_omp_num_threads_and_an_explicit_request_win(monkeypatch, restore_threads):
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    assert set_torch_threads() == 2 and th.get_num_threads() == 2
    assert set_torch_threads(3) == 3 and th.get_num_threads() == 3
    monkeypatch.setenv("OMP_NUM_THREADS", "not a number")
    assert torch_threads() == 1


@pytest.mark.parametrize("bad", [0, -1, 1.5])
def test_bad_thread_counts_are_refused(bad):
    with pytest.raises(ValueError, match="num_threads"):
        torch_threads(bad)


def test_aacher_demo_refuses_zero_threads(capsys):
    with pytest.raises(SystemExit) as exit_info:
        demo_main(["--num-threads", "0", "--out", "unused"])
    assert exit_info.value.code == 2
    assert "--num-threads=0 must be >= 1" in capsys.readouterr().err
