"""IR -> OpenCL C. Only structure becomes source; every value lives in the parameter buffer."""
from .assemble import assemble, prelude
from .shapes import ShapeProgram, SlotLayout, emit_shapes

__all__ = ["ShapeProgram", "SlotLayout", "emit_shapes", "assemble", "prelude"]
