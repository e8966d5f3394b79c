"""tools/eval_looks.py (issue 23's measure) on the built-in sample: the fitted character
at rest through the picture's camera has the picture's colours (palette distance near
0), a take measures within [0, 1] for both views, and the contact sheet is written."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_eval_looks_on_the_sample(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("eval_looks", REPO / "tools" / "eval_looks.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    samples = REPO / "samples"
    sheet = tmp_path / "sheet.png"
    code = tool.main([str(samples / "picture.png"), "--mask", str(samples / "picture_mask.png"),
                      "--joints", str(samples / "picture_joints.json"), "--bvh",
                      str(samples / "walk.bvh"), "--every", "12", "--size", "192",
                      "--sheet", str(sheet)])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0 and sheet.is_file()
    rest = re.search(r"\(at rest\)\s+picture\s+([\d.]+)", out)
    assert rest and float(rest.group(1)) <= 0.03, out  # the picture itself, but antialiasing
    for view in ("take", "three-quarter"):
        m = re.search(rf"walk\.bvh\s+{view}\s+([\d.]+)\s+([\d.]+)", out)
        assert m, out
        median, worst = float(m.group(1)), float(m.group(2))
        assert 0.0 <= median <= worst <= 1.0
