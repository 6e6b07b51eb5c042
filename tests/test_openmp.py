"""The entry points set libgomp's spin count before torch loads, unless the caller set one."""

import os
import subprocess
import sys


def spin_count_seen(env: dict[str, str]) -> str:
    script = "import multibody.openmp, os, torch; print(os.environ['GOMP_SPINCOUNT'])"
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=env, check=True)
    return done.stdout.strip()


def test_spin_count_is_set_unless_given():
    env = {k: v for k, v in os.environ.items() if k != "GOMP_SPINCOUNT"}
    assert spin_count_seen(env) == "10000"
    assert spin_count_seen({**env, "GOMP_SPINCOUNT": "500"}) == "500"


def test_train_and_eval_set_it_before_torch_is_imported():
    script = ("import sys\nimport hydra, omegaconf\nassert 'torch' not in sys.modules\n"
              "import multibody.openmp\nassert 'torch' not in sys.modules\n")
    lines = {entry: open(entry).read().splitlines() for entry in ("train.py", "eval.py")}
    subprocess.run([sys.executable, "-c", script], check=True)
    for entry, text in lines.items():
        order = [line.split()[1] for line in text if line.startswith(("import ", "from "))]
        # nothing before multibody.openmp may load torch (hydra and omegaconf do not)
        assert order.index("multibody.openmp") < order.index("multibody.training.pipeline")
        assert set(order[: order.index("multibody.openmp")]) <= {"hydra", "omegaconf"}, entry

