"""The suspension model assembled from config: element arrays, body, rest pose, DOF mask.

A :class:`Model` is plain data (NumPy arrays) that :mod:`hwm_sim.core.integrator` runs.  Effects
(the diagnosis' candidates, a semi-active damper, an extra attachment) derive new models
with :meth:`Model.replace`, :meth:`Model.add_element` or by editing a copy's rows, then
call :meth:`Model.settle` to re-solve the rest pose: the core is never forked.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from hwm_sim.core.config import MachineConfig
from hwm_sim.core.kernels import derivatives
from hwm_sim.core.layout import (
    B_CAB_C,
    B_CAB_K,
    B_CAB_MASS,
    B_G,
    B_JDRUM,
    B_MASS,
    B_MIG_MR,
    B_MIG_Z,
    B_MU,
    B_RU,
    B_ZU,
    BODY_SIZE,
    DAMPER,
    DAMPER_C0,
    DAMPER_C1,
    DAMPER_C2,
    DAMPER_C3,
    DAMPER_CLAMPED,
    DAMPER_COMMAND,
    DAMPER_SIGN_REG,
    PASSIVE,
    QUAT,
    QUAT_W,
    ROW_SIZE,
    SPRING,
    SPRING_FREE_LENGTH,
    SPRING_K,
    SPRING_K3,
    STATE_SIZE,
    TIE,
)
from hwm_sim.core.newton import solve_root

# which accelerations each model keeps: (x, y, z, rot x, rot y, rot z)
DOF_MASKS = {
    "6dof": (1, 1, 1, 1, 1, 1),   # thesis Model 1, spatial
    "3dof": (1, 1, 0, 0, 0, 1),   # thesis Model 2, planar with rotation about the drum axis
    "2dof": (1, 1, 0, 0, 0, 0),   # thesis Model 3, planar translation
}


@dataclass
class Model:
    """The suspension as plain arrays the kernels run; fields are named in :mod:`hwm_sim.core.layout`."""
    name: str                      # 6dof | 3dof | 2dof
    element_names: list[str]
    kind: np.ndarray               # (E,) int64: SPRING, DAMPER, TIE
    tub_pts: np.ndarray            # (E, 3) body-fixed tub points
    cab_pts: np.ndarray            # (E, 3) cabinet points
    rows: np.ndarray               # (E, ROW_SIZE) law parameters (fields: core.layout)
    body: np.ndarray               # (BODY_SIZE,) tub, drum, unbalance, cabinet mounts (fields: core.layout)
    inertia: np.ndarray            # (3, 3) about the CoM, body axes
    dof_mask: np.ndarray           # (6,)
    rest_state: np.ndarray = field(default_factory=lambda: np.zeros(STATE_SIZE))
    rest_force: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    equilibrium: dict = field(default_factory=dict)

    @property
    def inertia_inv(self) -> np.ndarray:
        """Inverse of the tub's inertia tensor (body axes)."""
        return np.linalg.inv(self.inertia)

    def kernel_args(self) -> tuple:
        """The model arrays in the order :func:`~hwm_sim.core.dynamics.derivatives` takes them."""
        rest = self.rest_force if len(self.rest_force) == len(self.kind) else np.zeros((len(self.kind), 3))
        return (self.body, self.inertia, self.inertia_inv, self.kind, self.tub_pts, self.cab_pts, self.rows,
                rest, self.dof_mask.astype(float))

    def index(self, name: str) -> int:
        """Row number of the element called ``name``."""
        try:
            return self.element_names.index(name)
        except ValueError:
            raise KeyError(f"no element {name!r}; elements are {', '.join(self.element_names)}") from None

    def indices(self, kind: int) -> np.ndarray:
        """Row numbers of the elements of one kind (``SPRING``, ``DAMPER``, ``TIE``)."""
        return np.flatnonzero(self.kind == kind)

    def copy(self) -> Model:
        """A deep copy: every array and the name list are the copy's own."""
        return dataclasses.replace(self, element_names=list(self.element_names),
                                   **{f.name: getattr(self, f.name).copy() for f in dataclasses.fields(self)
                                      if isinstance(getattr(self, f.name), np.ndarray)},
                                   equilibrium=dict(self.equilibrium))

    def replace(self, **changes) -> Model:
        """A copy with the given fields replaced (call :meth:`settle` after a geometry change)."""
        out = self.copy()
        for key, value in changes.items():
            setattr(out, key, value)
        return out

    def add_element(self, name: str, kind: int, tub_point, cabinet_point, row) -> Model:
        """A copy with one more element (e.g. a TIE for a door gasket); call :meth:`settle` after."""
        out = self.copy()
        out.element_names.append(name)
        out.kind = np.append(out.kind, kind)
        out.tub_pts = np.vstack([out.tub_pts, np.asarray(tub_point, float)])
        out.cab_pts = np.vstack([out.cab_pts, np.asarray(cabinet_point, float)])
        out.rows = np.vstack([out.rows, np.asarray(row, float).reshape(1, ROW_SIZE)])
        out.rest_force = np.vstack([out.rest_force, np.zeros((1, 3))])
        return out

    def static_load(self, state: np.ndarray, drum=(0.0, 0.0, 0.0), t: float = 0.0):
        """(dy, element force on the cabinet, accel) at ``state`` and time ``t`` with the drum as given."""
        dy = np.zeros(STATE_SIZE)
        fel = np.zeros((len(self.kind), 3))
        acc = np.zeros(6)
        derivatives(state, drum[0], drum[1], drum[2], t, *self.kernel_args(), dy, fel, acc)
        return dy, fel, acc

    def settle(self) -> Model:
        """Solve the static equilibrium under gravity (drum at rest, no velocity), move the
        frame origin to it (cabinet points shift, so the rest CoM is at 0 as the contract
        says) and record the offset from the configured geometry and the rest forces."""
        out = self.copy()
        mask = out.dof_mask.astype(bool)

        def residual(x):
            state = state_from_pose(x[:3], x[3:])
            acc = out.static_load(state)[2]
            return np.concatenate([acc[:3] * out.body[B_MASS], acc[3:] * np.diag(out.inertia)])[mask]

        def full(xm):
            x = np.zeros(6)
            x[mask] = xm
            return residual(x)

        x = np.zeros(6)
        x[mask] = solve_root(full, np.zeros(int(mask.sum())), what=f"rest pose of model {out.name}").x
        out.cab_pts = out.cab_pts - x[:3]
        out.rest_state = state_from_pose(np.zeros(3), x[3:])
        _, out.rest_force, acc = out.static_load(out.rest_state)
        out.equilibrium = {
            "offset_m": x[:3].tolist(),
            "rotation_rad": x[3:].tolist(),
            # largest unbalanced load left at the rest pose (N or N m)
            "residual": float(np.max(np.abs(np.concatenate([acc[:3] * out.body[B_MASS],
                                                            acc[3:] * np.diag(out.inertia)])))),
        }
        return out


