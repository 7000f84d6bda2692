"""The Hydra app in-process and as a subprocess (single run, multirun sweep, config errors);
generating a new movement from an exported latent space without retraining."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from motionlatent import load_latent_space
from motionlatent.cli.app import run
from motionlatent.dmp import DiscreteDMP
from motionlatent.kinematics import Robot
from motionlatent.pipeline import decode

TINY = ["dataset.num_steps=30", "dataset.num_reaches=5", "dataset.spacing=0.075",
        "trainer.max_steps=30", "plots=true"]
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def parallel_run(tmp_path_factory):
    from hydra import compose, initialize_config_dir

    import motionlatent.cli  # noqa: F401  (registers the app schema)
    from motionlatent._paths import conf_dir

    out = tmp_path_factory.mktemp("run")
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("config", overrides=["experiment=puma_parallel", *TINY])
    torch.set_num_threads(1)
    metrics, result = run(cfg, out, "puma_parallel")
    return out, metrics, result


def test_run_writes_every_output(parallel_run):
    out, metrics, _ = parallel_run
    written = json.loads((out / "metrics.json").read_text())
    assert written == json.loads(json.dumps(metrics))
    for column in ("reconstruction", "fitted", "modulated", "interpolated"):
        for space in ("latent", "joint", "task"):
            assert set(written[column][space]) == {"mean", "std"}
    assert "units" in written and "nmse_normaliser" in written
    table = (out / "table.md").read_text()
    assert "paper 4.12" in table  # side by side with Table 2
    assert (out / "trajectories.png").stat().st_size > 10_000
    assert (out / "config.yaml").read_text().count("puma560") >= 1


def test_exported_latent_space_generates_without_retraining(parallel_run):
    out, _, result = parallel_run
    space = load_latent_space(out / "latent_space.pt")
    torch.testing.assert_close(space.Z, result.model.Z.detach(), rtol=0, atol=0)
    robot = Robot.load(space.metadata["robot"])
    # A new reach: the first training movement's latent shape, modulated to a new goal.
    Z_demo = space.Z[:30]
    policy = DiscreteDMP().fit(Z_demo[None], dt=1.0 / 29)
    goal = (space.Z[30 * 1 - 1] + space.Z[30 * 2 - 1]) / 2
    Z_new = policy.modulate(g=goal[None]).rollout()[0][0]
    q_new = decode(space, Z_new)
    x_new = robot.fk(q_new)
    assert x_new.shape == (30, 3) and torch.isfinite(x_new).all()
    # Decoding the training latents through the loaded model reproduces the run's decoding
    # (to rounding: the run decoded on one thread, this test may use two, and the posterior
    # mean's K^-1 amplifies a changed summation order to ~2e-12 rad).
    torch.testing.assert_close(decode(space, space.Z[:30]), result.q_reconstructed[0],
                               rtol=0, atol=1e-10)


def _app(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", "motionlatent", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_two_job_multirun_and_aggregation(tmp_path):
    sweep = tmp_path / "sweep"
    proc = _app(["-m", "experiment=puma_parallel", "seed=0,1", *TINY, "plots=false",
                 f"hydra.sweep.dir={sweep}"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    runs = sorted(sweep.rglob("metrics.json"))
    assert len(runs) == 2
    first, second = (json.loads(p.read_text()) for p in runs)
    assert first["modulated"]["task"]["mean"] != second["modulated"]["task"]["mean"]  # seeds
    assert sorted(p.name for p in sweep.iterdir() if p.is_dir()) == ["0", "1"]  # numbered
    agg = subprocess.run([sys.executable, str(REPO / "scripts" / "aggregate_sweep.py"),
                          str(sweep), "--out", str(tmp_path / "table.md")],
                         capture_output=True, text=True, timeout=120)
    assert agg.returncode == 0, agg.stderr
    summary = json.loads(agg.stdout)
    assert summary["failed"] == []
    (group,) = summary["groups"].values()  # both seeds in one group
    assert group["num_seeds"] == 2
    expected = (first["modulated"]["task"]["mean"] + second["modulated"]["task"]["mean"]) / 2
    assert group["modulated/task"]["mean"] == pytest.approx(expected)
    assert "modulated/task" in (tmp_path / "table.md").read_text()


@pytest.mark.parametrize(
    "args, message",
    [
        (["robot=not_a_robot"], "not_a_robot"),
        (["pipeline.held_out=abc"], "held_out"),
        (["dataset.spacing=-1"], "spacing"),
    ],
)
def test_config_mistakes_fail_fast_with_a_message(tmp_path, args, message):
    proc = _app([*args, "trainer.max_steps=1", f"hydra.run.dir={tmp_path}"], tmp_path)
    assert proc.returncode != 0
    assert message in proc.stderr


@pytest.mark.slow
def test_a_failed_sweep_job_is_listed_with_its_error(tmp_path):
    sweep = tmp_path / "sweep"
    # Job 1 cannot work (a latent space of more dimensions than points): it fails before IK.
    proc = _app(["-m", "experiment=puma_parallel", "model.latent_dim=2,500", *TINY,
                 "plots=false", f"hydra.sweep.dir={sweep}"], tmp_path)
    assert proc.returncode != 0
    error = json.loads((sweep / "1" / "error.json").read_text())
    assert error["type"] == "ValueError" and "latent_dim" in error["message"]
    agg = subprocess.run([sys.executable, "-m", "motionlatent", "aggregate-sweep", str(sweep),
                          "--out", str(tmp_path / "table.md")],
                         capture_output=True, text=True, timeout=120)
    assert agg.returncode == 1  # a failed run
    summary = json.loads(agg.stdout)
    (failed,) = summary["failed"]
    assert failed["run"] == "1" and "model.latent_dim=500" in failed["overrides"]
    assert "latent_dim must be in [1, 120)" in failed["error"]
    assert "model.latent_dim=500" in (tmp_path / "table.md").read_text()
    (group,) = summary["groups"].values()
    assert group["num_seeds"] == 1


def test_default_run_lands_in_a_named_folder_and_saves_its_loss_curve(tmp_path):
    proc = _app([*TINY, "plots=true"], tmp_path)  # no experiment=: the default job
    assert proc.returncode == 0, proc.stderr[-3000:]
    (run,) = (tmp_path / "outputs" / "default").iterdir()
    rows = (run / "loss.csv").read_text().splitlines()
    assert rows[0].startswith("fit,step,train/nll") and len(rows) > 2
    assert (run / "loss.png").read_bytes()[:4] == b"\x89PNG"
    assert not (tmp_path / "outputs" / "None").exists()


def test_entry_point_imports_no_heavy_module_and_leaves_matplotlib_alone():
    """``motionlatent --help`` needs Hydra only; building figures keeps the user's backend."""
    code = ("import sys, motionlatent, motionlatent.cli.app; "
            "heavy = [m for m in ('torch', 'matplotlib', 'scipy') if m in sys.modules]; "
            "import motionlatent.plotting, motionlatent.experiments.punch_plots, matplotlib; "
            "print(heavy, matplotlib.get_backend())")
    env = {**os.environ, "MPLBACKEND": "svg"}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["[]", "svg"]
    help_text = subprocess.run([sys.executable, "-m", "motionlatent", "--help"],
                               capture_output=True, text=True, timeout=300)
    assert help_text.returncode == 0 and "experiment: " in help_text.stdout


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message without a GPU")
def test_cuda_device_without_a_gpu_fails_before_any_work(tmp_path):
    from hydra import compose, initialize_config_dir

    from motionlatent._paths import conf_dir

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("config", overrides=["device=cuda", *TINY])
    with pytest.raises(ValueError, match="device=cuda but torch sees no CUDA GPU"):
        run(cfg, tmp_path)
    assert not (tmp_path / "metrics.json").exists()


