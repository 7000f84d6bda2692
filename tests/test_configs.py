"""Every option of every config group and every experiment preset composes and instantiates."""

from __future__ import annotations

import importlib

import pytest
from hydra.errors import ConfigCompositionException
from hydra.utils import instantiate
from omegaconf import OmegaConf

from motionlatent._paths import conf_dir

GROUPS = ["robot", "dataset", "init", "model", "policy", "trainer", "runner", "logger",
          "callbacks"]


def _options(group: str) -> list[str]:
    return sorted(p.stem for p in (conf_dir() / group).glob("*.yaml"))


@pytest.mark.parametrize(
    "group, option", [(g, o) for g in GROUPS for o in _options(g)], ids=lambda v: str(v)
)
def test_every_group_option_instantiates(compose_app, group, option):
    cfg = compose_app([f"{group}={option}"])
    obj = instantiate(cfg[group])
    assert obj is not None


@pytest.mark.parametrize("experiment", _options("experiment"))
def test_every_experiment_preset_composes_and_instantiates(compose_app, experiment):
    if experiment == "punch":
        pytest.importorskip("motionlatent.data.punches")
    cfg = compose_app([f"experiment={experiment}"])
    for group in GROUPS:
        if group == "callbacks":  # none by default
            assert cfg.callbacks is None
            continue
        assert instantiate(cfg[group]) is not None


def test_every_target_is_public():
    """Each ``_target_`` names something listed in its module's ``__all__``."""
    targets = set()
    for path in conf_dir().rglob("*.yaml"):
        if "hydra" in path.relative_to(conf_dir()).parts:
            continue

        def collect(node):
            if isinstance(node, dict):
                if "_target_" in node:
                    targets.add(node["_target_"])
                for value in node.values():
                    collect(value)
            elif isinstance(node, list):
                for value in node:
                    collect(value)

        collect(OmegaConf.to_container(OmegaConf.load(path), resolve=False))
    assert targets
    for target in targets:
        module_name, _, name = target.rpartition(".")
        owner = name
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError:  # Class.method targets: the class is the public name
            module_name, _, owner = module_name.rpartition(".")
            module = importlib.import_module(module_name)
        assert owner in getattr(module, "__all__", []), f"{target} is not in {module_name}.__all__"


@pytest.mark.parametrize(
    "overrides, match",
    [
        (["robot=not_a_robot"], "robot"),
        (["pipeline.held_out=abc"], "held_out"),
        (["no_such_key=1"], "no_such_key"),
    ],
)
def test_config_mistakes_fail_fast_naming_them(compose_app, overrides, match):
    with pytest.raises(ConfigCompositionException, match=match):
        compose_app(overrides)


def test_default_pipeline_is_the_benchmarks_winner_and_paper_is_the_papers_method(compose_app):
    cfg = compose_app([])
    assert (cfg.pipeline.interpolation, cfg.pipeline.register_time) == ("conditioned", "auto")
    assert cfg.pipeline.modulation == "representative"  # conditioned lost parallel_curved
    assert cfg.policy.scale_forcing == "similarity"
    runner = instantiate(cfg.runner)
    assert (runner.keywords["interpolation"], runner.keywords["register_time"]) == (
        "conditioned", "auto")
    assert runner.keywords["modulation"] == "representative"
    conditioned = instantiate(compose_app(["pipeline.modulation=conditioned"]).runner)
    assert conditioned.keywords["modulation"] == "conditioned"
    # pipeline=paper: the representative's scaled CP, no registration (the old default).
    paper = compose_app(["pipeline=paper"])
    assert (paper.pipeline.interpolation, paper.pipeline.register_time) == (
        "representative", False)
    assert paper.pipeline.modulation == "representative"
    assert paper.pipeline.interpolate_in_task_space is True
    assert paper.policy.scale_forcing is True
    assert (paper.pipeline.representative, paper.pipeline.held_out) == (0, 2)
    runner = instantiate(paper.runner)
    assert (runner.keywords["interpolation"], runner.keywords["register_time"]) == (
        "representative", False)
    assert runner.keywords["modulation"] == "representative"
    # The Table 2 presets run the paper's method; a preset's own policy wins.
    for preset, target, roles in (("puma_parallel", "DiscreteDMP", (0, 2)),
                                  ("puma_star", "DiscreteDMP", (0, 5)),
                                  ("puma_figure8", "PeriodicDMP", (2, 1))):
        table = compose_app([f"experiment={preset}"])
        assert table.pipeline.interpolation == "representative", preset
        assert table.pipeline.modulation == "representative", preset
        assert table.pipeline.register_time is False, preset
        assert table.policy._target_.endswith(target), preset
        assert table.policy.get("scale_forcing", True) is True, preset
        assert (table.pipeline.representative, table.pipeline.held_out) == roles, preset


def test_coarse_to_fine_trainer_is_the_default_trainer_with_a_coarse_stride(compose_app):
    default = dict(compose_app([]).trainer)
    coarse = dict(compose_app(["trainer=coarse_to_fine"]).trainer)
    assert list(coarse.pop("coarse_stride")) == [50, 10]
    assert coarse == default
    # An override of a shared key reaches the preset (it inherits, not copies, the default).
    assert compose_app(["trainer=coarse_to_fine", "trainer.max_steps=7"]).trainer.max_steps == 7


def test_pipeline_period_key_reaches_run_pipeline(compose_app, monkeypatch):
    import types

    import motionlatent.experiments.runners as runners

    # Default null: run_pipeline estimates the period, as it does without the argument.
    assert compose_app([]).pipeline.period is None
    assert instantiate(compose_app([]).runner).keywords["period"] is None
    cfg = compose_app(["experiment=puma_figure8", "pipeline.period=2.0"])
    runner = instantiate(cfg.runner)
    assert runner.keywords["period"] == 2.0
    seen = {}
    monkeypatch.setattr(runners, "run_pipeline", lambda *args, **kwargs: seen.update(kwargs))
    setup = types.SimpleNamespace(dataset=instantiate(cfg.dataset), robot=None, fitter=None,
                                  policy=None, ik_options={})
    runner(setup, ".", plots=False)
    assert seen["period"] == 2.0
    with pytest.raises(ConfigCompositionException, match="period"):
        compose_app(["pipeline.period=abc"])


def test_coarse_to_fine_trainer_fits_its_levels_coarsest_first(compose_app, caplog):
    """The preset's list reaches fit_gplvm as Hydra builds it: on 4 sequences of 100 frames
    the fits are of every 50th point (8), every 10th (40), then all 400."""
    import torch

    from motionlatent.gplvm import SparseGPLVM
    from motionlatent.training import fit_gplvm, fit_options

    options = fit_options(instantiate(compose_app(["trainer=coarse_to_fine"]).trainer))
    t = torch.linspace(0, 3, 100, dtype=torch.float64)
    Y = torch.cat([torch.stack([(t + s).sin(), (t * s).cos(), t], 1) for s in range(4)])
    model = SparseGPLVM(Y, 2, num_inducing=6, sequence_lengths=[100] * 4)
    options.update(max_steps=2, enable_progress_bar=False, num_threads=1)
    with caplog.at_level("INFO", logger="motionlatent.training.fit"), \
            pytest.warns(UserWarning, match="max_steps"):
        fit_gplvm(model, **options)
    sizes = [r.getMessage().split(",")[0] for r in caplog.records
             if r.getMessage().startswith("GPLVM (N=")]
    assert sizes == ["GPLVM (N=8", "GPLVM (N=40", "GPLVM (N=400"]
