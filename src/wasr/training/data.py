"""Training data: datasets from the config, validated up front, augmented, in resumable order."""

from __future__ import annotations

import logging
from pathlib import Path

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from ..data.datasets import LaRS, DatasetError, ImageFolder, MaSTr1325, validate
from ..models import Preprocess
from .augment import Augment, Sample
from .config import TrainingConfig

log = logging.getLogger(__name__)


def _path(value) -> Path | None:
    """A path setting (relative ones were joined onto a config file's folder, else the working directory)."""
    return None if value is None else Path(value).expanduser()


def open_dataset(entry: dict, imu: bool, classes: tuple[str, ...] | None = None, context: int = 0,
                 size: tuple[int, int] | None = None):
    """A dataset from a checked ``data.train``/``data.val`` entry: format mastr, lars, folder
    (whose masks hold the ids of ``classes``, the model's) or synthetic (drawn at the entry's size,
    else ``size``, the working size); ``context``: the number of frames before each image a temporal
    model takes (mastr, lars and synthetic have them)."""
    kind = entry.get("format", "mastr")
    if kind == "synthetic":
        from ..data.synthetic.dataset import SyntheticScenes

        drawn = entry.get("size") or size
        if drawn is None:
            raise DatasetError("data format synthetic: give its size (or data.size) to draw the frames at")
        return SyntheticScenes(entry.get("frames", 1000), entry.get("seed", 0), tuple(drawn), imu, context)
    if kind == "mastr":
        root = _path(entry.get("root"))
        if root is None:
            raise DatasetError("data: give root (a MaSTr1325 folder or its dataset YAML)")
        return MaSTr1325(root, entry.get("split"), imu=imu, context=context)
    if kind == "lars":
        return LaRS(_path(entry.get("root")), context=context)
    if kind == "folder" and context:
        raise DatasetError(f"data format folder has no context frames, which a temporal model takes ({context} "
                           "before each image): use format mastr (images_hist/) or lars (images_seq/)")
    if kind == "folder":
        return ImageFolder(_path(entry.get("image_dir")), _path(entry.get("mask_dir")),
                           _path(entry.get("imu_dir")) if imu else None, entry.get("mask_suffix", "m"), classes)
    raise DatasetError(f"data format {kind!r}: choose mastr, lars, folder or synthetic")


def checked(dataset, skip_bad: bool, what: str):
    """Validate every file of ``dataset``; raise with all problems, or drop them when ``skip_bad``.

    A set with no items, or none left once the bad ones are dropped, is an error too:
    training on nothing would write untrained weights as if they were trained.
    """
    where = getattr(dataset, "root", None) or getattr(dataset, "image_dir", None)
    where = f" ({where})" if where else ""
    if not len(dataset):
        raise DatasetError(f"the {what} set{where} has no items")
    problems = {} if getattr(dataset, "generated", False) else validate(dataset)
    if not problems:
        return dataset
    listing = "\n".join(f"  {message}" for message in list(problems.values())[:50])
    more = f"\n  ... and {len(problems) - 50} more" if len(problems) > 50 else ""
    if not skip_bad:
        raise DatasetError(f"the {what} set has {len(problems)} bad item(s) of {len(dataset)}:\n{listing}{more}\n"
                           "Fix them, or train without them with data.skip_bad=true.")
    if len(problems) == len(dataset):
        raise DatasetError(f"the {what} set{where}: all its {len(dataset)} item(s) are bad, so data.skip_bad=true "
                           f"leaves none:\n{listing}{more}")
    log.warning("skipping %d bad item(s) of the %s set:\n%s%s", len(problems), what, listing, more)
    keep = [i for i in range(len(dataset)) if i not in problems]
    return torch.utils.data.Subset(dataset, keep)


class TrainingSet(Dataset):
    """Items as the network's input at the working size, keyed by the sampler's (epoch, round, index).

    ``preprocess`` (the model card's :class:`~wasr.models.Preprocess`) resizes each item
    before augmentation and normalises it after, as the Detector prepares a frame; the
    horizon mask is loaded when the card takes IMU input, and for a temporal card (its
    ``context`` T > 0) the T frames before the image go out as ``context`` (T x 3 x H x W,
    oldest first), augmented as the image is.  The augmentation of an item is drawn from
    (seed, epoch, round, index): the same however many workers or ranks load it, and
    different each time an epoch draws it again.
    """

    def __init__(self, dataset, preprocess: Preprocess, augment: Augment | None, seed: int):
        self.dataset, self.preprocess, self.augment, self.seed = dataset, preprocess, augment, seed
        self.imu, self.context = preprocess.card.imu, preprocess.card.context

    def __len__(self) -> int:
        return len(self.dataset)

    def _donor(self, rng) -> np.ndarray:
        return self.dataset[int(rng.integers(len(self.dataset)))]["image"]

    def __getitem__(self, key) -> dict:
        epoch, round_, index = key if isinstance(key, tuple) else (0, 0, key)
        item, p = self.dataset[index], self.preprocess
        sample = Sample(p.resize(item["image"]), p.resize_mask(item["labels"]),
                        p.resize_mask(item["imu"]) if self.imu else None,
                        tuple(p.resize(frame) for frame in item["context"]) if self.context else ())
        if self.augment is not None:
            sample = self.augment(sample, np.random.default_rng([self.seed, epoch, round_, index]), self._donor)
        out = {"image": torch.from_numpy(np.ascontiguousarray(p.normalise(sample.image))),
               "labels": torch.from_numpy(sample.labels.astype(np.int64))}
        if self.imu:
            out["imu"] = torch.from_numpy(sample.imu.astype(np.float32))
        if self.context:
            out["context"] = torch.from_numpy(np.ascontiguousarray(p.normalise(np.stack(sample.context))))
        return out


