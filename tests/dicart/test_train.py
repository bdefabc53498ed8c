from pathlib import Path

import pytest
import torch

from dicart.data import GenConfig, generate
from dicart.train import CheckpointError, TrainConfig, load_checkpoint, train


def test_training_runs_resumes_and_checkpoints_load_safely(tmp_path: Path) -> None:
    data = tmp_path / "data"
    generate(GenConfig("laptop", "val", samples=8, shard_size=8, n_points=128), data, workers=1)
    config = TrainConfig("laptop", epochs=1, batch=4, val_samples=4, val_reverse_steps=3)
    out = tmp_path / "run"
    model = train(config, data, data, out, log=lambda _: None)
    assert (out / "log.jsonl").read_text().count("\n") == 1
    train(
        TrainConfig("laptop", epochs=2, batch=4, val_samples=4, val_reverse_steps=3),
        data,
        data,
        out,
        log=lambda _: None,
    )
    assert (out / "log.jsonl").read_text().count("\n") == 2  # resumed at epoch 1, epoch 0 not redone
    net, cfg, _ = load_checkpoint(model)
    assert cfg.category == "laptop" and net.config.n_parts == 2
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a usable DICArt checkpoint"):
        load_checkpoint(bad)
    evil = tmp_path / "evil.pt"
    torch.save({"state_dict": {}, "config": "{}", "payload": object()}, evil)  # arbitrary objects need unpickling
    with pytest.raises(CheckpointError):
        load_checkpoint(evil)
    with pytest.raises(CheckpointError, match="another configuration"):
        train(
            TrainConfig("laptop", epochs=3, batch=8, val_samples=4, val_reverse_steps=3),
            data,
            data,
            out,
            log=lambda _: None,
        )
