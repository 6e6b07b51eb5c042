import os
from pathlib import Path

import pytest
import torch

from tests.helpers import make_data, train_tiny

os.environ.setdefault("WANDB_MODE", "offline")
torch.set_num_threads(min(2, os.cpu_count() or 1))


@pytest.fixture
def rng():
    return torch.Generator().manual_seed(0)


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory) -> Path:
    """One tiny training run (1 step) shared by the export, API and viz tests."""
    root = tmp_path_factory.mktemp("tiny_run")
    return train_tiny(root, make_data(root))
