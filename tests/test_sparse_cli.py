"""The sparse presets through the app: a fit, its outputs, and the export loading back sparse."""

from __future__ import annotations

import pytest
import torch

from motionlatent import load_latent_space
from motionlatent.gplvm import SparseGPLVM, StochasticSparseGPLVM

# Short fits on purpose: the "stopped at max_steps" advice is not what these tests check.
pytestmark = pytest.mark.filterwarnings("ignore:GPLVM fit stopped at max_steps")

TINY = ["experiment=puma_parallel", "dataset.num_steps=30", "dataset.num_reaches=5",
        "dataset.spacing=0.075", "model.num_inducing=40", "plots=false"]


@pytest.mark.parametrize(
    "overrides, model_cls",
    [
        (["model=sparse_gplvm", "trainer.max_steps=10"], SparseGPLVM),
        (["model=sparse_gplvm_stochastic", "model.batch_size=50", "trainer=adam_stochastic",
          "trainer.max_steps=30"], StochasticSparseGPLVM),
        (["model=sparse_gplvm_stochastic", "model.batch_size=50", "trainer=adam_stochastic",
          "model.natural_gradient_lr=0.2", "trainer.max_steps=30"], StochasticSparseGPLVM),
    ],
)
def test_sparse_presets_run_from_the_app(compose_app, tmp_path, overrides, model_cls):
    from motionlatent.cli.app import run

    cfg = compose_app([*TINY[:1], *overrides, *TINY[1:]])
    torch.set_num_threads(1)
    metrics, result = run(cfg, tmp_path, "puma_parallel")
    assert type(result.model) is model_cls and result.model.num_inducing == 40
    assert metrics["reconstruction"]["joint"]["mean"] is not None
    loaded = load_latent_space(tmp_path / "latent_space.pt")
    assert type(loaded) is model_cls
    assert loaded.config == result.model.config  # natural_gradient_lr included
    Z = result.model.Z.detach()[:5]
    with torch.no_grad():
        torch.testing.assert_close(loaded.predict(Z)[0], result.model.predict(Z)[0],
                                   rtol=0, atol=0)
