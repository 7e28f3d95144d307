"""Datasets on disk: MaSTr1325, LaRS and MODS, checked as they are read.

Items are dicts of NumPy arrays, so that training wraps them in tensors and evaluation
uses them directly: ``image`` RGB uint8 (H, W, 3), ``labels`` uint8 (H, W) with
0 obstacle, 1 water, 2 sky and ``IGNORE_INDEX`` (255) for pixels not to learn from,
``imu`` uint8 0/1 (H, W) or None, ``name``; for a temporal model (its card's ``context``
T > 0) also ``context``: the T frames before the image, oldest first, RGB uint8 of its size.

Context frames are where the published code keeps them: MaSTr1325's in ``images_hist/``
as ``NAME_<k-1>.jpg`` for the frame k steps before NAME (lojzezust/WaSR-T
``wasr_t/data/mastr.py``, ``_read_hist_images``: ``NAME_0`` is the frame just before, and
the list is reversed to put the oldest first), LaRS's in ``images_seq/`` as
``<sequence>_<frame - k, 5 digits>.jpg`` for the image ``<sequence>_<frame>``
(lojzezust/lars_evaluator ``tests/dataset/general.py``, ``test_seq``: 9 frames before each
image).  Neither reader of the published code has a fallback for a missing context frame
(it fails opening it); here that is an error naming the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..geometry.calibration import load_calibration
from ..imageio import ImageError, read_image, read_mask
from ..masks import require_size
from ..errors import InputError
from ..files import inside
from .frames import walk_images
from .mods import ModsLayout
from ..palettes import PROTOCOL_CLASSES

IGNORE_INDEX = 255


class DatasetError(InputError):
    """A dataset folder that does not have the expected layout or content."""


def read_image_list(path: Path) -> list[str]:
    """The names of an image list (MaSTr1325 splits, LaRS image_list.txt), one a line, without an image
    suffix; each must be a name inside the dataset (none absolute or climbing out)."""
    names = []
    for number, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
        if line.strip():
            inside(path.parent, line.strip(), f"{path}, line {number}")
            names.append(line.strip())
    if not names:
        raise DatasetError(f"{path}: the image list is empty")
    return [Path(n).stem if Path(n).suffix.lower() in (".jpg", ".png", ".jpeg") else n for n in names]


def _labels(path: Path, shape, known: dict[int, int], dataset: str, names: dict[int, str] | None = None) -> np.ndarray:
    mask = read_mask(path)
    require_size(mask, shape, "mask", "its image is", path, error=ImageError)
    values = np.unique(mask)
    unknown = [int(v) for v in values if int(v) not in known]
    if unknown:
        ids = ", ".join(f"{k} {v}" for k, v in (names or _LABEL_NAMES[dataset]).items())
        raise ImageError(f"{path}: labels {', '.join(map(str, unknown))} are not {dataset} ids ({ids})")
    lut = np.full(256, IGNORE_INDEX, np.uint8)
    for source, target in known.items():
        lut[source] = target
    return lut[mask]


_LABEL_NAMES = {"MaSTr1325": {0: "obstacle", 1: "water", 2: "sky", 4: "unknown"},
                "LaRS": {0: "obstacle", 1: "water", 2: "sky", 255: "ignore"}}
_MASTR_LABELS = {0: 0, 1: 1, 2: 2, 4: IGNORE_INDEX}
_LARS_LABELS = {0: 0, 1: 1, 2: 2, 255: IGNORE_INDEX}


def _imu(path: Path, shape) -> np.ndarray:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: IMU (horizon) mask not found; make one with `wasr horizon` "
                                "or use a model without IMU")
    mask = read_mask(path)
    require_size(mask, shape, "IMU mask", "its image is", path, error=ImageError)
    if not np.isin(mask, (0, 1, 255)).all():
        raise ImageError(f"{path}: an IMU mask holds 0 and 1 (or 255), found {np.unique(mask)[:8].tolist()}")
    return (mask > 0).view(np.uint8)


#: Where MaSTr1325's context frames are (the published ``mastr1325_context.zip`` unpacked) and LaRS's.
MASTR_CONTEXT_DIR, LARS_CONTEXT_DIR = "images_hist", "images_seq"


def mastr_context_name(name: str, offset: int) -> str:
    """The file of the frame ``offset`` (1, 2, ...) steps before MaSTr1325 image ``name``."""
    return f"{name}_{offset - 1}.jpg"


def lars_context_name(name: str, offset: int) -> str:
    """The file of the frame ``offset`` steps before LaRS image ``<sequence>_<frame>``."""
    sequence, _, frame = name.rpartition("_")
    if not sequence or not frame.isdigit():
        raise DatasetError(f"LaRS image {name!r}: a name of <sequence>_<frame number> is needed to find its "
                           f"context frames in {LARS_CONTEXT_DIR}/")
    if int(frame) < offset:
        raise DatasetError(f"LaRS image {name!r}: no frame {offset} before frame {int(frame)} of its sequence")
    return f"{sequence}_{int(frame) - offset:0{len(frame)}d}.jpg"  # the frame number's own width


def read_context(folder: Path, name: str, shape, length: int, file_name) -> list[np.ndarray]:
    """The ``length`` frames before image ``name`` (of ``shape``) from ``folder``, oldest first."""
    frames = []
    for offset in range(length, 0, -1):
        path = folder / file_name(name, offset)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: context frame t-{offset} of {name} not found (a temporal model "
                                    f"takes the {length} frames before each image)")
        frame = read_image(path)
        require_size(frame, shape, "context frame", "its image is", path, error=ImageError)
        frames.append(frame)
    return frames


def _context_dir(folder: Path, context: int, what: str) -> None:
    if context and not folder.is_dir():
        raise DatasetError(f"{folder}: no folder of context frames; a temporal model takes the {context} frames "
                           f"before each image ({what})")


#: The splits of MaSTr1325 whose published lists wasr carries (``wasr/data/splits/``, see its README).
PUBLISHED_SPLITS = ("train", "val")


def split_list(root: Path, split: str) -> list[str]:
    """The names of MaSTr1325 split ``split`` under ``root``: its ``<split>_images.txt``, else for
    ``train`` and ``val`` the published lists of lojzezust/WaSR that wasr carries (1,299 and 26 names)."""
    listed = root / f"{split}_images.txt"
    if listed.is_file() or split not in PUBLISHED_SPLITS:
        if not listed.is_file():
            raise DatasetError(f"{listed}: split list not found")
        return read_image_list(listed)
    from importlib.resources import as_file, files

    with as_file(files(__package__) / "splits" / f"{split}_images.txt") as path:
        return read_image_list(path)


class MaSTr1325:
    """``root/images/NAME.jpg``, ``masks/NAMEm.png``, ``imus/NAME.png`` (optional), split lists.

    ``split``: "train" or "val" (reads ``<split>_images.txt``, else the published list of that
    split: :func:`split_list`), a path to a list file, or None for every image.  ``imu=True`` requires the horizon masks; ``context`` > 0 the
    frames before each image in ``images_hist/`` (``image_hist_dir`` of a dataset file).
    """

    def __init__(self, root, split: str | None = None, imu: bool = False, masks: bool = True, context: int = 0):
        self.root = Path(root)
        self.image_dir, self.mask_dir, self.imu_dir = self.root / "images", self.root / "masks", self.root / "imus"
        self.context_dir, self.context = self.root / MASTR_CONTEXT_DIR, context
        if self.root.suffix in (".yaml", ".yml"):  # the published recipe's dataset file
            split = self._read_config(split)
        if not self.image_dir.is_dir():
            raise DatasetError(f"{self.root}: not a MaSTr1325 folder (no {self.image_dir.name}/ in it)")
        if masks and not self.mask_dir.is_dir():
            raise DatasetError(f"{self.root}: no masks/ folder (MaSTr1325 keeps NAMEm.png label masks there)")
        if imu and not self.imu_dir.is_dir():
            raise DatasetError(f"{self.root}: no imus/ folder of horizon masks; make them with `wasr horizon`")
        if split is None:
            self.names = sorted(p.stem for p in self.image_dir.glob("*.jpg"))
        elif Path(split).suffix == ".txt":
            if not Path(split).is_file():
                raise DatasetError(f"{split}: split list not found")
            self.names = read_image_list(Path(split))
        else:
            self.names = split_list(self.root, split)
        missing = [n for n in self.names if not (self.image_dir / f"{n}.jpg").is_file()]
        if missing:
            raise DatasetError(f"{self.image_dir}: {len(missing)} listed images are missing, e.g. {missing[0]}.jpg")
        _context_dir(self.context_dir, context, "MaSTr1325's are the published mastr1325_context.zip of "
                     "lojzezust/WaSR-T, NAME_0.jpg the frame just before NAME")
        self.masks, self.imu = masks, imu

    def _read_config(self, split):
        """``image_dir``, ``mask_dir``, ``imu_dir``, ``image_list``, ``image_hist_dir`` and
        ``image_hist_len`` (the published WaSR-T keys), relative to the YAML file."""
        import yaml

        if not self.root.is_file():
            raise DatasetError(f"{self.root}: dataset file not found")
        config = yaml.safe_load(self.root.read_text()) or {}
        if "image_dir" not in config:
            raise DatasetError(f"{self.root}: a MaSTr1325 dataset file names image_dir (and mask_dir, imu_dir, "
                               "image_list)")
        base = self.root.parent
        self.image_dir = base / config["image_dir"]
        self.mask_dir = base / config.get("mask_dir", "masks")
        self.imu_dir = base / config.get("imu_dir", "imus")
        self.context_dir = base / config.get("image_hist_dir", MASTR_CONTEXT_DIR)
        length = config.get("image_hist_len", self.context)
        if self.context and (not isinstance(length, int) or length < self.context):
            raise DatasetError(f"{self.root}: image_hist_len is {length!r}, fewer than the {self.context} context "
                               "frames the model takes")
        self.root = base
        return str(base / config["image_list"]) if "image_list" in config and split is None else split

    def __len__(self) -> int:
        return len(self.names)

    def __getitem__(self, index: int) -> dict:
        name = self.names[index]
        image = read_image(self.image_dir / f"{name}.jpg")
        item = {"name": name, "image": image, "labels": None, "imu": None}
        if self.masks:
            item["labels"] = _labels(self.mask_dir / f"{name}m.png", image.shape[:2], _MASTR_LABELS, "MaSTr1325")
        if self.imu:
            item["imu"] = _imu(self.imu_dir / f"{name}.png", image.shape[:2])
        if self.context:
            item["context"] = read_context(self.context_dir, name, image.shape, self.context, mastr_context_name)
        return item


class LaRS:
    """One LaRS split folder: ``image_list.txt``, ``images/``, ``semantic_masks/`` (and panoptic);
    ``context`` > 0: the frames before each image in ``images_seq/``."""

    def __init__(self, root, masks: bool = True, context: int = 0):
        self.root = Path(root)
        listed = self.root / "image_list.txt"
        if not listed.is_file():
            raise DatasetError(f"{self.root}: not a LaRS split folder (no image_list.txt)")
        self.names = read_image_list(listed)
        if masks and not (self.root / "semantic_masks").is_dir():
            raise DatasetError(f"{self.root}: no semantic_masks/ folder")
        missing = [n for n in self.names if not (self.root / "images" / f"{n}.jpg").is_file()]
        if missing:
            raise DatasetError(f"{self.root / 'images'}: {len(missing)} listed images are missing, e.g. {missing[0]}.jpg")
        self.context_dir, self.context = self.root / LARS_CONTEXT_DIR, context
        _context_dir(self.context_dir, context, "LaRS keeps them as <sequence>_<frame>.jpg")
        self.masks = masks

    def __len__(self) -> int:
        return len(self.names)

    def __getitem__(self, index: int) -> dict:
        name = self.names[index]
        image = read_image(self.root / "images" / f"{name}.jpg")
        labels = None
        if self.masks:
            labels = _labels(self.root / "semantic_masks" / f"{name}.png", image.shape[:2], _LARS_LABELS, "LaRS")
        item = {"name": name, "image": image, "labels": labels, "imu": None}
        if self.context:
            item["context"] = read_context(self.context_dir, name, image.shape, self.context, lars_context_name)
        return item


class MODS:
    """The MODS benchmark (:class:`~wasr.data.mods.ModsLayout`), every frame's files checked.

    Items carry the raw IMU ``roll``/``pitch``, the ``obstacles`` and the ``water_edges``
    (0-based N x 2 arrays of the last land row; MODS stores 1-based vertices), the sequence
    folder and its calibration (``calibration-<prefix>.yaml`` in ``calibration_dir``, by
    default ``root/calibration``).
    """

    def __init__(self, root, calibration_dir=None):
        self.layout = ModsLayout(root, calibration_dir, DatasetError)
        self.calibrations = {}
        for seq in self.layout.sequences:
            if not seq.frames_dir.is_dir():
                raise DatasetError(f"{seq.frames_dir}: sequence folder listed in mods.json is missing")
            missing = [f.image.name for f in seq.frames if not f.image.is_file()]
            if missing:
                raise DatasetError(f"{seq.frames_dir}: {len(missing)} frames listed in mods.json are missing, "
                                   f"e.g. {missing[0]}")
            if not seq.calibration.is_file():
                raise DatasetError(f"{seq.calibration}: calibration of sequence {seq.folder} not found "
                                   "(give the calibration folder)")
            self.calibrations[seq.folder] = load_calibration(seq.calibration)
        self.frames = self.layout.frames

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, index: int) -> dict:
        frame = self.frames[index]
        image = read_image(frame.image)
        return {
            "name": frame.name, "sequence": frame.sequence, "image": image, "labels": None,
            "imu": _imu(frame.imu, image.shape[:2]) if frame.imu.is_file() else None,
            "roll": frame.roll, "pitch": frame.pitch, "exhaustive": frame.exhaustive,
            "obstacles": frame.annotation.get("obstacles", []),
            "coverage": self.layout.coverage_of(frame),
            "water_edges": [np.stack([np.asarray(e["x_axis"], float), np.asarray(e["y_axis"], float)], 1) - 1
                            for e in frame.annotation.get("water_edges", []) if len(e["x_axis"])],
            "calibration": self.calibrations[frame.sequence],
        }


class ImageFolder:
    """Any tree of images with label masks beside it: ``mask_dir`` mirrors ``image_dir``.

    The mask of ``image_dir/a/b.jpg`` is ``mask_dir/a/b<mask_suffix>.png`` (or ``b.png``);
    its labels are the ids of ``classes`` (a model card's class names; default 0 obstacle,
    1 water, 2 sky), and 255 (and 4, when it is no class) are ignored.  ``imu_dir`` mirrors
    it with 0/1 horizon masks.
    """

    SUFFIXES = (".jpg", ".jpeg", ".png")

    def __init__(self, image_dir, mask_dir=None, imu_dir=None, mask_suffix: str = "m",
                 classes: tuple[str, ...] | None = None):
        self.image_dir = Path(image_dir)
        if not self.image_dir.is_dir():
            raise DatasetError(f"{self.image_dir}: image folder not found")
        self.files = sorted(p.relative_to(self.image_dir) for p in walk_images(self.image_dir)
                            if p.suffix.lower() in self.SUFFIXES)
        if not self.files:
            raise DatasetError(f"{self.image_dir}: no images in this folder tree")
        self.mask_dir = Path(mask_dir) if mask_dir else None
        self.imu_dir = Path(imu_dir) if imu_dir else None
        self.mask_suffix = mask_suffix
        self.names = [str(f.with_suffix("")) for f in self.files]
        self.label_names = dict(enumerate(classes or PROTOCOL_CLASSES))
        self.known = {i: i for i in self.label_names}
        for ignored in (4, IGNORE_INDEX):
            if ignored not in self.known:
                self.label_names[ignored], self.known[ignored] = "ignore", IGNORE_INDEX

    def __len__(self) -> int:
        return len(self.files)

    def _mask_path(self, relative: Path) -> Path:
        candidates = [self.mask_dir / relative.parent / f"{relative.stem}{self.mask_suffix}.png",
                      self.mask_dir / relative.with_suffix(".png")]
        found = next((c for c in candidates if c.is_file()), None)
        if found is None:
            raise FileNotFoundError(f"{self.image_dir / relative}: no label mask (looked for "
                                    f"{' and '.join(str(c) for c in candidates)})")
        return found

    def __getitem__(self, index: int) -> dict:
        relative = self.files[index]
        image = read_image(self.image_dir / relative)
        item = {"name": self.names[index], "image": image, "labels": None, "imu": None}
        if self.mask_dir is not None:
            path = self._mask_path(relative)
            item["labels"] = _labels(path, image.shape[:2], self.known, "folder", self.label_names)
        if self.imu_dir is not None:
            item["imu"] = _imu(self.imu_dir / relative.with_suffix(".png"), image.shape[:2])
        return item



def validate(dataset, progress=None) -> dict[int, str]:
    """Read every item of ``dataset``; {index: what is wrong} for the bad ones (empty when all are good)."""
    problems = {}
    for index in range(len(dataset)):
        try:
            dataset[index]
        except (ImageError, FileNotFoundError, DatasetError) as e:
            problems[index] = str(e)
        if progress:
            progress(index + 1, len(dataset))
    return problems
