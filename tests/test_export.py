"""Latent-space export and load: exact round trips, safe loading, clear errors."""

from __future__ import annotations

import io

import pytest
import torch

import motionlatent
from motionlatent.export import FORMAT_VERSION, export_latent_space, load_latent_space
from motionlatent.gplvm import GPLVM, DynamicsPrior, GaussianPrior, KernelBackConstraint
from motionlatent.training import GPLVMLitModule, ModelCheckpoint, Trainer


def data() -> torch.Tensor:
    t = torch.linspace(0, 2, 24, dtype=torch.float64)
    return torch.stack([torch.sin(2 * t), torch.cos(t), t**2 / 4, 0.1 * t], dim=1) * 3 + 1


def fitted(**kwargs) -> GPLVM:
    model = GPLVM(data(), 2, **kwargs)
    Trainer(max_steps=2, enable_progress_bar=False).fit(GPLVMLitModule(model))
    return model


VARIANTS = {
    "plain": {},
    "scaled": {"scale_data": True},
    "priors": {"prior": [GaussianPrior(2.0), DynamicsPrior()], "sequence_lengths": [10, 14]},
    "back_constrained": {"back_constraint": KernelBackConstraint()},
}


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_round_trip_predicts_bit_identically(variant, tmp_path) -> None:
    model = fitted(**VARIANTS[variant])
    path = export_latent_space(model, tmp_path / "space.pt", metadata={"robot": "puma560"})
    loaded = load_latent_space(path)
    Z = torch.randn(7, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        for got, want in zip(loaded.predict(Z), model.predict(Z), strict=True):
            assert torch.equal(got, want)
        assert torch.equal(loaded.confidence(Z), model.confidence(Z))
        assert torch.equal(loaded.reconstruct(), model.reconstruct())
        assert torch.equal(loaded.Z, model.Z)
        assert loaded.nll().item() == model.nll().item()
    assert torch.equal(loaded.project(data()[:3]), model.project(data()[:3]))
    assert loaded.sequence_lengths == model.sequence_lengths
    assert [type(p) for p in loaded.priors] == [type(p) for p in model.priors]
    assert loaded.metadata == {"robot": "puma560"}


def test_file_is_plain_data_with_versions_and_metadata(tmp_path) -> None:
    config = {"model": {"latent_dim": 2, "prior": None}, "seeds": [0, 1], "lr": 0.5}
    path = export_latent_space(
        fitted(),
        tmp_path / "a.pt",
        metadata={"robot": "planar3", "dataset": "grid", "config": config},
    )
    payload = torch.load(path, weights_only=True)  # no pickled code needed
    assert payload["format_version"] == FORMAT_VERSION
    assert payload["motionlatent_version"] == motionlatent.__version__
    assert payload["metadata"]["config"] == config
    assert set(payload["state_dict"]) >= {
        "Y",
        "data_mean",
        "data_scale",
        "latents",
        "raw_signal_variance",
    }
    # Re-exporting a loaded model keeps its metadata.
    again = export_latent_space(load_latent_space(path), tmp_path / "b.pt")
    assert load_latent_space(again).metadata["dataset"] == "grid"


def test_load_from_a_training_checkpoint(tmp_path) -> None:
    model = GPLVM(data(), 2)
    Trainer(
        max_steps=2, enable_progress_bar=False, callbacks=[ModelCheckpoint(dirpath=tmp_path)]
    ).fit(GPLVMLitModule(model))
    loaded = load_latent_space(tmp_path / "last.ckpt")
    assert torch.equal(loaded.Z, model.Z.detach())


def test_write_is_atomic(tmp_path, monkeypatch) -> None:
    path = export_latent_space(fitted(), tmp_path / "space.pt")
    before = path.read_bytes()

    def failing_save(obj, handle, *args, **kwargs):
        handle.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", failing_save)
    with pytest.raises(OSError, match="disk full"):
        export_latent_space(fitted(scale_data=True), path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["space.pt"]


def _payload(path) -> dict:
    return torch.load(path, weights_only=True)


def _save(payload: dict, path) -> None:
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    path.write_bytes(buffer.getvalue())


def test_bad_files_raise_clear_errors(tmp_path) -> None:
    good = export_latent_space(fitted(), tmp_path / "good.pt")
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        load_latent_space(tmp_path / "missing.pt")
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[: len(good.read_bytes()) // 2])
    with pytest.raises(ValueError, match="truncated or corrupt"):
        load_latent_space(truncated)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a torch file at all")
    with pytest.raises(ValueError, match="truncated or corrupt"):
        load_latent_space(garbage)

    payload = _payload(good)
    payload["format_version"] = FORMAT_VERSION + 1
    _save(payload, tmp_path / "future.pt")
    with pytest.raises(ValueError, match="format version 2"):
        load_latent_space(tmp_path / "future.pt")

    for corrupt in ("state", "settings"):
        payload = _payload(good)
        if corrupt == "state":
            payload["state_dict"]["latents"][0, 0] += 1.0  # silent corruption of one number
        else:
            payload["model"]["scale_data"] = True
        _save(payload, tmp_path / "flipped.pt")
        with pytest.raises(ValueError, match="checksum"):
            load_latent_space(tmp_path / "flipped.pt")

    from motionlatent.gplvm.serialization import checksum as _checksum

    payload = _payload(good)
    payload["model"]["latent_dim"] = 3  # settings that do not match the state
    payload["checksum"] = _checksum(payload["model"], payload["state_dict"])
    _save(payload, tmp_path / "mismatched.pt")
    with pytest.raises(ValueError, match="inconsistent"):
        load_latent_space(tmp_path / "mismatched.pt")

    payload = _payload(good)
    payload["model"]["prior"] = [{"_target_": "os.system", "command": "echo hi"}]
    payload["checksum"] = _checksum(payload["model"], payload["state_dict"])
    _save(payload, tmp_path / "hostile.pt")
    with pytest.raises(ValueError, match="unknown LatentPrior"):
        load_latent_space(tmp_path / "hostile.pt")

    _save({"format": "something.else", "format_version": 1}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="something.else"):
        load_latent_space(tmp_path / "other.pt")


def test_export_validation(tmp_path) -> None:
    with pytest.raises(TypeError, match="GPLVM"):
        export_latent_space(torch.nn.Linear(2, 2), tmp_path / "x.pt")
    with pytest.raises(TypeError, match=r"metadata\['config'\]\['fn'\]"):
        export_latent_space(fitted(), tmp_path / "x.pt", metadata={"config": {"fn": print}})
    assert not (tmp_path / "x.pt").exists()