@pytest.mark.parametrize("suffix, magic", [(".png", b"\x89PNG"), (".pdf", b"%PDF"),
                                           (".svg", b"<?xml")])
def test_figures_take_the_format_of_their_suffix(tmp_path, suffix, magic):
    from motionlatent.plotting import plot_loss_curves

    rows = [{"fit": f, "step": s, "train/nll": 10.0 / s + f} for f in (1, 2) for s in (1, 2, 3)]
    path = plot_loss_curves(rows, tmp_path / f"loss{suffix}")
    assert path.read_bytes().startswith(magic)


def test_a_run_writes_its_figures_in_the_asked_format(tmp_path):
    from hydra import compose, initialize_config_dir

    from motionlatent._paths import conf_dir

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("config", overrides=["experiment=puma_parallel", *TINY,
                                           "trainer.max_steps=3", "plot_format=svg"])
    torch.set_num_threads(1)
    with pytest.warns(UserWarning, match="max_steps"):
        run(cfg, tmp_path, "puma_parallel")
    for name in ("trajectories", "loss"):
        assert (tmp_path / f"{name}.svg").read_bytes().startswith(b"<?xml"), name
    assert not list(tmp_path.glob("*.png"))


def test_an_unknown_plot_format_fails_before_any_work(tmp_path):
    from hydra import compose, initialize_config_dir

    from motionlatent._paths import conf_dir

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("config", overrides=[*TINY, "plot_format=bmp"])
    with pytest.raises(ValueError, match="plot_format='bmp': pick one of png, pdf, svg"):
        run(cfg, tmp_path)
    assert not (tmp_path / "metrics.json").exists()
