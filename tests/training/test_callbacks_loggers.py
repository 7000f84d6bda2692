"""EarlyStopping, ModelCheckpoint, the progress bar and the CSV/JSON loggers."""

from __future__ import annotations

import csv
import json
import math
from types import SimpleNamespace

import pytest
import torch

from motionlatent.training import (
    CSVLogger,
    EarlyStopping,
    GPLVMLitModule,
    JSONLogger,
    ModelCheckpoint,
    ProgressLog,
    TensorBoardLogger,
    TQDMProgressBar,
    Trainer,
)


def run_stopping(callback: EarlyStopping, values: list[float]) -> int | None:
    """Feed ``values`` as the monitored metric, step by step; the step it stopped at."""
    trainer = SimpleNamespace(callback_metrics={}, global_step=0, should_stop=False)
    for value in values:
        trainer.global_step += 1
        trainer.callback_metrics["train/nll"] = value
        callback.on_train_batch_end(trainer, None, None, None, 0)
        if trainer.should_stop:
            return trainer.global_step
    return None


def test_early_stopping_on_relative_plateau() -> None:
    # Relative improvements: 1e-2, 1e-3, then 5e-10 three times (below 1e-9).
    values = [-1000.0, -1010.0, -1011.01]
    for _ in range(3):
        values.append(values[-1] * (1 + 5e-10))
    values.append(-2000.0)  # would improve a lot, but the run has stopped
    assert run_stopping(EarlyStopping(min_rel_delta=1e-9, patience=3), values) == 6
    assert run_stopping(EarlyStopping(min_rel_delta=1e-9, patience=4), values) is None
    # The same curve at 1e6 times the scale stops at the same step: the test is relative.
    assert run_stopping(EarlyStopping(patience=3), [v * 1e6 for v in values]) == 6


def test_early_stopping_treats_increases_as_no_improvement() -> None:
    assert run_stopping(EarlyStopping(patience=3), [10.0, 5.0, 6.0, 7.0, 8.0]) == 5
    assert run_stopping(EarlyStopping(patience=3), [10.0, 5.0, 6.0, 5.5, 5.2]) is None
    assert run_stopping(EarlyStopping(patience=2, mode="max"), [1.0, 2.0, 1.5, 1.4]) == 4
    assert run_stopping(EarlyStopping(patience=5), [1.0, math.nan]) == 2
    stopping = EarlyStopping(patience=5)
    run_stopping(stopping, [3.0, 2.0, 2.0])
    restored = EarlyStopping(patience=5)
    restored.load_state_dict(stopping.state_dict())
    assert (restored.previous, restored.wait) == (2.0, 1)
    with pytest.raises(KeyError, match="not logged"):
        EarlyStopping(monitor="val/loss").on_train_batch_end(
            SimpleNamespace(callback_metrics={"train/nll": 1.0}, global_step=1),
            None,
            None,
            None,
            0,
        )
    with pytest.raises(ValueError, match="patience"):
        EarlyStopping(patience=0)


def test_early_stopping_ends_a_gplvm_fit_at_convergence(make_model) -> None:
    stopping = EarlyStopping(min_rel_delta=1e-9)
    trainer = Trainer(max_steps=500, callbacks=[stopping], enable_progress_bar=False)
    trainer.fit(GPLVMLitModule(make_model(latent_dim=1)))
    assert stopping.stopped_step is not None and trainer.global_step < 500


def test_model_checkpoint_keeps_best_and_last(make_model, tmp_path) -> None:
    checkpoint = ModelCheckpoint(dirpath=tmp_path, every_n_steps=2)
    trainer = Trainer(max_steps=5, callbacks=[checkpoint], enable_progress_bar=False)
    trainer.fit(GPLVMLitModule(make_model()))
    last = torch.load(tmp_path / "last.ckpt", weights_only=True)
    best = torch.load(tmp_path / "best.ckpt", weights_only=True)
    assert last["global_step"] == 5
    assert checkpoint.best_model_score == trainer.callback_metrics["train/nll"]
    # L-BFGS never increases the NLL, so the best checkpoint is the latest check.
    assert best["global_step"] == 5
    assert checkpoint.best_model_path == str(tmp_path / "best.ckpt")
    assert not list(tmp_path.glob("*.tmp"))  # atomic writes leave no temporary files


