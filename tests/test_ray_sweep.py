"""A two-job sweep on a local Ray instance aggregates exactly like the same sweep on joblib.

Needs the ``ray`` extra (``pip install "motionlatent[ray]"``: hydra-ray-launcher and ray);
skipped with the reason otherwise. The Ray instance is local (``ray.init()`` on this machine,
no dashboard), so no network beyond the loopback is used.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ray", reason='needs the ray extra: pip install "motionlatent[ray]"')
pytest.importorskip(
    "hydra_plugins.hydra_ray_launcher",
    reason='needs hydra-ray-launcher: pip install "motionlatent[ray]"',
)

REPO = Path(__file__).resolve().parents[1]
TINY = ["experiment=puma_parallel", "seed=0,1", "dataset.num_steps=30", "dataset.num_reaches=5",
        "dataset.spacing=0.075", "trainer.max_steps=5", "plots=false"]


def _sweep(launcher: list[str], sweep: Path, cwd: Path) -> dict:
    env = {**os.environ, "MPLBACKEND": "Agg", "RAY_USAGE_STATS_ENABLED": "0"}
    proc = subprocess.run(
        [sys.executable, "-m", "motionlatent", "-m", *TINY, *launcher,
         f"hydra.sweep.dir={sweep}"],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert len(sorted(sweep.rglob("metrics.json"))) == 2
    agg = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "aggregate_sweep.py"), str(sweep)],
        capture_output=True, text=True, timeout=120,
    )
    assert agg.returncode == 0, agg.stderr
    summary = json.loads(agg.stdout)
    assert summary["failed"] == []
    return summary["groups"]


@pytest.mark.slow
def test_ray_sweep_aggregates_like_joblib(tmp_path):
    joblib = _sweep([], tmp_path / "joblib", tmp_path)
    ray = _sweep(["hydra/launcher=ray", "hydra.launcher.ray.init.num_cpus=2"],
                 tmp_path / "ray", tmp_path)
    assert ray.keys() == joblib.keys()
    (group,) = ray.values()
    assert group["num_seeds"] == 2
    for key, row in joblib.items():
        assert ray[key].keys() == row.keys()
        for cell, value in row.items():
            if cell == "num_seeds":
                assert ray[key][cell] == value
            else:  # same seeds, one thread per job: the same numbers, whichever launcher
                assert ray[key][cell]["mean"] == pytest.approx(value["mean"], rel=1e-9, abs=0)
                assert ray[key][cell]["std"] == pytest.approx(value["std"], rel=1e-6, abs=1e-15)
