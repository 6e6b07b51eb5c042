"""WeightEMA: the averaging formula, what validation and checkpoints see, and resuming."""

from __future__ import annotations

import lightning as L
import pytest
import torch
from hydra.utils import instantiate
from torch.utils.data import DataLoader, TensorDataset

from multibody.training.weight_ema import CHECKPOINT_KEY, WeightEMA
from tests.helpers import NO_LOGGER, compose_config, make_data, train_tiny


class ToyModule(L.LightningModule):
    """A linear regression whose ``net`` records the weights each step and validation saw."""

    def __init__(self, ema: WeightEMA) -> None:
        super().__init__()
        torch.manual_seed(0)
        self.net = torch.nn.Linear(3, 2)
        self.ema = ema
        self.trained: list[torch.Tensor] = []
        self.averages: list[torch.Tensor | None] = []
        self.stepped_from: list[torch.Tensor] = []
        self.tested: list[torch.Tensor] = []
        self.validated: list[tuple[torch.Tensor, torch.Tensor]] = []

    def training_step(self, batch, batch_idx):
        x, y = batch
        self.stepped_from.append(self.net.weight.detach().clone())
        return torch.nn.functional.mse_loss(self.net(x), y)

    def on_train_batch_end(self, outputs, batch, batch_idx) -> None:
        # Lightning runs the callbacks' hook first: this sees the step's update
        self.trained.append(self.net.weight.detach().clone())
        average = self.ema.average
        self.averages.append(None if average is None else average["weight"].clone())

    def validation_step(self, batch, batch_idx):
        self.validated.append(
            (self.net.weight.detach().clone(), self.ema.average["weight"].clone())
        )

    def test_step(self, batch, batch_idx):
        self.tested.append(self.net.weight.detach().clone())

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)


def loader() -> DataLoader:
    generator = torch.Generator().manual_seed(1)
    x = torch.randn(24, 3, generator=generator)
    return DataLoader(TensorDataset(x, x[:, :2] * 2.0 + 1.0), batch_size=4)


def fit(
    tmp_path, ema: WeightEMA, epochs: int = 2, ckpt_path=None, precision: str = "32-true"
) -> tuple[ToyModule, L.Trainer]:
    module = ToyModule(ema)
    trainer = L.Trainer(
        max_epochs=epochs, default_root_dir=tmp_path, callbacks=[ema], logger=False,
        enable_progress_bar=False, enable_model_summary=False, num_sanity_val_steps=0,
        precision=precision,
    )
    trainer.fit(module, loader(), loader(), ckpt_path=ckpt_path)
    return module, trainer


def test_average_follows_the_warmed_up_formula_and_is_the_model_after_fit(tmp_path):
    decay, start = 0.7, 2
    module, _ = fit(tmp_path, WeightEMA(decay=decay, start_step=start))
    # nothing before step start + 1, then exactly that step's weights, then the recursion
    assert module.averages[:start] == [None] * start
    expected = module.trained[start]
    torch.testing.assert_close(module.averages[start], expected, rtol=0, atol=0)
    for n, (weight, average) in enumerate(
        zip(module.trained[start + 1:], module.averages[start + 1:], strict=True), start=1
    ):
        step = min(decay, (1 + n) / (10 + n))
        expected = step * expected + (1 - step) * weight
        torch.testing.assert_close(average, expected, rtol=1e-6, atol=1e-7)
    torch.testing.assert_close(module.net.weight.detach(), expected, rtol=1e-6, atol=1e-7)
    assert module.ema.updates == len(module.trained) - start
    # the average trails the weights: it is not just the last step's
    assert not torch.allclose(expected, module.trained[-1])


def test_validation_sees_the_average_and_training_continues_from_the_current_weights(tmp_path):
    module, _ = fit(tmp_path, WeightEMA(decay=0.9))
    steps_per_epoch = len(module.trained) // 2
    for weight, average in module.validated:
        torch.testing.assert_close(weight, average)
    # epoch 1 starts from epoch 0's last current weights, not from the average that validation
    # swapped in
    torch.testing.assert_close(
        module.stepped_from[steps_per_epoch], module.trained[steps_per_epoch - 1]
    )
    assert not torch.allclose(module.validated[0][0], module.trained[steps_per_epoch - 1])


