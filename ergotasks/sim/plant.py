"""What the simulated robot does that the controller's model does not (``simulation.plant``).

``"ideal"``: the MuJoCo arms are exactly the controller's pinocchio model, the wrist sensors
are exact and immediate, the controller knows the object's mass. ``"realistic"`` adds, per
Panda arm (7 joints):

* **armature** (reflected rotor inertia) 0.1 kg m^2 per joint and **viscous friction**
  1 N m s/rad, the values of MuJoCo Menagerie's Panda model (``franka_emika_panda/panda.xml``,
  joint defaults); the friction identification below has a slope of 0.7-2 N m s/rad at zero
  velocity, the same order;
* **Coulomb friction** (MuJoCo ``frictionloss``) of half the sigmoid amplitude phi_1 identified
  by Gaz et al., "Dynamic Identification of the Franka Emika Panda Robot With Retrieval of
  Feasible Parameters Using Penalty-Based Optimization", IEEE RA-L 4(4), 2019:
  phi_1 = (0.546, 0.872, 0.641, 1.279, 0.839, 0.303, 0.565) N m, i.e. 0.15-0.64 N m;
* **wrist F/T noise and bias**: white noise of 0.1 N and 0.005 N m (standard deviation per
  axis; an assumed magnitude, of the order of a small strain-gauge sensor's resolution) and a
  constant bias drawn once per sensor, uniform in +-0.5 N and +-0.02 N m per axis (a tared
  strain-gauge sensor drifting; also assumed);
* a **measurement delay** of 1 ms on joint positions, velocities and wrenches (one servo step
  of a 1 kHz loop: the controller acts on the previous sample);
* the controller's **object mass off by 20 %** (it believes 1.2 m): its desired wrench, the
  nominal share of the weight, is wrong by that much.

The noise and bias come from a seeded generator, so a run is reproducible.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ergotasks.exceptions import InputError

__all__ = ["PLANTS", "DelayLine", "PlantModel", "WristSensorNoise"]

PLANTS = ("realistic", "ideal")

#: Gaz et al. 2019, sigmoid amplitude phi_1 of the joint friction [N m] (module docstring).
GAZ_PHI1 = (0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489)


@dataclass(frozen=True)
class PlantModel:
    """The simulated plant's departures from the controller's model (module docstring).

    Attributes:
        name: ``"realistic"`` or ``"ideal"`` (a label; the fields are what acts).
        armature: Per-joint reflected inertia of one arm, 7 values [kg m^2].
        viscous: Per-joint viscous friction, 7 values [N m s/rad].
        coulomb: Per-joint Coulomb friction, 7 values [N m].
        ft_noise: Standard deviation of the wrist F/T noise, (force [N], torque [N m]).
        ft_bias: Half-width of the uniform bias per axis, (force [N], torque [N m]).
        delay: Measurement delay [s] (a multiple of the simulation step).
        mass_error: Relative error of the object mass the controller assumes.
        seed: Seed of the noise and bias.
    """

    name: str = "ideal"
    armature: tuple[float, ...] = (0.0,) * 7
    viscous: tuple[float, ...] = (0.0,) * 7
    coulomb: tuple[float, ...] = (0.0,) * 7
    ft_noise: tuple[float, float] = (0.0, 0.0)
    ft_bias: tuple[float, float] = (0.0, 0.0)
    delay: float = 0.0
    mass_error: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.name not in PLANTS:
            raise InputError(f"PlantModel.name={self.name!r}; valid: {PLANTS}")
        for key in ("armature", "viscous", "coulomb"):
            v = np.asarray(getattr(self, key), dtype=float)
            if v.shape != (7,) or not np.all(np.isfinite(v)) or np.any(v < 0):
                raise InputError(f"PlantModel.{key} must be 7 finite values >= 0, got {v}")
            object.__setattr__(self, key, tuple(float(x) for x in v))
        for key in ("ft_noise", "ft_bias"):
            v = np.asarray(getattr(self, key), dtype=float)
            if v.shape != (2,) or not np.all(np.isfinite(v)) or np.any(v < 0):
                raise InputError(f"PlantModel.{key} must be (force, torque) >= 0, got {v}")
            object.__setattr__(self, key, tuple(float(x) for x in v))
        if not (math.isfinite(self.delay) and self.delay >= 0):
            raise InputError(f"PlantModel.delay must be >= 0 [s], got {self.delay!r}")
        if not (math.isfinite(self.mass_error) and self.mass_error > -1):
            raise InputError(f"PlantModel.mass_error must be > -1, got {self.mass_error!r}")

    @classmethod
    def ideal(cls) -> PlantModel:
        """The controller's model exactly."""
        return cls()

    @classmethod
    def realistic(cls, seed: int = 0) -> PlantModel:
        """Franka-like joints, a noisy biased delayed wrist sensor, a 20 % mass error."""
        return cls(
            name="realistic",
            armature=(0.1,) * 7,
            viscous=(1.0,) * 7,
            coulomb=tuple(round(0.5 * p, 3) for p in GAZ_PHI1),
            ft_noise=(0.1, 0.005),
            ft_bias=(0.5, 0.02),
            delay=1e-3,
            mass_error=0.2,
            seed=seed,
        )

    @classmethod
    def named(cls, name: str) -> PlantModel:
        """:meth:`realistic` or :meth:`ideal` by name."""
        if name not in PLANTS:
            raise InputError(f"plant {name!r}; valid: {PLANTS}")
        return cls.realistic() if name == "realistic" else cls.ideal()

    def delay_steps(self, dt: float) -> int:
        """The delay in simulation steps of ``dt`` [s]."""
        k = self.delay / dt
        if abs(k - round(k)) > 1e-9:
            raise InputError(f"PlantModel.delay={self.delay} s is not a multiple of dt={dt} s")
        return int(round(k))

    def apply(self, model: Any, dof_adr: np.ndarray) -> None:
        """Write armature, viscous and Coulomb friction into a compiled ``mujoco.MjModel`` for
        the arms' dofs ``dof_adr`` (14: left arm then right arm)."""
        idx = np.asarray(dof_adr, dtype=int).reshape(-1)
        n_arms = idx.size // 7
        model.dof_armature[idx] = np.tile(self.armature, n_arms)
        model.dof_damping[idx] = np.tile(self.viscous, n_arms)
        model.dof_frictionloss[idx] = np.tile(self.coulomb, n_arms)

    def sensor(self) -> WristSensorNoise:
        """A noise source for the two wrist sensors (bias drawn now)."""
        return WristSensorNoise(self)

    def as_dict(self) -> dict[str, Any]:
        """Plain-JSON description (for ``report.json``'s ``simulation.plant``)."""
        return asdict(self)


