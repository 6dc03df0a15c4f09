"""One factory per device family, keyed on the config's `kind`.

Backends are imported only when asked for, so a simulated cell never imports ur_rtde
and a real one never imports MuJoCo.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import typing
from typing import Any

from cell.errors import HardwareConfigError
from cell.hardware.arm import Arm, ArmDeviceConfig
from cell.hardware.camera import Camera, CameraDeviceConfig
from cell.hardware.gripper import Gripper, GripperDeviceConfig

# kind -> (module, config class, device class)
ARM_BACKENDS: dict[str, tuple[str, str, str]] = {
    "sim": ("cell.backends.sim", "SimArmConfig", "SimArm"),
    "ur_rtde": ("cell.backends.ur_rtde_arm", "URRTDEArmConfig", "URRTDEArm"),
}
GRIPPER_BACKENDS: dict[str, tuple[str, str, str]] = {
    "sim": ("cell.backends.sim", "SimGripperConfig", "SimGripper"),
    "robotiq_socket": ("cell.backends.robotiq_socket", "RobotiqSocketGripperConfig", "RobotiqSocketGripper"),
}
CAMERA_BACKENDS: dict[str, tuple[str, str, str]] = {
    "sim": ("cell.backends.sim", "SimCameraConfig", "SimCamera"),
    "azure_kinect": ("cell.backends.azure_kinect_camera", "AzureKinectCameraConfig", "AzureKinectCamera"),
    "recorded": ("cell.backends.recorded_camera", "RecordedCameraConfig", "RecordedCamera"),
}


def _backend(family: str, table: dict[str, tuple[str, str, str]], kind: str) -> tuple[type, type]:
    if kind not in table:
        raise HardwareConfigError(f"unknown {family} kind {kind!r}. Available kinds: {sorted(table)}")
    module_name, config_name, device_name = table[kind]
    module = importlib.import_module(module_name)
    return getattr(module, config_name), getattr(module, device_name)


def _make(family: str, table: dict[str, tuple[str, str, str]], config: Any) -> Any:
    config_cls, device_cls = _backend(family, table, config.kind)
    if not isinstance(config, config_cls):
        raise HardwareConfigError(
            f"a {family} of kind {config.kind!r} needs a {config_cls.__name__}, got {type(config).__name__}"
        )
    return device_cls(config)


def make_arm(config: ArmDeviceConfig) -> Arm:
    """The arm backend for `config.kind` ("sim", "ur_rtde")."""
    return _make("arm", ARM_BACKENDS, config)


def make_gripper(config: GripperDeviceConfig) -> Gripper:
    """The gripper backend for `config.kind` ("sim", "robotiq_socket")."""
    return _make("gripper", GRIPPER_BACKENDS, config)


def make_camera(config: CameraDeviceConfig) -> Camera:
    """The camera backend for `config.kind` ("sim", "azure_kinect", "recorded")."""
    return _make("camera", CAMERA_BACKENDS, config)


def _config_from_table(family: str, table: dict[str, tuple[str, str, str]], where: str, raw: Any, **extra: Any) -> Any:
    if not isinstance(raw, dict):
        raise HardwareConfigError(f"{where} must be a table, got {type(raw).__name__}")
    kind = raw.get("kind")
    if kind is None:
        raise HardwareConfigError(f"{where} needs a `kind`. Available kinds: {sorted(table)}")
    config_cls, _ = _backend(family, table, kind)
    fields = {f.name: f for f in dataclasses.fields(config_cls) if f.init}
    settable = set(fields) - set(extra)
    unknown = set(raw) - settable
    if unknown:
        raise HardwareConfigError(f"unknown key(s) {sorted(unknown)} in {where}. Allowed keys: {sorted(settable)}")
    values: dict[str, Any] = {}
    hints = typing.get_type_hints(config_cls)
    for key, value in raw.items():
        values[key] = _typed(f"{where}.{key}", hints.get(key), value)
    values.update({k: v for k, v in extra.items() if k in fields})  # e.g. a sim world only for sim devices
    try:
        return config_cls(**values)
    except (TypeError, ValueError) as error:
        raise HardwareConfigError(f"{where}: {error}") from None


def _typed(where: str, hint: Any, value: Any) -> Any:
    """`value` from TOML checked against a config field's plain type (str, int, float, bool).

    An int where a float is wanted is converted; other hints (tuples, Any) pass as they
    are, lists as tuples. A wrong type is a `HardwareConfigError` naming the key.
    """
    if isinstance(value, list):
        return tuple(value)
    if hint is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise HardwareConfigError(f"{where} must be a finite number, got {value!r}")
        return float(value)
    if hint in (str, int, bool, float) and type(value) is not hint:
        raise HardwareConfigError(f"{where} must be {_TYPE_WORDS[hint]}, got {value!r} ({type(value).__name__})")
    return value


_TYPE_WORDS = {str: "a string", int: "an integer", bool: "true or false", float: "a number"}


def arm_config_from_table(where: str, raw: dict[str, Any], **extra: Any) -> ArmDeviceConfig:
    """An arm config from a TOML table such as `[hardware.arms.left]`."""
    return _config_from_table("arm", ARM_BACKENDS, where, raw, **extra)


def gripper_config_from_table(where: str, raw: dict[str, Any], **extra: Any) -> GripperDeviceConfig:
    """A gripper config from a TOML table such as `[hardware.grippers.left]`."""
    return _config_from_table("gripper", GRIPPER_BACKENDS, where, raw, **extra)


def camera_config_from_table(where: str, raw: dict[str, Any], **extra: Any) -> CameraDeviceConfig:
    """A camera config from a TOML table such as `[hardware.cameras.kinect_left]`."""
    return _config_from_table("camera", CAMERA_BACKENDS, where, raw, **extra)
