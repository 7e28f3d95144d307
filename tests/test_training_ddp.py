"""Distributed training without GPUs: Lightning DDP on two CPU processes (gloo)."""

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from wasr.data.synthetic import generate_scenes
from wasr.data.synthetic.writers import write_mastr
from wasr.training.config import load_config
from wasr.training.plan import plan, poly


SCRIPT = Path(__file__).with_name("ddp_step.py")
# One thread per process in both runs, so that they compute alike (Lightning would otherwise give each process
# the CPUs over its node's devices: 1 thread on the two-device node, 2 on a node of one).
ONE_THREAD = {"OMP_NUM_THREADS": "1"}


def ranks(out: Path) -> tuple[dict, dict]:
    return tuple(torch.load(out / f"rank{r}.pt", weights_only=True) for r in (0, 1))


@pytest.fixture(scope="module")
def ddp_run(tmp_path_factory):
    """One epoch of 6 images on two CPU ranks of one node (tests/ddp_step.py): each rank's dump."""
    tmp_path = tmp_path_factory.mktemp("ddp")
    root = write_mastr(generate_scenes(4, 6, (64, 48)), tmp_path / "data")
    result = subprocess.run([sys.executable, str(SCRIPT), str(root), str(tmp_path / "out")],
                            capture_output=True, text=True, timeout=300, env={**os.environ, **ONE_THREAD})
    assert result.returncode == 0, result.stderr[-3000:]
    return *ranks(tmp_path / "out"), root


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def two_nodes(ddp_run, tmp_path_factory):
    """The same epoch on two "nodes" of one process each, started as torchrun or SLURM start them: NODE_RANK 0
    and 1, LOCAL_RANK 0, MASTER_ADDR 127.0.0.1 (gloo binds there)."""
    out = tmp_path_factory.mktemp("nodes")
    env = {**os.environ, **ONE_THREAD, "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(free_port()),
           "LOCAL_RANK": "0", "GLOO_SOCKET_IFNAME": "lo"}
    nodes = [subprocess.Popen([sys.executable, str(SCRIPT), str(ddp_run[2]), str(out), "2"], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env={**env, "NODE_RANK": str(rank)})
             for rank in (0, 1)]
    for node in nodes:
        _, err = node.communicate(timeout=300)
        assert node.returncode == 0, err[-3000:]
    return ranks(out)


def test_two_nodes_hold_the_same_weights_after_each_step_and_train_as_one_node_of_two_devices(ddp_run, two_nodes):
    node0, node1 = two_nodes
    assert (node0["num_nodes"], node0["world_size"], node1["world_size"]) == (2, 2, 2)
    assert len(node0["digests"]) == 3 and node0["digests"] == node1["digests"]  # after every step
    assert len(set(node0["digests"])) == 3  # and every step moved them
    one_node = ddp_run[0]
    assert (one_node["num_nodes"], one_node["world_size"]) == (1, 2)
    assert one_node["digests"] == ddp_run[1]["digests"] == node0["digests"]
    for key, value in one_node["state"].items():
        assert torch.equal(value, node0["state"][key]), key
    assert torch.equal(node0["rates"], one_node["rates"]) and node0["total"] == one_node["total"] == 3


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
