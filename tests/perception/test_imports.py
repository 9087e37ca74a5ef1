"""Importing the perception package (and the perceive command) stays cheap: heavy libraries load on use."""

from __future__ import annotations

import subprocess
import sys

HEAVY = ("open3d", "cv2", "gtsam", "onnxruntime")


def test_perception_modules_import_no_heavy_library() -> None:
    code = (
        "import sys\n"
        "import ltmem.perception, ltmem.perception.pipeline, ltmem.evals.render, ltmem.commands.perceive\n"
        f"print([m for m in {HEAVY!r} if m in sys.modules])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"
