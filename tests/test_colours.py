"""One colour per material in every picture, from the settings' `color` index."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cad2pfc.colours import PALETTE, material_colours, material_indices
from cad2pfc.config import load_settings

ROOT = Path(__file__).resolve().parents[1]


def test_toml_color_is_used_and_repeats_move_on(tmp_path: Path) -> None:
    slope = load_settings(None, ROOT / "samples" / "slope" / "slope.dxf")
    assert material_indices(slope) == {"sand": 2, "clay": 3, "rock": 4, "default": 1}
    assert material_colours(slope)["clay"] == PALETTE[3]
    cfg = tmp_path / "s.toml"
    cfg.write_text("[materials.a]\ncolor = 2\n[materials.b]\ncolor = 2\n[materials.c]\n")
    idx = material_indices(load_settings(cfg), extra=["stray"])
    assert idx["a"] == 2 and len(set(idx.values())) == len(idx) == 5  # a, b, c, default, stray
    assert idx["c"] != idx["default"]  # both ask for the default index 1


def test_stage_segments_and_servo_picture(tmp_path: Path) -> None:
    from cad2pfc.report.history_plots import servo_png, stage_segments

    step = np.arange(100, 1100, 100)
    stage = ["expansion: radius change 1"] * 4 + ["servo: walls moving"] * 6
    assert stage_segments(step, stage) == [(100, 400, stage[0]), (500, 1000, stage[-1])]
    ws = np.where(step[:, None] < 500, 0.0, 1e4) * np.ones((1, 3))  # zero stress: no gaps
    trace = {
        "step": step,
        "stage": np.array(stage),
        "wall_stress": ws,
        "mean_unbalanced": np.full(10, 1e-3),
        "kinetic_energy": np.ones(10),
        "ball_area": np.linspace(0.5, 0.8, 10),
        "wall_id": np.array([1, 2, 3]),
    }
    out = servo_png(tmp_path / "servo.png", trace, 1e4, 0.05, target=0.2, area=1.0, stage_cap=300)
    assert out.stat().st_size > 10_000
