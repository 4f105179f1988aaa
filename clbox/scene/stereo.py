"""camera.stereo: the layouts of a stereo frame (the eye images it holds, each eye's scene) and the
rules between the stereo values. The model declares the keys (clbox.scene.model.Camera: stereo,
eye_separation, convergence); the engine renders a packed frame eye by eye from ``eye_scene``
(clbox.engine.render) and builds each eye's rays (clbox.engine.program, kernels/render3d.cl); what the
conventions are is in docs/pipeline.md, "Stereo". Nothing here imports the model (it imports these)."""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .model import Scene

STEREO_PACKED = ("over-under", "side-by-side")  # camera.stereo: both eyes in one frame
STEREO_EYES = ("left", "right")  # camera.stereo: one eye at the frame's full size


def stereo_error(scene: "Scene") -> tuple[str, str] | None:
    """The rules of camera.stereo: 3D/4D only, packed layouts of whole eyes, each eye of an equirect
    frame 2:1, no convergence plane without a perspective camera."""
    cam, r = scene.camera, scene.render
    if cam.stereo == "off":
        return None
    if scene.fractal.dim == 2:
        return "camera.stereo", ("camera.stereo (stereo rendering) is for 3D and 4D scenes; a 2D frame has a view "
                                 "window, not a camera")
    if cam.stereo == "over-under" and r.height % 2:
        return "camera.stereo", (f"camera.stereo = \"over-under\" stacks two eyes of width x height/2: "
                                 f"render.height must be even, got {r.width}x{r.height}")
    if cam.stereo == "side-by-side" and r.width % 2:
        return "camera.stereo", (f"camera.stereo = \"side-by-side\" puts two eyes of width/2 x height side by side: "
                                 f"render.width must be even, got {r.width}x{r.height}")
    if cam.projection == "equirect" and cam.stereo in STEREO_PACKED:
        ew, eh = eye_size(scene)
        if ew != 2 * eh:
            if cam.stereo == "over-under":
                rule, example = "render.width must equal render.height", f"{r.width}x{r.width}"
            else:
                rule, example = "render.width must be 4 x render.height", f"{4 * r.height}x{r.height}"
            return "camera.projection", (
                f"camera.projection = \"equirect\" covers 360 x 180 degrees in each eye of camera.stereo = "
                f"\"{cam.stereo}\" ({ew}x{eh} here): {rule}, got {r.width}x{r.height} (e.g. {example})")
    if cam.projection != "perspective" and cam.convergence > 0:
        return "camera.convergence", (
            f"camera.convergence is for the perspective projection: {cam.projection} stereo is omni-directional "
            f"(each ray's origin moves sideways, its direction stays), with no convergence plane; leave it 0")
    return None


def stereo_eyes(scene: "Scene") -> tuple[tuple[str, tuple[int, int, int, int]], ...]:
    """The eye images of the scene's frame, ``(eye, (x0, y0, w, h))`` in its pixels: "over-under" the left
    eye in the top half and the right eye in the bottom half, "side-by-side" the left eye in the left half;
    otherwise one image, the whole frame, named by camera.stereo ("off", "left" or "right")."""
    W, H = int(scene.render.width), int(scene.render.height)
    stereo = scene.camera.stereo if scene.fractal.dim >= 3 else "off"
    if stereo == "over-under":
        return ("left", (0, 0, W, H // 2)), ("right", (0, H // 2, W, H // 2))
    if stereo == "side-by-side":
        return ("left", (0, 0, W // 2, H)), ("right", (W // 2, 0, W // 2, H))
    return ((stereo, (0, 0, W, H)),)


def eye_size(scene: "Scene") -> tuple[int, int]:
    """(width, height) of one eye's image: the frame's, halved for a packed stereo layout."""
    return stereo_eyes(scene)[0][1][2:]


def eye_scene(scene: "Scene", eye: str) -> "Scene":
    """The scene of one eye of a packed stereo frame ("left" or "right"): that eye alone, at the eye's
    size; the packed frame is the two of them side by side or stacked. Other scenes are their own."""
    if scene.fractal.dim < 3 or scene.camera.stereo not in STEREO_PACKED:
        return scene
    if eye not in STEREO_EYES:
        raise ValueError(f"eye must be one of {', '.join(STEREO_EYES)}, got {eye!r}")
    w, h = eye_size(scene)
    return scene.replace(**{"camera.stereo": eye, "render.width": w, "render.height": h})