def state_from_pose(position, rotation_vector) -> np.ndarray:
    """State at rest at ``position`` with orientation exp(rotation_vector)."""
    y = np.zeros(STATE_SIZE)
    y[:3] = position
    rv = np.asarray(rotation_vector, float)
    angle = np.linalg.norm(rv)
    y[3] = np.cos(angle / 2)
    if angle > 0:
        y[QUAT_W + 1:QUAT.stop] = np.sin(angle / 2) * rv / angle
    return y


def tustin_row(law, clamped: bool | None = None) -> np.ndarray:
    """Parameter row of a passive damper (:mod:`hwm_sim.core.damper_law`) from a
    :class:`~hwm_sim.core.config.TustinLaw`."""
    row = np.zeros(ROW_SIZE)
    clamp = (law.low_speed == "clamped") if clamped is None else clamped
    row[[DAMPER_C0, DAMPER_C1, DAMPER_C2, DAMPER_C3, DAMPER_SIGN_REG, DAMPER_CLAMPED, DAMPER_COMMAND]] = [
        law.C0_N, law.C1_N_s_m, law.C2_N, law.C3_m_s, law.sign_regularisation_m_s, float(clamp), PASSIVE]
    return row


def spring_row(k: float, free_length: float, k3: float = 0.0) -> np.ndarray:
    """Parameter row of a spring (:mod:`hwm_sim.core.spring_law`)."""
    row = np.zeros(ROW_SIZE)
    row[[SPRING_K, SPRING_FREE_LENGTH, SPRING_K3]] = [k, free_length, k3]
    return row


