"""The model contract: inputs, outputs, errors, and the building blocks."""

import pytest
import torch
import torch.nn.functional as F

import wasr
from wasr.models.blocks import ASPPv2, AttentionRefinementModule, FeatureFusionModule
from wasr.models.encoders import ResNetEncoder


@pytest.fixture(scope="module")
def imu_model():
    torch.manual_seed(0)
    return wasr.build_model("wasr_resnet18_imu").eval()


def horizon(batch, height, width, row):
    mask = torch.zeros(batch, height, width, dtype=torch.uint8)
    mask[:, row:] = 1
    return mask


@pytest.mark.parametrize("name", ["wasr_resnet18", "wasr_resnet18_imu", "wasr_resnet34_imu"])
@torch.inference_mode()
def test_outputs_are_stride4_logits_and_stride8_aux(name):
    model = wasr.build_model(name).eval()
    out = model(torch.randn(2, 3, 96, 160), horizon(2, 96, 160, 40))
    assert set(out) == {"logits", "aux", "state"} and out["state"] is None
    assert out["logits"].shape == (2, 3, 24, 40)
    assert out["aux"].shape == (2, model.backbone.channels["aux"], 12, 20)
    assert torch.isfinite(out["logits"]).all()


@pytest.mark.parametrize("arch", ["resnet18", "resnet34", "resnet50", "resnet101"])
def test_encoders_have_output_stride_8(arch):
    with torch.device("meta"):
        encoder = ResNetEncoder(arch)
        features = encoder(torch.empty(1, 3, 384, 512))
    assert {k: tuple(v.shape[1:]) for k, v in features.items()} == {
        k: (c, 96, 128) if k == "skip1" else (c, 48, 64) for k, c in encoder.channels.items()}
    dilated = [m for stage in (encoder.layer3, encoder.layer4) for m in stage.modules()
               if isinstance(m, torch.nn.Conv2d)]
    assert all(conv.stride == (1, 1) for conv in dilated)
    assert encoder.layer3[-1].conv2.dilation == (2, 2)
    assert encoder.layer4[0].conv2.dilation == (2, 2)
    assert encoder.layer4[-1].conv2.dilation == (4, 4)


@torch.inference_mode()
def test_mask_dtypes_and_layouts_agree(imu_model):
    image = torch.randn(1, 3, 64, 96)
    mask = horizon(1, 64, 96, 29)
    ref = imu_model(image, mask)["logits"]
    for variant in (mask.bool(), mask.float(), mask[:, None]):
        assert torch.equal(imu_model(image, variant)["logits"], ref)
    assert not torch.allclose(imu_model(image, horizon(1, 64, 96, 10))["logits"], ref)


@torch.inference_mode()
def test_plain_model_ignores_the_mask():
    model = wasr.build_model("wasr_resnet18").eval()
    image = torch.randn(1, 3, 64, 64)
    assert torch.equal(model(image)["logits"], model(image, horizon(1, 64, 64, 20))["logits"])


def test_imu_model_without_mask_says_what_to_do(imu_model):
    with pytest.raises(ValueError, match=r"wasr_resnet18_imu needs imu_mask.*use 'wasr_resnet18'.*wasr\.geometry\.horizon_mask.*`wasr horizon`"):
        imu_model(torch.randn(1, 3, 64, 64))


def test_mask_of_the_wrong_size_is_refused(imu_model):
    with pytest.raises(ValueError, match=r"imu_mask has shape \(1, 32, 64\); the image needs \(1, 64, 64\)"):
        imu_model(torch.randn(1, 3, 64, 64), horizon(1, 32, 64, 10))


def test_sizes_not_multiple_of_8_name_the_sizes_that_work(imu_model):
    with pytest.raises(ValueError, match=r"input size 383x500 .*multiples of 8.*height of 376 or 384 and a width of 496 or 504"):
        imu_model(torch.randn(1, 3, 383, 500), horizon(1, 383, 500, 100))


def test_wrong_channel_count_is_refused(imu_model):
    with pytest.raises(ValueError, match=r"expects a normalised B x 3 x H x W image tensor, got shape \(1, 4, 64, 64\)"):
        imu_model(torch.randn(1, 4, 64, 64), horizon(1, 64, 64, 10))


@pytest.mark.parametrize("name", ["wasr_resnet18", "wasr_resnet18_imu"])
def test_training_with_batch_size_1_runs_and_leaves_pooled_bn_stats(name):
    torch.manual_seed(1)
    model = wasr.build_model(name).train()
    arm_stats = model.decoder.arm1.bn1.running_mean.clone()
    stem_stats = model.backbone.bn1.running_mean.clone()
    out = model(torch.randn(1, 3, 64, 64), horizon(1, 64, 64, 30))
    out["logits"].square().mean().backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)
    assert model.decoder.arm1.conv1.weight.grad.abs().sum() > 0
    assert torch.equal(model.decoder.arm1.bn1.running_mean, arm_stats)
    assert not torch.equal(model.backbone.bn1.running_mean, stem_stats)
    model(torch.randn(2, 3, 64, 64), horizon(2, 64, 64, 30))  # batch 2 uses batch statistics
    assert not torch.equal(model.decoder.arm1.bn1.running_mean, arm_stats)


@torch.inference_mode()
def test_arm_is_channel_attention():
    torch.manual_seed(2)
    arm = AttentionRefinementModule(4).eval()
    x = torch.randn(2, 4, 5, 6)
    w = torch.sigmoid(arm.bn1(arm.conv1(x.mean((2, 3), keepdim=True))))
    assert torch.allclose(arm(x), x * w, atol=1e-6)
    last = AttentionRefinementModule(4, last=True).eval()
    last.load_state_dict(arm.state_dict())
    assert torch.allclose(last(x), (x * w).mean((2, 3), keepdim=True) * x * w, atol=1e-6)


@torch.inference_mode()
def test_ffm_upsamples_the_small_map_with_nearest_and_concatenates_big_first():
    torch.manual_seed(3)
    ffm = FeatureFusionModule(2, 3, 4).eval()
    big, small = torch.randn(1, 2, 8, 10), torch.randn(1, 3, 4, 5)
    up = small.repeat_interleave(2, 2).repeat_interleave(2, 3)
    u = F.relu(ffm.bn1(ffm.conv1(torch.cat([big, up], 1))))
    w = torch.sigmoid(ffm.conv3(ffm.conv2(u.mean((2, 3), keepdim=True))))
    assert torch.allclose(ffm(big, small), u + u * w, atol=1e-6)


@torch.inference_mode()
def test_aspp_sums_dilated_branches():
    torch.manual_seed(4)
    aspp = ASPPv2(3, (1, 2), 2)
    x = torch.randn(1, 3, 9, 9)
    expected = sum(F.conv2d(x, seq[0].weight, seq[0].bias, padding=r, dilation=r)
                   for seq, r in zip(aspp.convs, (1, 2)))
    assert torch.allclose(aspp(x), expected, atol=1e-6)
