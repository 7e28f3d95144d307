"""The WaSR losses against values computed by hand (WASR_SPEC.md section 7)."""

import math

import numpy as np
import pytest
import torch

from wasr.models import get_config
from wasr.training.losses import focal_loss, l2_penalty, one_hot, separation_loss, wasr_loss

CARD = get_config("wasr_resnet18")
IDS = (CARD.ids_counted_as("water"), CARD.ids_counted_as("obstacle"))  # (1,), (0,)

UNIFORM = -math.log(1 / 3 + 1e-9) * (2 / 3) ** 2  # focal loss of a pixel at p = 1/3


def test_one_hot_zeroes_every_ignore_value():
    labels = torch.tensor([[[0, 1, 2, 4, 255]]])
    hot = one_hot(labels, 3)
    assert hot.shape == (1, 3, 1, 5)
    assert hot[0, :, 0].T.tolist() == [[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 0], [0, 0, 0]]


def test_focal_loss_of_uniform_logits_and_the_two_ignore_conventions():
    logits = torch.zeros(1, 3, 2, 2)
    labels = torch.tensor([[[0, 1, 4, 4], [2, 1, 255, 255]] * 2]).reshape(1, 4, 4)  # half ignored
    assert focal_loss(logits, labels).item() == pytest.approx(UNIFORM / 2, rel=1e-6)
    assert focal_loss(logits, labels, normalization="labelled_pixels").item() == pytest.approx(UNIFORM, rel=1e-6)
    with pytest.raises(ValueError, match="normalization must be one of"):
        focal_loss(logits, labels, normalization="mean")


def test_focal_loss_of_one_pixel_by_hand():
    scores = np.array([2.0, 0.0, -1.0])
    p = np.exp(scores) / np.exp(scores).sum()
    expected = -math.log(p[1] + 1e-9) * (1 - p[1]) ** 2
    logits = torch.tensor(scores, dtype=torch.float32).reshape(1, 3, 1, 1)
    labels = torch.ones(1, 4, 4, dtype=torch.long)  # water everywhere; logits upsampled 1x1 -> 4x4
    assert focal_loss(logits, labels).item() == pytest.approx(expected, rel=1e-6)
    assert focal_loss(logits, labels, gamma=0.0).item() == pytest.approx(-math.log(p[1]), rel=1e-6)


def test_all_ignore_batch_gives_zero_loss_and_zero_gradient():
    logits = torch.randn(2, 3, 3, 4, requires_grad=True)
    labels = torch.full((2, 12, 16), 255)
    for normalization in ("all_pixels", "labelled_pixels"):
        loss = focal_loss(logits, labels, normalization=normalization)
        loss.backward()
        assert loss.item() == 0.0 and torch.isfinite(logits.grad).all() and logits.grad.abs().max() == 0
        logits.grad = None


def separation_by_hand(x, labels):
    """The spec's formula in NumPy, one channel at a time, masks at feature size."""
    water, obstacle = (labels == 1).astype(float), (labels == 0).astype(float)
    n_w, n_o = max(water.sum(), 1), obstacle.sum()
    losses = []
    for c in range(x.shape[1]):
        xc = x[:, c]
        mu = (water * xc).sum() / n_w
        var = ((water * xc - water * mu) ** 2).sum() / n_w
        d = ((obstacle * xc - obstacle * mu) ** 2).sum()
        losses.append(n_o * var / (d + 0.01))
    return np.mean(losses)


def test_separation_loss_by_hand():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(2, 3, 4, 4))
    labels = rng.choice([0, 1, 1, 2], size=(2, 4, 4))
    got = separation_loss(torch.tensor(x), torch.tensor(labels), *IDS)
    assert got.item() == pytest.approx(separation_by_hand(x, labels), rel=1e-9)


def test_separation_masks_are_area_averages_at_feature_size():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(1, 2, 4, 4))
    labels = np.repeat(np.repeat(np.array([[0, 0, 1, 1], [0, 0, 1, 1], [0, 1, 1, 2], [0, 0, 1, 2]])[None], 2, 1), 2, 2)  # 8x8, blocks of 2x2
    labels[0, 0, 0] = 255  # an ignored pixel makes that cell's masks a quarter lighter
    assert separation_loss(torch.tensor(x), torch.tensor(labels), *IDS).item() == pytest.approx(
        separation_by_hand_soft(x, labels), rel=1e-9)


