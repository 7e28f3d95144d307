"""The published network's function: parity with the fixtures and an independent reference."""

import pytest
import torch

import wasr
from functional_reference import wasr_reference
from reference import PUBLISHED, parity_fixture, relative_error, seeded_state_dict


def aux_statistics(aux: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    per_channel = aux.double().transpose(0, 1).flatten(1)
    return per_channel.mean(1), per_channel.std(1)


@pytest.fixture(scope="module", params=PUBLISHED)
def published(request, tmp_path_factory):
    """(name, path of a published-style .pth with the seeded weights) per variant."""
    name = request.param
    path = tmp_path_factory.mktemp("published") / f"{name}.pth"
    torch.save(seeded_state_dict(name), path)
    return name, path


@torch.inference_mode()
def test_published_checkpoint_reproduces_the_fixture_logits(published):
    name, path = published
    fixture = parity_fixture(name)
    model = wasr.build_model(name, weights=path).eval()
    out = model(torch.from_numpy(fixture["image"]), torch.from_numpy(fixture["imu_mask"]))
    assert out["logits"].dtype == torch.float32
    assert relative_error(out["logits"], fixture["logits"]) < 1e-4
    mean, std = aux_statistics(out["aux"])
    assert relative_error(mean, fixture["aux_channel_mean"]) < 1e-4
    assert relative_error(std, fixture["aux_channel_std"]) < 1e-4


@torch.inference_mode()
def test_parity_fails_for_a_slipped_architecture(published):
    """The check has teeth: other weights (salt 1) are far off the salt-0 fixture."""
    name, _ = published
    fixture = parity_fixture(name)
    model = wasr.build_model(name).eval()
    model.load_state_dict(seeded_state_dict(name, salt=1))
    out = model(torch.from_numpy(fixture["image"]), torch.from_numpy(fixture["imu_mask"]))
    assert relative_error(out["logits"], fixture["logits"]) > 1e-2


@pytest.mark.parametrize("name", ["wasr_resnet50", "wasr_resnet50_imu"])
@torch.inference_mode()
def test_functional_reference_reproduces_the_fixture(name):
    fixture = parity_fixture(name)
    out = wasr_reference(seeded_state_dict(name), torch.from_numpy(fixture["image"]),
                         torch.from_numpy(fixture["imu_mask"]))
    assert relative_error(out["logits"], fixture["logits"]) < 1e-6


def tilted_mask(batch: int, height: int, width: int, slope: float) -> torch.Tensor:
    rows = torch.arange(height).view(1, -1, 1)
    cols = torch.arange(width).view(1, 1, -1)
    return (rows > height * 0.4 + slope * (cols - width / 2)).to(torch.uint8).expand(batch, -1, -1)


@pytest.mark.parametrize("name,salt,batch,height,width", [
    ("wasr_resnet50_imu", 7, 2, 136, 200),
    ("wasr_resnet50", 11, 1, 104, 152),
    ("wasr_resnet101_imu", 3, 1, 96, 128),
])
@torch.inference_mode()
def test_other_salts_and_sizes_match_the_reference(tmp_path, name, salt, batch, height, width):
    state = seeded_state_dict(name, salt)
    path = tmp_path / "published.pth"
    torch.save({"model": state}, path)  # the other published container
    model = wasr.build_model(name, weights=path).eval()
    image = torch.randn(batch, 3, height, width, generator=torch.Generator().manual_seed(salt))
    mask = tilted_mask(batch, height, width, slope=-0.07)
    out = model(image, mask)
    ref = wasr_reference(state, image, mask)
    assert out["logits"].shape == (batch, 3, height // 4, width // 4)
    assert relative_error(out["logits"], ref["logits"]) < 1e-4
    assert relative_error(out["aux"], ref["aux"]) < 1e-4
