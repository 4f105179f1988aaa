"""OpenCL runtime: device choice, one context and queue per process, memoised programs."""
from .device import Runtime, get_runtime, kernel_digest, kernels_dir, limit_pocl_threads, list_devices, pocl_env

__all__ = ["Runtime", "get_runtime", "kernel_digest", "kernels_dir", "limit_pocl_threads", "list_devices", "pocl_env"]
