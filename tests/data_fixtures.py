"""Test scaffolding shared by the data tests (tests/test_data_*.py)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import pytest

from multibody.data.common import DataFormatError, PairDataModule, PairDataset


def assert_error_names(names: Sequence[str], load: Callable[[], object]) -> None:
    """``load()`` must raise a :class:`DataFormatError` whose message holds all of ``names``."""
    with pytest.raises(DataFormatError) as err:
        load()
    for name in names:
        assert name in str(err.value)


def first_item(dataset: PairDataset, precomputed_flow: bool) -> object:
    """Read pair 0 of ``dataset``: its precomputed flow, or its loaded arrays."""
    return dataset.load_precomputed_flow(0) if precomputed_flow else dataset.load_pair(0)


def first_train_batch(datamodule: PairDataModule) -> dict[str, Any]:
    """Prepare (generate on first use), set up and return the first training batch."""
    datamodule.prepare_data()
    datamodule.setup("fit")
    return next(iter(datamodule.train_dataloader()))
