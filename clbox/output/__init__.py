"""The output layer: render passes to image files, contact sheets and videos.

Everything that writes pixels to disk goes through here so colour handling (linear renders,
sRGB files), provenance metadata and atomic writes are the same for every command.
"""
from .colour import srgb_decode, srgb_encode, to_display, to_display_uint8
from .images import (
    SUPPORTED_EXTENSIONS,
    check_output,
    file_checksum,
    image_info,
    read_display,
    read_image,
    read_metadata,
    write_image,
)
from .sheet import contact_sheet
from .video import encode_video, find_sequence

__all__ = [
    "SUPPORTED_EXTENSIONS",
    "check_output",
    "contact_sheet",
    "encode_video",
    "file_checksum",
    "find_sequence",
    "image_info",
    "read_display",
    "read_image",
    "read_metadata",
    "srgb_decode",
    "srgb_encode",
    "to_display",
    "to_display_uint8",
    "write_image",
]
