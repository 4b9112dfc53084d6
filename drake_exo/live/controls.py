"""The user's controls in the Meshcat page: what they push with, and the session's buttons.

- Push keys W/A/S/D (Meshcat buttons with those key codes, clickable too): each press pushes
  ``key_force`` along its axis for ``key_hold`` s of simulated time; a held key's auto-repeat
  presses again, so holding a key keeps pushing. Opposite keys cancel.
- Sliders ``F_x [N]`` and ``F_z [N]`` (±``max_force``): a steady push that stays until it is
  moved back (or Release is pressed).
- A gamepad's left stick, where one is connected to the page (``Meshcat.GetGamepad``; the
  browser reports it once a button or the stick has been moved): ±``max_force`` per axis.
- Buttons: Release (X: sliders to 0, key pushes off), Pause/resume (Space), Reset (R: start
  over), Reshaping on/off (T: start over with the reshaper on or off), Quit and save (Q).

The command is their sum, clipped to ``max_force`` (norm); ``LiveHumanForce`` samples it.
``KeyPushes`` is the keys' logic on its own (no Meshcat), for tests.
"""

import dataclasses

import numpy as np
from pydrake.geometry import Meshcat

from drake_exo.blocks.live_force import LiveForceConfig, clip_norm

__all__ = ["ACTIONS", "PUSH_KEYS", "SLIDERS", "Controls", "KeyPushes", "Poll"]

#: Push keys: name -> (button label, key code, direction (x, z)).
PUSH_KEYS = {
    "push_forward": ("Push +x (D)", "KeyD", (1.0, 0.0)),
    "push_back": ("Push -x (A)", "KeyA", (-1.0, 0.0)),
    "push_up": ("Push +z (W)", "KeyW", (0.0, 1.0)),
    "push_down": ("Push -z (S)", "KeyS", (0.0, -1.0)),
}
#: Session buttons: name -> (button label, key code).
ACTIONS = {
    "release": ("Release (X)", "KeyX"),
    "pause": ("Pause / resume (Space)", "Space"),
    "reset": ("Reset (R)", "KeyR"),
    "reshaping": ("Reshaping on/off (T)", "KeyT"),
    "quit": ("Quit and save (Q)", "KeyQ"),
}
#: Slider labels for F_x and F_z [N].
SLIDERS = ("F_x [N]", "F_z [N]")
#: Stick deflection below which a gamepad axis reads 0 (sticks rest a few % off centre).
STICK_DEADZONE = 0.1


class KeyPushes:
    """Which push keys are pushing: a press at time t pushes until t + ``hold`` [s]."""

    def __init__(self, force: float, hold: float):
        self.force, self.hold = float(force), float(hold)
        self._until = {name: -np.inf for name in PUSH_KEYS}

    def press(self, name: str, t: float) -> None:
        self._until[name] = t + self.hold

    def release(self) -> None:
        for name in self._until:
            self._until[name] = -np.inf

    def active(self, t: float) -> list[str]:
        """The keys pushing at time ``t``."""
        return [name for name, until in self._until.items() if t < until]

    def command(self, t: float) -> np.ndarray:
        """The keys' force at time ``t`` [N] (x, z)."""
        total = np.zeros(2)
        for name in self.active(t):
            total += self.force * np.asarray(PUSH_KEYS[name][2])
        return total


@dataclasses.dataclass
class Poll:
    """What one look at the controls found: the commanded force [N] and the session
    buttons pressed since the previous look (``pressed``: names of ``ACTIONS`` and
    ``PUSH_KEYS``, once per click)."""

    command: np.ndarray
    pressed: list[str]
    keys: list[str]
    sliders: np.ndarray
    stick: np.ndarray


class Controls:
    """The buttons and sliders of a session in ``meshcat`` (added on construction, removed
    by ``close``) and the keys' state."""

    def __init__(self, meshcat: Meshcat, config: LiveForceConfig):
        self._meshcat = meshcat
        self._max = float(config.max_force)
        self.keys = KeyPushes(config.key_force, config.key_hold)
        step = 0.5
        for label in SLIDERS:
            meshcat.AddSlider(label, -self._max, self._max, step, 0.0)
        self._labels = {name: spec[0] for name, spec in {**PUSH_KEYS, **ACTIONS}.items()}
        for label, keycode, *_ in (*PUSH_KEYS.values(), *ACTIONS.values()):
            meshcat.AddButton(label, keycode)
        self._clicks = dict.fromkeys(self._labels, 0)

    def label(self, name: str) -> str:
        """The button label of a control ``name`` (``PUSH_KEYS``, ``ACTIONS``)."""
        return self._labels[name]

    def _stick(self) -> np.ndarray:
        pad = self._meshcat.GetGamepad()
        if pad.index is None or len(pad.axes) < 2:
            return np.zeros(2)
        x, y = float(pad.axes[0]), float(pad.axes[1])
        x, y = (v if abs(v) > STICK_DEADZONE else 0.0 for v in (x, y))
        return self._max * np.array([x, -y])  # stick up is −y in the browser's Gamepad API

    def poll(self, t: float) -> Poll:
        """Looks at the controls at simulated time ``t`` [s]."""
        pressed = []
        for name, label in self._labels.items():
            clicks = self._meshcat.GetButtonClicks(label)
            pressed += [name] * max(0, clicks - self._clicks[name])
            self._clicks[name] = clicks
        for name in pressed:
            if name in PUSH_KEYS:
                self.keys.press(name, t)
        if "release" in pressed:
            self.keys.release()
            for label in SLIDERS:
                self._meshcat.SetSliderValue(label, 0.0)
        sliders = np.array([self._meshcat.GetSliderValue(label) for label in SLIDERS])
        stick = self._stick()
        keys = self.keys.active(t)
        command = clip_norm(sliders + stick + self.keys.command(t), self._max)
        return Poll(command=command, pressed=pressed, keys=keys, sliders=sliders, stick=stick)

    def restart(self) -> None:
        """A new run starts at t = 0: the key pushes of the old one end."""
        self.keys.release()

    def close(self) -> None:
        self._meshcat.DeleteAddedControls()
