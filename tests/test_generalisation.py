"""The generalisation benchmark's machinery (motionlatent.experiments.generalisation) and its
baselines: structure of a tiny run and facts derivable without the methods."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from motionlatent.data.synthetic import minimum_jerk, parallel_reaches, reach_path
from motionlatent.evaluation import baselines
from motionlatent.experiments.generalisation import (
    EXTRA_FAMILIES,
    FAMILIES,
    METHODS,
    VARIATIONS,
    GeneralisationReport,
    common_phase,
    compare_reports,
    dtw_path,
    evaluate_case,
    load_report,
    main,
    make_case,
    registered_nmse,
    retime,
    run_generalisation,
    similarity_map,
    similarity_transfer,
    task_progress,
)
from motionlatent.kinematics import Robot

# The tiny runs cut their GPLVM fits short on purpose (machinery, not accuracy).
pytestmark = pytest.mark.filterwarnings("ignore:GPLVM fit stopped at max_steps")


@pytest.fixture(scope="module")
def robot():
    return Robot.load("puma560")


@pytest.fixture(scope="module")
def tiny(robot, tmp_path_factory):
    out = tmp_path_factory.mktemp("generalisation")
    report = run_generalisation(["parallel_vertical"], ["clean"], [0], METHODS, robot=robot,
                                max_steps=2, out_dir=out)
    return report, out


def _independent_nmse(pred: np.ndarray, target: np.ndarray, data: np.ndarray) -> float:
    # The documented convention: per-dimension population variance of the whole data set;
    # a dimension constant over it (below 1e-12 of the largest) takes the others' mean.
    variance = data.reshape(-1, data.shape[-1]).var(axis=0)
    constant = variance < 1e-12 * variance.max()
    variance[constant] = variance[~constant].mean()
    return float((((pred - target) ** 2).mean(axis=0) / variance).mean())


def test_tiny_run_structure_and_files(tiny):
    report, out = tiny
    assert [r["method"] for r in report.records] == list(METHODS)
    summary = report.summary()
    cell = summary["parallel_vertical/clean"]
    assert set(cell["methods"]) == set(METHODS)
    for method in METHODS:
        assert set(cell["methods"][method]["interpolated"]) == {"joint", "task", "task_plane"}
        assert cell["methods"][method]["interpolated"]["joint"]["n"] == 1
    assert cell["winner"]["joint"] in METHODS
    text = report.markdown()
    assert "latent averaging (paper)" in text and "task-space endpoints" in text
    assert "| target | value | mark |" in text
    for name in ("generalisation.json", "generalisation.md",
                 "generalisation_parallel_vertical.png"):
        assert (out / name).stat().st_size > 0
    reloaded = load_report(out / "generalisation.json")
    assert reloaded.records == report.records and reloaded.settings["seeds"] == [0]


def test_nearest_baseline_is_the_nmse_between_the_two_movements(tiny, robot):
    # Midway between equally long neighbours, "nearest" is the first neighbour itself: its
    # error is the nMSE between two generated movements, computed here from scratch.
    report, _ = tiny
    case = make_case("parallel_vertical", "clean", 0, robot,
                     {"orientation": robot.default_rotation})
    assert case.weight == pytest.approx(0.5)
    record = next(r for r in report.records if r["method"] == "nearest")
    a, h = case.neighbours[0], case.held_out
    q = torch.stack(case.q).numpy()
    x = torch.stack(case.x).numpy()
    assert record["interpolated"]["joint"] == pytest.approx(
        _independent_nmse(q[a], q[h], q) * 1e3, rel=1e-9)
    # Task: x is constant over the vertical plane (normalised by the others' mean).
    assert record["interpolated"]["task"] == pytest.approx(
        _independent_nmse(x[a], x[h], x) * 1e3, rel=1e-9)


def test_blend_of_identical_demonstrations_reproduces_them():
    t = torch.linspace(0, 1, 37, dtype=torch.float64)
    Y = torch.stack([t**2, torch.sin(3 * t), 1 - t], dim=-1)
    torch.testing.assert_close(baselines.blend([Y, Y], [0.3, 0.7], 37), Y, rtol=0,
                               atol=1e-15)
    # Extrapolating weights reproduce them too; a straight line resamples exactly.
    torch.testing.assert_close(baselines.blend([Y, Y], [-0.5, 1.5], 37), Y, rtol=0,
                               atol=1e-14)
    line = torch.stack([t, 2 * t], dim=-1)
    u = torch.linspace(0, 1, 11, dtype=torch.float64)
    torch.testing.assert_close(baselines.resample(line, 11), torch.stack([u, 2 * u], -1))
    with pytest.raises(ValueError, match="sum to 1"):
        baselines.blend([Y, Y], [0.5, 0.6], 37)


def test_task_dmp_transfers_a_straight_reach_exactly():
    # A straight minimum-jerk reach is an affine image of any other per dimension, so the
    # scaled DMP maps one onto the other; x does not move (the unscaled form keeps it).
    start = torch.tensor([0.6, -0.1, 0.0], dtype=torch.float64)
    goal = torch.tensor([0.6, 0.2, 0.1], dtype=torch.float64)
    demo = reach_path(start, goal, duration=1.0, dt=0.02).double()
    new_start = torch.tensor([0.6, 0.0, -0.05], dtype=torch.float64)
    new_goal = torch.tensor([0.6, 0.1, 0.3], dtype=torch.float64)
    out = baselines.dmp_transfer(demo, 0.02, new_start.double(), new_goal.double(), 51)
    expected = reach_path(new_start, new_goal, duration=1.0, dt=0.02)
    torch.testing.assert_close(out, expected, rtol=0, atol=1e-6)
    # Retimed (tau = 1.2), the discrete integration at another step size costs < 1 mm.
    out = baselines.dmp_transfer(demo, 0.02, new_start.double(), new_goal.double(), 61)
    expected = reach_path(new_start, new_goal, duration=1.2, dt=0.02)
    torch.testing.assert_close(out, expected, rtol=0, atol=1e-3)
    assert float((out[:, 0] - 0.6).abs().max()) < 1e-9  # the weight fit's round-off


def test_similarity_map_turns_and_scales_in_the_plane_of_the_two_vectors():
    u = torch.tensor([1.0, 2.0, -0.5], dtype=torch.float64)
    v = torch.tensor([-0.3, 0.4, 2.0], dtype=torch.float64)
    A = similarity_map(u, v)
    torch.testing.assert_close(A @ u, v, rtol=0, atol=1e-12)
    s = float(v.norm() / u.norm())
    torch.testing.assert_close(A.T @ A, s**2 * torch.eye(3, dtype=torch.float64), rtol=0,
                               atol=1e-12)
    assert float(torch.linalg.det(A / s)) == pytest.approx(1.0, abs=1e-12)  # a rotation
    normal = torch.linalg.cross(u, v)
    torch.testing.assert_close(A @ normal, s * normal, rtol=0, atol=1e-12)  # axis kept
    # 2-D: the rotation by the angle between the vectors (atan2), scaled.
    a, b = torch.tensor([1.0, 0.0], dtype=torch.float64), torch.tensor([0.0, 3.0],
                                                                       dtype=torch.float64)
    torch.testing.assert_close(similarity_map(a, b), torch.tensor(
        [[0.0, -3.0], [3.0, 0.0]], dtype=torch.float64), rtol=0, atol=1e-12)
    # Opposite directions: a half turn, still A u = v.
    torch.testing.assert_close(similarity_map(u, -2 * u) @ u, -2 * u, rtol=0, atol=1e-12)
    # A zero target displacement maps everything to the start (the DMP stays at its goal).
    assert float(similarity_map(u, torch.zeros(3, dtype=torch.float64)).abs().max()) == 0.0
    with pytest.raises(ValueError, match="non-zero"):
        similarity_map(torch.zeros(3, dtype=torch.float64), u)


def test_similarity_transfer_is_the_scaled_dmp_for_parallel_displacements_and_axis_free():
    # A curved latent path: along the displacement a minimum-jerk ramp, across it a bulge.
    s = minimum_jerk(51).double()
    demo = torch.stack([2 * s, 0.3 * torch.sin(math.pi * s)], -1)
    start = torch.tensor([0.5, -1.0], dtype=torch.float64)
    goal = start + 1.5 * (demo[-1] - demo[0])  # parallel, 1.5x as long
    from motionlatent.dmp import DiscreteDMP

    # The second axis barely moves net, so the scaled DMP is unusable there; compare with
    # the scaled DMP on a demonstration whose axes both move (a rotated copy).
    turn = torch.tensor([[0.6, -0.8], [0.8, 0.6]], dtype=torch.float64)
    demo_r, start_r, goal_r = demo @ turn.T, start @ turn.T, goal @ turn.T
    scaled = DiscreteDMP().fit(demo_r[None], dt=0.02).modulate(
        z0=start_r[None], g=goal_r[None]).rollout(num_steps=51)[0][0]
    ours = similarity_transfer(demo_r, 0.02, start_r, goal_r, 51)
    torch.testing.assert_close(ours, scaled, rtol=0, atol=1e-9)
    # Axis-free: rotating the inputs rotates the output.
    torch.testing.assert_close(similarity_transfer(demo, 0.02, start, goal, 51) @ turn.T,
                               ours, rtol=0, atol=1e-9)
    # The bulge keeps its shape, scaled 1.5x: no per-axis ratio blows it up.
    expected = start + 1.5 * (demo - demo[0])
    torch.testing.assert_close(similarity_transfer(demo, 0.02, start, goal, 51), expected,
                               rtol=0, atol=2e-3)


def test_time_registration_recovers_velocity_profiles_and_replays_paths_along_them():
    start = torch.tensor([0.6, -0.1, 0.0], dtype=torch.float64)
    goal = torch.tensor([0.6, 0.2, 0.1], dtype=torch.float64)
    s = minimum_jerk(51).double()
    reaches = {p: reach_path(start, goal, duration=1.0, dt=0.02, power=p).double()
               for p in (0.8, 1.25)}
    for p, x in reaches.items():  # a straight reach's progress is its profile s^p
        torch.testing.assert_close(task_progress(x), s**p, rtol=0, atol=1e-12)
    # Noise cannot step progress back; it still runs from 0 to 1.
    jitter = 1e-3 * torch.randn(51, 3, dtype=torch.float64)
    noisy = task_progress(reaches[0.8] + jitter)
    assert float(noisy[0]) == 0.0 and float(noisy[-1]) == 1.0
    assert bool((noisy[1:] >= noisy[:-1]).all())
    # The common phase is the mean profile, also across sample counts (to interpolation).
    phase = common_phase([s**0.8, s**1.25], 51)
    torch.testing.assert_close(phase, (s**0.8 + s**1.25) / 2, rtol=0, atol=1e-12)
    long = minimum_jerk(101).double()
    torch.testing.assert_close(common_phase([long**0.8, s**1.25], 51),
                               (s**0.8 + s**1.25) / 2, rtol=0, atol=1e-3)
    # Replaying the s^0.8 reach along the common phase gives the reach with that phase
    # (to the linear interpolation between samples), and back again.
    x = reaches[0.8]
    along = retime(x, s**0.8, phase)
    torch.testing.assert_close(along, start + phase[:, None] * (goal - start), rtol=0,
                               atol=2e-4)
    torch.testing.assert_close(retime(x, s**0.8, s**0.8), x, rtol=0, atol=1e-9)
    torch.testing.assert_close(retime(along, phase, s**0.8), x, rtol=0, atol=4e-4)
    with pytest.raises(ValueError, match="goal differs"):
        task_progress(torch.zeros(5, 3, dtype=torch.float64))


def test_dtw_aligns_a_retimed_copy():
    s = minimum_jerk(60).numpy()
    path = np.stack([s, 2 * s], axis=-1)
    retimed = np.stack([s**1.3, 2 * s**1.3], axis=-1)
    i, j = dtw_path(path, path)
    assert (i == j).all() and len(i) == 60
    i, j = dtw_path(retimed, path)
    assert (np.diff(i) >= 0).all() and (np.diff(j) >= 0).all()
    assert (i[0], j[0], i[-1], j[-1]) == (0, 0, 59, 59)
    a, b = torch.as_tensor(retimed), torch.as_tensor(path)
    norm = torch.ones(2, dtype=torch.float64)
    raw = float(((a - b) ** 2).mean(0).mean())
    assert float(registered_nmse(a, b, norm, (i, j))) < 0.1 * raw


def test_case_variations(robot):
    ik = {"orientation": robot.default_rotation}
    off = make_case("parallel_vertical", "off_midway", 1, robot, ik)
    # offsets -0.075, -0.03, 0.075: (0.045 / 0.15) of the way.
    assert off.weight == pytest.approx(0.3, abs=1e-9)
    velocity = make_case("star", "velocity_profiles", 2, robot, ik)
    assert set(velocity.floors) == {"rep_timing", "neighbour_timing", "mean_timing"}
    # The mean timing is the mean of the training reaches' progress along their chords.
    mean_path, _ = velocity.floors["mean_timing"]
    start, goal = velocity.target["start"], velocity.target["goal"]
    progress = [task_progress(velocity.x[m]) for m in velocity.train]
    torch.testing.assert_close(mean_path, start + torch.stack(progress).mean(0)[:, None]
                               * (goal - start), rtol=0, atol=1e-12)
    durations = make_case("parallel_long", "durations", 3, robot, ik)
    lengths = [len(x) for x in durations.x]
    assert len(set(lengths)) > 1 and all(41 <= n <= 61 for n in lengths)
    noisy = make_case("parallel_vertical", "noise_3mm", 0, robot, ik)
    # In-plane noise: the plane's normal coordinate (x) stays constant; the clean copy is
    # the same placement without noise.
    assert float(torch.cat(noisy.x)[:, 0].std()) < 1e-12
    assert 0.001 < float((noisy.x[0] - noisy.x_clean[0]).norm(dim=-1).mean()) < 0.01
    with pytest.raises(ValueError, match="does not apply"):
        make_case("figure8", "durations", 0, robot, ik)
    assert FAMILIES["figure8"].periodic
    curved = EXTRA_FAMILIES["parallel_curved"]
    assert [v for v in VARIATIONS if VARIATIONS[v].applies_to(curved)] == [
        "clean", "noise_1mm", "noise_3mm", "off_midway"]


def test_generators_keep_their_defaults_and_validate_new_options():
    base = parallel_reaches()
    same = parallel_reaches(offsets=[-0.15, -0.09, -0.03, 0.03, 0.09, 0.15])
    torch.testing.assert_close(base.x, same.x, rtol=0, atol=1e-15)
    powers = parallel_reaches(profile_powers=[1.0] * 6)
    torch.testing.assert_close(base.x, powers.x, rtol=0, atol=0)
    with pytest.raises(ValueError, match="profile_powers"):
        parallel_reaches(profile_powers=[1.0, 2.0])
    with pytest.raises(ValueError, match="offsets"):
        parallel_reaches(offsets=[0.0])
    # A bow of bulge + growth * v^2 along v at mid-progress (s = 1/2 at the middle sample
    # of 51), none at the ends; bulge 0 is the straight family, to the bit.
    straight = parallel_reaches(num_reaches=5, spacing=0.075, num_steps=51)
    bowed = parallel_reaches(num_reaches=5, spacing=0.075, num_steps=51, bulge=0.02,
                             bulge_growth=2.0)
    v = torch.tensor([-0.15, -0.075, 0.0, 0.075, 0.15], dtype=torch.float64)
    side = bowed.params["plane"][1]
    torch.testing.assert_close(bowed.x[:, 25] - straight.x[:, 25],
                               (0.02 + 2.0 * v**2)[:, None] * side, rtol=0, atol=1e-12)
    torch.testing.assert_close(bowed.x[:, [0, -1]], straight.x[:, [0, -1]], rtol=0,
                               atol=1e-12)
    torch.testing.assert_close(parallel_reaches(bulge=0.0).x, base.x, rtol=0, atol=0)
    path = reach_path(torch.zeros(3), torch.ones(3), duration=0.8, dt=0.02, power=1.2)
    assert path.shape == (41, 3) and float(path[-1].sum()) == pytest.approx(3.0)
    assert math.isclose(float(path[0].abs().sum()), 0.0)


def test_periodic_baselines_and_the_exact_task_space_transfer(robot):
    # A figure-8 of amplitude A is the one of amplitude A' scaled about its centre, so the
    # periodic DMP in task space (amplitude ratio, known centre and period) is exact.
    ik = {"orientation": robot.default_rotation}
    case = make_case("figure8", "off_midway", 0, robot, ik)
    assert case.period == pytest.approx(2.0) and case.weight == pytest.approx(0.3)
    records = evaluate_case(case, robot, ["task_dmp_ik", "joint_dmp", "blend", "nearest"],
                            ik_options=ik)
    scores = {r["method"]: r["interpolated"] for r in records}
    assert scores["task_dmp_ik"]["task"] < 1e-6
    assert all(np.isfinite(list(s.values())).all() for s in scores.values())
    assert scores["nearest"]["task"] > scores["blend"]["task"]


def _compose(overrides: list[str]):
    from hydra import compose, initialize_config_dir

    import motionlatent.cli  # noqa: F401  (registers the app schema)
    from motionlatent._paths import conf_dir

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return compose("config", overrides=["experiment=generalisation", *overrides])


def test_hydra_preset_runs_the_benchmark_as_the_api_does(tmp_path, robot):
    import json

    from motionlatent.cli.app import run

    cfg = _compose(["runner.families=parallel_vertical", "runner.variations=[off_midway]",
                    "runner.seeds=1", "runner.max_steps=2",
                    "runner.methods=[default,conditioned,blend]", "plot_format=svg"])
    metrics, report = run(cfg, tmp_path, "generalisation")
    # The preset's keys reach the benchmark: one family (a bare name), one cell, one seed.
    assert report.cells() == [("parallel_vertical", "off_midway")]
    assert [r["method"] for r in report.records] == ["default", "conditioned", "blend"]
    written = json.loads((tmp_path / "generalisation.json").read_text())
    assert written["records"] == json.loads(json.dumps(report.records))
    assert json.loads((tmp_path / "metrics.json").read_text()) == json.loads(
        json.dumps(metrics))
    text = (tmp_path / "generalisation.md").read_text()
    assert "## Targets (issue 12) for `conditioned`" in text
    # Only the candidates that ran get targets and overview columns.
    assert "for `similarity`" not in text and set(metrics["targets"]) == {"default",
                                                                           "conditioned"}
    assert "| cell | default (library, run_pipeline) | conditioned | best baseline |" in text
    assert (tmp_path / "generalisation_parallel_vertical.svg").stat().st_size > 10_000
    assert not (tmp_path / "latent_space.pt").exists()  # one latent space per case: none
    # The same cell through the API (its default IK options are the preset's robot's).
    api = run_generalisation(["parallel_vertical"], ["off_midway"], [0],
                             ["default", "conditioned", "blend"], robot=robot, max_steps=2)
    for ours, theirs in zip(report.records, api.records):
        assert ours["interpolated"] == pytest.approx(theirs["interpolated"], rel=1e-9)


def test_hydra_preset_keys_default_to_the_full_benchmark():
    cfg = _compose([])
    assert list(cfg.runner.families) == list(FAMILIES)
    assert list(cfg.runner.variations) == list(VARIATIONS)
    assert list(cfg.runner.methods) == list(METHODS)
    assert cfg.runner.seeds == 10


@pytest.mark.slow
def test_hydra_sweep_runs_one_family_per_job(tmp_path):
    import json
    import os
    import subprocess
    import sys

    sweep = tmp_path / "sweep"
    proc = subprocess.run(
        [sys.executable, "-m", "motionlatent", "-m", "experiment=generalisation",
         "runner.families=parallel_vertical,figure8", "runner.variations=[clean]",
         "runner.seeds=1", "runner.methods=[blend,nearest]", "plots=false",
         f"hydra.sweep.dir={sweep}"],
        cwd=tmp_path, env={**os.environ, "MPLBACKEND": "Agg"}, capture_output=True, text=True,
        timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    jobs = sorted(sweep.rglob("generalisation.json"))
    families = [json.loads(p.read_text())["settings"]["families"] for p in jobs]
    assert families == [["parallel_vertical"], ["figure8"]]
    merged = load_report(*jobs)
    assert merged.cells() == [("parallel_vertical", "clean"), ("figure8", "clean")]


def test_conditioned_policy_survives_a_latent_axis_the_blend_barely_moves_along(robot):
    # parallel_radial/off_midway seed 4: the neighbours' latent blend moves (1.74, 0.002)
    # net while its projected target moves (1.74, -0.012), so the per-axis scaled forcing
    # multiplied the second axis' excursion by -7.7 (joint nMSE 92e-3). The similarity
    # turns the path by about half a degree instead; the representative's scaled CP at the
    # task-space ends (task_ends, the library default before issue 12) is the reference.
    # The library default (the pipeline's conditioned interpolation with the similarity
    # policy) survives it as well.
    case = make_case("parallel_radial", "off_midway", 4, robot,
                     {"orientation": robot.default_rotation})
    records = {r["method"]: r["interpolated"]["joint"]
               for r in evaluate_case(case, robot, ["task_ends", "conditioned", "default"],
                                      ik_options={"orientation": robot.default_rotation})}
    assert records["conditioned"] < 0.1 < records["task_ends"]
    assert records["default"] < 0.1


def test_benchmark_default_is_the_pipeline_and_agrees_with_the_registered_reading(robot):
    # Two implementations of one method: ``default`` runs run_latent_pipeline (its own fit,
    # registration, conditioned interpolation, similarity policy); ``registered`` composes
    # the benchmark's own pieces. Same data, same fit seed: the same movements.
    ik = {"orientation": robot.default_rotation}
    case = make_case("parallel_vertical", "velocity_profiles", 1, robot, ik)
    records = {r["method"]: r for r in evaluate_case(case, robot, ["default", "registered"],
                                                     ik_options=ik, max_steps=10)}
    for space in ("joint", "task"):
        assert records["default"]["interpolated"][space] == pytest.approx(
            records["registered"]["interpolated"][space], rel=1e-6)
    # The default's modulated column is run_latent_pipeline's default modulation, the
    # representative's similarity CP in the registered GPLVM: registered's.
    for space_name in ("joint", "task"):
        assert records["default"]["modulated"][space_name] == pytest.approx(
            records["registered"]["modulated"][space_name], rel=1e-6)


def test_each_candidate_is_held_to_the_timing_floor_its_movement_comes_out_with():
    from motionlatent.experiments.generalisation import GeneralisationReport

    floors = {"rep_timing": {"joint": 5.0, "task": 3.0},
              "neighbour_timing": {"joint": 4.0, "task": 2.5},
              "mean_timing": {"joint": 3.0, "task": 2.0}}
    records = [{"family": "star", "variation": "velocity_profiles", "seed": seed,
                "method": method, "weight": 0.5, "modulated": None, "floor": floors,
                "interpolated": {"joint": value, "task": value, "joint_registered": 0.2,
                                 "task_registered": 0.2}}
               for seed in (0, 1) for method, value in (("task_ends", 5.5), ("default", 3.3),
                                                        ("blend", 9.0))]
    report = GeneralisationReport(records, {"methods": ["task_ends", "default", "blend"],
                                            "seeds": [0, 1], "max_steps": 1})
    floor_checks = {c: [t for t in report.targets(c) if "timing floor" in t["target"]]
                    for c in ("task_ends", "default")}
    # task_ends replays the representative's timing, default the training reaches' mean.
    assert {t["target"].split("(")[1] for t in floor_checks["task_ends"]} == {"rep_timing)"}
    assert {t["target"].split("(")[1] for t in floor_checks["default"]} == {"mean_timing)"}
    # 5.5 <= 1.2 x 5.0 (joint) passes, 5.5 > 1.2 x 3.0 (task) does not; 3.3 <= 3.6, 3.3 > 2.4.
    assert [t["passed"] for t in floor_checks["task_ends"]] == [True, False]
    assert [t["passed"] for t in floor_checks["default"]] == [True, False]


def test_seed_offset_runs_the_held_out_seeds(robot, tmp_path):
    # Cheap methods only (no GPLVM): the machinery, not the methods.
    common = ["--families", "parallel_vertical", "--variations", "clean", "--methods", "nearest",
              "blend", "--seeds", "2"]
    main(common + ["--out", str(tmp_path / "in")])
    main(common + ["--seed-offset", "10", "--out", str(tmp_path / "held")])
    held = load_report(tmp_path / "held" / "generalisation.json")
    assert held.settings["seeds"] == [10, 11]
    assert sorted({r["seed"] for r in held.records}) == [10, 11]
    # The records are seed 10's and 11's cases (scored again here), not seed 0's.
    case = make_case("parallel_vertical", "clean", 11, robot,
                     {"orientation": robot.default_rotation})
    (again,) = evaluate_case(case, robot, ["nearest"])
    record = next(r for r in held.records if r["seed"] == 11 and r["method"] == "nearest")
    assert record["interpolated"] == again["interpolated"]
    seed_1 = next(r for r in load_report(tmp_path / "in" / "generalisation.json").records
                  if r["seed"] == 1 and r["method"] == "nearest")
    assert seed_1["interpolated"]["joint"] != pytest.approx(record["interpolated"]["joint"])
    with pytest.raises(ValueError, match="no 'default' records"):
        compare_reports(load_report(tmp_path / "in" / "generalisation.json"), held)
    with pytest.raises(SystemExit):
        main(common + ["--seed-offset", "-1", "--out", str(tmp_path / "bad")])


def _report(seeds, values):
    """A report of one cell from ``{method: [(joint, task) per seed]}``."""
    records = [{"family": "star", "variation": "noise_1mm", "seed": s, "method": m,
                "weight": 0.5, "interpolated": {"joint": j, "task": t}, "modulated": None,
                "floor": {}}
               for m, per in values.items() for s, (j, t) in zip(seeds, per)]
    return GeneralisationReport(records, {"seeds": list(seeds), "methods": list(values),
                                          "families": ["star"], "variations": ["noise_1mm"],
                                          "max_steps": 1})


def test_compare_reports_counts_wins_and_lists_the_flipped_targets(tmp_path):
    # In-sample: default 1.0 / 2.0 against blend's 1.5 / 1.5 (wins joint, loses task);
    # held out: 2.0 / 1.0 against 1.5 / 1.5 (the other way round).
    ref = _report([0, 1], {"default": [(0.5, 2.5), (1.5, 1.5)], "blend": [(1.5, 1.5)] * 2})
    other = _report([10, 11], {"default": [(2.0, 1.0)] * 2, "blend": [(1.0, 2.0), (2.0, 1.0)]})
    text = compare_reports(ref, other)
    assert "| targets passed | 1 of 2 | 1 of 2 |" in text
    assert "| cells won, joint (mean <= best baseline's) | 1 of 1 | 0 of 1 |" in text
    assert "| cells won, task (mean <= best baseline's) | 0 of 1 | 1 of 1 |" in text
    assert "| star | 1 / 2 | 1.5 / 1.5 | 2 / 1 | 1.5 / 1.5 |" in text
    assert "Targets whose mark differs: 2." in text
    assert "| star/noise_1mm: mean joint nMSE <= best baseline's | 1 vs blend 1.5 (pass) | " \
           "2 vs blend 1.5 (MISS) |" in text
    # The CLI: --merge a finished run, --compare it against the reference.
    ref.save(tmp_path / "ref", plots=False)
    other.save(tmp_path / "other", plots=False)
    main(["--merge", str(tmp_path / "other" / "generalisation.json"), "--compare",
          str(tmp_path / "ref" / "generalisation.json"), "--out", str(tmp_path / "cmp")])
    written = (tmp_path / "cmp" / "comparison.md").read_text()
    assert written.startswith("# Generalisation benchmark against a reference run")
    assert text in written and other.markdown() in written
    assert "this run's seeds are all held out" in other.markdown()
    assert "this run is (partly) in-sample" in ref.markdown()


def test_merging_a_rerun_replaces_its_records_in_place(tmp_path):
    run = _report([0, 1], {"default": [(1.0, 1.0), (2.0, 2.0)], "blend": [(3.0, 3.0)] * 2})
    rerun = _report([1], {"default": [(0.5, 0.25)]})  # one method, one seed, after a change
    run.save(tmp_path / "run", plots=False)
    rerun.save(tmp_path / "rerun", plots=False)
    merged = load_report(tmp_path / "run" / "generalisation.json",
                         tmp_path / "rerun" / "generalisation.json")
    assert [(r["method"], r["seed"]) for r in merged.records] == [
        ("default", 0), ("default", 1), ("blend", 0), ("blend", 1)]
    assert merged.values("star", "noise_1mm", "default", "interpolated", "joint") == [1.0, 0.5]
    assert merged.settings["seeds"] == [0, 1] and merged.settings["methods"] == [
        "default", "blend"]


def test_a_method_whose_ik_fails_is_recorded_as_failed_not_ending_the_run(robot, monkeypatch):
    import motionlatent.experiments.generalisation as generalisation

    case = make_case("parallel_vertical", "clean", 0, robot,
                     {"orientation": robot.default_rotation})
    call = generalisation._Runner.__call__

    def failing(self, method):
        if method == "blend":
            raise RuntimeError("IK failed for 1 of 51 targets")
        return call(self, method)

    monkeypatch.setattr(generalisation._Runner, "__call__", failing)
    records = evaluate_case(case, robot, ["nearest", "blend"])
    assert [r["method"] for r in records] == ["nearest", "blend"]
    assert records[0]["interpolated"] is not None and "failed" not in records[0]
    assert records[1]["interpolated"] is None
    assert records[1]["failed"] == "IK failed for 1 of 51 targets"
    report = GeneralisationReport(records, {"seeds": [0], "methods": ["nearest", "blend"],
                                            "families": ["parallel_vertical"],
                                            "variations": ["clean"], "max_steps": 1})
    assert report.summary()["parallel_vertical/clean"]["methods"]["blend"]["interpolated"] == {}
    assert "| parallel_vertical/clean | 0 | blend | IK failed for 1 of 51 targets |" in (
        report.markdown())
