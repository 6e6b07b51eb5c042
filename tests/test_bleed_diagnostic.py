"""scripts/bleed_diagnostic.py: bled points kept in their part's slot, on a tiny run."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from omegaconf import OmegaConf, open_dict

from multibody.data.generate import generate
from tests.helpers import NO_LOGGER, TINY_OVERRIDES, compose_config, load_script

EXACT_BLEED = {"noise": {"bleed_radius": 0.1, "smooth_sigma": 0.0, "smooth_relative": 0.0,
                         "jitter_sigma": 0.0, "outlier_fraction": 0.0}}


@pytest.fixture(scope="module")
def script():
    return load_script("bleed_diagnostic")


def test_a_point_is_kept_when_it_has_the_mode_slot_of_its_parts_clean_points(script):
    slots = np.array([0, 0, 0, 1, 1, 1, 1, 2])
    parts = np.array([1, 1, 1, 1, 2, 2, 2, 3])
    bled = np.array([False, False, True, True, False, False, True, True])
    kept = script.kept_with_part(slots, parts, bled)
    # part 1's clean points say slot 0: its bled point 3 (slot 1) is not kept, point 2 is;
    # part 3 bled entirely, so it has no slot to keep
    np.testing.assert_array_equal(kept, [True, True, True, False, True, True, True, False])


def test_the_script_reads_a_run_and_its_bleed_only_reference(script, tiny_run, tmp_path, capsys):
    # tiny_run's data: tests.helpers.make_data (8 articulated scenes, seed 0) beside its run;
    # a copy of the run gets the .hydra/config.yaml that train.py writes
    data = tiny_run.parent / "articulated"
    run = shutil.copytree(tiny_run, tmp_path / "run")
    cfg = compose_config([*TINY_OVERRIDES, f"dataset.datamodule.root={data}", *NO_LOGGER],
                         tmp_path / "compose", data_dir=data)
    with open_dict(cfg):
        del cfg.hydra
    (run / ".hydra").mkdir()
    OmegaConf.save(cfg, run / ".hydra" / "config.yaml")
    reference = generate("articulated", tmp_path / "ref", scenes=8, seed=0, **EXACT_BLEED)
    script.main([str(run), "--reference", str(reference), "--split", "test"])
    words = capsys.readouterr().out.split()
    bled = float(words[words.index("bled;") - 4])
    assert 0.0 < bled < 0.6
    other = generate("articulated", tmp_path / "other", scenes=8, seed=1, **EXACT_BLEED)
    with pytest.raises(ValueError, match="other points than the run's data"):
        script.main([str(run), "--reference", str(other), "--split", "test"])
