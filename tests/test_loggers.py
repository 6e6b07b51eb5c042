"""Every logger config writes its files in a tiny run; RenderCallback logs renders to each.

wandb runs offline (``WANDB_MODE=offline``, set in conftest.py): nothing leaves the machine.
"""

from pathlib import Path

import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from tests.helpers import RENDER, make_data, train_tiny


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    return make_data(tmp_path_factory.mktemp("loggers_data"))


def check_csv(out: Path) -> None:
    (metrics,) = out.glob("csv/version_*/metrics.csv")
    header = metrics.read_text().splitlines()[0].split(",")
    assert {"train/loss_epoch", "val/AP", "lr-Adam"} <= set(header), header


def check_tensorboard(out: Path) -> None:
    events = list(out.glob("tensorboard/**/events.out.tfevents.*"))
    assert events
    tags: dict[str, list[str]] = {"scalars": [], "images": []}
    for event in events:
        acc = EventAccumulator(str(event))
        acc.Reload()
        for kind in tags:
            tags[kind] += acc.Tags()[kind]
    assert "val/AP" in tags["scalars"] and "train/loss_epoch" in tags["scalars"]
    assert tags["images"] == ["render/000005_0-1"]


def check_wandb(out: Path) -> None:
    import wandb

    wandb.finish()  # flush and close the offline run
    (run,) = out.glob("wandb/offline-run-*")
    assert list(run.glob("run-*.wandb"))
    points = list(run.glob("files/media/object3D/points/*.pts.json"))
    assert len(points) == 2  # frames 1 and 2 of the rendered pair, coloured by predicted part
    assert list(run.glob("files/media/images/render/*.png"))


CHECKS = {
    "csv": [check_csv],
    "tensorboard": [check_tensorboard],
    "wandb": [check_wandb],
    "many": [check_csv, check_tensorboard],
}


@pytest.mark.parametrize("logger", sorted(CHECKS))
def test_logger_config_writes_its_files(logger, data, tmp_path):
    out = train_tiny(tmp_path, data, (f"logger={logger}", *RENDER))
    for check in CHECKS[logger]:
        check(out)
    pngs = list((out / "renders" / "epoch_000").glob("*.png"))
    assert [p.name for p in pngs] == ["000005_0-1.png"]


def test_every_logger_config_is_covered():
    configs = {p.stem for p in (Path(__file__).parents[1] / "conf" / "logger").glob("*.yaml")}
    assert configs - {"none"} == set(CHECKS)
