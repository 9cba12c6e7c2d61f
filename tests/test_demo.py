"""`make demo` end to end: every demonstration runs on the generated code and writes its plot."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PLOTS = {"panda_computed_torque.png", "ur5_computed_torque.png", "panda_rod_000.png",
         "panda_push_004.png", "cole_001.png", "hand_001.png"}


def test_demo_writes_every_plot(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "hybridgen", "demo", "--out", str(tmp_path),
                           "--root", str(ROOT)], capture_output=True, text=True, check=False,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert {p.name for p in tmp_path.iterdir()} == PLOTS
    assert all((tmp_path / name).stat().st_size > 10_000 for name in PLOTS)
    for line in ("panda_rod (fixed faces)", "panda_push (light soft plate)", "cartesian3_peg:",
                 "hand_pen:"):
        assert line in proc.stdout