class DelayLine:
    """A measurement delayed by ``steps`` calls: returns the sample given ``steps`` calls ago
    (the first sample until there is one that old)."""

    def __init__(self, steps: int) -> None:
        if int(steps) != steps or steps < 0:
            raise InputError(f"DelayLine steps must be an integer >= 0, got {steps!r}")
        self.steps = int(steps)
        self._buf: list[Any] = []

    def __call__(self, sample: Any) -> Any:
        if self.steps == 0:
            return sample
        self._buf.append(sample)
        out = self._buf[0]
        if len(self._buf) > self.steps:
            self._buf.pop(0)
        return out


class WristSensorNoise:
    """Adds the plant's bias and white noise to the two wrist wrenches, ``(2, 6)``.

    The noise is drawn ``BLOCK`` samples at a time (the generator fills arrays in order, so
    the sequence is that of one draw per call, at a fraction of the cost)."""

    BLOCK = 1024

    def __init__(self, plant: PlantModel) -> None:
        self._rng = np.random.default_rng(plant.seed)
        half = np.repeat(np.asarray(plant.ft_bias), 3)  # (6,) force then torque
        self.bias = self._rng.uniform(-1.0, 1.0, size=(2, 6)) * half
        self._sd = np.repeat(np.asarray(plant.ft_noise), 3)
        self._on = bool(np.any(self._sd > 0) or np.any(half > 0))
        self._noise = np.zeros((0, 2, 6))
        self._next = 0

    def __call__(self, wrench: np.ndarray) -> np.ndarray:
        if not self._on:
            return wrench
        return wrench + self.bias + self.draws(1)[0]

    def draws(self, n: int) -> np.ndarray:
        """The noise of the next ``n`` calls, ``(n, 2, 6)`` (zeros for a noiseless sensor):
        what ``n`` calls add after the bias, in the same sequence."""
        out = np.zeros((n, 2, 6))
        if not self._on:
            return out
        for k in range(n):
            if self._next == len(self._noise):
                self._noise = self._rng.standard_normal((self.BLOCK, 2, 6)) * self._sd
                self._next = 0
            out[k] = self._noise[self._next]
            self._next += 1
        return out
