"""`wasr predict SOURCE...` on a local Ray (2 workers of 1 thread) against one process of 2 threads.

    nice -n 0 .venv/bin/python benchmarks/ray.py [--videos 8] [--frames 8] [--repeats 2]

Input: ``--videos`` generated videos of ``--frames`` frames at 160x120 (``write_video``), predicted by
``wasr_resnet18`` (random weights, PyTorch float32, working size 128x96) into a tree with
:func:`wasr.predict_many`.  Per run: the wall time from the call to the end; the start-up (to the
workers' models: for Ray its start and the actors' Detectors); and per source the time from its
submission to its result less its frame loop (``PredictRun.finished - started``), i.e. what
a source costs besides its frames (opening its folder and manifest, the sinks' commit, and on Ray
the task's transfer and scheduling).  Runs alternate (one process, Ray, ...); medians printed.
The two trees are checked to be identical (masks, detections, manifests).
"""

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).parent.resolve()]  # not this ray.py

from wasr.data.synthetic import generate_sequence  # noqa: E402
from wasr.data.synthetic.writers import write_video  # noqa: E402
from wasr.inference.many import DetectorOptions, predict_many  # noqa: E402
from wasr.outputs import LOCK  # noqa: E402

OPTIONS = DetectorOptions("wasr_resnet18", None, "torch", "cpu", (128, 96))


def tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name != LOCK}


def measure(sources, out: Path, **how) -> dict:
    begun = time.perf_counter()
    run = predict_many(sources, out, OPTIONS, **how)
    wall = time.perf_counter() - begun
    assert not run.failed, run.failed
    extra = [run.seconds[name] - (r.finished - r.started) for name, r in run.runs.items()]
    loops = [r.finished - r.started for r in run.runs.values()]
    return {"wall": wall, "startup": run.ready - run.started, "work": run.finished - run.ready,
            "extra": statistics.median(extra), "loop": statistics.median(loops), "frames": run.written}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--videos", type=int, default=8)
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    import torch

    torch.set_num_threads(2)  # the one process: 2 threads; each Ray worker sets its own 1
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        sources = [str(write_video(generate_sequence(k, args.frames, (160, 120)), root / f"v{k}.mp4", fps=10.0))
                   for k in range(args.videos)]
        results = {"one process, 2 threads": [], "Ray local, 2 workers x 1 thread": []}
        for repeat in range(args.repeats):
            here, ray = root / f"here{repeat}", root / f"ray{repeat}"
            results["one process, 2 threads"].append(measure(sources, here))
            results["Ray local, 2 workers x 1 thread"].append(measure(sources, ray, ray="local", workers=2, threads=1))
            assert tree(here) == tree(ray), "the Ray tree differs from the one process's"
    print(f"{args.videos} videos x {args.frames} frames (160x120), wasr_resnet18 at 128x96, torch float32; "
          f"median of {args.repeats}; trees identical")
    print("| run | wall s | start-up s | sources s | frames/s (sources) | per source: loop s | per source: "
          "besides its frames s |")
    print("|---|---|---|---|---|---|---|")
    for name, runs in results.items():
        m = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
        print(f"| {name} | {m['wall']:.2f} | {m['startup']:.2f} | {m['work']:.2f} | {m['frames'] / m['work']:.2f} | "
              f"{m['loop']:.3f} | {m['extra']:.3f} |")


if __name__ == "__main__":
    main()
