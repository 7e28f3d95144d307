"""The leaner training step (issue 18): channels-last layout, activation checkpointing and a
compiled graph change the cost of a step, never what it computes."""

import csv
import os
import subprocess
import sys

import pytest
import torch

from wasr import build_model
from wasr.data.synthetic import generate_scenes
from wasr.data.synthetic.writers import write_mastr
from wasr.errors import InputError
from wasr.models import Preprocess
from wasr.models.memory_format import channels_last
from wasr.training import lean
from wasr.training.config import load_config
from wasr.training.losses import wasr_loss
from wasr.training.module import WaSRTraining
from wasr.training.trainer import train


def batch(model, count=2, size=(64, 48)):
    frames = list(generate_scenes(5, count, size))
    image, imu = Preprocess(model.config, size)([f.image for f in frames], [f.horizon for f in frames])
    return image, imu, torch.stack([torch.from_numpy(f.semantic).long() for f in frames])


def gradients(model, image, imu, labels):
    model.zero_grad(set_to_none=True)
    loss = wasr_loss(model(image, imu), labels, model.config)["loss"]
    loss.backward()
    return loss.detach(), {n: p.grad.clone() for n, p in model.named_parameters()}


def twins(dtype=torch.float32, name="wasr_resnet18_imu"):
    torch.manual_seed(0)
    a = build_model(name).to(dtype).train()
    b = build_model(name).to(dtype).train()
    b.load_state_dict(a.state_dict())
    return a, b


# the stem, the stages in segments (ResNet-34's 3, 4, 6 and 3 blocks: 2 + 1, 2 + 2, 3 + 3, 2 + 1;
# ResNet-18's 2 blocks: one each), the decoder's stride-8 half and its FFM; batch norms in each of them
@pytest.mark.parametrize("model, parts, norms", [
    ("wasr_resnet34_imu", 11, ("backbone.bn1", "backbone.layer3.0.bn1", "backbone.layer3.5.bn2", "decoder.ffm1.bn1",
                                "decoder.ffm.bn1")),
    ("wasr_resnet18", 7, ("backbone.bn1", "backbone.layer4.1.bn2", "decoder.arm2.0.bn1", "decoder.ffm.bn1"))])
def test_checkpointing_gives_the_same_gradients_and_counts_each_batch_once(model, parts, norms):
    plain, checkpointed = twins(torch.float64, model)
    assert lean.checkpoint_model(checkpointed) == parts
    image, imu, labels = batch(plain)
    image = image.double()
    loss_a, grad_a = gradients(plain, image, imu, labels)
    loss_b, grad_b = gradients(checkpointed, image, imu, labels)
    assert torch.equal(loss_a, loss_b)
    assert grad_a.keys() == grad_b.keys()
    for name in grad_a:
        torch.testing.assert_close(grad_b[name], grad_a[name], rtol=1e-9, atol=1e-12, msg=name)
    # the recomputation in the backward pass leaves the running statistics as one forward pass does
    buffers_a, buffers_b = dict(plain.named_buffers()), dict(checkpointed.named_buffers())
    assert buffers_a.keys() == buffers_b.keys()
    for name in buffers_a:
        assert torch.equal(buffers_a[name], buffers_b[name]), name
    for norm in norms:
        assert int(buffers_b[f"{norm}.num_batches_tracked"]) == 1, norm
    assert checkpointed.state_dict().keys() == plain.state_dict().keys()  # the weights keep their names


def test_the_encoder_is_checkpointed_in_segments_of_about_the_square_root_of_a_stage():
    with torch.device("meta"):
        model = build_model("wasr_resnet101_imu")
    stages = [model.backbone.layer1, model.backbone.layer2, model.backbone.layer3, model.backbone.layer4]
    assert [[len(s) for s in lean._segments(stage)] for stage in stages] == [[2, 1], [2, 2], [5, 5, 5, 5, 3], [2, 1]]
    names = list(model.state_dict())
    assert lean.checkpoint_model(model) == 1 + 2 + 2 + 5 + 2 + 2  # the stem, the segments, decoder.fuse and .ffm
    assert list(model.state_dict()) == names


def test_checkpointed_blocks_run_as_before_in_evaluation():
    plain, checkpointed = twins()
    lean.checkpoint_model(checkpointed)
    image, imu, _ = batch(plain, 1)
    with torch.no_grad():
        torch.testing.assert_close(checkpointed.eval()(image, imu)["logits"], plain.eval()(image, imu)["logits"])


