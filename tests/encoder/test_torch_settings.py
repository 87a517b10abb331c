"""torch's CPU threads during training and embedding (``encoder.train.torch_settings``)."""

from __future__ import annotations

import torch

from ped_pipeline.encoder.train import torch_settings

CPU = torch.device("cpu")


def test_null_threads_leave_torchs_own_count_and_a_number_sets_it_for_the_block():
    before = torch.get_num_threads()  # OMP_NUM_THREADS (tests/conftest.py), else torch's default
    with torch_settings(None, True, CPU):
        assert torch.get_num_threads() == before  # not every core of the machine
    with torch_settings(before + 1, True, CPU):
        assert torch.get_num_threads() == before + 1
        assert torch.are_deterministic_algorithms_enabled()
    assert torch.get_num_threads() == before
