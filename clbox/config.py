"""Settings: how clbox runs (which device, which kernel, the farm's timeouts), never what it renders.

One frozen object, built once at the edge and passed down: the CLI builds it from its flags over the
``CLBOX_*`` environment variables (read here and nowhere else), the Python API takes it as an
argument, and the farm pickles it into every task, so a worker renders with the client's settings
and no module carries a setting through ``os.environ``. Being frozen and hashable it also keys the
per-process renderer cache of farm workers.

    from clbox import Settings
    s = Settings(kernel="scalar")                  # or Settings.from_env(), as the CLI does
    s = s.with_(lanes=16)                          # a copy; None leaves a value as it is

Nothing here changes a frame's pixels except through the engine's documented identities (packet
and scalar kernels, any lane count, give the same pixels), so settings are not part of a frame's hash.
"""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass

from .errors import ClboxError

KERNELS = ("packet", "scalar")
LANES = (4, 8, 16, 32)


class SettingsError(ClboxError):
    """A setting (flag or environment variable) with a value clbox cannot use."""


@dataclass(frozen=True)
class Settings:
    """device: ``platform[:device]`` by index or name piece (None: the PoCL CPU device).
    kernel: "packet" or "scalar" (None: packet on CPUs). lanes: pixels per packet (None: by device).
    scheduler: a Dask scheduler address for farm commands (None: render here).
    connect_timeout / worker_wait: seconds to reach a scheduler / to wait for its first worker."""

    device: str | None = None
    kernel: str | None = None
    lanes: int | None = None
    scheduler: str | None = None
    connect_timeout: float = 10.0
    worker_wait: float = 60.0

    def __post_init__(self):
        if self.kernel is not None and self.kernel not in KERNELS:
            raise SettingsError(f"kernel must be one of {', '.join(KERNELS)}, got {self.kernel!r}")
        if self.lanes is not None and (isinstance(self.lanes, bool) or self.lanes not in LANES):
            raise SettingsError(f"lanes must be 4, 8, 16 or 32, got {self.lanes!r}")
        for name in ("connect_timeout", "worker_wait"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise SettingsError(f"{name} must be a positive number of seconds, got {v!r}")

    def with_(self, **changes) -> "Settings":
        """A copy with the given values; None means "not given" and keeps the current one."""
        given = {k: v for k, v in changes.items() if v is not None}
        return dataclasses.replace(self, **given) if given else self

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> "Settings":
        """The settings the ``CLBOX_*`` variables ask for (``PYOPENCL_CTX`` names the device too, as in
        pyopencl); a bad value is an error naming the variable."""
        env = os.environ if environ is None else environ
        values: dict = {}
        device = env.get("CLBOX_DEVICE") or env.get("PYOPENCL_CTX")
        if device:
            values["device"] = device
        for var, key, parse in (("CLBOX_KERNEL", "kernel", str), ("CLBOX_LANES", "lanes", int),
                                ("CLBOX_SCHEDULER", "scheduler", str),
                                ("CLBOX_CONNECT_TIMEOUT", "connect_timeout", float),
                                ("CLBOX_WORKER_WAIT", "worker_wait", float)):
            raw = env.get(var)
            if not raw:
                continue
            try:
                values[key] = parse(raw)
            except ValueError:
                raise SettingsError(f"{var}={raw!r}: {_EXPECTED[key]}") from None
        try:
            return cls(**values)
        except SettingsError as err:
            var = next(v for v, k in _VARIABLES.items() if str(err).startswith(k))
            raise SettingsError(f"{var}={env[var]!r}: {_EXPECTED[_VARIABLES[var]]}") from None


_VARIABLES = {"CLBOX_KERNEL": "kernel", "CLBOX_LANES": "lanes", "CLBOX_CONNECT_TIMEOUT": "connect_timeout",
              "CLBOX_WORKER_WAIT": "worker_wait"}
_EXPECTED = {"kernel": "expected packet or scalar", "lanes": "expected 4, 8, 16 or 32",
             "scheduler": "expected tcp://HOST:PORT",
             "connect_timeout": "expected a positive number of seconds",
             "worker_wait": "expected a positive number of seconds"}