def test_model_checkpoint_default_directory(make_model, tmp_path) -> None:
    trainer = Trainer(
        max_steps=1,
        callbacks=[ModelCheckpoint()],
        default_root_dir=tmp_path,
        enable_progress_bar=False,
    )
    trainer.fit(GPLVMLitModule(make_model()))
    assert (tmp_path / "checkpoints" / "last.ckpt").is_file()


def test_progress_bar_reports_steps(make_model, capsys) -> None:
    trainer = Trainer(max_steps=2, callbacks=[TQDMProgressBar()])
    trainer.fit(GPLVMLitModule(make_model()))
    assert "nll" in capsys.readouterr().err
    assert sum(isinstance(c, TQDMProgressBar) for c in trainer.callbacks) == 1


def test_csv_and_json_loggers_write_the_loss_curve(make_model, tmp_path) -> None:
    loggers = [CSVLogger(tmp_path), JSONLogger(tmp_path)]
    trainer = Trainer(max_steps=4, logger=loggers, enable_progress_bar=False)
    trainer.fit(GPLVMLitModule(make_model()))
    with open(tmp_path / "metrics.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [int(r["step"]) for r in rows] == [1, 2, 3, 4]
    nll = [float(r["train/nll"]) for r in rows]
    assert nll == sorted(nll, reverse=True)
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert data["status"] == "success"
    assert [r["train/nll"] for r in data["metrics"]] == pytest.approx(nll, rel=1e-15)
    assert "optimizer" in data["hyperparameters"]
    assert json.loads((tmp_path / "hparams.json").read_text())["status"] == "success"


def test_one_logger_numbers_the_fits_it_serves(make_model, tmp_path) -> None:
    logger = CSVLogger(tmp_path)
    for steps in (2, 3):
        Trainer(max_steps=steps, logger=logger, enable_progress_bar=False).fit(
            GPLVMLitModule(make_model()))
    with open(tmp_path / "metrics.csv", newline="") as handle:
        rows = [(int(r["fit"]), int(r["step"])) for r in csv.DictReader(handle)]
    assert rows == [(1, 1), (1, 2), (2, 1), (2, 2), (2, 3)]


def test_progress_log_writes_lines_without_a_terminal(make_model, caplog) -> None:
    import logging

    with caplog.at_level(logging.INFO, logger="motionlatent.training.callbacks"):
        Trainer(max_steps=3, callbacks=[ProgressLog(interval=1e-9, name="toy")],
                enable_progress_bar=False).fit(GPLVMLitModule(make_model()))
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("toy:")]
    assert lines[0] == "toy: started at step 0 of at most 3"
    assert [line.split(",")[0] for line in lines[1:-1]] == ["toy: step 1/3", "toy: step 2/3",
                                                         "toy: step 3/3"]
    assert lines[-1].startswith("toy: ended at step 3, nll ")
    with pytest.raises(ValueError, match="interval"):
        ProgressLog(interval=0)


def test_tensorboard_logger_writes_events(make_model, tmp_path) -> None:
    pytest.importorskip("tensorboard", reason="TensorBoardLogger needs tensorboard (optional)")
    logger = TensorBoardLogger(tmp_path / "tb")
    Trainer(max_steps=2, logger=logger, enable_progress_bar=False).fit(
        GPLVMLitModule(make_model()))
    assert [r["step"] for r in logger.rows] == [1, 2]
    assert any(p.name.startswith("events.out.tfevents") for p in (tmp_path / "tb").iterdir())


def test_loggers_write_growing_columns_and_non_finite_values(tmp_path) -> None:
    logger = CSVLogger(tmp_path, filename="log.csv")
    logger.log_metrics({"a": 1.0}, step=1)
    logger.log_metrics({"a": 2.0, "b": math.inf}, step=2)
    logger.save()
    assert (tmp_path / "log.csv").read_text().splitlines() == [
        "fit,step,a,b", "1,1,1.0,", "1,2,2.0,inf"]
    json_logger = JSONLogger(tmp_path)
    json_logger.log_metrics({"a": math.nan}, step=1)
    json_logger.finalize("failed")
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert data == {"hyperparameters": {}, "status": "failed",
                    "metrics": [{"fit": 1, "step": 1, "a": None}]}
