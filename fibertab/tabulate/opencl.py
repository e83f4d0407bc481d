"""OpenCL platforms, devices, contexts and the models' programs (the one module that owns them).

The default device is the PoCL CPU device that ``pip install fibertab`` brings along; ``--device``
(or ``FIBERTAB_DEVICE``) picks another one: ``P:D`` (platform and device index, as
``fibertab devices`` lists them), ``cpu``, ``gpu``, or part of the device's or platform's name.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping


from fibertab.errors import DeviceError, KernelError

if TYPE_CHECKING:  # pragma: no cover
    import pyopencl as cl

__all__ = ["Buffers", "DeviceInfo", "Runtime", "c_floats", "kernel_dir", "list_devices", "select_device"]

#: floats per work item on CPU devices that state no preferred width (PoCL vectorises floatN
#: arithmetic and built-ins; it prefers 16 on AVX-512 machines)
VECTOR_WIDTH_CPU = 8

INSTALL_HINT = ("install PoCL's CPU driver with `pip install pocl-binary-distribution` "
                "(fibertab's own install brings it: `pip install fibertab`), or a vendor OpenCL driver")


def _cl() -> Any:
    try:
        import pyopencl as cl
    except ImportError as exc:  # pragma: no cover - pyopencl is a hard dependency
        raise DeviceError(f"pyopencl is not importable ({exc}); install it with `pip install 'pyopencl[pocl]'`") from exc
    return cl


def kernel_dir() -> Path:
    """The folder with the OpenCL sources: inside the installed package, else the checkout's."""
    here = Path(__file__).resolve().parents[1]  # the package fibertab/, this module is in fibertab/tabulate/
    for candidate in (here / "kernels", here.parent / "kernels"):
        if (candidate / "fibertab.h").is_file():
            return candidate
    raise KernelError(f"the OpenCL kernels were not found next to {here}; the installation is incomplete")


@dataclass(frozen=True)
class DeviceInfo:
    index: str  # "P:D"
    platform: str
    name: str
    kind: str  # cpu, gpu, accelerator, other
    compute_units: int
    global_mem_bytes: int
    version: str

    def describe(self) -> str:
        return (f"{self.index}  {self.name} [{self.kind}] on {self.platform}, "
                f"{self.compute_units} compute units, {self.global_mem_bytes / 2**30:.1f} GiB, {self.version}")


def _platforms() -> list[Any]:
    cl = _cl()
    try:
        platforms = cl.get_platforms()
    except cl.Error as exc:
        raise DeviceError(f"no OpenCL platform found ({exc}); {INSTALL_HINT}") from None
    if not platforms:
        raise DeviceError(f"no OpenCL platform found; {INSTALL_HINT}")
    return platforms


def _kind(dev: Any) -> str:
    cl = _cl()
    t = dev.type
    if t & cl.device_type.GPU:
        return "gpu"
    if t & cl.device_type.CPU:
        return "cpu"
    if t & cl.device_type.ACCELERATOR:
        return "accelerator"
    return "other"


def _all_devices() -> list[tuple[DeviceInfo, Any]]:
    cl = _cl()
    found = []
    for p, plat in enumerate(_platforms()):
        try:
            devices = plat.get_devices()
        except cl.Error:
            continue
        for d, dev in enumerate(devices):
            info = DeviceInfo(f"{p}:{d}", plat.name.strip(), dev.name.strip(), _kind(dev),
                              int(dev.max_compute_units), int(dev.global_mem_size), dev.version.strip())
            found.append((info, dev))
    if not found:
        raise DeviceError(f"OpenCL platforms were found but no devices; {INSTALL_HINT}")
    return found


def list_devices() -> list[DeviceInfo]:
    """Every OpenCL device of every platform."""
    return [info for info, _ in _all_devices()]


def _default(found: list[tuple[DeviceInfo, Any]]) -> tuple[DeviceInfo, Any]:
    for info, dev in found:
        if "portable computing language" in info.platform.lower() or "pocl" in info.platform.lower():
            return info, dev
    return found[0]


def select_device(spec: str | None = None) -> tuple[DeviceInfo, Any]:
    """The device named by ``spec`` (see the module docstring); PoCL's by default."""
    spec = (spec if spec is not None else os.environ.get("FIBERTAB_DEVICE", "")).strip()
    found = _all_devices()
    if not spec:
        return _default(found)
    choices = "; ".join(info.describe() for info, _ in found)
    if ":" in spec and all(part.strip().isdigit() for part in spec.split(":", 1)):
        for info, dev in found:
            if info.index == spec.replace(" ", ""):
                return info, dev
        raise DeviceError(f"no OpenCL device {spec!r}; the devices are: {choices}")
    low = spec.lower()
    if low in ("cpu", "gpu", "accelerator"):
        for info, dev in found:
            if info.kind == low:
                return info, dev
        raise DeviceError(f"no OpenCL {low.upper()} device; the devices are: {choices}")
    for info, dev in found:
        if low in f"{info.platform} {info.name}".lower():
            return info, dev
    raise DeviceError(f"no OpenCL device matches {spec!r}; the devices are: {choices}")