def _free_lengths(cfg: MachineConfig) -> np.ndarray:
    """Spring free lengths that balance gravity in the configured rest pose.

    Tensions are the least-squares solution of force and moment balance (dampers carry no
    static load); with the symmetric geometry it is exact, with the printed one it is not
    and :meth:`Model.settle` then finds the true rest pose.
    """
    rows, A = [], np.zeros((6, len(cfg.springs.elements)))
    weight = np.array([cfg.body.mass_kg * cfg.body.gravity_m_s2, 0.0, 0.0])
    lengths = []
    for i, el in enumerate(cfg.springs.elements):
        tub, cab = np.array(el.tub_m), np.array(el.cabinet_m)
        d = tub - cab
        length = np.linalg.norm(d)
        e = d / length
        A[:3, i] = -e                    # unit tension pulls the tub towards the cabinet
        A[3:, i] = np.cross(tub, -e)
        lengths.append(length)
    tension, *_ = np.linalg.lstsq(A, -np.concatenate([weight, np.zeros(3)]), rcond=None)
    k, k3 = cfg.springs.stiffness_N_m, cfg.springs.cubic_N_m3
    free = []
    for length, t in zip(lengths, tension):
        # solve k s + k3 s^3 = t for the stretch s (monotone for k3 >= 0 and small |k3|)
        roots = np.roots([k3, 0.0, k, -t]) if k3 else np.array([t / k])
        real = roots[np.abs(roots.imag) < 1e-9].real
        s = real[np.argmin(np.abs(real - t / k))]
        free.append(length - s)
        rows.append(spring_row(k, length - s, k3))
    return np.array(rows)


def body_array(cfg: MachineConfig) -> np.ndarray:
    cab = cfg.cabinet
    body = np.zeros(BODY_SIZE)
    u = cfg.unbalance
    body[[B_MASS, B_G, B_JDRUM, B_MU, B_RU, B_ZU, B_MIG_MR, B_MIG_Z]] = [
        cfg.body.mass_kg, cfg.body.gravity_m_s2, cfg.drum.polar_inertia_kgm2,
        u.mass_kg, u.radius_m, u.z_m, u.mr_rate_per_s, u.z_rate_m_s]
    if cab.compliant:
        body[B_CAB_MASS] = cab.mass_kg
        body[B_CAB_K:B_CAB_K + 3] = cab.mount_stiffness_N_m
        body[B_CAB_C:B_CAB_C + 3] = cab.mount_damping_N_s_m
    return body


def build_model(cfg: MachineConfig, model: str | None = None) -> Model:
    """The thesis's Model 1, 2 or 3 for a config, settled at its static equilibrium."""
    name = model or cfg.simulation.model
    if name not in DOF_MASKS:
        raise ValueError(f"unknown model {name!r}; choose one of {', '.join(DOF_MASKS)}")
    springs, dampers = cfg.springs.elements, cfg.dampers.elements
    elements = list(springs) + list(dampers)
    rows = np.vstack([_free_lengths(cfg)] + [tustin_row(cfg.dampers.law)[None, :] for _ in dampers])
    m = Model(
        name=name,
        element_names=[e.name for e in elements],
        kind=np.array([SPRING] * len(springs) + [DAMPER] * len(dampers), dtype=np.int64),
        tub_pts=np.array([e.tub_m for e in elements], float),
        cab_pts=np.array([e.cabinet_m for e in elements], float),
        rows=rows,
        body=body_array(cfg),
        inertia=np.diag(cfg.body.inertia_kgm2).astype(float),
        dof_mask=np.array(DOF_MASKS[name], dtype=float),
        rest_force=np.zeros((len(elements), 3)),
    )
    return m.settle()


__all__ = ["DAMPER", "DOF_MASKS", "SPRING", "TIE", "Model", "build_model", "state_from_pose"]
