"""Assembling a MuJoCo scene: the terrain heightfield plus n robots from models/.

Robots are placed at plan points (scaled to metres) with a heading (yaw, radians), a
little above the surface, so that they settle onto it when simulated.
"""

from __future__ import annotations

import math
import re
from importlib import resources
from pathlib import Path
from string import Template
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from convnav.errors import InvalidParameterError
from validation.terrain import CONTACT, Terrain


def _models_dir() -> Path:
    """The MJCF models: ``validation/models/`` inside an installed wheel (the build maps the
    repository's ``models/`` there), else ``models/`` beside the source tree (a checkout or
    an editable install)."""
    packaged = Path(str(resources.files("validation") / "models"))
    if (packaged / "robot_body.xml").is_file():
        return packaged
    return Path(__file__).resolve().parent.parent / "models"


MODELS = _models_dir()
WHEEL_RADIUS_M = 0.04
DROP_M = 0.01  # placed this far above the surface, then settles


def _template(name: str) -> Template:
    return Template((MODELS / name).read_text(encoding="utf-8"))


def robot_name(i: int) -> str:
    """The MJCF name prefix of robot i (0 is the nominal)."""
    return "nominal" if i == 0 else f"r{i:03d}"


def scene_xml(terrain: Terrain, starts: ArrayLike, yaws: ArrayLike,
              timestep: float = 0.005) -> str:
    """MJCF of the terrain with one robot per start (plan units, (n, 2)) and yaw (n,)."""
    q = np.asarray(starts, dtype=float).reshape(-1, 2)
    psi = np.broadcast_to(np.asarray(yaws, dtype=float), (q.shape[0],))
    if not np.all(np.isfinite(q)) or not np.all(np.isfinite(psi)):
        raise InvalidParameterError("robot starts and yaws must be finite")
    off = ~terrain.covers(q)
    if off.any():
        i = int(np.flatnonzero(off)[0])
        raise InvalidParameterError(
            f"robot {robot_name(i)} start {q[i].tolist()} lies off the terrain "
            f"[{terrain.x_range[0]:.3g}, {terrain.x_range[1]:.3g}] x "
            f"[{terrain.y_range[0]:.3g}, {terrain.y_range[1]:.3g}]")
    body, io = _template("robot_body.xml"), _template("robot_io.xml")
    xy = terrain.to_world(q)
    z = terrain.surface_m(q) + WHEEL_RADIUS_M + DROP_M
    bodies, acts, sens = [], [], []
    for i in range(q.shape[0]):
        name = robot_name(i)
        quat = f"{math.cos(psi[i] / 2):.9g} 0 0 {math.sin(psi[i] / 2):.9g}"
        bodies.append(body.substitute(name=name, pos=f"{xy[i, 0]:.9g} {xy[i, 1]:.9g} {z[i]:.9g}",
                                      quat=quat, contact=CONTACT))
        text = io.substitute(name=name)
        acts.append(re.search(r"<actuators>(.*)</actuators>", text, re.S).group(1))  # type: ignore[union-attr]
        sens.append(re.search(r"<sensors>(.*)</sensors>", text, re.S).group(1))  # type: ignore[union-attr]
    asset, geom = terrain.mjcf()
    body_xml = re.sub(r"<!--.*?-->", "", "\n".join(bodies), flags=re.S)
    return f"""<mujoco model="convnav_swarm">
  <option timestep="{timestep}" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <asset>{asset}</asset>
  <worldbody>
    <light pos="0 0 50" dir="0 0 -1"/>
    {geom}
    {body_xml}
  </worldbody>
  <actuator>{''.join(acts)}</actuator>
  <sensor>{''.join(sens)}</sensor>
</mujoco>"""


def build_scene(terrain: Terrain, starts: ArrayLike, yaws: ArrayLike,
                timestep: float = 0.005) -> Any:
    """The compiled MjModel, with the heightfield data written."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(scene_xml(terrain, starts, yaws, timestep))
    model.hfield_data[:] = terrain.normalized().ravel()
    return model
