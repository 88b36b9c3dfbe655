"""What a 3D viewer (RViz, Foxglove) needs besides the samples: the frame tree, the machine's URDF
and markers of the tub and its elements.

Frames: ``world`` (REP 103, z up, on the floor under the cabinet's centre) -> ``hwm_cabinet``
(the thesis frame, x down) on ``/tf_static`` with the element mounts; ``hwm_cabinet`` ->
``hwm_tub`` (the tub's pose, equal to ``/hwm/tub/pose``) and ``hwm_tub`` -> ``hwm_drum`` (the
drum angle about z, joint ``drum`` of ``/hwm/drum/state``) on ``/tf``.  Every size drawn comes
from the machine config: the tub is the cylinder through its element attachment points, the
drum has the unbalance radius (Table 2.5, r), the cabinet is ``cabinet.width_m`` wide and
``height_m`` high standing on the floor ``floor_x_m`` below the tub; no depth is configured, so
it is drawn as deep as it is wide.
"""
from __future__ import annotations

import html
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from hwm_sim.core.config import MachineConfig
from hwm_sim.core.model import Model
from hwm_sim.core.samples import TruthSamples

from .cdr_columns import FixedLayout
from .convert import Series, _xyz, header_msg, seconds_to_ns, stamp_columns, zero_message
from .topics import (
    DRUM_JOINT,
    FRAME_CABINET,
    FRAME_DRUM,
    FRAME_TUB,
    FRAME_WORLD,
    MARKER,
    MARKER_ARRAY,
    TF,
    TF_MESSAGE,
    mount_frame,
)
from .typestore import msg_class

# world is z-up; hwm_cabinet has x down and the drum axis z horizontal.  A +90 deg turn about
# world y maps cabinet x -> world -z, z -> world +x, y -> world +y.
CABINET_IN_WORLD_XYZW = (0.0, math.sqrt(0.5), 0.0, math.sqrt(0.5))
# drawing only: line width of the spring/damper markers, size of the unbalance block on the drum (m)
_LINE_M = 0.012
_BLOCK_M = 0.04
_MARKER_COLOUR = {"springs": "spring", "dampers": "damper"}
_COLOURS = {"cabinet": (0.75, 0.75, 0.8, 0.15), "tub": (0.55, 0.6, 0.7, 0.5), "drum": (0.8, 0.8, 0.8, 0.6),
            "unbalance": (0.9, 0.3, 0.1, 1.0), "spring": (0.2, 0.6, 0.2, 1.0), "damper": (0.2, 0.3, 0.9, 1.0)}


