"""Host synchronisations of the likelihood, the trainer and L-BFGS, counted on the CPU.

``tests/helpers/device_checks.HostSyncs`` counts what would wait for a GPU (``.item()``,
``float``, ``bool`` of a tensor, ``nonzero``, ...). The likelihood's sync-free path (the one
a GPU runs, ``gplvm.likelihood._sync_free``) is forced here. The trainer's own read-back
(``devices.read_back``, one ``tolist`` per device) is counted by a spy. The CUDA tests
repeat the claims under ``torch.cuda.set_sync_debug_mode("error")``, which sees every kind
of synchronisation (also ``.cpu()`` and ``.tolist()``, which do not dispatch on the CPU).
"""

from __future__ import annotations

import functools

import pytest
import torch

from motionlatent import devices
from motionlatent.gplvm import likelihood
from motionlatent.training import GPLVMLitModule, Trainer, trainer as trainer_module
from motionlatent.training.lbfgs import CompactLBFGS
from helpers.device_checks import HostSyncs

needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")

#: Host reads per L-BFGS iteration with the strong-Wolfe line search, measured below on a
#: GPLVM: the Wolfe tests and the stopping rules compare scalars (module docstring of
#: ``training.lbfgs``), so they are inherent; the bound is asserted per iteration.
LBFGS_SYNCS_PER_ITERATION = 12


@pytest.fixture
def sync_free(monkeypatch):
    """The likelihood's GPU path (0-d device tensors, no float()) on the CPU."""
    monkeypatch.setattr(likelihood, "_sync_free", lambda tensor: True)


def test_nll_and_its_gradients_make_no_host_synchronisation(make_model, sync_free) -> None:
    model = make_model()
    model.nll_and_gradient()  # first call: any lazily built state
    with HostSyncs() as syncs:
        model.nll_and_gradient()
        model.nll().backward()
    assert syncs.count == 0, syncs.sites


def test_adam_fit_reads_back_only_every_sync_interval(make_model, sync_free,
                                                     monkeypatch) -> None:
    """Twelve Adam steps, read-back interval 5: no host read anywhere in the loop (steps,
    metric logging, hooks), and read-backs (one ``tolist`` each, not counted by the
    dispatch mode) only at steps 5, 10 and 12, each of all the buffered steps' metrics."""
    module = GPLVMLitModule(make_model(), optimizer=functools.partial(torch.optim.Adam,
                                                                      lr=0.01))
    trainer = Trainer(max_steps=12, sync_every_n_steps=5, enable_progress_bar=False)
    read_backs: list[tuple[int, int]] = []
    original = devices.read_back

    def spy(values):
        read_backs.append((trainer.global_step, len(values)))
        return original(values)

    monkeypatch.setattr(devices, "read_back", spy)

    def adam_step_counter(tensor: torch.Tensor) -> bool:
        # torch keeps Adam's step counters on the CPU on every device (unless capturable
        # or fused): reading one never waits for a GPU.
        return any(tensor is state.get("step") for optimizer in trainer.optimizers
                   for state in optimizer.state.values())

    with HostSyncs(ignore=adam_step_counter) as syncs:
        trainer.fit(module)
    assert trainer.global_step == 12
    assert syncs.count == 0, syncs.sites
    # Four metrics a step: the nll and the three kernel hyperparameters.
    assert read_backs == [(5, 5 * 4), (10, 5 * 4), (12, 2 * 4)]
    assert trainer.callback_metrics["train/nll"] == pytest.approx(
        float(module.model.nll().detach()), rel=1e-2)


def test_sync_interval_defaults(make_model) -> None:
    """``"auto"``: every step on the CPU and for L-BFGS; every ``DEVICE_SYNC_INTERVAL``
    steps for a first-order optimizer off the CPU (a ``meta`` module stands in for a GPU:
    only its parameters' device is read)."""
    adam = functools.partial(torch.optim.Adam, lr=0.01)
    cpu = Trainer(max_steps=1, enable_progress_bar=False)
    cpu.fit(GPLVMLitModule(make_model(), optimizer=adam))
    assert cpu.sync_interval == 1
    off_cpu = torch.nn.Linear(3, 1, device="meta")
    for optimizer, expected in ((adam, trainer_module.DEVICE_SYNC_INTERVAL),
                                (CompactLBFGS, 1), (torch.optim.LBFGS, 1)):
        trainer = Trainer(enable_progress_bar=False)
        trainer.optimizers = [optimizer(off_cpu.parameters())]
        assert trainer._sync_interval(off_cpu) == expected, optimizer
    assert Trainer(sync_every_n_steps=3)._sync_interval(off_cpu) == 3
    with pytest.raises(ValueError, match="sync_every_n_steps"):
        Trainer(sync_every_n_steps=0)


@pytest.mark.parametrize("form", ["compact", "dense"])
def test_lbfgs_host_reads_per_iteration_are_bounded(make_model, sync_free, monkeypatch,
                                                    form) -> None:
    model = make_model()
    params = list(model.parameters())
    optimizer = CompactLBFGS(params, lr=1.0, max_iter=20, history_size=100,
                             line_search_fn="strong_wolfe", inverse_hessian=form)
    read_backs = []
    original = devices.read_back
    monkeypatch.setattr(devices, "read_back",
                        lambda values: read_backs.append(len(values)) or original(values))

    def closure():
        loss, gradients = model.nll_and_gradient()
        for parameter in params:
            parameter.grad = gradients.get(parameter)
        return loss

    optimizer.step(closure)  # the first step (no curvature pairs yet)
    state = optimizer.state[params[0]]
    for _ in range(3):
        iterations, evaluations = state["n_iter"], state["func_evals"]
        read_backs.clear()
        with HostSyncs() as syncs:
            optimizer.step(closure)
        iterations = state["n_iter"] - iterations
        evaluations = state["func_evals"] - evaluations
        assert iterations >= 5
        reads = syncs.count + len(read_backs)
        print(f"L-BFGS step: {reads} host reads ({len(read_backs)} read_backs) in "
              f"{iterations} iterations, {evaluations} evaluations: "
              f"{reads / iterations:.2f} per iteration")
        # Inherent ones: one per closure call (the line search compares losses), one for
        # the descent test, one for the curvature pair, one for the stopping test.
        assert 4 * iterations <= reads <= LBFGS_SYNCS_PER_ITERATION * iterations, syncs.sites


@needs_cuda
def test_cuda_adam_steps_between_read_backs_do_not_synchronise(make_model) -> None:
    model = make_model().to("cuda")
    module = GPLVMLitModule(model, optimizer=functools.partial(torch.optim.Adam, lr=0.01))
    Trainer(max_steps=2, enable_progress_bar=False).fit(module)  # warm-up (kernels, state)
    trainer = Trainer(max_steps=6, sync_every_n_steps=6, enable_progress_bar=False)
    original = devices.read_back
    torch.cuda.synchronize()

    def read_back_allowed(values):
        torch.cuda.set_sync_debug_mode("default")
        try:
            return original(values)
        finally:
            torch.cuda.set_sync_debug_mode("error")

    devices.read_back = read_back_allowed
    torch.cuda.set_sync_debug_mode("error")
    try:
        trainer.fit(module)
    finally:
        torch.cuda.set_sync_debug_mode("default")
        devices.read_back = original
    assert trainer.global_step == 6
