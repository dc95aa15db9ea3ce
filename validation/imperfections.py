"""Imperfect robots and imperfect maps: named, seeded imperfections of a physics rollout.

Every level defaults to zero, and at zero nothing is drawn and nothing changes: a rollout
reproduces the ideal robot's numbers exactly. Each robot's draws come from one seed
(``seed``, through one numpy Generator, robot by robot), so a rollout is reproducible and the
imperfections and their seed are part of every output that carries them.

| field | unit | what |
|---|---|---|
| ``tilt_noise_deg`` | deg | white noise on the sensed tilt, per control step (10 ms), per axis |
| ``tilt_bias_deg`` | deg | a constant tilt bias per robot, drawn N(0, level) per axis |
| ``heading_noise_deg`` | deg | white noise on the sensed heading, per control step |
| ``heading_bias_deg`` | deg | a constant compass offset per robot, drawn N(0, level) |
| ``heading_walk_deg`` | deg / sqrt(s) | a gyro's bias random walk: the offset's std after 1 s |
| ``wheel_mismatch_pct`` | % | left/right radius difference per robot, drawn N(0, level) |
| ``wheel_spread_pct`` | % | radius difference between robots (both wheels), N(0, level) |
| ``friction`` | - | the wheel-terrain sliding friction coefficient (None: the model's 1.2) |
| ``map_relief_m`` | m | the robots drive on the map plus smooth random relief of this std |
| ``map_corr_m`` | m | the relief's correlation length (Gaussian kernel std), default 2 m |

The nominal robot (robot 0) gets its own draws like every other: all robots are equally
imperfect. How each is realized in MuJoCo:

* sensor errors rotate the orientation sensor's reading (tilt about the world's x and y
  axes, heading about z) before the onboard controller reads it; the accelerometer's reading
  is rotated the same way, so both tilt sensors see the same error;
* a wheel of radius r (1 + d) is emulated on the model's wheel of radius r: its commanded
  spin is scaled by (1 + d) (the same ground speed) and its encoder reading by 1 / (1 + d)
  (the angle the larger wheel would turn), so the robot's odometry is wrong exactly as a
  real robot's would be; the chassis' tilt from unequal wheels is not modelled;
* friction sets the sliding coefficient of the wheels and the terrain (MuJoCo combines
  the two by their maximum);
* map error adds the relief to the heightfield (not to the hill the plan and the kinematic
  model use) and starts the robots on the perturbed surface.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from convnav.errors import InvalidParameterError, check_integer, check_number
from validation.terrain import Terrain

FloatArray = NDArray[np.float64]
LEVELS = ("tilt_noise_deg", "tilt_bias_deg", "heading_noise_deg", "heading_bias_deg",
          "heading_walk_deg", "wheel_mismatch_pct", "wheel_spread_pct", "map_relief_m")
MAX_DEG = 45.0
MAX_PCT = 50.0


@dataclass(frozen=True)
class Imperfections:
    """The imperfections of a rollout (see the module docstring); all zero by default."""

    tilt_noise_deg: float = 0.0
    tilt_bias_deg: float = 0.0
    heading_noise_deg: float = 0.0
    heading_bias_deg: float = 0.0
    heading_walk_deg: float = 0.0
    wheel_mismatch_pct: float = 0.0
    wheel_spread_pct: float = 0.0
    friction: float | None = None
    map_relief_m: float = 0.0
    map_corr_m: float = 2.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in LEVELS:
            v = check_number(name, getattr(self, name), low=0.0)
            high = MAX_PCT if name.endswith("_pct") else 10.0 if name.endswith("_m") \
                else MAX_DEG
            if v > high:
                raise InvalidParameterError(f"`{name}` must be in [0, {high:g}], got {v:g}")
        if self.friction is not None:
            v = check_number("friction", self.friction, low=0.0, strict=True)
            if v > 5.0:
                raise InvalidParameterError(f"`friction` must be in (0, 5], got {v:g}")
        check_number("map_corr_m", self.map_corr_m, low=0.0, strict=True)
        check_integer("seed", self.seed, low=0, high=2**63 - 1)

    @property
    def ideal(self) -> bool:
        """No imperfection at all: the rollout is the ideal robot's."""
        return all(getattr(self, n) == 0.0 for n in LEVELS) and self.friction is None

    def to_json(self) -> dict[str, Any]:
        """The fields as a JSON object (part of every output that carries them)."""
        return asdict(self)

    @classmethod
    def from_json(cls, obj: Any, what: str = "imperfections") -> Imperfections:
        """From a JSON object whose keys are field names; unknown keys are refused."""
        if not isinstance(obj, dict):
            raise InvalidParameterError(f"{what}: must be a JSON object of levels")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(obj) - known)
        if unknown:
            raise InvalidParameterError(
                f"{what}: unknown imperfection {unknown[0]!r}; known: {', '.join(sorted(known))}")
        return cls(**obj)

    @classmethod
    def read(cls, path: str | Path) -> Imperfections:
        """From a JSON file (a regular file of bounded size, ``convnav.planfile``)."""
        from convnav.planfile import read_json_file

        obj = read_json_file(path, "imperfections")
        return cls.from_json(obj, f"imperfections file {path}")


