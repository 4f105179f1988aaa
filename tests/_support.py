"""Helpers shared by several test modules (imported as `_support`; pytest puts tests/ on sys.path,
and test_oclgrind.py's worker runs from this folder)."""
from __future__ import annotations

from pathlib import Path


def tiny_animation(tmp_path: Path, frames: int = 3, size: tuple[int, int] = (24, 16), extra: str = "") -> Path:
    """A fast 2D animation file: a square of inversion turning by 40 degrees over ``frames``."""
    p = tmp_path / "tiny.toml"
    p.write_text(f"""
name = "tiny"
fps = 12
frames = {frames}
[scene]
name = "tiny"
[scene.fractal]
dim = 2
shape = "rotate(square(0.8), $a)"
min_shape = "circle(0.3)"
scale = -1.45
fold = 0.95
iterations = 7
bailout = 4.8
[scene.params]
a = 0.0
[scene.view]
width = 5.0
[scene.render]
width = {size[0]}
height = {size[1]}

[[track]]
key = "$a"
interpolation = "linear"
keys = [[0, 0.0], [{frames - 1}, 40.0]]
{extra}
""")
    return p


def default_expression(name: str, dim: int) -> str:
    """The name with every argument at its default; required shape arguments are default balls and
    cubes, a gauge gets the Euclidean norm."""
    from clbox.shapes import lookup

    prim, _ = lookup(name)
    parts = []
    for spec in prim.params_for(dim):
        if spec.kind == "shape":
            parts.append("cube" if not parts else "ball")
        elif spec.kind == "shapes":
            parts += ["ball", "cube"]
        elif spec.kind == "formula":
            parts.append("sqrt(" + " + ".join(f"{c}^2" for c in "xyzw"[:dim]) + ")")
        elif spec.default is None:  # a required number: its lower bound, else 1
            parts.append(f"{spec.lo if spec.lo is not None and not spec.lo_open else 1}")
    return f"{name}({', '.join(parts)})" if parts else name


def camera_move(path: Path, scene: Path, eyes, targets, frames: int, sets: dict, name: str = "slide") -> Path:
    """An animation file at ``path``: ``scene`` with its camera eye and target moving linearly from
    ``eyes[0]``/``targets[0]`` at frame 0 to ``eyes[1]``/``targets[1]`` at the last frame; ``sets``: its [set]."""
    def vec(v) -> str:
        return "[" + ", ".join(f"{float(x):.9f}" for x in v) + "]"

    body = "\n".join(f'"{k}" = {v}' for k, v in sets.items())
    tracks = "".join(f'''[[track]]
key = "{key}"
interpolation = "linear"
keys = [[0, {vec(a)}], [{frames - 1}, {vec(b)}]]
''' for key, (a, b) in (("camera.eye", eyes), ("camera.target", targets)))
    path.write_text(f'name = "{name}"\nscene = "{scene.as_posix()}"\nfps = 24\nframes = {frames}\n'
                    f'[set]\n{body}\n{tracks}')
    return path


def assert_2d_iterations_match(renderer, scene, bands: int = 3, share: float = 0.995, what: str = "") -> None:
    """A 2D render's "iterations" pass against the float64 escape iteration (clbox.engine.reference, which
    iterates a formula scene by its own reference): at least ``bands`` escape bands, ``share`` of pixels equal."""
    import numpy as np

    from clbox.engine import reference as ref

    got = renderer.render(scene, passes=("iterations",)).passes["iterations"]
    want = ref.iterations_2d(scene)
    assert len(np.unique(want)) >= bands, "the view should show several escape bands"
    agree = np.mean(got == want)
    assert agree >= share, f"{what}: only {agree:.4f} of pixels agree"
