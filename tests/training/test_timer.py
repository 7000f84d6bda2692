"""Timer: a wall-time budget for a fit (Lightning's Timer), and fit_gplvm(max_time_s=...)."""

from __future__ import annotations

import pytest
import torch

from motionlatent.gplvm import GPLVM
from motionlatent.training import Callback, Timer, fit_gplvm


class _FakeTrainer:
    def __init__(self) -> None:
        self.should_stop = False
        self.global_step = 0


def test_timer_stops_at_the_first_read_back_past_its_budget() -> None:
    now = [100.0]
    timer = Timer(2.5, clock=lambda: now[0])
    trainer = _FakeTrainer()
    timer.on_train_start(trainer, None)
    for step in range(1, 10):  # each step takes one fake second
        now[0] += 1.0
        trainer.global_step = step
        timer.on_train_batch_end(trainer, None, None, None, 0)
        if trainer.should_stop:
            break
    assert trainer.global_step == 3  # 3 s >= 2.5 s; 2 s was not
    assert timer.stopped_step == 3


@pytest.mark.parametrize("bad", [0, -1.0, float("inf"), float("nan"), True, "10"])
def test_timer_rejects_a_budget_that_is_not_a_positive_number(bad) -> None:
    with pytest.raises(ValueError, match="duration_s"):
        Timer(bad)


def _model() -> GPLVM:
    generator = torch.Generator().manual_seed(0)
    t = torch.linspace(0, 1, 40, dtype=torch.float64)[:, None]
    Y = torch.cat([torch.sin(3 * t), torch.cos(2 * t), t], 1)
    Y = Y + 0.01 * torch.randn(Y.shape, generator=generator, dtype=torch.float64)
    return GPLVM(Y, 2)


def test_fit_gplvm_stops_at_its_time_budget_and_says_so(monkeypatch) -> None:
    # A clock that advances 1 s per reading: the 2.5 s budget runs out after at most three
    # step ends (fewer if something else reads the clock), long before the 500-step cap or
    # the plateau (min_rel_delta=0 never plateaus on a descending NLL).
    import motionlatent.training.callbacks as callbacks

    now = [0.0]

    def clock() -> float:
        now[0] += 1.0
        return now[0]

    class Steps(Callback):
        count = 0

        def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
            Steps.count = trainer.global_step

    monkeypatch.setattr(callbacks.time, "monotonic", clock)
    with pytest.warns(UserWarning, match="time budget max_time_s=2.5"):
        fit_gplvm(_model(), max_time_s=2.5, min_rel_delta=0.0, enable_progress_bar=False,
                  callbacks=[Steps()])
    assert 1 <= Steps.count <= 3


def test_fit_gplvm_rejects_a_bad_time_budget() -> None:
    with pytest.raises(ValueError, match="duration_s"):
        fit_gplvm(_model(), max_time_s=-5, enable_progress_bar=False)