@dataclass
class Corruption:
    """The draws of one rollout's n robots and the sensor errors they make, step by step."""

    imp: Imperfections
    n: int
    dt: float

    def __post_init__(self) -> None:
        rng = np.random.default_rng(self.imp.seed)
        i, rad = self.imp, math.radians
        # Fixed per-robot draws first, in a fixed order, so that one level's draws do not
        # depend on which other levels are on.
        self.tilt_bias = rng.normal(0.0, 1.0, (self.n, 2)) * rad(i.tilt_bias_deg)
        self.heading_bias = rng.normal(0.0, 1.0, self.n) * rad(i.heading_bias_deg)
        self.mismatch = rng.normal(0.0, 1.0, self.n) * i.wheel_mismatch_pct / 100.0
        self.spread = rng.normal(0.0, 1.0, self.n) * i.wheel_spread_pct / 100.0
        self.rng = rng
        self.walk = np.zeros(self.n)
        self.wheel = np.stack([1.0 + self.spread + 0.5 * self.mismatch,
                               1.0 + self.spread - 0.5 * self.mismatch], axis=1)
        if np.any(self.wheel <= 0.1):
            raise InvalidParameterError("wheel_mismatch_pct/wheel_spread_pct: a drawn wheel "
                                        "radius fell below a tenth of the model's")

    @property
    def sensors_exact(self) -> bool:
        """No sensor error at all (the readings pass through untouched)."""
        i = self.imp
        return not (i.tilt_noise_deg or i.tilt_bias_deg or i.heading_noise_deg
                    or i.heading_bias_deg or i.heading_walk_deg)

    def sense(self, quat: FloatArray, accel: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The orientation (n, 4, w x y z) and accelerometer (n, 3) readings as the robots'
        imperfect sensors give them, one control step further on."""
        if self.sensors_exact:
            return quat, accel
        i, rad = self.imp, math.radians
        tilt = self.tilt_bias + self.rng.normal(0.0, 1.0, (self.n, 2)) * rad(i.tilt_noise_deg)
        self.walk += self.rng.normal(0.0, 1.0, self.n) * rad(i.heading_walk_deg) * math.sqrt(
            self.dt)
        yaw = (self.heading_bias + self.walk
               + self.rng.normal(0.0, 1.0, self.n) * rad(i.heading_noise_deg))
        err = _rotation_quat(np.column_stack([tilt, yaw]))
        sensed = _quat_mul(err, quat)
        # The accelerometer reads in the body frame: the same error seen from the body is
        # the rotation of the reading by the inverse of the body-frame error.
        return sensed, _rotate_body(quat, sensed, accel)

    def wheel_commands(self, left: FloatArray, right: FloatArray) -> tuple[FloatArray,
                                                                            FloatArray]:
        """Commanded spins scaled to the emulated radii (unchanged at zero)."""
        if not (self.imp.wheel_mismatch_pct or self.imp.wheel_spread_pct):
            return left, right
        return left * self.wheel[:, 0], right * self.wheel[:, 1]

    def encoders(self, left: FloatArray, right: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Encoder angles as the emulated wheels would read them (unchanged at zero)."""
        if not (self.imp.wheel_mismatch_pct or self.imp.wheel_spread_pct):
            return left, right
        return left / self.wheel[:, 0], right / self.wheel[:, 1]


def _rotation_quat(v: FloatArray) -> FloatArray:
    """Quaternions (n, 4) of the rotations by the vectors v (n, 3) (axis times angle)."""
    ang = np.linalg.norm(v, axis=1)
    half = 0.5 * ang
    k = np.where(ang > 0, np.sin(half) / np.where(ang > 0, ang, 1.0), 0.5)
    return np.column_stack([np.cos(half), v * k[:, None]])


def _quat_mul(a: FloatArray, b: FloatArray) -> FloatArray:
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.column_stack([aw * bw - ax * bx - ay * by - az * bz,
                            aw * bx + ax * bw + ay * bz - az * by,
                            aw * by - ax * bz + ay * bw + az * bx,
                            aw * bz + ax * by - ay * bx + az * bw])


def _matrix(q: FloatArray) -> FloatArray:
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)],
        axis=1)


