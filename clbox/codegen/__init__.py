"""IR -> OpenCL C. Only structure becomes source; every value lives in the parameter buffer."""
from .shapes import ShapeProgram, SlotLayout, emit_shapes
from .assemble import assemble, prelude

__all__ = ["ShapeProgram", "SlotLayout", "emit_shapes", "assemble", "prelude"]
