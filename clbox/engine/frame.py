"""A rendered frame: its passes as float32 NumPy arrays, with what made it (shared by the grid and
adaptive renders)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import RenderError
from ..scene.model import Scene

PASS_CHANNELS = {"RGBA": 4, "iterations": 1, "Z": 1, "N": 3, "steps": 1, "trap": 4, "beauty": 4, "background": 3,
                 "distance": 1, "P": 3, "albedo": 3, "overstep": 1}


@dataclass
class Frame:
    """One rendered frame: float32 passes, the program's sha256 and the kernels' wall time."""

    passes: dict[str, np.ndarray]
    kernel_hash: str
    seconds: float
    scene: Scene | None = None
    tiles: int = 1
    device: str = ""
    meta: dict = field(default_factory=dict)

    def march(self) -> dict:
        """What the march did that a frame's file and log keep (deterministic: no timings): the step
        "auto" chose for it and what its measurement found, and the share of hits that overstepped."""
        out: dict = {}
        auto = self.meta.get("fudge_auto")
        if auto:
            out.update({k: auto[k] for k in ("fudge", "step", "max_steps", "mask_differ", "deeper_of_hits")})
        if "overstep_share" in self.meta:
            out["overstep_share"] = round(float(self.meta["overstep_share"]), 6)
        return out

    @property
    def rgba(self) -> np.ndarray:
        """The picture as display outputs show it (the scene's view applied), (H, W, 4) float32 decoded
        to linear with the sRGB curve, alpha 1."""
        return self.passes["RGBA"]

    @property
    def beauty(self) -> np.ndarray:
        """3D/4D: the scene-linear light, (H, W, 4) float32 premultiplied, alpha = coverage (an EXR's
        R, G, B, A); 2D: the picture."""
        return self.passes.get("beauty", self.passes["RGBA"])

    def display(self, dtype=np.uint8) -> np.ndarray:
        """The picture as a PNG of this frame shows it: sRGB (H, W, 3) integers."""
        from ..output import to_display

        return to_display(self.rgba, dtype=dtype)

    def save(self, path, *, bits: int | None = None):
        """Write the frame atomically (EXR: every pass; PNG/TIFF/JPEG: the beauty) with its scene as
        provenance, so ``clbox render --from`` can render it again; the folder is created if needed.
        Returns the path."""
        from pathlib import Path

        from ..output import check_output, write_image
        from ..version import __version__
        from .camera_space import exr_header

        path = Path(path)
        check_output(path, bits)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise RenderError(f"cannot create the folder {path.parent}: {err.strerror}") from None

        meta: dict[str, Any] = {"clbox_version": __version__, "kernel_hash": self.kernel_hash}
        if self.scene is not None:
            meta = {"scene": self.scene.to_dict(), **meta}
        header = exr_header(self.scene) if self.scene is not None else None
        return write_image(path, self.passes, meta, bits=bits, header=header)

    def _repr_png_(self) -> bytes:
        """PNG bytes of the beauty, so a Jupyter notebook shows the frame."""
        import tempfile
        from pathlib import Path

        from ..output import write_image

        with tempfile.TemporaryDirectory(prefix="clbox-repr-") as tmp:
            path = write_image(Path(tmp) / "frame.png", {"RGBA": self.rgba})
            return path.read_bytes()
