"""Distributed training without GPUs: Lightning DDP on two CPU processes (gloo)."""

import subprocess
import sys
from pathlib import Path

import torch

from wasr.data.synthetic import generate_scenes
from wasr.data.synthetic.writers import write_mastr


def test_ddp_ranks_agree_after_a_step_and_batch_norm_is_synchronised(tmp_path):
    root = write_mastr(generate_scenes(4, 6, (64, 48)), tmp_path / "data")
    script = Path(__file__).with_name("ddp_step.py")
    result = subprocess.run([sys.executable, str(script), str(root), str(tmp_path / "out")],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    rank0, rank1 = (torch.load(tmp_path / "out" / f"rank{r}.pt", weights_only=True) for r in (0, 1))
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
