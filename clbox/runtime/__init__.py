"""OpenCL runtime: device choice, one context and queue per process, memoised programs."""
from .device import Runtime, get_runtime, kernels_dir, list_devices

__all__ = ["Runtime", "get_runtime", "kernels_dir", "list_devices"]
