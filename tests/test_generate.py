"""A new movement from an exported latent space, without the training setup, for every
preset's export: the README recipe, ``motionlatent.generation`` and ``motionlatent generate``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import motionlatent as ml
from motionlatent.cli.app import run

#: Small versions of every preset (the recipe needs an export, not a good fit).
PRESETS = {
    "puma_parallel": ["dataset.num_steps=30", "dataset.num_reaches=5",
                      "dataset.spacing=0.075"],
    "puma_star": ["dataset.num_steps=30", "dataset.num_reaches=7", "pipeline.held_out=3"],
    "puma_figure8": ["dataset.num_steps=60"],
    "grid_planar": ["dataset.rows=4"],
    "grid_planar_weighted": ["dataset.rows=4"],
    "grid_puma": ["dataset.rows=4"],
    "punch": [],
}
#: Presets that export no latent space: the benchmark fits one per case and the punch
#: leave-one-out one per fold and method (their own tests, tests/test_generalisation.py and
#: tests/test_punch_loo.py, cover them).
NO_EXPORT = {"generalisation", "punch_loo"}


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """``{preset: (latent_space.pt, run result)}`` of a short run of every preset."""
    from hydra import compose, initialize_config_dir

    from motionlatent._paths import conf_dir

    out = {}
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        for preset, overrides in PRESETS.items():
            cfg = compose("config", overrides=[f"experiment={preset}", *overrides,
                                               "trainer.max_steps=2", "plots=false"])
            folder = tmp_path_factory.mktemp(preset)
            _, result = run(cfg, folder, preset)
            out[preset] = (folder / "latent_space.pt", result)
    return out


def test_presets_cover_every_experiment():
    from motionlatent._paths import conf_dir

    presets = {p.stem for p in (conf_dir() / "experiment").glob("*.yaml")}
    assert NO_EXPORT <= presets
    assert set(PRESETS) == presets - NO_EXPORT


def _readme_recipe() -> str:
    """The README's first code block after "A new movement from an exported latent space"."""
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    after = text.split("**A new movement from an exported latent space", 1)[1]
    return after.split("```python\n", 1)[1].split("```", 1)[0]


@pytest.mark.slow
@pytest.mark.parametrize("preset", list(PRESETS))
def test_readme_recipe_works_for_every_preset(exports, preset):
    path, result = exports[preset]
    recipe = _readme_recipe()
    assert '"reaches.pt"' in recipe
    scope = {"ml": ml}
    exec(recipe.replace('"reaches.pt"', repr(str(path))), scope)  # the README, verbatim
    space, task, Z, x_new = (scope[k] for k in ("space", "task", "Z", "x_new"))
    assert x_new.shape == (len(Z), 3) and torch.isfinite(x_new).all()
    # The training latents decode to the run's own task-space reconstruction of that
    # movement (a grid's first row).
    if preset.startswith("grid"):
        x_run = result.x_reconstructed[:len(Z)]
    else:
        x_run = (result.pipeline if preset == "punch" else result).x_reconstructed[0]
    torch.testing.assert_close(task.fk(ml.decode(space, Z)), x_run, atol=1e-9, rtol=0)
    assert ml.load_robot(space).name == space.metadata["robot"]


@pytest.mark.slow
def test_an_export_without_its_policy_falls_back_to_the_library_default(exports):
    from motionlatent.dmp import DiscreteDMP, PeriodicDMP
    from motionlatent.pipeline import PERIODIC_NUM_BASIS

    space = ml.load_latent_space(exports["puma_figure8"][0])
    space.metadata = {**space.metadata, "config": {}}  # no policy recorded
    demo = ml.movement_latents(space)[0]
    dt = float(space.metadata["dt"])
    new = ml.generate(space, amplitude=1.3, periodic=True)
    smooth = PeriodicDMP(num_basis=PERIODIC_NUM_BASIS).fit(demo[None], dt=dt)
    expected = smooth.modulate(A=1.3, tau=1.0).rollout(num_steps=len(demo))[0][0]
    torch.testing.assert_close(new.Z, expected, rtol=0, atol=1e-12)
    new = ml.generate(space, goal_offset=[0.1, 0.0], periodic=False)
    similarity = DiscreteDMP(scale_forcing="similarity").fit(demo[None], dt=dt)
    goal = (demo[-1] + torch.tensor([0.1, 0.0], dtype=demo.dtype))[None]
    expected = similarity.modulate(g=goal, tau=1.0).rollout(num_steps=len(demo))[0][0]
    torch.testing.assert_close(new.Z, expected, rtol=0, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("preset", list(PRESETS))
def test_generate_writes_every_space(exports, preset, tmp_path):
    path, _ = exports[preset]
    space = ml.load_latent_space(path)
    periodic = preset == "puma_figure8"
    options = {"amplitude": 1.3} if periodic else {"goal_offset": [0.2, -0.1]}
    new = ml.generate(space, **options)
    Z = ml.movement_latents(space)[0]
    assert new.Z.shape == Z.shape and new.x.shape == (len(Z), 3)
    if not periodic:  # the discrete policy ends at its goal
        torch.testing.assert_close(new.Z[-1], Z[-1] + torch.tensor([0.2, -0.1],
                                                                  dtype=Z.dtype), atol=1e-2,
                                   rtol=0)
    torch.testing.assert_close(new.x, new.task_space.fk(ml.decode(space, new.Z)))
    files = {p.name: p for p in new.write(tmp_path)}
    task = np.loadtxt(files["generated_task.csv"], delimiter=",", skiprows=1)
    np.testing.assert_allclose(task[:, 1:], new.x.numpy(), rtol=0, atol=1e-15)
    np.testing.assert_allclose(task[:, 0], np.arange(len(Z)) * new.dt, atol=1e-12)
    header = files["generated_joint.csv"].read_text().splitlines()[0].split(",")
    assert header == ["t_s", *new.task_space.robot.joint_names]
    if preset == "punch":  # a skeleton: the BVH plays the generated hand path
        bvh = ml.read_bvh(files["generated.bvh"])
        skeleton = new.task_space.skeleton
        hand = skeleton.robot.fk(skeleton.robot_q(skeleton.bvh_to_q(bvh)))
        torch.testing.assert_close(hand, new.x, atol=1e-6, rtol=0)
    else:
        assert "generated.bvh" not in files


@pytest.mark.slow
def test_generate_command_line(exports, tmp_path):
    path, _ = exports["punch"]
    proc = subprocess.run([sys.executable, "-m", "motionlatent", "generate", str(path),
                           "--goal-offset", "0.1", "0.1", "--tau", "1.5", "--out",
                           str(tmp_path / "gen")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    written = json.loads(proc.stdout)
    assert {p.rsplit("/", 1)[-1] for p in written["files"]} == {
        "generated_latent.csv", "generated_joint.csv", "generated_task.csv", "generated.bvh"}
    length = len(ml.movement_latents(ml.load_latent_space(path))[0])
    assert written["samples"] == round(1.5 * length)
    bad = subprocess.run([sys.executable, "-m", "motionlatent", "generate", str(path),
                          "--amplitude", "2"], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "discrete policy takes start / goal" in bad.stderr
    typo = subprocess.run([sys.executable, "-m", "motionlatent", "generate", str(path),
                           "--device", "cdua"], capture_output=True, text=True, timeout=300)
    assert typo.returncode == 2 and "cdua" in typo.stderr, typo.stderr[-2000:]
