"""An independent, functional float64 re-statement of the published WaSR (WASR_SPEC.md).

It shares no code with the package: it reads a state dict and applies the spec's
equations with ``torch.nn.functional``. Checked against the parity fixtures, it then
serves as the reference at other seeds and input sizes, where no fixture exists.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

Tensor = torch.Tensor


def _conv(sd: dict, key: str, x: Tensor, stride: int = 1, dilation: int = 1, padding: int = 0) -> Tensor:
    return F.conv2d(x, sd[f"{key}.weight"], sd.get(f"{key}.bias"), stride, padding, dilation)


def _bn(sd: dict, key: str, x: Tensor) -> Tensor:
    return F.batch_norm(x, sd[f"{key}.running_mean"], sd[f"{key}.running_var"],
                        sd[f"{key}.weight"], sd[f"{key}.bias"], training=False, eps=1e-5)


def _bottleneck(sd: dict, key: str, x: Tensor, stride: int, dilation: int) -> Tensor:
    y = F.relu(_bn(sd, f"{key}.bn1", _conv(sd, f"{key}.conv1", x)))
    y = F.relu(_bn(sd, f"{key}.bn2", _conv(sd, f"{key}.conv2", y, stride, dilation, dilation)))
    y = _bn(sd, f"{key}.bn3", _conv(sd, f"{key}.conv3", y))
    if f"{key}.downsample.0.weight" in sd:
        x = _bn(sd, f"{key}.downsample.1", _conv(sd, f"{key}.downsample.0", x, stride))
    return F.relu(y + x)


def _stage(sd: dict, index: int, x: Tensor, stride: int, first_dilation: int, dilation: int) -> Tensor:
    blocks = len({k.split(".")[2] for k in sd if k.startswith(f"backbone.layer{index}.")})
    for b in range(blocks):
        x = _bottleneck(sd, f"backbone.layer{index}.{b}", x, stride if b == 0 else 1,
                        first_dilation if b == 0 else dilation)
    return x


def _arm(sd: dict, key: str, x: Tensor, last: bool = False) -> Tensor:
    w = torch.sigmoid(_bn(sd, f"{key}.bn1", _conv(sd, f"{key}.conv1", x.mean((2, 3), keepdim=True))))
    y = x * w
    return y.mean((2, 3), keepdim=True) * y if last else y


def _ffm(sd: dict, key: str, big: Tensor, small: Tensor) -> Tensor:
    if small.shape[-1] < big.shape[-1]:
        small = small.repeat_interleave(2, dim=2).repeat_interleave(2, dim=3)
    u = F.relu(_bn(sd, f"{key}.bn1", _conv(sd, f"{key}.conv1", torch.cat([big, small], 1), padding=1)))
    w = torch.sigmoid(_conv(sd, f"{key}.conv3", _conv(sd, f"{key}.conv2", u.mean((2, 3), keepdim=True))))
    return u + u * w


def _aspp(sd: dict, key: str, x: Tensor, rates: tuple[int, ...]) -> Tensor:
    return sum(_conv(sd, f"{key}.convs.{i}.0", x, 1, r, r) for i, r in enumerate(rates))


def _nearest(mask: Tensor, size: tuple[int, int]) -> Tensor:
    """Legacy nearest: source index floor(i * in / out)."""
    h, w = mask.shape[-2:]
    rows = (torch.arange(size[0]) * h // size[0]).long()
    cols = (torch.arange(size[1]) * w // size[1]).long()
    return mask[:, :, rows][:, :, :, cols]


def wasr_reference(sd: dict[str, Tensor], image: Tensor, imu_mask: Tensor | None = None) -> dict[str, Tensor]:
    """Logits and aux features of the published network, in float64."""
    sd = {k: v.double() for k, v in sd.items() if not k.endswith("num_batches_tracked")}
    x = F.relu(_bn(sd, "backbone.bn1", _conv(sd, "backbone.conv1", image.double(), 2, 1, 3)))
    x = F.max_pool2d(x, 3, 2, 1)
    skip1 = _stage(sd, 1, x, 1, 1, 1)
    skip2 = _stage(sd, 2, skip1, 2, 1, 1)
    aux = _stage(sd, 3, skip2, 1, 1, 2)
    out = _stage(sd, 4, aux, 1, 2, 4)
    if "decoder.aspp1.convs.0.0.weight" not in sd:
        fused = _arm(sd, "decoder.arm1", out) + _conv(sd, "decoder.arm2.1", _arm(sd, "decoder.arm2.0", skip2, True))
        x = _ffm(sd, "decoder.ffm", skip1, fused)
    else:
        mask = imu_mask.double()[:, None]
        m8, m4 = _nearest(mask, out.shape[-2:]), _nearest(mask, skip1.shape[-2:])
        f1 = _ffm(sd, "decoder.ffm1", _arm(sd, "decoder.arm1", torch.cat([out, m8], 1)),
                  _aspp(sd, "decoder.aspp1", out, (6, 12, 18)))
        fused = f1 + _conv(sd, "decoder.arm2.1", _arm(sd, "decoder.arm2.0", torch.cat([skip2, m8], 1), True))
        x = _ffm(sd, "decoder.ffm", torch.cat([skip1, m4], 1), fused)
    return {"logits": _aspp(sd, "decoder.aspp", x, (6, 12, 18, 24)), "aux": aux}