@dataclass(frozen=True)
class Scene:
    """Geometry of one machine as drawn; :meth:`from_model` builds it from the config and the model."""

    name: str
    floor_x_m: float                     # floor below the tub's centre of mass at rest (x down)
    cabinet_size_m: tuple[float, float, float]   # x (height), y (width), z (depth)
    tub_radius_m: float
    tub_length_m: float
    drum_radius_m: float
    unbalance_z_m: float
    mounts: Mapping[str, tuple[float, ...]]        # element -> cabinet point (x, y, z)
    tub_points: Mapping[str, tuple[float, ...]]    # element -> body-fixed tub point (x, y, z)

    @classmethod
    def from_model(cls, cfg: MachineConfig, model: Model) -> Scene:
        tub = np.vstack([model.tub_pts, np.asarray(cfg.sensors.accel_points_m, float)])
        c = cfg.cabinet
        return cls(
            name=cfg.machine, floor_x_m=float(c.floor_x_m),
            cabinet_size_m=(float(c.height_m), float(c.width_m), float(c.width_m)),
            tub_radius_m=float(np.hypot(tub[:, 0], tub[:, 1]).max()),
            tub_length_m=float(2 * np.abs(tub[:, 2]).max()),
            drum_radius_m=float(cfg.unbalance.radius_m), unbalance_z_m=float(cfg.unbalance.z_m),
            mounts={n: tuple(map(float, p)) for n, p in zip(model.element_names, model.cab_pts)},
            tub_points={n: tuple(map(float, p)) for n, p in zip(model.element_names, model.tub_pts)})

    def urdf(self) -> str:
        """The machine as URDF: ``hwm_cabinet`` (root) with the element mounts fixed to it, the tub
        on a floating joint (driven by /tf) and the drum on the continuous joint ``drum``."""
        hx, wy, dz = self.cabinet_size_m
        cabinet_x = self.floor_x_m - hx / 2

        def colour(name: str) -> str:
            return f'<material name="{name}"><color rgba="{" ".join(f"{v:g}" for v in _COLOURS[name])}"/></material>'

        def visual(shape: str, xyz=(0.0, 0.0, 0.0), material: str = "") -> str:
            return (f'<visual><origin xyz="{" ".join(f"{v:.6g}" for v in xyz)}" rpy="0 0 0"/>'
                    f'<geometry>{shape}</geometry><material name="{material}"/></visual>')

        def joint(name: str, kind: str, parent: str, child: str, xyz=(0.0, 0.0, 0.0), axis: str = "") -> str:
            # html.escape, not xml.sax.saxutils.quoteattr: that module imports urllib and http (~20 ms)
            return (f'<joint name="{html.escape(name)}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
                    f'<origin xyz="{" ".join(f"{v:.6g}" for v in xyz)}" rpy="0 0 0"/>{axis}</joint>')

        tub_cylinder = f'<cylinder radius="{self.tub_radius_m:.6g}" length="{self.tub_length_m:.6g}"/>'
        drum_cylinder = f'<cylinder radius="{self.drum_radius_m:.6g}" length="{self.tub_length_m:.6g}"/>'
        block = f'<box size="{_BLOCK_M:g} {_BLOCK_M:g} {_BLOCK_M:g}"/>'
        robot = re.sub(r"[^a-z0-9]+", "_", self.name.lower()).strip("_")
        lines = [f'<robot name="{robot}">', *(colour(n) for n in _COLOURS),
                 f'<link name="{FRAME_CABINET}">'
                 + visual(f'<box size="{hx:.6g} {wy:.6g} {dz:.6g}"/>', (cabinet_x, 0.0, 0.0), "cabinet") + '</link>',
                 f'<link name="{FRAME_TUB}">{visual(tub_cylinder, material="tub")}</link>',
                 joint("tub", "floating", FRAME_CABINET, FRAME_TUB),
                 f'<link name="{FRAME_DRUM}">{visual(drum_cylinder, material="drum")}'
                 f'{visual(block, (self.drum_radius_m, 0.0, self.unbalance_z_m), "unbalance")}</link>',
                 joint(DRUM_JOINT, "continuous", FRAME_TUB, FRAME_DRUM, axis='<axis xyz="0 0 1"/>')]
        for name, point in self.mounts.items():
            lines.append(f'<link name="{mount_frame(name)}"/>')
            lines.append(joint(f"{name}_mount", "fixed", FRAME_CABINET, mount_frame(name), point))
        lines.append("</robot>")
        return "\n".join(lines) + "\n"

    def tf_static_msg(self, stamp_ns: int) -> object:
        """``/tf_static``: world -> hwm_cabinet and hwm_cabinet -> each element's mount frame."""
        return tf_static_msg(stamp_ns, self.mounts, self.floor_x_m)

    def markers_msg(self, stamp_ns: int, pos: np.ndarray, quat_xyzw: np.ndarray) -> object:
        """``/hwm/markers``: tub, springs and dampers in ``hwm_cabinet`` for a tub pose."""
        T = msg_class
        point, colour = T("geometry_msgs/msg/Point"), T("std_msgs/msg/ColorRGBA")
        marker = msg_class(MARKER)
        rot = _rotation(quat_xyzw)
        header = header_msg(stamp_ns, FRAME_CABINET)

        def make(mid: int, ns: str, kind: int, scale, pose=None, points=()) -> Any:
            m = zero_message(MARKER)
            m.header, m.ns, m.id, m.type, m.action = header, ns, mid, kind, m.ADD
            m.pose = pose or m.pose
            m.scale.x, m.scale.y, m.scale.z = scale
            m.color = colour(*_COLOURS[_MARKER_COLOUR.get(ns, ns)])
            m.points = list(points)
            return m

        def segments(kind: str) -> list:
            out = []
            for name, cab in self.mounts.items():
                if name.startswith(kind):
                    tub = np.asarray(pos) + rot @ np.asarray(self.tub_points[name])
                    out += [point(x=cab[0], y=cab[1], z=cab[2]), point(x=tub[0], y=tub[1], z=tub[2])]
            return out

        d = 2 * self.tub_radius_m
        return T(MARKER_ARRAY)(markers=[
            make(0, "tub", marker.CYLINDER, (d, d, self.tub_length_m), _pose(pos, quat_xyzw)),
            make(1, "springs", marker.LINE_LIST, (_LINE_M, 0.0, 0.0), points=segments("spring_")),
            make(2, "dampers", marker.LINE_LIST, (_LINE_M, 0.0, 0.0), points=segments("damper_")),
        ])


