"""The likelihood's sync-free path (what runs on a GPU) and CUDA runs of the GPLVM.

The sync-free path keeps every scalar on the device; it is forced on the CPU here and must
give the CPU path's numbers. The CUDA tests need a GPU and skip without one.
"""

from __future__ import annotations

import pytest
import torch

from motionlatent.gplvm import GPLVM, DynamicsPrior, likelihood

F64 = torch.float64
needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")


def _model(prior=None) -> GPLVM:
    g = torch.Generator().manual_seed(3)
    t = torch.linspace(0, 3, 40, dtype=F64)
    Y = torch.stack([t.sin(), t.cos(), 0.3 * t], 1) + 0.01 * torch.randn(40, 3, generator=g,
                                                                            dtype=F64)
    return GPLVM(Y, 2, prior=prior, sequence_lengths=[40] if prior else None)


def _value_and_gradients(model: GPLVM) -> tuple[torch.Tensor, list[torch.Tensor]]:
    model.zero_grad()
    value = model.nll()
    value.backward()
    return value.detach(), [p.grad.clone() for p in model.parameters()]


@pytest.mark.parametrize("prior", [None, DynamicsPrior()], ids=["data term", "with prior"])
def test_sync_free_path_gives_the_cpu_numbers(monkeypatch, prior) -> None:
    model = _model(prior)
    value, gradients = _value_and_gradients(model)
    closed = model.nll_and_gradient() if prior is None else None
    monkeypatch.setattr(likelihood, "_sync_free", lambda tensor: True)
    sync_free_value, sync_free_gradients = _value_and_gradients(model)
    assert isinstance(sync_free_value, torch.Tensor)
    torch.testing.assert_close(sync_free_value, value, rtol=1e-12, atol=0)
    for a, b in zip(sync_free_gradients, gradients, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-9)
    if closed is not None:
        again = model.nll_and_gradient()
        torch.testing.assert_close(again[0], closed[0], rtol=1e-12, atol=0)
        for parameter, gradient in closed[1].items():
            torch.testing.assert_close(again[1][parameter], gradient, rtol=1e-9, atol=1e-9)


def test_sync_free_path_marks_a_failed_factorisation_nan(monkeypatch) -> None:
    monkeypatch.setattr(likelihood, "_sync_free", lambda tensor: True)
    K = torch.tensor([[1.0, 2.0], [2.0, 1.0]], dtype=F64)  # indefinite
    assert torch.isnan(likelihood.gaussian_nll(K, torch.ones(2, 1, dtype=F64)))


@needs_cuda
def test_cuda_evaluation_makes_no_host_synchronisation() -> None:
    model = _model().to("cuda")
    model.nll_and_gradient()  # warm-up: the first call may set up kernels
    torch.cuda.synchronize()
    torch.cuda.set_sync_debug_mode("error")
    try:
        value, _ = model.nll_and_gradient()
        model.nll().backward()
    finally:
        torch.cuda.set_sync_debug_mode("default")
    cpu = _model()
    torch.testing.assert_close(value.cpu(), cpu.nll_and_gradient()[0], rtol=1e-10, atol=0)


@needs_cuda
def test_cuda_fit_matches_the_cpu_fit() -> None:
    from motionlatent.training import fit_gplvm

    cpu, gpu = _model(), _model()
    fit_gplvm(cpu, max_steps=5, enable_progress_bar=False)
    fit_gplvm(gpu, max_steps=5, enable_progress_bar=False, device="cuda")
    assert gpu.Z.device.type == "cuda"
    torch.testing.assert_close(gpu.Z.detach().cpu(), cpu.Z.detach(), rtol=1e-6, atol=1e-6)
