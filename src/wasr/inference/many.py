"""``wasr predict SOURCE...`` (:func:`predict_many`): several sources into one ``--out`` tree, each one
run of :func:`.predict.predict`.

Every source (a video, a bag, an image folder, an image, a MODS folder; a glob names each of its
matches) is a :class:`Task`: a :class:`~.spec.PredictSpec` whose ``out`` is ``OUT/<name>`` (the
source's file or folder name without its suffix), run by the one loop with the source's own
sources and sinks, into an :class:`~wasr.outputs.OutputFolder` with its own manifest and lock.
An image folder may be split into shards of N frames (``shard_frames``), each a task of its own,
``OUT/<name>/<first>-<last>`` (positions among the kept frames).  A MODS folder (``layout="mods"``) is a
task per sequence, ``OUT/<name>/<sequence>``, which holds that sequence's masks where the run of the
whole folder into ``OUT/<name>`` puts them.  Hence:

- a task's folder holds what ``wasr predict SOURCE --out OUT/<name>`` would write (a shard's or a
  sequence's part of it);
- a rerun resumes: a finished task is skipped, an unfinished one goes on as its source resumes
  (an image folder frame by frame, a video or a bag redone whole), also one whose worker died;
- the tasks are listed in ``OUT/.wasr-sources.json`` (:func:`wasr.outputs.write_sources`), whose
  finished ones ``wasr evaluate`` reads, naming the others;
- a task that fails is reported by its name, and the others run.

The tasks run in this process one after the other with one Detector (``ray=None``), or on a Ray
cluster, each worker an actor that holds one Detector (:mod:`.cluster`).
"""

from __future__ import annotations

import glob as globbing
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..data.frames import ImageFiles, Selection, source_kind
from ..data.mods import ModsLayout
from ..data.rosbag import is_bag
from ..errors import InputError
from ..outputs import write_sources
from .runs import PredictRun, describe
from .spec import PredictSpec


@dataclass(frozen=True)
class DetectorOptions:
    """What each worker builds its :class:`~.detector.Detector` from (its arguments)."""

    model: str
    weights: str | None = None
    backend: str = "auto"
    device: str = "cpu"
    size: tuple[int, int] | None = None
    quantized: str | None = None

    def open(self):
        from .detector import Detector

        return Detector(self.model, self.weights, backend=self.backend, device=self.device, size=self.size,
                        quantized=self.quantized)


@dataclass(frozen=True)
class Task:
    """One source (or shard of a folder): its ``name`` (its folder below the tree's root) and its run."""

    name: str
    spec: PredictSpec


def expand(sources) -> list[str]:
    """The sources, a glob replaced by its matches (sorted); a glob that matches nothing is refused."""
    found = []
    for source in map(str, sources):
        if Path(source).exists() or not any(c in source for c in "*?["):
            found.append(source)
            continue
        matches = sorted(globbing.glob(source, recursive=True))
        if not matches:
            raise InputError(f"{source}: no file or folder matches")
        found.extend(matches)
    return found


def task_name(source: str) -> str:
    """A source's folder below the tree's root: its file or folder name without the suffix."""
    if source_kind(source) in ("camera", "stream"):
        raise InputError(f"{source}: a camera or a stream runs until it is stopped; predict it alone "
                         "(wasr predict SOURCE --out FOLDER)")
    path = Path(source)
    return path.name if path.is_dir() else path.stem


def shards(task: Task, frames: int, card) -> list[Task]:
    """An image folder's task as tasks of ``frames`` kept frames each (other sources stay whole)."""
    spec = task.spec
    if spec.layout != "tree" or is_bag(spec.source) or not Path(spec.source).is_dir():
        return [task]
    if card.stateful:
        raise InputError(f"--shard-frames {frames}: {card.name} carries its memory from frame to frame (context "
                         f"{card.context}); a shard would start without it. Predict {spec.source} whole")
    chosen = spec.selection
    total = len(ImageFiles(spec.source, spec.frame_times, chosen.stride, chosen.max_frames, exclude=spec.own_folders))
    parts = []
    for first in range(0, total, frames):
        count = min(frames, total - first)
        name = f"{task.name}/{first:06d}-{first + count - 1:06d}"
        parts.append(Task(name, replace(spec, out=spec.out / name.partition("/")[2],
                                        selection=Selection(chosen.stride, count, first))))
    return parts


def sequences(task: Task) -> list[Task]:
    """A MODS folder's task as one task per sequence that holds kept frames (see the module notes)."""
    spec = task.spec
    try:
        kept = spec.selection.apply(ModsLayout(spec.source, coverage=False).frames)
    except (InputError, OSError):  # no MODS folder: the task fails when it runs, named, and the others run
        return [task]
    return [Task(f"{task.name}/{folder}", replace(spec, out=spec.out / folder, mods_sequence=folder))
            for folder in dict.fromkeys(frame.sequence for frame in kept)]


def plan(sources, out, card, make_spec: Callable[[str, Path], PredictSpec],
         shard_frames: int | None = None) -> list[Task]:
    """The tasks of ``sources`` into the tree ``out``: ``make_spec(source, folder)`` is each one's run;
    two sources of one name are refused."""
    if shard_frames is not None and shard_frames < 1:
        raise InputError(f"--shard-frames {shard_frames}: give a number of frames, 1 or more")
    out, tasks, named = Path(out), [], {}
    for source in expand(sources):
        name = task_name(source)
        if name in named:
            raise InputError(f"{named[name]} and {source} would both write {out / name}: give sources of "
                             "distinct names")
        named[name] = source
        task = Task(name, make_spec(source, out / name))
        if task.spec.layout == "mods":
            tasks.extend(sequences(task))
        else:
            tasks.extend(shards(task, shard_frames, card) if shard_frames else [task])
    return tasks