def _rotate_body(true_q: FloatArray, sensed_q: FloatArray, accel: FloatArray) -> FloatArray:
    """The body-frame reading ``accel`` of a body at ``true_q`` as a body at ``sensed_q``
    would read the same world-frame vector."""
    world = np.einsum("nij,nj->ni", _matrix(true_q), accel)
    return np.einsum("nji,nj->ni", _matrix(sensed_q), world)


def relief_field(shape: tuple[int, int], cell_m: float, imp: Imperfections) -> FloatArray:
    """Smooth random relief (rows, cols) [m] of std ``map_relief_m`` and correlation length
    ``map_corr_m``, drawn from the seed (after the robots' draws: a separate stream)."""
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng([imp.seed, 1])
    field = gaussian_filter(rng.normal(0.0, 1.0, shape), sigma=imp.map_corr_m / cell_m,
                            mode="reflect")
    std = float(field.std())
    return field * (imp.map_relief_m / std) if std > 0 else field


@dataclass(frozen=True)
class ReliefTerrain(Terrain):
    """A terrain whose heightfield carries map error that the hill does not know:
    ``relief_m`` (rows, cols) [m] is added to the heightfield, and ``surface_m`` follows it
    (bilinear between the samples), so robots are placed on the ground they drive on."""

    relief_m: FloatArray = field(default_factory=lambda: np.zeros((1, 1)))

    def surface_m(self, q: ArrayLike) -> FloatArray:
        """The perturbed surface at plan points q (..., 2), in metres."""
        a = np.asarray(q, dtype=float)
        nrow, ncol = self.shape
        fx = (a[..., 0] - self.x_range[0]) / (self.x_range[1] - self.x_range[0]) * (ncol - 1)
        fy = (a[..., 1] - self.y_range[0]) / (self.y_range[1] - self.y_range[0]) * (nrow - 1)
        j = np.clip(np.floor(fx).astype(int), 0, ncol - 2)
        i = np.clip(np.floor(fy).astype(int), 0, nrow - 2)
        u, v = np.clip(fx - j, 0.0, 1.0), np.clip(fy - i, 0.0, 1.0)
        r = self.relief_m
        extra = ((1 - u) * (1 - v) * r[i, j] + u * (1 - v) * r[i, j + 1]
                 + (1 - u) * v * r[i + 1, j] + u * v * r[i + 1, j + 1])
        return np.asarray(super().surface_m(q) + extra, dtype=float)