def test_checkpoints_hold_the_average_and_a_resumed_run_continues_both(tmp_path):
    ema = WeightEMA(decay=0.9)
    module, trainer = fit(tmp_path, ema, epochs=1)
    path = tmp_path / "one.ckpt"
    trainer.save_checkpoint(path)
    saved = torch.load(path, weights_only=False)
    torch.testing.assert_close(saved["state_dict"]["net.weight"], ema.average["weight"])
    torch.testing.assert_close(saved[CHECKPOINT_KEY]["current"]["weight"], module.trained[-1])
    assert saved[CHECKPOINT_KEY]["updates"] == ema.updates

    # testing a checkpoint with the callback attached scores the average, not the current weights
    trainer.test(module, loader(), ckpt_path=path, weights_only=False, verbose=False)
    torch.testing.assert_close(module.tested[-1], saved["state_dict"]["net.weight"])
    assert not torch.allclose(module.tested[-1], module.trained[-1])

    # an uninterrupted two-epoch run and a one-epoch run resumed for a second epoch agree
    straight, _ = fit(tmp_path / "straight", WeightEMA(decay=0.9), epochs=2)
    resumed, _ = fit(tmp_path / "resumed", WeightEMA(decay=0.9), epochs=2, ckpt_path=path)
    torch.testing.assert_close(resumed.trained[-1], straight.trained[-1])
    torch.testing.assert_close(resumed.ema.average["weight"], straight.ema.average["weight"])
    assert resumed.ema.updates == straight.ema.updates


def test_a_resumed_run_follows_the_module_to_its_precision(tmp_path):
    """The checkpoint is restored before the strategy converts the module (here to float64)."""
    ema = WeightEMA(decay=0.9)
    _, trainer = fit(tmp_path, ema, epochs=1, precision="64-true")
    path = tmp_path / "double.ckpt"
    trainer.save_checkpoint(path)
    resumed, _ = fit(tmp_path / "resumed", WeightEMA(decay=0.9), epochs=2, ckpt_path=path,
                     precision="64-true")
    straight, _ = fit(tmp_path / "straight", WeightEMA(decay=0.9), precision="64-true")
    assert resumed.ema.average["weight"].dtype == torch.float64
    torch.testing.assert_close(resumed.ema.average["weight"], straight.ema.average["weight"])


def test_a_second_fit_continues_from_the_current_weights_not_the_average(tmp_path):
    ema = WeightEMA(decay=0.9)
    module, _ = fit(tmp_path, ema, epochs=1)
    first_steps = len(module.trained)
    holding = module.net.weight.detach().clone()  # the average, after the first fit
    trainer = L.Trainer(max_epochs=1, default_root_dir=tmp_path / "again", callbacks=[ema],
                        logger=False, enable_progress_bar=False, enable_model_summary=False,
                        num_sanity_val_steps=0)
    trainer.fit(module, loader(), loader())
    torch.testing.assert_close(module.stepped_from[first_steps], module.trained[first_steps - 1])
    assert not torch.allclose(module.stepped_from[first_steps], holding)


def test_a_module_without_a_network_is_refused_at_fit(tmp_path):
    class Bare(ToyModule):
        def __init__(self):
            super().__init__(WeightEMA())
            self.layer = self.net
            del self.net

    trainer = L.Trainer(max_epochs=1, default_root_dir=tmp_path, callbacks=[WeightEMA()],
                        logger=False, enable_progress_bar=False, enable_model_summary=False)
    with pytest.raises(TypeError, match="WeightEMA averages the weights of pl_module.net"):
        trainer.fit(Bare(), loader())


@pytest.mark.parametrize("kwargs", [{"decay": 1.0}, {"decay": -0.1}, {"start_step": -1}])
def test_bad_arguments_are_rejected(kwargs):
    with pytest.raises(ValueError, match="WeightEMA"):
        WeightEMA(**kwargs)


def test_config_adds_the_callback_to_the_defaults(tmp_path):
    cfg = compose_config(["callbacks=[default,weight_ema]"], tmp_path)
    ema = instantiate(cfg.callbacks.weight_ema)
    assert isinstance(ema, WeightEMA) and ema.decay == cfg.callbacks.weight_ema.decay
    assert "online_flow_update" in cfg.callbacks


def test_a_train_py_run_with_the_callback_saves_and_tests_the_average(tmp_path):
    out = train_tiny(tmp_path, make_data(tmp_path),
                     (*NO_LOGGER, "callbacks=[default,weight_ema]", "test=true",
                      "trainer.limit_train_batches=3"))
    saved = torch.load(out / "checkpoints" / "last.ckpt", weights_only=False)
    current = saved[CHECKPOINT_KEY]["current"]
    assert saved[CHECKPOINT_KEY]["updates"] == 3
    assert current.keys() == {k[len("net."):] for k in saved["state_dict"] if k.startswith("net.")}
    # the average of three steps' weights is not the last step's
    assert any(not torch.equal(saved["state_dict"][f"net.{k}"], v) for k, v in current.items())
    assert (out / "metrics.json").exists()
