"""One ``device`` through the pipeline: checks, propagation (on the CPU) and CUDA runs.

A CPU-only machine cannot run a second device, so propagation is checked by bookkeeping
(``tests/helpers/device_checks``): with the device given as ``"cpu"`` or
``torch.device("cpu")``, no tensor factory on the IK, GPLVM, DMP and decoding path may omit
its device (on a GPU such a tensor would be a CPU tensor among CUDA ones), every result
comes back on the CPU, and the numbers equal those of a run without a device. The
likelihood's GPU path is forced (``_sync_free``), since it is the one a GPU runs. The CUDA
tests need a GPU and skip without one.
"""

from __future__ import annotations

import pytest
import torch

from motionlatent import devices
from motionlatent.data.synthetic import figure8, grid, parallel_reaches
from motionlatent.dmp import DiscreteDMP, PeriodicDMP
from motionlatent.experiments.punch import run_punch
from motionlatent.generation import generate
from motionlatent.gplvm import GPLVM, likelihood
from motionlatent.kinematics import Robot
from motionlatent.pipeline import run_grid, run_pipeline
from motionlatent.training import LatentSpaceFitter, fit_latent_space
from helpers.device_checks import FactoryCalls

needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
FIT = LatentSpaceFitter(model=GPLVM, trainer={"max_steps": 4, "enable_progress_bar": False})

#: Factories without a device that are sound: integer bookkeeping of Python lists, read
#: back at once (``gplvm/priors.py``), and the grid's topology measures, computed on the
#: result after it came back to the CPU (``evaluation/topology.py``).
ALLOWED = ("gplvm/priors.py:", "evaluation/topology.py:")


def _reaches():
    return parallel_reaches(num_reaches=4, spacing=0.075, length=0.3, num_steps=20,
                            centre=(0.62, 0.0, -0.05), plane_axes=((0, 1, 0), (0, 0, 1)))


def _tensors(result) -> list[torch.Tensor]:
    found = []
    stack = [vars(result)]
    while stack:
        item = stack.pop()
        if isinstance(item, torch.Tensor):
            found.append(item)
        elif isinstance(item, torch.nn.Module):
            found += list(item.parameters()) + list(item.buffers())
        elif isinstance(item, dict):
            stack += list(item.values())
        elif isinstance(item, (list, tuple)):
            stack += list(item)
    return found


@pytest.mark.parametrize("bad, message", [
    ("cdua", "not a torch device"), ("meta", "runs on 'cpu' or 'cuda'"), (3, "must be a string"),
])
def test_a_bad_device_fails_before_any_work(puma, bad, message) -> None:
    with pytest.raises((ValueError, TypeError), match=message):
        run_pipeline(puma, _reaches(), fit_model=FIT, policy=DiscreteDMP(), representative=0,
                     held_out=1, device=bad)
    with pytest.raises((ValueError, TypeError), match=message):
        fit_latent_space(torch.randn(10, 3, dtype=torch.float64), device=bad)
    # run_punch checks its device before it touches the punches (none are given here).
    with pytest.raises((ValueError, TypeError), match=message):
        run_punch(None, device=bad)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU")
def test_cuda_without_a_gpu_names_the_problem(puma) -> None:
    with pytest.raises(ValueError, match="no CUDA GPU"):
        run_pipeline(puma, _reaches(), fit_model=FIT, policy=DiscreteDMP(),
                     representative=0, held_out=1, device="cuda")
    with pytest.raises(ValueError, match="no CUDA GPU"):
        devices.resolve("cuda:0")


def test_using_sets_the_device_of_calls_without_one() -> None:
    assert devices.current() is None
    with devices.using("cpu") as device:
        assert device == torch.device("cpu") and devices.requested(None) == device
        with devices.using(None):
            assert devices.current() == device
    assert devices.current() is None and devices.requested(None) is None


@pytest.mark.filterwarnings("ignore:GPLVM fit stopped at max_steps")
@pytest.mark.parametrize("device, periodic", [("cpu", False), (torch.device("cpu"), True)],
                         ids=["str-reaches", "torch.device-figure-8s"])
def test_pipeline_tensors_follow_the_requested_device(puma, monkeypatch, device,
                                                      periodic) -> None:
    data = (figure8(amplitudes=(0.1, 0.2, 0.3), scale=0.5, num_steps=100,
                    centre=(0.62, 0.0, -0.05)) if periodic else _reaches())
    options = dict(fit_model=FIT, policy=PeriodicDMP() if periodic else DiscreteDMP(),
                   representative=2 if periodic else 0, held_out=1,
                   ik_options={"orientation": puma.default_rotation})
    reference = run_pipeline(puma, data, **{**options, "policy": type(options["policy"])()})
    monkeypatch.setattr(likelihood, "_sync_free", lambda tensor: True)
    with FactoryCalls() as factories:
        result = run_pipeline(puma, data, **options, device=device)
    stray = {site: n for site, n in factories.sites.items() if not site.startswith(ALLOWED)}
    assert not stray, f"tensor factories without a device: {stray}"
    assert {t.device.type for t in _tensors(result)} == {"cpu"}
    # The sync-free likelihood path gives the CPU path's numbers up to rounding, which the
    # unconverged 4-step L-BFGS fit may grow: after CompactLBFGS's products were reordered
    # (training.lbfgs, issue 15) the reaches' task errors differed by up to 1.8e-5 relative
    # (2.9e-7 absolute; 1e-12 before); a wrong path differs by far more than 1e-4.
    for column in ("fitted", "modulated", "interpolated"):
        torch.testing.assert_close(result.errors[column]["task"],
                                   reference.errors[column]["task"], rtol=1e-4, atol=1e-12)