def test_channels_last_gives_the_same_loss_and_gradients():
    plain, nhwc = twins(torch.float64)
    channels_last(nhwc)
    assert nhwc.backbone.conv1.weight.is_contiguous(memory_format=torch.channels_last)
    image, imu, labels = batch(plain)
    image = image.double()
    loss_a, grad_a = gradients(plain, image, imu, labels)
    loss_b, grad_b = gradients(nhwc, lean.channels_last_input(image), imu, labels)
    torch.testing.assert_close(loss_b, loss_a, rtol=1e-10, atol=0)
    scale = max(g.abs().max() for g in grad_a.values())  # sums in another order: round-off of the largest
    for name in grad_a:
        torch.testing.assert_close(grad_b[name], grad_a[name], rtol=1e-7, atol=1e-9 * scale, msg=name)


def test_channels_last_takes_a_temporal_model_with_its_5d_convolution():
    with torch.device("meta"):
        model = channels_last(build_model("wasrt_mobilenet_v3"))
    five = [p for p in model.parameters() if p.ndim == 5]
    assert five and all(p.is_contiguous() for p in five)
    assert all(p.is_contiguous(memory_format=torch.channels_last) for p in model.parameters() if p.ndim == 4)


FREED = """
import os, torch
from wasr.training import lean
page = os.sysconf("SC_PAGE_SIZE")
def resident():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * page
torch.ones(6 * 2 ** 20).sum()  # a 24 MiB block freed: glibc raises its threshold to that
print(lean.map_large_allocations())
x = torch.ones(2 ** 22)  # 16 MiB
held = resident()
del x
print((held - resident()) / 2 ** 20)
"""


@pytest.mark.skipif(not os.path.exists("/proc/self/statm") or not hasattr(os, "confstr")
                    or "CS_GNU_LIBC_VERSION" not in os.confstr_names, reason="glibc on Linux only")
def test_large_allocations_go_back_to_the_system_when_freed():
    out = subprocess.run([sys.executable, "-c", FREED], capture_output=True, text=True, check=True).stdout.split()
    assert out[0] == "True"
    assert float(out[1]) > 15  # the 16 MiB tensor's memory, given back when it was freed


@pytest.fixture(scope="module")
def mastr(tmp_path_factory):
    return write_mastr(generate_scenes(3, 4, (64, 48)), tmp_path_factory.mktemp("lean") / "mastr")


def tiny(root, out, *extra):
    return load_config("cpu_smoke", [f"data.train.root={root}", "data.val=null", "data.size=[64,48]",
                                     "data.batch_size=2", f"output={out}", "trainer.progress=false",
                                     "trainer.epochs=4", "trainer.checkpoint_every_steps=0", "augment.recipe=none",
                                     "optim.lr=1e-3", *extra])


def losses(out):
    with open(out / "logs" / "metrics.csv") as f:
        return [float(r["train/loss"]) for r in csv.DictReader(f) if r.get("train/loss")]


def test_a_run_with_channels_last_and_checkpointing_trains(mastr, tmp_path):
    result = train(tiny(mastr, tmp_path / "run", "trainer.channels_last=true", "trainer.checkpointing=true"))
    seen = losses(tmp_path / "run")
    assert result.steps == 8 and len(seen) == 8
    assert all(torch.isfinite(torch.tensor(seen)))
    assert sum(seen[-3:]) < sum(seen[:3])  # 4 epochs over the same 4 frames: the loss falls
    build_model("wasr_resnet18_imu", weights=result.final_weights)  # the weights load into a plain model


def test_the_options_are_in_the_config_and_checked():
    t = load_config("cpu_smoke").trainer
    assert (t.channels_last, t.checkpointing, t.compile) == (False, False, False)
    with pytest.raises(InputError, match="trainer.compile"):
        load_config("cpu_smoke", ["trainer.compile=1"])
    with pytest.raises(InputError, match="trainer.checkpointing: segnet"):
        WaSRTraining(load_config("segnet", ["trainer.checkpointing=true", "model.backbone_weights=null"]))


def test_compile_compiles_the_model_in_place():
    module = WaSRTraining(load_config("cpu_smoke", ["trainer.compile=true"]))
    assert module.model._compiled_call_impl is not None
    assert "model.backbone.conv1.weight" in module.state_dict()  # no _orig_mod prefix in checkpoints
