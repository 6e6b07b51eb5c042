import os

import numpy as np
import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from multibody.flow import FlowMemory
from multibody.geometry.rotations import random_rotation


def test_pairs_of_one_scene_do_not_overwrite_each_other(rng):
    # Pairs 0..2 could be (scene "a", 0->1), ("a", 1->2), ("a", 2->3): separate rows.
    mem = FlowMemory(num_pairs=4, num_points=5)
    eye = torch.eye(3).expand(1, 3, 3)
    flows = torch.randn(3, 1, 5, 3, generator=rng)
    for i in range(3):
        mem.write(torch.tensor([i]), flows[i], eye)
    for i in range(3):
        assert torch.equal(mem.read(torch.tensor([i]), eye), flows[i])
    assert mem.filled.tolist() == [True, True, True, False]


def test_rotation_round_trip_and_dataset_frame_storage(rng):
    mem = FlowMemory(num_pairs=3, num_points=6)
    dataset_flow = torch.randn(2, 6, 3, generator=rng)
    rot_a, rot_b = random_rotation((2,), rng), random_rotation((2,), rng)
    index = torch.tensor([2, 0])
    # The batch sees dataset-frame flow rotated by its augmentation.
    mem.write(index, dataset_flow @ rot_a.transpose(-1, -2), rot_a)
    assert torch.allclose(mem.flow[index], dataset_flow, atol=1e-6)
    # A later visit with another augmentation reads it in that frame.
    out = mem.read(index, rot_b)
    assert torch.allclose(out, dataset_flow @ rot_b.transpose(-1, -2), atol=1e-6)


def test_repeated_pairs_last_write_wins():
    mem = FlowMemory(num_pairs=2, num_points=1)
    flow = torch.tensor([1.0, 2.0, 3.0])[:, None, None].expand(3, 1, 3)
    mem.write(torch.tensor([1, 1, 1]), flow, torch.eye(3).expand(3, 3, 3))
    assert torch.equal(mem.flow[1], torch.full((1, 3), 3.0))
    assert mem.filled.tolist() == [False, True]


def test_state_dict_and_file_round_trip(tmp_path, rng):
    class Holder(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.memory = FlowMemory(3, 4)

    a = Holder()
    a.memory.write(torch.tensor([1]), torch.randn(1, 4, 3, generator=rng), torch.eye(3)[None])
    state = a.state_dict()
    assert set(state) == {"memory.flow", "memory.filled"}
    b = Holder()
    b.load_state_dict(state)
    assert torch.equal(b.memory.flow, a.memory.flow)
    assert torch.equal(b.memory.filled, a.memory.filled)

    path = tmp_path / "sub" / "memory.pt"
    a.memory.save(path)
    assert [p.name for p in path.parent.iterdir()] == ["memory.pt"]  # no temp files left
    c = FlowMemory(3, 4)
    c.load(path)
    assert torch.equal(c.flow, a.memory.flow) and torch.equal(c.filled, a.memory.filled)
    with pytest.raises(ValueError, match="expected flow"):
        FlowMemory(3, 5).load(path)


def test_memmap_backing_writes_to_disk(tmp_path, rng):
    path = tmp_path / "flow.bin"
    mem = FlowMemory(2, 3, storage_path=str(path))
    flow = torch.randn(1, 3, 3, generator=rng)
    mem.write(torch.tensor([1]), flow, torch.eye(3)[None])
    on_disk = np.memmap(path, np.float32, mode="r", shape=(2, 3, 3))
    np.testing.assert_array_equal(on_disk[1], flow[0].numpy())
    # Restoring a state dict copies into the memmap in place.
    other = FlowMemory(2, 3)
    other.write(torch.tensor([0]), torch.ones(1, 3, 3), torch.eye(3)[None])
    mem.load_state_dict(other.state_dict())
    np.testing.assert_array_equal(np.memmap(path, np.float32, mode="r", shape=(2, 3, 3))[0], 1.0)


def test_errors():
    mem = FlowMemory(2, 3)
    eye = torch.eye(3)[None]
    with pytest.raises(IndexError, match=r"\[2\] out of range"):
        mem.read(torch.tensor([2]), eye)
    with pytest.raises(IndexError, match="out of range"):
        mem.write(torch.tensor([-1]), torch.zeros(1, 3, 3), eye)
    with pytest.raises(KeyError, match="never"):
        mem.read(torch.tensor([0]), eye)
    with pytest.raises(ValueError, match=r"flow must be \(1, 3, 3\)"):
        mem.write(torch.tensor([0]), torch.zeros(1, 4, 3), eye)
    with pytest.raises(ValueError, match="aug_rot must be"):
        mem.write(torch.tensor([0]), torch.zeros(1, 3, 3), torch.eye(3))
    bad = torch.zeros(1, 3, 3)
    bad[0, 1, 2] = float("nan")
    with pytest.raises(ValueError, match=r"NaN/inf flow for pair\(s\) \[1\]"):
        mem.write(torch.tensor([1]), bad, eye)
    with pytest.raises(ValueError, match="integer"):
        mem.read(torch.tensor([0.0]), eye)
    with pytest.raises(ValueError, match=">= 1"):
        FlowMemory(0, 3)
    assert not mem.filled.any()  # failed writes change nothing


def _ddp_worker(rank: int, world: int, init_file: str, out_dir: str) -> None:
    dist.init_process_group("gloo", init_method=f"file://{init_file}", rank=rank, world_size=world)
    torch.set_num_threads(1)
    mem = FlowMemory(num_pairs=4, num_points=2)
    # Each rank writes a different pair; both must end up in every rank's memory.
    flow = torch.full((1, 2, 3), float(rank + 1))
    mem.write(torch.tensor([rank]), flow, torch.eye(3)[None])
    mem.save(os.path.join(out_dir, f"rank{rank}.pt"))
    dist.destroy_process_group()


def test_write_all_gathers_across_ranks(tmp_path):
    mp.spawn(_ddp_worker, args=(2, str(tmp_path / "init"), str(tmp_path)), nprocs=2, join=True)
    for rank in range(2):
        mem = FlowMemory(4, 2)
        mem.load(tmp_path / f"rank{rank}.pt")
        assert mem.filled.tolist() == [True, True, False, False]
        assert torch.equal(mem.flow[0], torch.full((2, 3), 1.0))
        assert torch.equal(mem.flow[1], torch.full((2, 3), 2.0))
