"""The experiment runners the config names (``conf/runner/``): one per kind of data set.

A preset picks its runner by ``_target_`` (``runner: grid`` for the latent grids of Fig. 2,
``trajectories`` for Table 2's reaches and figure-8s, ``punch`` for the motion capture,
``generalisation`` for issue 12's benchmark of held-out synthetic movements, ``punch_loo``
for its punch leave-one-out).
Each runner is called as ``runner(setup, output_dir, plots=..., title=..., plot_format=...)``
with the parts the other config groups built (:class:`ExperimentSetup`), runs its experiment,
writes its figures (as ``plot_format`` files: png, pdf or svg) and, for punches, BVH files into
``output_dir``, and returns the result (whose
``metrics()`` the app writes) and the robot whose task space the result lives in. The app
(``motionlatent.cli``) writes ``metrics.json``, ``table.md``, ``config.yaml`` and the
exported latent space for every runner whose result has one latent space (``model``); the
benchmark fits one per case and writes its own report instead. Runners leave the thread count alone
(``num_threads=None``): the app's ``threads`` key has set it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from motionlatent.data.punches import PunchSet
from motionlatent.data.synthetic import GridDataset, TrajectoryDataset
from motionlatent.dmp import DiscreteDMP, PeriodicDMP
from motionlatent.experiments.generalisation import GeneralisationReport, run_generalisation
from motionlatent.experiments.punch import PunchResult, run_punch
from motionlatent.experiments.punch_loo import PunchLOOResult, run_punch_loo
from motionlatent.experiments.punch_plots import plot_punches
from motionlatent.kinematics import Robot
from motionlatent.pipeline import GridResult, PipelineResult, run_grid, run_pipeline
from motionlatent.plotting import plot_grids, plot_trajectories
from motionlatent.training.fit import LatentSpaceFitter

__all__ = ["ExperimentSetup", "generalisation_runner", "grid_runner", "punch_loo_runner",
           "punch_runner", "trajectory_runner"]


@dataclass
class ExperimentSetup:
    """The parts of one run, as the config groups build them.

    Attributes:
        robot: the ``robot`` choice (not used by the punch runner: a capture brings its own).
        dataset: the ``dataset`` choice; each runner checks that it is its kind.
        fitter: the latent-space fit (``model``, ``init``, ``trainer`` and the seed).
        policy: the unfitted ``policy`` choice.
        ik_options: keyword arguments of ``Robot.ik`` (``ik`` key, ``fixed_orientation``).
        seed: the run's seed.
    """

    robot: Robot
    dataset: Any
    fitter: LatentSpaceFitter
    policy: DiscreteDMP | PeriodicDMP
    ik_options: dict[str, Any] = field(default_factory=dict)
    seed: int = 0


def _check_dataset(setup: ExperimentSetup, kind: type, runner: str) -> None:
    if not isinstance(setup.dataset, kind):
        raise TypeError(
            f"the {runner} runner needs a {kind.__name__}, but the dataset config builds a "
            f"{type(setup.dataset).__name__} (pick the runner that fits dataset._target_)"
        )


def grid_runner(setup: ExperimentSetup, output_dir: str | Path, *, plots: bool = True,
                title: str | None = None, plot_format: str = "png"
                ) -> tuple[GridResult, Robot]:
    """The latent space of a task-space grid (``run_grid``); plots ``latent_grid.<format>``."""
    _check_dataset(setup, GridDataset, "grid")
    result = run_grid(setup.robot, setup.dataset, fit_model=setup.fitter,
                      ik_options=setup.ik_options, num_threads=None)
    if plots:
        plot_grids([result], [title or "latent space"], Path(output_dir) / f"latent_grid.{plot_format}")
    return result, setup.robot


def trajectory_runner(setup: ExperimentSetup, output_dir: str | Path, *, representative: int,
                      held_out: int, interpolation: str = "conditioned",
                      modulation: str = "representative",
                      register_time: bool | str = "auto", interpolate_in_task_space: bool = True,
                      period: float | None = None, plots: bool = True, title: str | None = None,
                      plot_format: str = "png"
                      ) -> tuple[PipelineResult, Robot]:
    """The seven steps on task-space movements (``run_pipeline``, its arguments); plots
    ``trajectories.<format>``."""
    _check_dataset(setup, TrajectoryDataset, "trajectories")
    result = run_pipeline(
        setup.robot, setup.dataset, fit_model=setup.fitter, policy=setup.policy,
        representative=representative, held_out=held_out, interpolation=interpolation,
        modulation=modulation,
        register_time=register_time, interpolate_in_task_space=interpolate_in_task_space,
        period=period, ik_options=setup.ik_options,
        num_threads=None,
    )
    if plots:
        plot_trajectories(result, Path(output_dir) / f"trajectories.{plot_format}")
    return result, setup.robot


def punch_runner(setup: ExperimentSetup, output_dir: str | Path, *, plots: bool = True,
                 title: str | None = None, plot_format: str = "png", **options: Any
                 ) -> tuple[PunchResult, Robot]:
    """The punch experiment (``run_punch`` with ``options``: roles, variants, ...) on the
    capture's skeleton; writes the generated and captured punches as BVH and its figures."""
    _check_dataset(setup, PunchSet, "punch")
    result = run_punch(setup.dataset, policy=setup.policy, model=setup.fitter.model,
                       init=setup.fitter.init, trainer=setup.fitter.trainer, seed=setup.seed,
                       num_threads=None, **options)
    result.export_bvh(output_dir)
    if plots:
        plot_punches(result, output_dir, plot_format=plot_format)
    return result, setup.dataset.robot


