"""Teleoperation of the simulated arm in Cartesian space: device -> ee velocity -> IK -> joint targets.

Devices implement :class:`TeleopDevice` (``ee_velocity_command() -> (lin, ang, gripper)`` plus episode
controls). Keyboard (pynput), 3Dconnexion SpaceMouse (pyspacemouse) and gamepad (pygame) are optional
dependencies (``pip install 'colada[teleop]'``), imported only when the device is opened.
:class:`ScriptedDevice` replays commands, so the whole path runs on a machine without display or device.
"""

from __future__ import annotations

import abc
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from recorders.sources import Control, Source

GRIPPER_OPEN, GRIPPER_CLOSED = 0.08, 0.0  # m, the action's gripper range


def _require(module: str, device: str, extra: str = ""):
    """Import an optional device library or say exactly what to install."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ImportError(
            f"the {device} teleop device needs the optional package '{module}' ({exc}). Install it with "
            f"`pip install 'colada[teleop]'` (or `pip install {module}`){extra}."
        ) from exc


Command = tuple[np.ndarray, np.ndarray, float]  # linear (m/s), angular (rad/s), gripper opening target (m)


class TeleopDevice(abc.ABC):
    """An input device giving a Cartesian velocity command and episode controls."""

    name: str = "device"

    @abc.abstractmethod
    def ee_velocity_command(self) -> Command:
        """Current command: linear velocity (3,), angular velocity (3,), gripper opening target."""

    def poll_controls(self) -> list[Control]:
        return []

    def close(self) -> None:
        pass


@dataclass
class Scales:
    """Full deflection of a device axis maps to these speeds."""

    linear: float = 0.15  # m/s
    angular: float = 0.8  # rad/s


class ScriptedDevice(TeleopDevice):
    """Replays ``commands`` (one per step, the last one repeats); sends ``controls[n]`` once n commands were given."""

    name = "scripted-teleop"

    def __init__(self, commands: Sequence[Command] | Callable[[int], Command],
                 controls: dict[int, Control] | None = None) -> None:
        self._commands, self._controls, self._step = commands, dict(controls or {}), 0

    def ee_velocity_command(self) -> Command:
        step = self._step
        self._step += 1
        if callable(self._commands):
            return self._commands(step)
        lin, ang, grip = self._commands[min(step, len(self._commands) - 1)]
        return np.asarray(lin, float), np.asarray(ang, float), float(grip)

    def poll_controls(self) -> list[Control]:
        c = self._controls.pop(self._step, None)
        return [c] if c else []


class _ToggleGripper:
    def __init__(self) -> None:
        self.opening = GRIPPER_OPEN

    def toggle(self) -> None:
        self.opening = GRIPPER_CLOSED if self.opening > 0.5 * GRIPPER_OPEN else GRIPPER_OPEN


class KeyboardDevice(TeleopDevice):
    """Keyboard (pynput; needs a display). Hold keys to move:

    w/s: +x/-x, a/d: +y/-y, r/f: +z/-z, q/e: yaw +/-, space: open/close gripper,
    enter: stop, y: success, n: failure, backspace: re-record, delete: discard, esc: quit.
    """

    name = "keyboard"
    AXES = {"w": (0, 1), "s": (0, -1), "a": (1, 1), "d": (1, -1), "r": (2, 1), "f": (2, -1)}
    YAW = {"q": 1, "e": -1}
    CONTROLS = {"enter": Control.STOP, "y": Control.SUCCESS, "n": Control.FAILURE, "backspace": Control.RERECORD,
                "delete": Control.DISCARD, "esc": Control.QUIT}

    def __init__(self, scales: Scales = Scales(), listen: bool = True) -> None:
        self.scales = scales
        self._pressed: set[str] = set()  # a set: pynput reports special keys twice per press
        self._controls: list[Control] = []
        self._gripper = _ToggleGripper()
        self._lock = threading.Lock()
        self._listener = None
        if listen:
            keyboard = _require("pynput.keyboard", "keyboard", " and a display (X11/Wayland), or use PYNPUT_BACKEND")
            self._listener = keyboard.Listener(on_press=lambda k: self.press(_key_name(k)),
                                               on_release=lambda k: self.release(_key_name(k)))
            self._listener.start()

    def press(self, key: str) -> None:
        with self._lock:
            if key in self._pressed:
                return
            self._pressed.add(key)
            if key == "space":
                self._gripper.toggle()
            elif key in self.CONTROLS:
                self._controls.append(self.CONTROLS[key])

    def release(self, key: str) -> None:
        with self._lock:
            self._pressed.discard(key)

    def ee_velocity_command(self) -> Command:
        lin, ang = np.zeros(3), np.zeros(3)
        with self._lock:
            for key in self._pressed:
                if key in self.AXES:
                    axis, sign = self.AXES[key]
                    lin[axis] += sign * self.scales.linear
                elif key in self.YAW:
                    ang[2] += self.YAW[key] * self.scales.angular
            return lin, ang, self._gripper.opening

    def poll_controls(self) -> list[Control]:
        with self._lock:
            out, self._controls = self._controls, []
        return out

    def close(self) -> None:
        if self._listener is not None:
            self._listener.stop()


def _key_name(key: Any) -> str:
    char = getattr(key, "char", None)
    return char.lower() if char else str(getattr(key, "name", key)).lower()


class SpaceMouseDevice(TeleopDevice):
    """3Dconnexion SpaceMouse (pyspacemouse; needs libhidapi). Left button: gripper, right button: success."""

    name = "spacemouse"

    def __init__(self, scales: Scales = Scales(), deadzone: float = 0.05, open_device: bool = True) -> None:
        self.scales, self.deadzone = scales, deadzone
        self._gripper = _ToggleGripper()
        self._buttons = [0, 0]
        self._controls: list[Control] = []
        self._dev = None
        if open_device:
            lib = _require("pyspacemouse", "SpaceMouse", " (and Debian's libhidapi-hidraw0)")
            self._dev = lib.open()
            if not self._dev:
                raise RuntimeError("no SpaceMouse found (is it plugged in and readable: udev rules for hidraw?)")

    def from_state(self, state: Any) -> Command:
        """Map a pyspacemouse state (x y z roll pitch yaw in [-1, 1], buttons) to a command."""
        axes = np.array([state.x, state.y, state.z, state.roll, state.pitch, state.yaw], dtype=float)
        axes[np.abs(axes) < self.deadzone] = 0.0
        buttons = list(state.buttons) + [0, 0]
        if buttons[0] and not self._buttons[0]:
            self._gripper.toggle()
        if buttons[1] and not self._buttons[1]:
            self._controls.append(Control.SUCCESS)
        self._buttons = buttons[:2]
        return axes[:3] * self.scales.linear, axes[3:] * self.scales.angular, self._gripper.opening

    def ee_velocity_command(self) -> Command:
        return self.from_state(self._dev.read())

    def poll_controls(self) -> list[Control]:
        out, self._controls = self._controls, []
        return out

    def close(self) -> None:
        if self._dev is not None:
            self._dev.close()


class GamepadDevice(TeleopDevice):
    """Gamepad (pygame). Left stick: x/y, triggers (axes 2/5): down/up, right stick x: yaw;
    A: gripper, B: success, X: failure, Y: re-record, start: stop, back: quit."""

    name = "gamepad"
    BUTTONS = {1: Control.SUCCESS, 2: Control.FAILURE, 3: Control.RERECORD, 7: Control.STOP, 6: Control.QUIT}

    def __init__(self, scales: Scales = Scales(), deadzone: float = 0.1, index: int = 0, open_device: bool = True):
        self.scales, self.deadzone = scales, deadzone
        self._gripper = _ToggleGripper()
        self._controls: list[Control] = []
        self._prev: set[int] = set()
        self._joy = None
        if open_device:
            self._pygame = _require("pygame", "gamepad")
            self._pygame.init()
            self._pygame.joystick.init()
            if self._pygame.joystick.get_count() <= index:
                raise RuntimeError(f"no gamepad number {index} found ({self._pygame.joystick.get_count()} connected)")
            self._joy = self._pygame.joystick.Joystick(index)

    def from_state(self, axes: Sequence[float], buttons: set[int]) -> Command:
        """Map axis values and the set of pressed buttons to a command."""
        a = np.array(list(axes) + [0.0] * max(0, 6 - len(axes)), dtype=float)
        a[np.abs(a) < self.deadzone] = 0.0
        up = (a[5] + 1) / 2 - (a[2] + 1) / 2 if len(axes) >= 6 else 0.0  # triggers rest at -1
        for b in buttons - self._prev:
            if b == 0:
                self._gripper.toggle()
            elif b in self.BUTTONS:
                self._controls.append(self.BUTTONS[b])
        self._prev = set(buttons)
        lin = np.array([-a[1], -a[0], up]) * self.scales.linear
        ang = np.array([0.0, 0.0, -a[3]]) * self.scales.angular
        return lin, ang, self._gripper.opening

    def ee_velocity_command(self) -> Command:
        self._pygame.event.pump()
        axes = [self._joy.get_axis(i) for i in range(self._joy.get_numaxes())]
        buttons = {i for i in range(self._joy.get_numbuttons()) if self._joy.get_button(i)}
        return self.from_state(axes, buttons)

    def poll_controls(self) -> list[Control]:
        out, self._controls = self._controls, []
        return out

    def close(self) -> None:
        if self._joy is not None:
            self._pygame.quit()


DEVICES: dict[str, type[TeleopDevice]] = {"keyboard": KeyboardDevice, "spacemouse": SpaceMouseDevice,
                                          "gamepad": GamepadDevice}


class TeleopSource(Source):
    """A :class:`TeleopDevice` driving the simulated arm through the kitchen's Cartesian controller."""

    def __init__(self, device: TeleopDevice) -> None:
        self.teleop_device = device
        self.device = device.name
        self._controller = None

    def reset(self, kitchen: Any, skill: str, seed: int) -> None:
        from sim.teleop import CartesianController

        self._controller = CartesianController(kitchen)

    def act(self, observation: dict) -> np.ndarray:
        lin, ang, gripper = self.teleop_device.ee_velocity_command()
        return np.asarray(self._controller.command(lin, ang, gripper), dtype=np.float32)

    @property
    def ee_target(self) -> tuple[np.ndarray, np.ndarray] | None:
        return self._controller.ee_target if self._controller is not None else None

    def poll_controls(self) -> list[Control]:
        return self.teleop_device.poll_controls()

    def close(self) -> None:
        self.teleop_device.close()
