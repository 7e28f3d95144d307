"""Make tests/data/golden: the inputs (``wasr synth``, kept as files) and the outputs of each case of
tests/golden_cases.py.  Run once, on main before a change that must not move the outputs:

    python tests/make_golden.py            # inputs made when absent, outputs recorded
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from golden_cases import CASES, INPUTS, run, save

SYNTH = {  # folder: (wasr synth options, what of its output the cases read)
    "mastr": (["--layout", "mastr", "--frames", "4", "--seed", "3"], ["images", "imus"]),
    "video": (["--layout", "video", "--frames", "4", "--seed", "4"], ["synthetic.mp4",
                                                                      "synthetic_calibration.yaml"]),
    "bag": (["--layout", "rosbag", "--frames", "3", "--seed", "5"], ["synthetic.mcap"]),
    "mods": (["--layout", "mods", "--frames", "3", "--num-sequences", "2", "--seed", "6"],
             ["mods.json", "calibration", "imu_offsets.json", "sequence_mapping.txt", "dextr_coverage.json",
              "sequences"]),
}


def make_inputs() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        for folder, (options, kept) in SYNTH.items():
            made = Path(tmp) / folder
            subprocess.run([sys.executable, "-m", "wasr", "synth", *options, "--size", "160x120", "--out", str(made)],
                           check=True)
            for name in kept:
                copy = shutil.copytree if (made / name).is_dir() else shutil.copy2
                (INPUTS / folder).mkdir(parents=True, exist_ok=True)
                copy(made / name, INPUTS / folder / name)


def main() -> None:
    if not INPUTS.is_dir():
        make_inputs()
    for case in CASES:
        with tempfile.TemporaryDirectory() as tmp:
            result = run(case, Path(tmp) / "out")
            if result.returncode:
                raise SystemExit(f"{case}: wasr predict failed:\n{result.stderr}")
            save(case, Path(tmp) / "out")
            print(f"{case}: recorded")


if __name__ == "__main__":
    main()