class ResumableSampler(Sampler):
    """(epoch, round, index) keys in an order that is a function of (seed, epoch), split across ranks.

    An epoch is ``samples`` draws (default: the dataset's length): whole shuffled passes
    over the dataset (round 0, 1, ...), each a permutation keyed by (seed, epoch, round),
    the last one cut short, so that every item is drawn as evenly as possible.  ``skip``
    drops the first samples of this rank's epoch: after a mid-epoch resume the run
    continues with exactly the samples it had not seen.
    """

    def __init__(self, length: int, seed: int, shuffle: bool = True, rank: int = 0, world: int = 1,
                 samples: int | None = None):
        self.length, self.seed, self.shuffle, self.rank, self.world = length, seed, shuffle, rank, world
        self.samples = length if samples is None else samples
        self.epoch, self.skip = 0, 0

    def set_epoch(self, epoch: int) -> None:
        if epoch != self.epoch:
            self.skip = 0
        self.epoch = epoch

    def _keys(self) -> np.ndarray:
        rounds = -(-self.samples // self.length)
        order = [np.random.default_rng([self.seed, self.epoch, r]).permutation(self.length) if self.shuffle
                 else np.arange(self.length) for r in range(rounds)]
        keys = np.stack([np.repeat(np.arange(rounds), self.length), np.concatenate(order)], 1)[:self.samples]
        per_rank = len(self)
        keys = np.resize(keys, (per_rank * self.world, 2))  # pad by repeating, as DistributedSampler does
        return keys[self.rank::self.world]

    def __iter__(self):
        return iter([(self.epoch, int(r), int(i)) for r, i in self._keys()[self.skip:]])

    def __len__(self) -> int:
        return -(-self.samples // self.world)


class ResumableLoader(DataLoader):
    """A DataLoader whose position inside the epoch is saved in Lightning checkpoints.

    ``progress`` (a dict the LightningModule sets at the start of each batch) says how
    many batches of the epoch are trained once that batch's step is done; Lightning stores
    :meth:`state_dict` in the checkpoint and calls :meth:`load_state_dict` on resume.  Its
    length stays the whole epoch's, as Lightning's own batch count continues from the
    checkpoint too.
    """

    def __init__(self, dataset, sampler: ResumableSampler, progress: dict, **kwargs):
        super().__init__(dataset, sampler=sampler, **kwargs)
        self.progress = progress

    def state_dict(self) -> dict:
        return {"epoch": self.sampler.epoch, "batches": int(self.progress.get("batches", 0))}

    def load_state_dict(self, state: dict) -> None:
        self.sampler.epoch = state["epoch"]
        self.sampler.skip = state["batches"] * self.batch_size
        self.progress["batches"] = state["batches"]



class WaSRData(L.LightningDataModule):
    """Builds the loaders once Lightning knows this process's rank and the world size."""

    def __init__(self, config: TrainingConfig, train: TrainingSet, val: TrainingSet | None, progress: dict):
        super().__init__()
        self.config, self.train_set, self.val_set, self.progress = config, train, val, progress

    def train_dataloader(self):
        d = self.config.data
        sampler = ResumableSampler(len(self.train_set), self.config.seed, True, self.trainer.global_rank,
                                   self.trainer.world_size, d.samples_per_epoch)
        return ResumableLoader(self.train_set, sampler, self.progress, batch_size=d.batch_size,
                               num_workers=d.workers, drop_last=len(sampler) > d.batch_size)

    def val_dataloader(self):
        if self.val_set is None:
            return []
        d = self.config.data
        sampler = ResumableSampler(len(self.val_set), 0, False, self.trainer.global_rank, self.trainer.world_size)
        return DataLoader(self.val_set, sampler=sampler, batch_size=d.val_batch_size, num_workers=d.workers)
