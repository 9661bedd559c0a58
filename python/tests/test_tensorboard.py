"""TensorBoard's own reader finds a Pendulum run's `train.csv` in its event file."""
import csv
import math

import pytest
from tensorboard.backend.event_processing import event_accumulator  # in the [test] extras


def test_event_file_holds_train_csv_under_cleanrl_tags(cli, tmp_path):
    out = tmp_path / "run"
    cli("train", "--env", "pendulum", "--steps", 3000, "--set", "eval_every=1000", "--out", out)
    agent = out / "seed_0"
    acc = event_accumulator.EventAccumulator(str(agent), size_guidance={event_accumulator.SCALARS: 0})
    acc.Reload()
    with open(agent / "train.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 15  # 3000 steps, episodes of 200
    returns = acc.Scalars("charts/episodic_return")
    assert [e.step for e in returns] == [int(r["step"]) for r in rows]
    assert [e.value for e in returns] == pytest.approx([float(r["return"]) for r in rows], rel=1e-6)
    losses = [(int(r["step"]), float(r["qf_loss"])) for r in rows if not math.isnan(float(r["qf_loss"]))]
    logged = acc.Scalars("losses/qf_loss")  # NaN before the first update is a gap
    assert [e.step for e in logged] == [s for s, _ in losses]
    assert [e.value for e in logged] == pytest.approx([v for _, v in losses], rel=1e-6)
    assert len(acc.Scalars("charts/SPS")) == len(rows)
    with open(agent / "validation.csv") as f:
        validation = list(csv.DictReader(f))
    assert [e.step for e in acc.Scalars("eval/mean_return")] == [int(r["step"]) for r in validation]
    assert len(validation) == 3


def test_no_tensorboard_writes_no_event_file(cli, tmp_path):
    out = tmp_path / "run"
    cli("train", "--env", "pendulum", "--steps", 400, "--no-tensorboard", "--out", out)
    assert (out / "seed_0" / "train.csv").exists()
    assert not list((out / "seed_0").glob("*tfevents*"))
