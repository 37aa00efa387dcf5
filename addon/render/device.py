"""The render device: ``--device cpu|gpu|auto`` (TOML ``device``, the panel's *Device*).

``cpu`` (the default: the presets were measured there) renders on the CPU. ``gpu`` takes the
best GPU backend Cycles finds, in the order of :data:`GPU_BACKENDS` (OptiX, CUDA, HIP, oneAPI,
Metal), with all of that backend's devices; a machine without one stops in one line naming
the backends looked for (exit code 1). ``auto`` takes a GPU where there is one and otherwise
the CPU, and the render's progress says which (:func:`...render.job_scene.build_scene`).

The presets stay as they are on a GPU (Cycles sizes its tiles itself); the denoiser,
OpenImageDenoise, then runs on the GPU where it can. Cycles keeps its device list in the
add-on preferences (``bpy.context.preferences.addons["cycles"]``): the one place here that
reads ``bpy.context``, there being no other.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Any

from ...convert.errors import InputError

__all__ = ["DEVICE_PROP", "GPU_BACKENDS", "Device", "find_gpu", "use_device"]

#: Cycles' GPU backends, best first, and how they are called.
GPU_BACKENDS: dict[str, str] = {
    "OPTIX": "OptiX", "CUDA": "CUDA", "HIP": "HIP", "ONEAPI": "oneAPI", "METAL": "Metal",
}  # fmt: skip
#: On the scene: the line saying which device its renders use (set by :func:`use_device`).
DEVICE_PROP = "lv_device"


@dataclass(frozen=True)
class Device:
    """Where a render runs: the CPU, or a GPU backend and its devices' names."""

    backend: str | None = None
    names: tuple[str, ...] = ()
    #: Why the CPU where a GPU was welcome ("" otherwise).
    note: str = ""

    def line(self) -> str:
        """One line for the progress: ``device: GPU (OptiX: NVIDIA ...)`` or ``device: CPU``."""
        if self.backend is None:
            return f"device: CPU{f' ({self.note})' if self.note else ''}"
        return f"device: GPU ({GPU_BACKENDS[self.backend]}: {', '.join(self.names)})"


def _cycles_preferences() -> Any | None:
    import bpy

    addon = bpy.context.preferences.addons.get("cycles")
    return None if addon is None else addon.preferences


def _looked_for() -> str:
    return ", ".join(GPU_BACKENDS.values())


def find_gpu() -> Device | None:
    """The best GPU backend with at least one device, or None (nothing is switched on)."""
    prefs = _cycles_preferences()
    if prefs is None:
        return None
    offered = {
        item.identifier for item in prefs.bl_rna.properties["compute_device_type"].enum_items
    }
    for backend in GPU_BACKENDS:
        if backend not in offered:
            continue
        prefs.compute_device_type = backend
        with contextlib.suppress(Exception):  # a broken driver: this backend has no devices
            prefs.refresh_devices()
        names = tuple(d.name for d in prefs.devices if d.type == backend)
        if names:
            return Device(backend, names)
    prefs.compute_device_type = "NONE"
    return None


def _switch_on(device: Device) -> None:
    """Cycles' preferences: the device's backend, its devices on, every other device off."""
    prefs = _cycles_preferences()
    prefs.compute_device_type = device.backend
    for d in prefs.devices:
        d.use = d.type == device.backend


def use_device(scene: Any, kind: str) -> Device:
    """Render ``scene`` on the device ``kind`` asks for (``cpu``, ``gpu`` or ``auto``); the
    scene records its line (:data:`DEVICE_PROP`). ``gpu`` without a GPU raises InputError."""
    device = Device() if kind == "cpu" else find_gpu()
    if device is None and kind == "gpu":
        raise InputError(
            f"--device gpu: no GPU found (looked for {_looked_for()}); use --device cpu or auto"
        )
    if device is None:
        device = Device(note=f"no GPU found: looked for {_looked_for()}")
    cy = scene.cycles
    if device.backend is None:
        cy.device = "CPU"
    else:
        _switch_on(device)
        cy.device = "GPU"
        with contextlib.suppress(AttributeError):  # OpenImageDenoise on the GPU where it can
            cy.denoising_use_gpu = True
    scene[DEVICE_PROP] = device.line()
    return device
