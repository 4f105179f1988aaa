"""Putting a complete OpenCL program together: prelude, hand-written headers, generated code, kernel."""
from __future__ import annotations


def prelude(dim: int) -> str:
    return f"#define CLBOX_DIM {int(dim)}\n#include \"clbox_shapes.h\"\n"


def assemble(dim: int, generated: str, kernel_file: str, defines: dict[str, int] | None = None,
             extra: str = "") -> str:
    """Source for one program; kernel_file is a hand-written .cl under kernels/ (#included).

    The integer defines come before the headers (CLBOX_W, the lane count, shapes clbox_common.h);
    ``extra`` is generated C (macros only) placed after the headers, before the shape code."""
    if not kernel_file.replace("_", "").replace(".", "").isalnum():
        raise ValueError(f"bad kernel file name {kernel_file!r}")
    lines = [f"#define CLBOX_DIM {int(dim)}\n"]
    for name, value in sorted((defines or {}).items()):
        if not name.isidentifier():
            raise ValueError(f"bad define {name!r}")
        lines.append(f"#define {name} {int(value)}\n")
    lines.append("#include \"clbox_shapes.h\"\n")
    lines.append(extra)
    lines.append(generated)
    lines.append(f"#include \"{kernel_file}\"\n")
    return "".join(lines)
