"""Regenerate the figures of docs/user-guide.md (docs/figures/*.png) with the CLI commands it shows.

Usage: ``.venv/bin/python docs/make_figures.py`` (a few minutes on two cores).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIG = ROOT / "docs" / "figures"

STUDY = """[study]
name = "clutch C, last-stage hysteresis"
conditions = ["wot"]
rpm = [2000.0, 2600.0]
rpm_points = 121
[sweep]
harmonics = 128
stability = false
check_points = 0
[[grid]]
name = "C"
clutch = "C"
vary = { "clutch.C.hysteresis[3]" = [15.0, 20.0, 26.5, 35.0] }
"""


def hbtool(*args: str) -> None:
    cmd = [str(ROOT / ".venv" / "bin" / "hbtool"), *args]
    print("$ hbtool", " ".join(args), flush=True)
    subprocess.run(
        cmd,
        check=True,
        cwd=ROOT,
        env={**os.environ, "MPLBACKEND": "Agg", "OPENBLAS_NUM_THREADS": "1"},
        stdout=subprocess.DEVNULL,
    )


def main() -> None:
    FIG.mkdir(parents=True, exist_ok=True)
    hbtool("frf", "--plot", str(FIG / "frf.png"))
    hbtool("clutch", "--plot", str(FIG / "clutch.png"))
    hbtool("criterion", "--vary", "rpm", "--range", "600:6000", "--plot", str(FIG / "criterion.png"))
    hbtool("frc", "examples/duffing.toml", "--plot", str(FIG / "frc.png"))
    hbtool("hb", "--clutch", "A", "--condition", "wot", "--rpm", "1800", "--plot", str(FIG / "hb.png"))
    hbtool(
        "sweep",
        "--clutch",
        "C",
        "--condition",
        "wot",
        "--rpm",
        "1000:4000",
        "--check-points",
        "0",
        "--plot",
        str(FIG / "sweep.png"),
    )
    with tempfile.TemporaryDirectory() as tmp:
        study = Path(tmp) / "study.toml"
        study.write_text(STUDY)
        hbtool("study", str(study), "--out", tmp, "--workers", "1")
        (FIG / "comparison.png").write_bytes((Path(tmp) / "comparison.png").read_bytes())
    print(f"figures in {FIG}", file=sys.stderr)


if __name__ == "__main__":
    main()