def c_floats(values) -> str:
    """An OpenCL C initialiser ``{1.000000000e+00f,...}`` of float constants, for a -D option."""
    return "{" + ",".join(f"{float(v):.9e}f" for v in values) + "}"


class Buffers:
    """The device buffers of one tabulation, released together: inputs copied from host arrays
    and scratch space."""

    def __init__(self, ctx: Any) -> None:
        self.ctx = ctx
        self._held: list[Any] = []

    def input(self, array: Any) -> Any:
        """A read-only buffer holding a copy of ``array``."""
        import numpy as np

        cl = _cl()
        b = cl.Buffer(self.ctx, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR,
                      hostbuf=np.ascontiguousarray(array))
        self._held.append(b)
        return b

    def scratch(self, nbytes: int) -> Any:
        """A read-write buffer of ``nbytes`` (at least 4)."""
        cl = _cl()
        b = cl.Buffer(self.ctx, cl.mem_flags.READ_WRITE, size=max(int(nbytes), 4))
        self._held.append(b)
        return b

    def release(self) -> None:
        for b in self._held:
            b.release()
        self._held.clear()


class Runtime:
    """An OpenCL context and queue on one device, with the models' programs built on demand."""

    def __init__(self, device: str | None = None) -> None:
        cl = _cl()
        self.info, self.device = select_device(device)
        try:
            self.ctx = cl.Context([self.device])
            self.queue = cl.CommandQueue(self.ctx)
        except cl.Error as exc:
            raise DeviceError(f"cannot open OpenCL device {self.info.describe()}: {exc}") from None
        self._programs: dict[tuple[str, tuple[tuple[str, str], ...]], Any] = {}
        self._lock = threading.Lock()
        #: seconds spent building programs and compiling kernels (fibertab.tabulate.engine)
        self.build_seconds = 0.0
        #: the kernels this runtime has compiled (fibertab.tabulate.engine._kernel_key)
        self.compiled: set[tuple[str, ...]] = set()
        self.vector_width = self._vector_width()

    def _vector_width(self) -> int:
        """Cells per work item: floatN lanes on CPUs (PoCL maps them to SIMD), 1 on GPUs."""
        env = os.environ.get("FIBERTAB_VECTOR_WIDTH", "").strip()
        if env:
            if env not in ("1", "2", "4", "8", "16"):
                raise DeviceError(f"FIBERTAB_VECTOR_WIDTH must be 1, 2, 4, 8 or 16; got {env!r}")
            return int(env)
        if self.info.kind != "cpu":
            return 1
        preferred = int(getattr(self.device, "preferred_vector_width_float", 0) or VECTOR_WIDTH_CPU)
        return max(w for w in (1, 2, 4, 8, 16) if w <= max(preferred, 1))

    def global_size(self, count: int) -> tuple[int]:
        """The NDRange for ``count`` cells: one work item per vector of cells."""
        return (max(1, -(-count // self.vector_width)),)

    @cached_property
    def kernel_dir(self) -> Path:
        return kernel_dir()

    def program(self, stem: str, defines: Mapping[str, object], width: int | None = None) -> "cl.Program":
        """The built program ``kernels/<stem>.cl`` for the given ``-D`` defines (cached), with
        ``width`` cells per work item (the device's :attr:`vector_width` by default)."""
        cl = _cl()
        width = self.vector_width if width is None else int(width)
        key = (stem, tuple(sorted((k, str(v)) for k, v in {**defines, "FT_W": width}.items())))
        with self._lock:
            if key in self._programs:
                return self._programs[key]
            path = self.kernel_dir / f"{stem}.cl"
            if not path.is_file():
                raise KernelError(f"no kernel source {path}")
            options = [f"-I{self.kernel_dir}"] + [f"-D{k}={v}" for k, v in key[1]]
            t0 = time.perf_counter()
            try:
                prg = cl.Program(self.ctx, path.read_text()).build(options=options)
            except cl.Error as exc:
                raise KernelError(f"building {path.name} for {self.info.name} failed:\n{exc}") from None
            self.build_seconds += time.perf_counter() - t0
            self._programs[key] = prg
            return prg


_runtimes: dict[str, Runtime] = {}


def get_runtime(device: str | None = None) -> Runtime:
    """A shared :class:`Runtime` per device selection."""
    key = (device if device is not None else os.environ.get("FIBERTAB_DEVICE", "")).strip()
    if key not in _runtimes:
        _runtimes[key] = Runtime(key)
    return _runtimes[key]
