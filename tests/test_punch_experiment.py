"""The punch experiment: topology measures, shape alignment, turn alignment and noise floor on
constructed inputs with known answers, and the experiment itself on the real CMU punches."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from motionlatent.data import read_bvh, shipped_mocap
from motionlatent.experiments import (
    align_turns,
    capture_noise_floor,
    mocap_file,
    sequence_topology,
    spearman,
)
from motionlatent.gplvm import ShapeAlignmentPrior, align_shapes, resample_sequence, shape_deviation
from motionlatent.paper import TABLES

CMU = "cmu_14_03_excerpt.bvh"


# -- topology ----------------------------------------------------------------------------


def _arcs(offsets, num_points=(40, 50, 60)):
    """Three arcs of radius 1 sampled at constant speed, centred at (offset, 0), and data
    moving at constant speed along a line (so every latent/data step ratio is the same)."""
    Z_list, Y_list = [], []
    for offset, n in zip(offsets, num_points):
        theta = torch.linspace(0, math.pi, n, dtype=torch.float64)
        Z_list.append(torch.stack([offset + theta.cos(), theta.sin()], dim=1))
        t = torch.arange(n, dtype=torch.float64)
        Y_list.append(torch.stack([t, 2 * t, torch.full_like(t, offset)], dim=1))
    return Z_list, Y_list


def test_topology_of_continuous_ordered_curves():
    Z_list, Y_list = _arcs([0.0, 3.0, 6.0])
    topo = sequence_topology(Z_list, Y_list, [0.8, 1.2, 1.4], num_neighbours=6)
    # Constant latent and data steps: every step's ratio equals its sequence's median.
    assert topo["max_stretch"] == pytest.approx(1.0, abs=1e-9)
    assert topo["tears"] == 0
    # Arcs 3 apart with steps <= pi/39: the 6 nearest points are the +-3 frames around.
    assert topo["temporal_neighbours"] == pytest.approx(1.0)
    assert topo["order"] == pytest.approx(1.0)
    assert topo["axis0_order"] == pytest.approx(1.0)


def test_topology_of_shuffled_and_swapped_curves():
    Z_list, Y_list = _arcs([0.0, 6.0, 3.0])  # middle height placed last along axis 0
    generator = torch.Generator().manual_seed(0)
    shuffled = [Z[torch.randperm(len(Z), generator=generator)] for Z in Z_list]
    topo = sequence_topology(shuffled, Y_list, [0.8, 1.2, 1.4], num_neighbours=6)
    # (max_stretch compares a step with the sequence's median step: it flags isolated tears,
    # not a sequence scrambled throughout, which the neighbourhood measures catch.)
    assert topo["tears"] > 0.7 * (150 - 3)  # almost every step jumps
    assert topo["temporal_neighbours"] < 0.4
    # Means along axis 0 ranked (0, 2, 1) against heights (0, 1, 2):
    # Spearman = 1 - 6 * (0 + 1 + 1) / (3 * (9 - 1)) = 0.5.
    assert topo["order"] == pytest.approx(0.5)
    assert topo["axis0_order"] == pytest.approx(0.5)


def test_one_jump_is_one_tear():
    Z_list, Y_list = _arcs([0.0, 3.0, 6.0])
    torn = Z_list[1].clone()
    torn[25:] += torch.tensor([0.0, 20.0], dtype=torch.float64)  # second half moved away
    topo = sequence_topology([Z_list[0], torn, Z_list[2]], Y_list, [1, 2, 3], num_neighbours=6)
    assert topo["tears"] == 1
    step = math.pi / 49  # the arc's step; the jump is ~20 long
    assert topo["max_stretch"] == pytest.approx(
        float(torch.dist(torn[25], torn[24])) / (2 * math.sin(step / 2)), rel=1e-9)


def test_topology_rejects_bad_input():
    Z_list, Y_list = _arcs([0.0, 3.0, 6.0])
    with pytest.raises(ValueError, match="heights"):
        sequence_topology(Z_list, Y_list, [1.0, 2.0])
    with pytest.raises(ValueError, match="sequence 1"):
        sequence_topology([Z_list[0], Z_list[1][:5], Z_list[2]], Y_list, [1, 2, 3])
    with pytest.raises(ValueError, match="num_neighbours"):
        sequence_topology(Z_list, Y_list, [1, 2, 3], num_neighbours=150)


def test_spearman_matches_closed_form():
    a = torch.tensor([3.0, 1.0, 2.0, 5.0])
    b = torch.tensor([10.0, 20.0, 30.0, 40.0])
    # ranks (2, 0, 1, 3) vs (0, 1, 2, 3): sum d^2 = 4 + 1 + 1 + 0 = 6 -> 1 - 36 / 60 = 0.4
    assert spearman(a, b) == pytest.approx(0.4)


# -- shape alignment ---------------------------------------------------------------------


def test_resample_matches_numpy_interp():
    Z = torch.tensor([[0.0, 1.0], [2.0, -1.0], [3.0, 5.0], [7.0, 0.0]], dtype=torch.float64)
    out = resample_sequence(Z, 7)
    u = np.linspace(0, 3, 7)
    for d in range(2):
        np.testing.assert_allclose(out[:, d].numpy(), np.interp(u, np.arange(4), Z[:, d]),
                                   atol=1e-12)
    with pytest.raises(ValueError, match="num_samples"):
        resample_sequence(Z, 1)


def test_shape_deviation_closed_form_and_prior():
    # Shapes (-.5, 0), (.5, 0) and (0, -.5), (0, .5): mean shape +-(.25, .25), every point
    # .125 from it in squared distance, shapes of squared size .25 -> deviation 0.5.
    Z = torch.tensor([[0, 0], [1, 0], [0, 0], [0, 1]], dtype=torch.float64)
    assert float(shape_deviation(Z, [2, 2])) == pytest.approx(0.5)
    assert float(ShapeAlignmentPrior(weight=3.0).nll(Z, [2, 2])) == pytest.approx(
        0.5 * 3.0 * 4 * 0.5)


def test_shape_deviation_invariances():
    generator = torch.Generator().manual_seed(1)
    Z = torch.randn(30, 2, generator=generator, dtype=torch.float64)
    lengths = [12, 18]
    angle = 0.7
    rotation = torch.tensor([[math.cos(angle), -math.sin(angle)],
                             [math.sin(angle), math.cos(angle)]], dtype=torch.float64)
    moved = 3.0 * Z @ rotation.T + torch.tensor([5.0, -2.0], dtype=torch.float64)
    moved[12:] += torch.tensor([40.0, 9.0], dtype=torch.float64)  # one sequence moved apart
    assert float(shape_deviation(moved, lengths)) == pytest.approx(
        float(shape_deviation(Z, lengths)), rel=1e-12)


def test_translated_copies_of_a_line_have_no_deviation():
    # Linear interpolation is exact on a straight line, so copies sampled at different
    # rates are the same shape.
    copies = [torch.linspace(0, 1, n, dtype=torch.float64)[:, None] * torch.tensor(
        [[2.0, 1.0]], dtype=torch.float64) + shift for n, shift in ((20, 0.0), (33, 4.0))]
    assert float(shape_deviation(torch.cat(copies), [20, 33])) == pytest.approx(0, abs=1e-28)


def test_shape_deviation_gradient():
    generator = torch.Generator().manual_seed(2)
    Z = torch.randn(17, 2, generator=generator, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda z: shape_deviation(z, [8, 9], num_samples=11), (Z,))


def test_align_shapes_keeps_means_and_separates_copies():
    lengths = [20, 30, 25]
    Z = torch.cat([  # three smooth curves of different shapes, 2 apart along both axes
        torch.stack([(math.pi * (m + 1) * u).cos(), (math.pi * u).sin()], dim=1) + 2.0 * m
        for m, u in enumerate(torch.linspace(0, 1, n, dtype=torch.float64) for n in lengths)
    ])
    out = align_shapes(Z, lengths, separation=0.5)
    means_in = torch.stack([z.mean(0) for z in Z.split(lengths)])
    means_out = torch.stack([z.mean(0) for z in out.split(lengths)])
    torch.testing.assert_close(means_out, means_in)
    closest = float(torch.pdist(means_in).min())
    for i, a in enumerate(out.split(lengths)):
        for j, b in enumerate(out.split(lengths)):
            if i < j:  # each copy within a quarter of the closest spacing of its mean
                assert float(torch.cdist(a, b).min()) > 0.45 * closest
    assert float(shape_deviation(out, lengths)) < 1e-3
    with pytest.raises(ValueError, match="separation"):
        align_shapes(Z, lengths, separation=1.5)


def test_shape_prior_validates():
    with pytest.raises(ValueError, match="weight"):
        ShapeAlignmentPrior(weight=0.0)
    with pytest.raises(ValueError, match="2 sequences"):
        ShapeAlignmentPrior().nll(torch.zeros(5, 2, dtype=torch.float64), [5])


# -- turns, noise floor, data files --------------------------------------------------------


def test_align_turns_shifts_rotations_only():
    base = torch.tensor([[0.1, 0.2, 0.3], [0.2, 0.1, 0.4]], dtype=torch.float64)
    offset = torch.tensor([4 * math.pi, -2 * math.pi, 4 * math.pi], dtype=torch.float64)
    aligned, turns = align_turns([base, base + offset], rotation_dims=[0, 1])
    assert turns.tolist() == [[0, 0, 0], [2, -1, 0]]
    torch.testing.assert_close(aligned[1][:, :2], base[:, :2])
    torch.testing.assert_close(aligned[1][:, 2], base[:, 2] + 4 * math.pi)  # not a rotation


def test_noise_floor_closed_forms():
    t = torch.arange(200, dtype=torch.float64)
    a = 0.3
    alternating = (a * (-1.0) ** t)[:, None]
    # Second differences are -4a(-1)^t: variance 16 a^2, over 6, over var = a^2 -> 16 / 6.
    assert capture_noise_floor([alternating], torch.tensor([a**2])) == pytest.approx(16 / 6)
    ramp = (0.5 * t)[:, None]  # a constant-velocity movement has no noise
    assert capture_noise_floor([ramp], torch.tensor([1.0])) == pytest.approx(0.0, abs=1e-20)


def test_missing_capture_names_path_and_variable(tmp_path, monkeypatch):
    monkeypatch.setenv("MOTIONLATENT_MOCAP_DIR", str(tmp_path))
    with pytest.raises(FileNotFoundError, match="MOTIONLATENT_MOCAP_DIR") as info:
        mocap_file("other_take.bvh")
    assert str(tmp_path / "other_take.bvh") in str(info.value)
    # The shipped excerpt is found when the folder lacks it; a copy in the folder wins.
    assert mocap_file(CMU) == shipped_mocap(CMU)
    (tmp_path / f"{CMU}.gz").write_bytes(shipped_mocap(CMU).read_bytes())
    assert mocap_file(CMU) == tmp_path / f"{CMU}.gz"
    with pytest.raises(FileNotFoundError, match="not shipped"):
        shipped_mocap("other_take.bvh")


# -- the real CMU punches ------------------------------------------------------------------


@pytest.fixture(scope="module")
def cmu_punches():
    """The punches of the shipped CMU excerpt."""
    from motionlatent.data import load_punches

    return load_punches(shipped_mocap(CMU))


@pytest.fixture(scope="module")
def cmu_result(cmu_punches):
    """The preset's fit (its ``trainer.max_steps``): the topology is checked where the fits
    have settled. A shorter fit stops the aligned latents mid-way, where the path depends on
    rounding: 40 steps gave no tears on one machine and 4 (max stretch 52) on an AMD EPYC."""
    from omegaconf import OmegaConf

    from motionlatent._paths import conf_dir
    from motionlatent.experiments import run_punch

    steps = OmegaConf.load(conf_dir() / "experiment" / "punch.yaml").trainer.max_steps
    return run_punch(cmu_punches, variants=("gplvm", "staged", "aligned"),
                     held_out_check=False, trainer={"max_steps": steps})


@pytest.mark.mocap
def test_run_punch_rejects_bad_roles(cmu_punches):
    from motionlatent.experiments import run_punch

    with pytest.raises(ValueError, match="'top' is not a punch label"):
        run_punch(cmu_punches, representative="top")
    with pytest.raises(ValueError, match="variants"):
        run_punch(cmu_punches, variants=("gplvm", "gpdm"))
    with pytest.raises(ValueError, match="modulate_to"):
        run_punch(cmu_punches, modulate_to=("middle", "low"))  # the representative
    with pytest.raises(ValueError, match="modulate_to"):
        run_punch(cmu_punches, modulate_to=("high",), interpolate=("low", "high"))
    with pytest.raises(ValueError, match="three punches"):
        run_punch(cmu_punches, modulate_to=("high",))  # only middle and high are used
    with pytest.raises(TypeError, match="partial"):
        run_punch(cmu_punches, model=lambda Y, **kw: None)


@pytest.mark.mocap
@pytest.mark.slow
def test_punch_reconstruction_and_topology(cmu_result):
    metrics = cmu_result.metrics()
    # Linear reduction fails, a 2-D GPLVM reconstructs (the paper: 4780.6e-3, 86.8e-3 vs
    # 0.001e-3; with the per-dimension-variance normaliser PCA cannot exceed 1000e-3).
    assert metrics["pca10"]["mean"] < metrics["pca2"]["mean"] < 1000
    assert metrics["gplvm"]["mean"] < 1e-3 * metrics["pca2"]["mean"]
    assert metrics["reconstruction"]["joint"]["mean"] < metrics["noise_floor"]["joint"]
    topology = metrics["topology"]
    # The paper's staged recipe orders the punches by height along latent axis 0 ...
    assert topology["staged"]["axis0_order"] == pytest.approx(1.0)
    # ... the aligned latent space keeps that order and each punch one continuous curve.
    aligned = topology["aligned"]
    # No tears; the worst latent step is ~2.5x the median (2.45-2.6 on two machines); a tear
    # gives tens.
    assert aligned["tears"] == 0 and aligned["max_stretch"] < 10
    assert aligned["order"] == pytest.approx(1.0) and aligned["axis0_order"] == pytest.approx(1.0)
    # The plain GPLVM tears punches apart (the paper's finding).
    assert topology["gplvm"]["max_stretch"] > 3 * aligned["max_stretch"]


@pytest.mark.mocap
@pytest.mark.slow
def test_punch_modulation_beats_paper_tenfold(cmu_result):
    metrics = cmu_result.metrics()
    paper = TABLES["punch"]["modulated"]
    for space in ("latent", "joint", "task"):
        assert metrics["modulated"][space]["mean"] < paper[space][0] / 10
    assert metrics["movements"]["labels"] == ["low", "middle", "high"]
    assert metrics["movements"]["representative"] == 1


@pytest.mark.mocap
@pytest.mark.slow
def test_punch_task_space_and_bvh_export(cmu_result, cmu_punches, tmp_path):
    # Whole turns do not move the hand: FK of the aligned data equals FK of the capture.
    for label, x, Y in zip(cmu_result.labels, cmu_result.x, cmu_punches.Y_list):
        assert label in cmu_punches.labels
        torch.testing.assert_close(x, cmu_punches.robot.fk(cmu_punches.to_q(Y)),
                                   atol=1e-9, rtol=0)
    # An exported generated punch, read back, has the generated hand path.
    paths = {p.stem: p for p in cmu_result.export_bvh(tmp_path)}
    run = cmu_result.pipeline
    high = cmu_result.labels.index("high")
    bvh = read_bvh(paths["generated_modulated_high"])
    skeleton = cmu_punches.skeleton
    hand = skeleton.robot.fk(skeleton.robot_q(skeleton.bvh_to_q(bvh)))
    torch.testing.assert_close(hand, run.x_modulated[run.modulated.index(high)],
                               atol=1e-5, rtol=0)


@pytest.mark.mocap
@pytest.mark.slow
def test_cli_punch_preset_writes_its_outputs(compose_app, cmu_punches, tmp_path):
    import json

    from motionlatent.cli.app import run

    cfg = compose_app(["experiment=punch", "trainer.max_steps=3",  # a smoke run
                       "runner.interpolation=conditioned"])
    metrics, result = run(cfg, tmp_path, "punch")
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written["variant"] == "aligned" and set(written["topology"]) == {
        "gplvm", "dynamics", "back_constrained", "staged", "aligned"}
    for key in ("pca2", "pca10", "gplvm", "noise_floor", "held_out_check"):
        assert key in written
    assert written["policy"] == "DiscreteDMP(scale_forcing=False)"
    assert written["interpolation"] == result.held_out.interpolation == "conditioned"
    assert 0.0 <= written["held_out_check"]["interpolated_confidence"] <= 1.0
    assert "(paper 351.55" in (tmp_path / "table.md").read_text()
    for name in ("trajectories.png", "hand_paths.png", "latent_topology.png",
                 "generated_modulated_high.bvh", "generated_modulated_low.bvh",
                 "generated_interpolated_middle_high.bvh", "latent_space.pt"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert result.model.num_data == sum(len(Y) for Y in cmu_punches.Y_list)
