"""Write a trainer checkpoint with the layout-1 replay (obs and next_obs) of the base commit.

Run with that commit's code: ``git archive f24390f src | tar -x -C /tmp/old`` and
``PYTHONPATH=/tmp/old/src python make_fixture.py /tmp/fx``; then at2/checkpoints/last.pt,
at2/config.yaml and full/metrics.csv (as uninterrupted_metrics.csv) are the fixture.
"""

import shutil
import sys
from pathlib import Path

from cptmarl.training import runner
from cptmarl.training.config import load_config

assert "next_obs" in runner.ReplayBuffer._FIELDS  # the old code
out = Path(sys.argv[1])
cfg = dict(
    env="spread",
    env_kwargs={"max_steps": 4},
    variant="cpt",
    agents="tk92",
    iterations=4,
    num_envs=3,
    steps_per_iteration=6,
    updates_per_iteration=3,
    batch_size=8,
    buffer_size=30,
    hidden=[8],
    checkpoint_every=2,
    seeds=[0, 1],
    compile=False,
)
config = load_config(cfg)
keep = out / "at2"


def copy(trainer):
    if trainer.iteration == 2:
        shutil.copytree(out / "full", keep)


runner.train(config, out / "full", progress=False, on_iteration=copy)