def separation_by_hand_soft(x, labels):
    def cells(mask):
        return mask.reshape(1, 4, 2, 4, 2).mean((2, 4))
    water, obstacle = cells(labels == 1), cells(labels == 0)
    n_w, n_o = max(water.sum(), 1), obstacle.sum()
    assert n_o >= 5 and n_w >= 5
    out = []
    for c in range(x.shape[1]):
        xc = x[:, c]
        mu = (water * xc).sum() / n_w
        out.append(n_o * ((water * xc - water * mu) ** 2).sum() / n_w / (((obstacle * xc - obstacle * mu) ** 2).sum() + 0.01))
    return np.mean(out)


@pytest.mark.parametrize("labels", [np.ones((1, 4, 4)), np.zeros((1, 4, 4)), np.full((1, 4, 4), 2)],
                         ids=["no-obstacle", "no-water", "sky-only"])
def test_separation_is_zero_without_both_water_and_obstacles(labels):
    features = torch.randn(1, 5, 4, 4, requires_grad=True)
    loss = separation_loss(features, torch.tensor(labels, dtype=torch.long), *IDS)
    assert loss.item() == 0.0
    loss.backward()  # still part of the graph
    assert features.grad.abs().max() == 0


def test_gradients_match_finite_differences():
    logits = torch.randn(1, 3, 2, 3, dtype=torch.float64, requires_grad=True)
    labels = torch.tensor(np.random.default_rng(2).choice([0, 1, 2, 4], size=(1, 8, 12)))
    assert torch.autograd.gradcheck(lambda z: focal_loss(z, labels, normalization="labelled_pixels"), (logits,))
    features = torch.randn(1, 2, 4, 6, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda f: separation_loss(f, labels, *IDS), (features,))


def test_total_loss_is_float32_under_mixed_precision_and_weights_the_separation():
    logits = torch.randn(2, 3, 6, 8).bfloat16()
    aux = torch.randn(2, 4, 3, 4).bfloat16()
    labels = torch.tensor(np.random.default_rng(3).choice([0, 1, 2], size=(2, 24, 32)))
    with torch.autocast("cpu", dtype=torch.bfloat16):
        parts = wasr_loss({"logits": logits, "aux": aux}, labels, CARD, separation_weight=0.5)
    assert parts["loss"].dtype == torch.float32 and torch.isfinite(parts["loss"])
    assert parts["loss"].item() == pytest.approx(parts["focal"].item() + 0.5 * parts["separation"].item(), rel=1e-6)
    nows = wasr_loss({"logits": logits, "aux": aux}, labels, CARD, separation_weight=0.0)
    assert nows["separation"].item() == 0.0 and nows["loss"].item() == pytest.approx(parts["focal"].item(), rel=1e-3)


def test_l2_penalty_is_half_the_weighted_square_norm():
    weights = [torch.tensor([1.0, 2.0]), torch.tensor([[3.0]])]
    assert l2_penalty(weights, 0.1).item() == pytest.approx(0.1 * 14 / 2)


def test_losses_of_more_classes_count_the_cards_obstacle_classes_as_obstacle():
    """Five classes (boat 3 and buoy 4 count as obstacle): the separation loss equals the three-class
    one with them labelled obstacle; the focal loss is over five channels."""
    rng = np.random.default_rng(4)
    x = torch.tensor(rng.normal(size=(2, 3, 4, 4)))
    labels = torch.tensor(rng.choice([0, 1, 1, 2, 3, 4, 255], size=(2, 8, 8)))
    three = torch.where((labels == 3) | (labels == 4), 0, labels)
    assert separation_loss(x, labels, (1,), (0, 3, 4)).item() == pytest.approx(
        separation_loss(x, three, *IDS).item(), rel=1e-12)
    assert one_hot(labels, 5).sum(1).max() == 1 and one_hot(labels, 5)[:, 3:].sum() == ((labels == 3) | (labels == 4)).sum()
    logits = torch.zeros(2, 5, 2, 2)
    uniform = -math.log(1 / 5 + 1e-9) * (4 / 5) ** 2
    assert focal_loss(logits, labels, normalization="labelled_pixels").item() == pytest.approx(uniform, rel=1e-6)
