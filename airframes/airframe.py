"""Airframe parameters, read from the JSBSim XML that JSBSim itself flies.

The XML in `airframes/aircraft/<name>/<name>.xml` is the single source of truth: JSBSim integrates it, and the mixer
and the gain design read the same numbers from it here (the `landsim/*` properties of its `rotors` system).
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from landsim.core.errors import ConfigError

#: JSBSim root directory holding `aircraft/`.
JSBSIM_ROOT = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Airframe:
    """Multirotor parameters in SI units.

    Attributes:
        name: airframe name (the JSBSim model name).
        mass: take-off mass (kg).
        inertia: principal moments of inertia Ixx, Iyy, Izz (kg m²), shape (3,).
        rotor_xy: rotor positions in body FRD x (forward), y (right) (m), shape (n, 2).
        rotor_spin: +1 for a rotor turning CCW seen from above (its reaction torque is +z body), shape (n,).
        kT: thrust coefficient (N per (rad/s)²).
        kQ: torque coefficient (N m per (rad/s)²).
        omega_max: rotor speed at full command (rad/s).
        motor_tau: first-order motor time constant (s).
        crash_speed: touchdown speed above which a landing is a crash (m/s).
        drag_cd_area: body drag CD·S (m²).
    """

    name: str
    mass: float
    inertia: np.ndarray
    rotor_xy: np.ndarray
    rotor_spin: np.ndarray
    kT: float
    kQ: float
    omega_max: float
    motor_tau: float
    crash_speed: float
    drag_cd_area: float

    @property
    def n_rotors(self) -> int:
        """Number of rotors."""
        return len(self.rotor_spin)

    @property
    def thrust_max(self) -> float:
        """Thrust of one rotor at full command (N)."""
        return self.kT * self.omega_max**2

    @property
    def allocation(self) -> np.ndarray:
        """Allocation matrix B (4×n): [T, τx, τy, τz] = B · rotor thrusts (N, N m).

        A rotor at (x, y) pushing along −z gives τx = −y T and τy = x T; its drag torque gives τz = spin (kQ/kT) T.
        """
        x, y = self.rotor_xy[:, 0], self.rotor_xy[:, 1]
        return np.vstack([np.ones_like(x), -y, x, self.rotor_spin * self.kQ / self.kT])


def airframe_names() -> list[str]:
    """Names of the airframes shipped in `airframes/aircraft/`."""
    return sorted(p.name for p in (JSBSIM_ROOT / "aircraft").iterdir() if (p / f"{p.name}.xml").is_file())


@lru_cache(maxsize=None)
def load_airframe(name: str) -> Airframe:
    """Parse `aircraft/<name>/<name>.xml`. Raises `ConfigError` for an unknown name."""
    path = JSBSIM_ROOT / "aircraft" / name / f"{name}.xml"
    if not path.is_file():
        raise ConfigError(
            f"unknown airframe '{name}'. Known airframes: {', '.join(airframe_names())}.", field="scenario.airframe"
        )
    root = ET.parse(path).getroot()
    props = {el.text.strip(): float(el.get("value")) for el in root.iter("property") if el.get("value") is not None}
    n = int(props["landsim/rotor-count"])
    mb = root.find("mass_balance")
    assert mb is not None
    inertia = np.array([float(mb.find(k).text) for k in ("ixx", "iyy", "izz")])  # type: ignore[union-attr]
    area = float(root.find("metrics/wingarea").text)  # type: ignore[union-attr]
    return Airframe(
        name=name,
        mass=float(mb.find("emptywt").text),  # type: ignore[union-attr]
        inertia=inertia,
        rotor_xy=np.array([[props[f"landsim/rotor{i}/x-m"], props[f"landsim/rotor{i}/y-m"]] for i in range(n)]),
        rotor_spin=np.array([props[f"landsim/rotor{i}/spin"] for i in range(n)]),
        kT=props["landsim/kT-N_per_rad2s2"],
        kQ=props["landsim/kQ-Nm_per_rad2s2"],
        omega_max=props["landsim/omega-max-rad_sec"],
        motor_tau=props["landsim/motor-tau-s"],
        crash_speed=props["landsim/crash-speed-mps"],
        drag_cd_area=props["landsim/body-cd"] * area,
    )


def hover_command(af: Airframe, gravity: float) -> float:
    """Normalised rotor command that holds hover with all rotors equal, for local gravity ``gravity`` (m/s²)."""
    return math.sqrt(af.mass * gravity / af.n_rotors / af.kT) / af.omega_max
