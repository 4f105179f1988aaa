"""clbox: render and animate shape-inversion Mandelboxes with OpenCL on the CPU.

Pipeline: clbox.dsl (parse -> IR) -> clbox.codegen (OpenCL C) -> clbox.runtime (PoCL device)
-> clbox.engine (2D/3D/4D frames) -> clbox.output (EXR/PNG/TIFF, video) -> clbox.anim (keyframes).
"""
__version__ = "0.1.0"
