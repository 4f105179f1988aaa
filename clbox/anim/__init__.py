"""The pure-math animation layer: keyframe tracks, interpolations, camera paths, frame ranges."""
from .camera import CameraPath
from .frameranges import format_frame_ranges, parse_frame_ranges
from .interpolate import (
    DEFAULT_SHAPE_INTERPOLATION,
    EXTEND_MODES,
    INTERPOLATION_NAMES,
    Interpolation,
    Track,
    parse_interpolation,
)

__all__ = [
    "CameraPath",
    "DEFAULT_SHAPE_INTERPOLATION",
    "EXTEND_MODES",
    "INTERPOLATION_NAMES",
    "Interpolation",
    "Track",
    "format_frame_ranges",
    "parse_frame_ranges",
    "parse_interpolation",
]