def _rotation(q: np.ndarray) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _pose(xyz, xyzw) -> object:
    T = msg_class
    return T("geometry_msgs/msg/Pose")(position=T("geometry_msgs/msg/Point")(*(float(v) for v in xyz)),
                                       orientation=T("geometry_msgs/msg/Quaternion")(*(float(v) for v in xyzw)))


def _transform(stamp_ns: int, parent: str, child: str, xyz, xyzw) -> object:
    T = msg_class
    return T("geometry_msgs/msg/TransformStamped")(
        header=header_msg(stamp_ns, parent), child_frame_id=child,
        transform=T("geometry_msgs/msg/Transform")(
            translation=T("geometry_msgs/msg/Vector3")(*(float(v) for v in xyz)),
            rotation=T("geometry_msgs/msg/Quaternion")(*(float(v) for v in xyzw))))


def tf_static_msg(stamp_ns: int, mounts: Mapping[str, object] | None = None, floor_x_m: float = 0.0) -> object:
    """``/tf_static``: world -> hwm_cabinet (upright in z-up viewers, its origin ``floor_x_m`` above the
    floor) and hwm_cabinet -> each element's mount frame at its cabinet attachment point."""
    identity = (0.0, 0.0, 0.0, 1.0)
    transforms = [_transform(stamp_ns, FRAME_WORLD, FRAME_CABINET, (0.0, 0.0, floor_x_m), CABINET_IN_WORLD_XYZW)]
    transforms += [_transform(stamp_ns, FRAME_CABINET, mount_frame(name), point, identity)
                   for name, point in (mounts or {}).items()]
    return msg_class(TF_MESSAGE)(transforms=transforms)


def truth_mounts(truth: TruthSamples) -> dict[str, np.ndarray]:
    """Element name -> cabinet attachment point of a run's truth, for :func:`tf_static_msg`."""
    return dict(zip(truth.element_names, truth.element_cabinet_points, strict=True))


@cache
def _tf_layout() -> FixedLayout:
    # two transforms per message: the tub in the cabinet, the drum in the tub
    return FixedLayout(msg_class(TF_MESSAGE)(transforms=[
        _transform(1, FRAME_CABINET, FRAME_TUB, (0, 0, 0), (0, 0, 0, 1)),
        _transform(1, FRAME_TUB, FRAME_DRUM, (0, 0, 0), (0, 0, 0, 1))]), TF_MESSAGE)


def tf_series(truth: TruthSamples, rows: slice = slice(None), epoch_ns: int = 0) -> Series:
    """``/tf`` rows: hwm_cabinet -> hwm_tub (= ``/hwm/tub/pose``) and hwm_tub -> hwm_drum (drum angle about z),
    stamped as :func:`~hwm_msgs_py.convert.truth_series` stamps (``epoch_ns`` plus the sample time)."""
    ns = seconds_to_ns(truth.t[rows]) + int(epoch_ns)
    half = 0.5 * np.asarray(truth.drum_angle[rows], float)
    cols = {}
    for i, values in enumerate((
            {**_xyz("transform.translation", truth.pos[rows]),
             **_xyz("transform.rotation", truth.quat_xyzw[rows], "xyzw")},
            {"transform.rotation.z": np.sin(half), "transform.rotation.w": np.cos(half)})):
        cols.update(stamp_columns(ns, f"transforms[{i}].header.stamp"))
        cols.update({f"transforms[{i}].{k}": v for k, v in values.items()})
    return Series(TF, TF_MESSAGE, ns, _tf_layout().encode(len(ns), cols))
