"""The WaSR losses (WASR_SPEC.md section 7), always computed in float32.

Labels are class ids at full image size, as the model's card numbers its classes (WaSR:
0 obstacle, 1 water, 2 sky); any other value (MaSTr1325's 4, LaRS's 255, the ignore fill
of augmentation) is ignored.  The separation loss takes the ids the card counts as water
and as obstacle.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F


def _float(x: torch.Tensor) -> torch.Tensor:
    """Half and bfloat16 tensors in float32; float32 and float64 stay as they are."""
    return x if x.dtype in (torch.float32, torch.float64) else x.float()
#: How the focal loss is averaged.  "all_pixels": over every pixel, ignored ones
#: included (the published PyTorch recipe, which produced the released weights);
#: "labelled_pixels": over the pixels that carry a class (the TensorFlow original).
IGNORE_NORMALIZATIONS = ("all_pixels", "labelled_pixels")


def one_hot(labels: torch.Tensor, classes: int) -> torch.Tensor:
    """B x H x W class ids -> B x ``classes`` x H x W float32 one-hot, all zeros where ignored."""
    labels = labels.long()
    valid = (labels >= 0) & (labels < classes)
    hot = F.one_hot(torch.where(valid, labels, 0), classes).permute(0, 3, 1, 2).float()
    return hot * valid.unsqueeze(1)


def focal_loss(logits: torch.Tensor, labels: torch.Tensor, gamma: float = 2.0,
               normalization: str = "all_pixels") -> torch.Tensor:
    """Focal loss of ``logits`` (B x C x h x w) against full-size ``labels`` (B x H x W).

    p = softmax(logits upsampled bilinearly to the label size); per pixel
    sum_c -y_c log(p_c + 1e-9) (1 - p_c)^gamma; averaged as ``normalization`` says.
    """
    if normalization not in IGNORE_NORMALIZATIONS:
        raise ValueError(f"normalization must be one of {IGNORE_NORMALIZATIONS}, got {normalization!r}")
    logits = _float(logits)
    target = one_hot(labels, logits.shape[1]).to(logits.dtype)
    logits = F.interpolate(logits, size=labels.shape[-2:], mode="bilinear", align_corners=False)
    p = torch.softmax(logits, dim=1)
    per_pixel = (-target * torch.log(p + 1e-9) * (1.0 - p) ** gamma).sum(1)
    if normalization == "all_pixels":
        return per_pixel.mean()
    labelled = target.sum(1)
    return per_pixel.sum() / labelled.sum().clamp(min=1.0)


def separation_loss(features: torch.Tensor, labels: torch.Tensor, water: Sequence[int], obstacle: Sequence[int],
                    epsilon: float = 0.01, min_pixels: float = 5.0) -> torch.Tensor:
    """The water-obstacle separation loss on the ``aux`` features (B x C x h x w).

    ``water`` and ``obstacle``: the class ids counted as each (the card's).  Soft masks
    m_w, m_o: the labels' water and obstacle indicators averaged over each feature cell;
    counts pooled over the batch.  Per channel, the water variance over the obstacles' spread around the
    water mean, times the obstacle count; the mean over channels.  Zero when fewer than
    ``min_pixels`` water or obstacle cells are present.
    """
    features = _float(features)
    labels = labels.long()
    indicators = torch.stack([torch.isin(labels, labels.new_tensor(ids)) for ids in (water, obstacle)], 1)
    masks = F.interpolate(indicators.to(features.dtype), size=features.shape[-2:], mode="area")
    water, obstacle = masks[:, 0:1], masks[:, 1:2]
    n_water = water.sum().clamp(min=1.0)
    n_obstacle = obstacle.sum()
    if n_obstacle < min_pixels or n_water < min_pixels:
        return features.sum() * 0.0  # keeps the graph (and DDP's gradient sync) intact
    mean = (water * features).sum((0, 2, 3), keepdim=True) / n_water
    variance = ((water * features - water * mean) ** 2).sum((0, 2, 3), keepdim=True) / n_water
    spread = ((obstacle * features - obstacle * mean) ** 2).sum((0, 2, 3), keepdim=True)
    return (n_obstacle * variance / (spread + epsilon)).mean()


#: The layers whose weights the TF original's L2 term covers (its ``weights`` variables).
CONVOLUTIONS = (torch.nn.Conv1d, torch.nn.Conv2d, torch.nn.Conv3d,
                torch.nn.ConvTranspose1d, torch.nn.ConvTranspose2d, torch.nn.ConvTranspose3d)


def conv_weights(model: torch.nn.Module) -> list[torch.Tensor]:
    """The convolution kernels of ``model``: no biases, no batch-norm scales or offsets."""
    return [m.weight for m in model.modules() if isinstance(m, CONVOLUTIONS)]


def l2_penalty(parameters, weight: float) -> torch.Tensor:
    """weight * sum ||w||^2 / 2 over ``parameters`` (the TF original's explicit term, on
    :func:`conv_weights`)."""
    total = sum(p.float().pow(2).sum() for p in parameters)
    return weight * total / 2


def wasr_loss(output: dict, labels: torch.Tensor, card, separation_weight: float = 0.01, gamma: float = 2.0,
              normalization: str = "all_pixels") -> dict[str, torch.Tensor]:
    """L = focal + separation_weight * separation; returns the parts and the total.

    ``card``: the model's :class:`~wasr.models.ModelCard` (which ids are water and obstacle).
    A separation_weight of 0 is the paper's WaSR_NOWS ablation.  L2 regularisation is the
    optimizer's weight decay in the PyTorch recipe; use :func:`l2_penalty` for the TF form.
    """
    with torch.autocast(device_type=output["logits"].device.type, enabled=False):
        focal = focal_loss(output["logits"], labels, gamma, normalization)
        separation = (separation_loss(output["aux"], labels, card.ids_counted_as("water"),
                                      card.ids_counted_as("obstacle"))
                      if separation_weight else focal.new_zeros(()))
        return {"loss": focal + separation_weight * separation, "focal": focal, "separation": separation}