def generalisation_runner(setup: ExperimentSetup, output_dir: str | Path, *,
                          families: str | Sequence[str], variations: str | Sequence[str],
                          seeds: int | Sequence[int], methods: str | Sequence[str],
                          max_steps: int, plots: bool = True, title: str | None = None,
                          plot_format: str = "png") -> tuple[GeneralisationReport, Robot]:
    """The generalisation benchmark (``run_generalisation``) on the ``robot`` choice with
    its IK options; writes ``generalisation.json``, ``generalisation.md`` and (``plots``)
    one figure per family into ``output_dir``.

    ``families``, ``variations`` and ``methods`` take one name or a list (so that a sweep
    ``runner.families=star,figure8`` runs one family per job); ``seeds`` is a count
    (seeds ``0 .. N-1``) or a list. The ``dataset``, ``model``, ``init`` and ``trainer``
    choices are not used: every case generates its own data and fits its own latent spaces
    (L-BFGS, ``max_steps``).
    """
    def names(value: str | Sequence[str]) -> list[str]:
        return [value] if isinstance(value, str) else list(value)

    report = run_generalisation(
        names(families), names(variations),
        range(seeds) if isinstance(seeds, int) else list(seeds), names(methods),
        robot=setup.robot, ik_options=setup.ik_options, max_steps=max_steps, threads=None)
    report.save(output_dir, plot_format, plots=plots)
    return report, setup.robot


def punch_loo_runner(setup: ExperimentSetup, output_dir: str | Path, *,
                     methods: str | Sequence[str], max_steps: int, name: str | None = None,
                     plots: bool = True, title: str | None = None, plot_format: str = "png"
                     ) -> tuple[PunchLOOResult, Robot]:
    """The punch leave-one-out (``run_punch_loo``) on every punch of the ``dataset`` choice
    (``dataset: punch_all``); writes ``punch_loo.json`` and ``punch_loo.md`` into
    ``output_dir``, as ``motionlatent-punch-loo`` does for one take. ``name`` names the take
    in the report (default: the preset's ``title``); ``model``, ``init``, ``trainer`` and
    ``policy`` are not used (each method fits its own models, ``max_steps`` per GPLVM fit).
    No figures."""
    from motionlatent._io import write_json, write_text

    _check_dataset(setup, PunchSet, "punch_loo")
    result = run_punch_loo(setup.dataset, [methods] if isinstance(methods, str) else
                           list(methods), name=name or title or "take", max_steps=max_steps,
                           seed=setup.seed, num_threads=None)
    write_json(Path(output_dir) / "punch_loo.json", {result.name: result.metrics()})
    write_text(Path(output_dir) / "punch_loo.md", result.markdown() + "\n")
    return result, setup.dataset.robot
