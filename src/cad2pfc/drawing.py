"""Stage 1's result: what a drawing says, as plain closed outlines (numpy only).

:func:`cad2pfc.dxf_reader.read_drawing` makes a :class:`Drawing`; :mod:`cad2pfc.geometry` takes it.
Conventions: coordinates are metres in the drawing's own (world) frame (drawing units times
``scale``); rings are open (first point != last) and not yet oriented or cleaned.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Outline:
    """A closed outline: (n, 2) float64 metres, drawing coordinates, open ring."""

    points: np.ndarray
    layer: str
    handle: str
    kind: str

    def describe(self) -> str:
        """``KIND #handle on layer LAYER`` for messages."""
        return f"{self.kind} #{self.handle} on layer {self.layer}"

    def __repr__(self) -> str:
        return f"<Outline {self.describe()}, {len(self.points)} points>"


@dataclass(frozen=True)
class Drawing:
    """Everything the drawing says, in metres (drawing frame)."""

    path: Path
    sha256: str
    units: str
    scale: float
    boundaries: tuple[Outline, ...]
    deliveries: tuple[Outline, ...]
    zones: tuple[tuple[str, Outline], ...]
    ignored_layers: tuple[str, ...]
    warnings: tuple[str, ...]

    def __repr__(self) -> str:
        return (
            f"<Drawing {self.path.name}: {len(self.boundaries)} boundary, "
            f"{len(self.deliveries)} delivery, {len(self.zones)} zone outlines, {self.units}>"
        )


# $INSUNITS code -> (name, metres per unit). 0 = unitless.
INSUNITS: dict[int, tuple[str, float]] = {
    1: ("in", 0.0254),
    2: ("ft", 0.3048),
    3: ("mi", 1609.344),
    4: ("mm", 0.001),
    5: ("cm", 0.01),
    6: ("m", 1.0),
    7: ("km", 1000.0),
    8: ("uin", 2.54e-8),
    9: ("mil", 2.54e-5),
    10: ("yd", 0.9144),
    11: ("angstrom", 1e-10),
    12: ("nm", 1e-9),
    13: ("um", 1e-6),
    14: ("dm", 0.1),
    15: ("dam", 10.0),
    16: ("hm", 100.0),
    17: ("Gm", 1e9),
    18: ("au", 1.495978707e11),
    19: ("ly", 9.46073047258e15),
    20: ("pc", 3.08567758149e16),
}
