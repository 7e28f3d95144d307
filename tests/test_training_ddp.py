"""Distributed training without GPUs: Lightning DDP on two CPU processes (gloo)."""

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from wasr.data.synthetic import generate_scenes
from wasr.data.synthetic.writers import write_mastr
from wasr.training.config import load_config
from wasr.training.plan import plan, poly


@pytest.fixture(scope="module")
def ddp_run(tmp_path_factory):
    """One epoch of 6 images on two CPU ranks (tests/ddp_step.py): each rank's dump."""
    tmp_path = tmp_path_factory.mktemp("ddp")
    root = write_mastr(generate_scenes(4, 6, (64, 48)), tmp_path / "data")
    script = Path(__file__).with_name("ddp_step.py")
    result = subprocess.run([sys.executable, str(script), str(root), str(tmp_path / "out")],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    rank0, rank1 = (torch.load(tmp_path / "out" / f"rank{r}.pt", weights_only=True) for r in (0, 1))
    return rank0, rank1, root


def test_ddp_ranks_agree_after_training_and_batch_norm_is_synchronised(ddp_run):
    rank0, rank1, _ = ddp_run
    assert rank0["batchnorm_types"] == ["AllReduceBatchNorm2d"]
    before = __import__("wasr").build_model("wasr_resnet18_imu").state_dict()
    moved = 0
    for key, value in rank0["state"].items():
        assert torch.equal(value, rank1["state"][key]), key  # gradients were averaged across the ranks
        moved += not torch.equal(value, before[key]) if value.is_floating_point() else 0
    assert moved > 0  # the step changed the weights
    # each rank saw different images; equal running statistics mean they were computed together
    stats = [k for k in rank0["state"] if k.endswith("running_mean")]
    assert stats and all(torch.equal(rank0["state"][k], rank1["state"][k]) for k in stats)


def test_under_ddp_the_per_step_decay_reaches_its_end(ddp_run):
    """6 images, 2 ranks, batch 1: 3 steps per rank; the schedule counts those, not 6."""
    rank0, rank1, root = ddp_run
    assert rank0["total"] == rank1["total"] == 3
    expected = torch.tensor([[rate * poly(step, 3, 0.9) for rate in (1e-4, 1e-3, 2e-3)] for step in range(3)],
                            dtype=torch.float64)
    for rank in (rank0, rank1):
        assert torch.allclose(rank["rates"].double(), expected, rtol=1e-12)  # last step: 1e-4 * (1/3) ** 0.9
    config = load_config(None, [f"data.train.root={root}", "data.batch_size=1", "optim.schedule=step",
                                "trainer.epochs=1", "model.backbone_weights=null"])
    assert plan(config, 6, world_size=2).steps == rank0["total"]  # --print-config predicts it
