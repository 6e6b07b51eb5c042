"""Export: weights + resolved net config in one .pt file, rebuilt without Hydra.

``tiny_run`` (a one-step training run on generated data) is shared with test_api / test_viz.
"""

import functools

import pytest
import torch
from hydra.utils import instantiate

from multibody.export import (
    EXPORT_FORMAT,
    build,
    export,
    load_inference,
    load_network,
    main,
    read_checkpoint,
    resolve_checkpoint,
)
from tests.helpers import NO_LOGGER, TINY_OVERRIDES, compose_config, run_without_hydra


def pair_batch(n: int = 64, b: int = 2) -> tuple[torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(0)
    pc1 = 0.3 * torch.randn(b, n, 3, generator=gen)
    return pc1, pc1 + 0.02 * torch.randn(b, n, 3, generator=gen)


def test_export_file_rebuilds_the_trained_network(tiny_run, tmp_path):
    out = export(tiny_run, tmp_path / "model.pt")
    payload = torch.load(out, map_location="cpu", weights_only=True)  # no pickled objects
    assert payload["format"] == EXPORT_FORMAT
    assert payload["scale"]["num_points"] == 512
    # reference: the LightningModule of the run, restored from its checkpoint
    ckpt = read_checkpoint(resolve_checkpoint(tiny_run))
    cfg = compose_config([*TINY_OVERRIDES, *NO_LOGGER], tmp_path)
    module = instantiate(cfg.model.module)
    module.load_state_dict(
        {k: v for k, v in ckpt["state_dict"].items() if not k.startswith("flow_memory")},
        strict=False,
    )
    module.eval()
    net = build(payload["net_config"])  # no Hydra: multibody.export.build
    reference = instantiate(payload["net_config"])
    assert [(k, v.shape) for k, v in net.state_dict().items()] == [
        (k, v.shape) for k, v in reference.state_dict().items()]
    net.load_state_dict(payload["state_dict"], strict=True)
    net.eval()
    pc1, pc2 = pair_batch()
    with torch.no_grad():
        mine, ref = net(pc1, pc2), module(pc1, pc2)
    for key in ("masks1", "masks2", "rot", "trans"):
        torch.testing.assert_close(mine[key], ref[key], rtol=0, atol=0)
    assert not any(k.startswith("flow_memory") for k in payload["state_dict"])


def test_load_network_accepts_export_checkpoint_and_run_dir(tiny_run, tmp_path):
    out = export(tiny_run, tmp_path / "model.pt")
    pc1, pc2 = pair_batch()
    results = []
    for source in (out, resolve_checkpoint(tiny_run), tiny_run):
        net, scale = load_network(source)
        assert not net.training and scale["num_slots"] == 8
        with torch.no_grad():
            results.append(net(pc1, pc2)["masks1"])
    torch.testing.assert_close(results[0], results[1], rtol=0, atol=0)
    torch.testing.assert_close(results[0], results[2], rtol=0, atol=0)


def test_export_without_a_postprocess_entry_still_loads(tiny_run, tmp_path):
    """Files written before the ``postprocess`` entry existed load with no post-process."""
    out = export(tiny_run, tmp_path / "model.pt")
    payload = torch.load(out, weights_only=True)
    assert "postprocess" in payload and payload["postprocess"] is None
    del payload["postprocess"]
    torch.save(payload, out)
    loaded = load_inference(out)
    assert loaded.postprocess is None and loaded.scale["num_slots"] == 8
    assert not loaded.net.training


def test_export_records_the_runs_motion_estimator_and_older_files_get_the_default(
        tiny_run, tmp_path):
    out = export(tiny_run, tmp_path / "model.pt")
    payload = torch.load(out, weights_only=True)
    assert payload["motion"]["_target_"] == "multibody.motion.PartMotionEstimator"
    assert payload["motion"]["method"] == "icp"
    del payload["motion"]
    torch.save(payload, out)
    assert load_inference(out).motion == {"_target_": "multibody.motion.PartMotionEstimator"}


def test_cli_writes_the_export(tiny_run, tmp_path, capsys):
    main([str(tiny_run / "checkpoints" / "last.ckpt"), str(tmp_path / "sub" / "last.pt")])
    assert (tmp_path / "sub" / "last.pt").is_file()
    assert "last.pt" in capsys.readouterr().out
    assert not list((tmp_path / "sub").glob(".*.tmp"))  # the atomic write left no temp file


def test_resolve_checkpoint_picks_best_or_last(tiny_run):
    best = resolve_checkpoint(tiny_run, "best")
    assert best.name.startswith("epoch_") and best.parent.name == "checkpoints"
    assert resolve_checkpoint(tiny_run, "last").name == "last.ckpt"
    assert resolve_checkpoint(best) == best
    with pytest.raises(ValueError, match="which"):
        resolve_checkpoint(tiny_run, "newest")


def test_bad_inputs_are_named(tiny_run, tmp_path):
    with pytest.raises(ValueError, match=r"\.pt file"):
        export(tiny_run, tmp_path / "model.bin")
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        export(tmp_path / "missing", tmp_path / "model.pt")
    empty = tmp_path / "empty_run"
    (empty / "checkpoints").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match="no \\*.ckpt"):
        resolve_checkpoint(empty)
    foreign = tmp_path / "foreign.ckpt"
    torch.save({"state_dict": {"net.w": torch.zeros(1)}}, foreign)
    with pytest.raises(ValueError, match="multibody_config"):
        export(foreign, tmp_path / "model.pt")
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="cannot read export file"):
        load_network(garbage)
    other = tmp_path / "other.pt"
    torch.save({"format": "something-else"}, other)
    with pytest.raises(ValueError, match="is not a multibody-export/1 file"):
        load_network(other)


def test_build_calls_targets_and_makes_partials():
    node = {"_target_": "multibody.motion.PartMotionEstimator", "method": "kabsch",
            "robust_iters": 2}
    estimator = build(node)
    assert estimator.method == "kabsch" and estimator.robust_iters == 2
    made = build({"_target_": "multibody.geometry.split_disconnected_slots", "_partial_": True,
                  "radius": 0.1, "extra": [{"_target_": "builtins.dict", "a": 1}]})
    assert isinstance(made, functools.partial) and made.keywords["extra"] == [{"a": 1}]
    with pytest.raises(ValueError, match=r"unsupported keys \['_recursive_'\]"):
        build({"_target_": "builtins.dict", "_recursive_": False})
    with pytest.raises(ValueError, match="cannot locate 'multibody.nothing_here'"):
        build({"_target_": "multibody.nothing_here"})


def test_build_passes_over_a_removed_option_only_at_its_off_value():
    head = {"_target_": "multibody.models.InvariantSegHead", "level_dims": [8], "num_slots": 4,
            "num_anchors": 1, "position_encoding": False}
    assert build({**head, "handedness": False}).embed[0].in_features == 8
    with pytest.raises(TypeError, match="handedness"):
        build({**head, "handedness": True})


def test_an_export_segments_without_hydra_omegaconf_or_lightning(tiny_run, tmp_path):
    out = export(tiny_run, tmp_path / "model.pt")
    script = (
        "import numpy as np, multibody\n"
        f"seg = multibody.load({str(out)!r})\n"
        "pc = np.random.default_rng(0).standard_normal((64, 3)).astype('float32')\n"
        "out = seg.segment(pc, pc + 0.01, flow=np.full_like(pc, 0.01))\n"
        "print(out['labels1'].shape)\n"
    )
    assert run_without_hydra(script, tmp_path) == "(64,)"