@pytest.mark.filterwarnings("ignore:GPLVM fit stopped at max_steps")
def test_grid_follows_the_requested_device(monkeypatch) -> None:
    robot = Robot.load("planar3")
    data = grid(rows=4, cols=4, spacing=0.1, centre=(1.6, 0.0, 0.0))
    monkeypatch.setattr(likelihood, "_sync_free", lambda tensor: True)
    with FactoryCalls() as factories:
        result = run_grid(robot, data, fit_model=FIT, device="cpu")
    stray = {site: n for site, n in factories.sites.items() if not site.startswith(ALLOWED)}
    assert not stray, f"tensor factories without a device: {stray}"
    assert result.model.Y.device.type == "cpu" and result.x_reconstructed.device.type == "cpu"


@needs_cuda
@pytest.mark.parametrize("periodic", [False, True], ids=["reaches", "figure-8s"])
def test_cuda_pipeline_matches_the_cpu_pipeline(puma, periodic) -> None:
    """The tiny pipeline on a GPU: results on the CPU, errors as on the CPU within 1e-6
    relative (the GPU's Cholesky and reductions round differently; 4 L-BFGS steps)."""
    data = (figure8(amplitudes=(0.1, 0.2, 0.3), scale=0.5, num_steps=100,
                    centre=(0.62, 0.0, -0.05)) if periodic else _reaches())

    def run(device):
        return run_pipeline(puma, data, fit_model=FIT,
                            policy=PeriodicDMP() if periodic else DiscreteDMP(),
                            representative=2 if periodic else 0, held_out=1,
                            ik_options={"orientation": puma.default_rotation}, device=device)

    cpu, gpu = run("cpu"), run("cuda")
    assert {t.device.type for t in _tensors(gpu)} == {"cpu"}
    torch.testing.assert_close(gpu.Z_fitted, cpu.Z_fitted, rtol=1e-6, atol=1e-8)
    for column in ("reconstruction", "fitted", "modulated", "interpolated"):
        torch.testing.assert_close(gpu.errors[column]["joint"], cpu.errors[column]["joint"],
                                   rtol=1e-6, atol=1e-10)


@pytest.mark.filterwarnings("ignore:GPLVM fit stopped at max_steps")
def test_fit_and_generate_follow_the_requested_device(puma, monkeypatch, tmp_path) -> None:
    """``fit_latent_space(device=)`` builds and fits there; ``generate(device=)`` moves the
    space there for the call and back, and returns the movement on the CPU."""
    from motionlatent.export import export_latent_space, load_latent_space, robot_metadata

    result = run_pipeline(puma, _reaches(), fit_model=FIT, policy=DiscreteDMP(),
                          representative=0, held_out=1,
                          ik_options={"orientation": puma.default_rotation})
    path = tmp_path / "latent_space.pt"
    export_latent_space(result.model, path, metadata={
        **robot_metadata(puma), "dt": 0.05, "movement_lengths": result.model.sequence_lengths})
    space = load_latent_space(path)
    reference = generate(space, goal_offset=[0.1, 0.0])
    monkeypatch.setattr(likelihood, "_sync_free", lambda tensor: True)
    with FactoryCalls() as factories:
        made = generate(space, goal_offset=[0.1, 0.0], device=torch.device("cpu"))
        model = fit_latent_space(torch.cat(result.q_reconstructed), device="cpu",
                                 max_steps=2, enable_progress_bar=False)
    stray = {site: n for site, n in factories.sites.items() if not site.startswith(ALLOWED)}
    assert not stray, f"tensor factories without a device: {stray}"
    assert model.Y.device.type == "cpu" and space.Y.device.type == "cpu"
    for name in ("Z", "Y", "q", "x"):
        value = getattr(made, name)
        assert value.device.type == "cpu"
        torch.testing.assert_close(value, getattr(reference, name), rtol=1e-9, atol=1e-12)


def test_align_turns_makes_its_masks_on_the_data_device() -> None:
    """The punch experiment's turn alignment (run before the fits, on the data's device)
    creates no tensor that names no device, and still removes whole turns."""
    from motionlatent.data.punches import align_turns

    first = torch.tensor([[0.1, 0.5], [0.2, 0.6]], dtype=torch.float64)
    second = first + torch.tensor([2 * torch.pi * 3, 0.0], dtype=torch.float64)
    with FactoryCalls() as factories:
        aligned, turns = align_turns([first, second], [0])
    assert not factories.sites, dict(factories.sites)
    assert turns.tolist() == [[0, 0], [3, 0]]
    torch.testing.assert_close(aligned[1], first)