def perturbed_terrain(terrain: Terrain, imp: Imperfections) -> Terrain:
    """``terrain`` with the map error added to its heightfield (itself when there is none)."""
    if not imp.map_relief_m:
        return terrain
    relief = relief_field(terrain.shape, terrain.scale.cell_m, imp)
    return ReliefTerrain(terrain.hill, terrain.scale, terrain.x_range, terrain.y_range,
                         terrain.heights_m + relief, relief_m=relief)


def dumps(imp: Imperfections) -> str:
    """The imperfections as one line of JSON (for tables and rows)."""
    return json.dumps(imp.to_json(), sort_keys=True)


FLAG_UNITS = {"tilt_noise_deg": "deg per control step", "tilt_bias_deg": "deg, per robot",
              "heading_noise_deg": "deg per control step",
              "heading_bias_deg": "deg, per robot", "heading_walk_deg": "deg/sqrt(s)",
              "wheel_mismatch_pct": "%, left/right", "wheel_spread_pct": "%, between robots",
              "map_relief_m": "m, std", "map_corr_m": "m (2)"}


def flag_of(name: str) -> str:
    """The command-line flag of an imperfection field (``tilt_noise_deg`` -> --tilt-noise)."""
    for suffix in ("_deg", "_pct", "_m"):
        if name.endswith(suffix) and name != "map_corr_m":
            name = name[: -len(suffix)]
            break
    return "--" + name.replace("_", "-")


def add_flags(parser: Any) -> None:
    """The imperfection flags of ``compare`` and ``rollout`` (each default 0: ideal)."""
    from convnav.console import finite_number

    group = parser.add_argument_group("imperfections (default: the ideal robot)")
    group.add_argument("--imperfections", default=None, metavar="FILE.json",
                       help="levels as a JSON object of field names (the flags below "
                            "override it)")
    for name, unit in FLAG_UNITS.items():
        group.add_argument(flag_of(name), dest=f"imp_{name}", type=finite_number,
                           default=None, metavar="X", help=f"{name} [{unit}]".replace("%", "%%"))
    group.add_argument("--friction", dest="imp_friction", type=finite_number, default=None,
                       metavar="MU", help="wheel-terrain sliding friction (the model's 1.2)")
    group.add_argument("--imperfection-seed", dest="imp_seed", type=int, default=None,
                       metavar="S", help="seed of the robots' draws (0)")


def from_args(args: Any) -> Imperfections:
    """The imperfections the flags (and --imperfections FILE) ask for."""
    from dataclasses import replace

    imp = Imperfections() if args.imperfections is None else Imperfections.read(
        args.imperfections)
    changes = {n: getattr(args, f"imp_{n}") for n in (*FLAG_UNITS, "friction", "seed")
               if getattr(args, f"imp_{n}", None) is not None}
    return replace(imp, **changes) if changes else imp


def true_hill(terrain: Terrain, max_samples: int = 400) -> Any:
    """The ground a perturbed terrain really is, as a grid hill in plan units (its
    heightfield, at most ``max_samples`` per side): the kinematic model run on it tells a
    plan's sensitivity to the map from the robot's."""
    from convnav.grid_hill import GridHill

    nrow, ncol = terrain.shape
    sy, sx = max(1, math.ceil(nrow / max_samples)), max(1, math.ceil(ncol / max_samples))
    h = terrain.heights_m[::sy, ::sx] / terrain.scale.vertical_m
    x1 = terrain.x_range[0] + (h.shape[1] - 1) * sx * (
        terrain.x_range[1] - terrain.x_range[0]) / (ncol - 1)
    y1 = terrain.y_range[0] + (h.shape[0] - 1) * sy * (
        terrain.y_range[1] - terrain.y_range[0]) / (nrow - 1)
    return GridHill(h, (terrain.x_range[0], x1), (terrain.y_range[0], y1), degree=3)
