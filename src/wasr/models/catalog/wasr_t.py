"""The cards of WaSR-T (:mod:`wasr.models.wasr_t`): the published ResNet-101 and MobileNetV3 networks."""

from __future__ import annotations

from ..card import ModelCard, PublishedWeights, Reported


RELEASES = "https://github.com/lojzezust/WaSR-T/releases/download/"
PUBLISHER = "lojzezust/WaSR-T (GitHub), the authors' PyTorch implementation"
LICENCE = "MIT (the repository's licence; the release states none of its own)"
README = "lojzezust/WaSR-T README"


def _reported(table: str, rows) -> tuple[Reported, ...]:
    return tuple(Reported("MODS", (("f1_percent", f1), ("f1_danger_zone_percent", f1_danger)),
                          f"{README}, {table}", f"trained on {data} ({file}), T = 5, at {size}")
                 for data, file, size, f1, f1_danger in rows)


def _published(release: str) -> PublishedWeights:
    """The MaSTr1325 weights of ``release`` (a path in the releases without its ``_mastr1325.pth``),
    naming its MaSTr1478 twin."""
    return PublishedWeights(f"{RELEASES}{release}_mastr1325.pth", None, PUBLISHER, LICENCE,
                            f"trained on MaSTr1325; the same network trained on MaSTr1478 is {RELEASES}{release}"
                            "_mastr1478.pth (give it as weights=PATH)")


def cards() -> list[tuple[ModelCard, str]]:
    """WaSR-T's cards, each with its builder's import path."""
    common = dict(family="wasr-t", context=5, output_stride=4, origin="the published WaSR-T (lojzezust/WaSR-T)")
    resnet = ModelCard(
        "wasrt_resnet101", encoder="resnet101", size_multiple=8,
        size_reason="the stride-4 map must be twice the stride-8 map",
        weights=_published("weights/wasrt"),
        reported=_reported("Model weights", [
            ("MaSTr1325", "wasrt_mastr1325.pth", "512x384", 93.7, 87.3),
            ("MaSTr1478", "wasrt_mastr1478.pth", "512x384", 94.4, 93.6)]),
        **common)
    mobile = ModelCard(
        "wasrt_mobilenet_v3", encoder="mobilenet_v3_large", size=(256, 192), size_multiple=16,
        size_reason="the stride-4 map must be four times the stride-16 map",
        weights=_published("weights-mobile/wasrt_mobile"),
        reported=_reported("Mobile weights", [
            ("MaSTr1325", "wasrt_mobile_mastr1325.pth", "256x192", 84.4, 70.3),
            ("MaSTr1478", "wasrt_mobile_mastr1478.pth", "256x192", 82.2, 69.7)]),
        **common)
    return [(resnet, "wasr.models.wasr_t:WaSRT"), (mobile, "wasr.models.wasr_t:WaSRT")]