@dataclass
class ManyRun:
    """What :func:`predict_many` did: each finished task's run, each failed one's error, by name;
    ``seconds``: each task from its start (its submission to a worker) to its result;
    ``started``/``ready``/``finished``: ``time.perf_counter()`` at the call, when the workers held
    their Detectors, and at the end."""

    out: Path
    total: int
    runs: dict[str, PredictRun] = field(default_factory=dict)
    failed: dict[str, str] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)
    started: float = 0.0
    ready: float = 0.0
    finished: float = 0.0

    @property
    def written(self) -> int:
        return sum(run.written for run in self.runs.values())

    @property
    def interrupted(self) -> bool:
        return any(run.interrupted for run in self.runs.values())

    @property
    def frames_per_s(self) -> float | None:
        """Frames written per second, from when the workers were ready."""
        seconds = (self.finished or time.perf_counter()) - self.ready
        return self.written / seconds if self.written and seconds > 0 else None

    def report(self, name: str, seconds: float, run: PredictRun | None = None, error: str | None = None) -> None:
        self.seconds[name] = seconds
        if run is not None:
            self.runs[name] = run
        else:
            self.failed[name] = error

    def summary(self) -> tuple[list[str], list[str], int]:
        """What ``wasr predict SOURCE...`` says at the end: (lines, problems, exit status)."""
        skipped = sum(run.skipped for run in self.runs.values())
        rate = f"{self.frames_per_s:.2f} frames/s" if self.frames_per_s else "no frame predicted"
        lines = [f"wrote {self.written} frames of {len(self.runs)} of {self.total} sources to {self.out}"
                 + (f", skipped {skipped} already done" if skipped else ""),
                 f"start-up {self.ready - self.started:.2f} s (to the workers' models), {rate}, "
                 f"wall {self.finished - self.started:.2f} s"]
        problems = [f"failed: {name}: {error}" for name, error in self.failed.items()]
        for name, run in self.runs.items():
            problems += [f"failed: {name}: {problem}" for problem in run.failed]
        left = self.total - len(self.runs) - len(self.failed)
        if self.interrupted or left:
            problems.append(f"interrupted: the run stopped before its end ({left} sources not started); a rerun "
                            "continues with the sources not done")
            return lines, problems, 130
        return lines, problems, 1 if problems else 0


def predict_many(sources, out, detector: DetectorOptions, *, ray: str | None = None, workers: int = 1,
                 threads: int = 1, shard_frames: int | None = None,
                 progress: Callable[[int, int, float | None], None] | None = None, **options) -> ManyRun:
    """Predict every source of ``sources`` into the tree ``out`` (see the module notes).

    ``options``: the runs' options (:meth:`PredictSpec.from_options`, the same for every source);
    ``ray``: None runs the tasks here, one after the other; ``"local"`` starts a Ray for the run (on
    127.0.0.1), ``auto``, ``ray://host:port`` or ``host:port`` is Ray's address of a running cluster;
    ``workers``: Ray actors, each with one Detector on ``threads`` CPU threads (or one GPU, device
    cuda); ``progress(sources done, sources, frames/s)`` after each source."""
    from ..models import get_config

    if workers < 1 or threads < 1:
        raise InputError(f"--workers {workers}, --worker-threads {threads}: both must be 1 or more")
    single = [f"--{name}" for name in ("foxglove", "coco") if options.get(name) is not None]
    if single:  # every task would serve on one port, or write one file over the others'
        raise InputError(f"{' and '.join(single)}: for the run of one source; give one, without --ray or "
                         "--shard-frames")
    if ray is not None:
        from .cluster import check_address, require

        check_address(ray)
        require()
    started = time.perf_counter()
    tasks = plan(sources, out, get_config(detector.model),
                 lambda source, folder: PredictSpec.from_options(source, folder, **options), shard_frames)
    write_sources(out, {task.name: task.spec.source for task in tasks},
                  {task.name: task.spec.mods_sequence for task in tasks if task.spec.mods_sequence is not None})
    result = ManyRun(Path(out), len(tasks), started=started)

    def report(task: Task, seconds: float, run: PredictRun | None = None, error: str | None = None) -> None:
        result.report(task.name, seconds, run, error)
        if progress:
            progress(len(result.runs) + len(result.failed), result.total, result.frames_per_s)

    if ray is None:
        _run_here(detector, tasks, result, report)
    else:
        from .cluster import run_on_ray

        run_on_ray(tasks, detector, ray, workers, threads, result, report)
    result.finished = time.perf_counter()
    return result


def _run_here(options: DetectorOptions, tasks: list[Task], result: ManyRun, report) -> None:
    """The tasks one after the other with one Detector; a signal's stop ends the run after its task."""
    from .predict import predict

    detector = options.open()
    result.ready = time.perf_counter()
    for task in tasks:
        begun = time.perf_counter()
        try:
            run = predict(detector, task.spec)
        except Exception as e:  # noqa: BLE001 -- one source's failure, named; the others run
            report(task, time.perf_counter() - begun, error=describe(e))
            continue
        report(task, time.perf_counter() - begun, run)
        if run.interrupted:
            break
