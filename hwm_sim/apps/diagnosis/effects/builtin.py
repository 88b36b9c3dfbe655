"""The built-in candidate effects (ids as in issue 4) and the recalibration baseline.

Every parameter is relative to the configured nominal value where the nominal has one (a
scale of 1 or a shift of 0 is the null), so a lab's own config keeps its meaning.  Each
hook returns "no change" at the null, so a candidate at its null IS the nominal model.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy.signal import lfilter

from hwm_sim.apps.diagnosis.effects import Effect, EffectError, Param, small_rotation
from hwm_sim.core.layout import B_JDRUM, DAMPER, DAMPER_BUSHING_K, DAMPER_C1, DAMPER_C3, MAX_BUSHINGS, POS, TIE

# below these compliances the stiff limit is taken as rigid: a stiffer spring would need a
# smaller step than the integrator's (the limit is continuous, see docs/diagnosis.md)
RIGID_CABINET_M_N = 1e-7
RIGID_BUSHING_M_N = 1e-6


def _changed(effect: Effect, p: dict) -> bool:
    return any(p[q.name] != q.null for q in effect.params if not q.sensor)


class DrumGyroscopic(Effect):
    id = "drum_gyroscopic"
    meaning = """Angular momentum of the spinning drum and laundry (polar inertia J about the drum
    axis): couples the tilts about x and y at J*omega and puts the motor's reaction torque
    J*domega/dt on the tub during speed changes.  The thesis leaves it out (J = 0)."""
    params = (Param("polar_inertia_kgm2", 0.0, 1.0, 0.0, "kg m^2", 0.3, "drum + laundry polar inertia"),)

    def calibrated_overrides(self, cfg, p):
        return {"drum": {"polar_inertia_kgm2": cfg.drum.polar_inertia_kgm2 + p["polar_inertia_kgm2"]}}

    def edit_model(self, model, p):
        if not _changed(self, p):
            return None
        out = model.copy()
        out.body[B_JDRUM] = p["polar_inertia_kgm2"]
        return out


class DoorGasket(Effect):
    id = "door_gasket"
    meaning = """Bellow (door gasket) between the tub's front opening and the cabinet: a radial
    spring and dashpot at the tub front, here on the drum axis at z = +0.30 m (the front is
    taken as +z; the thesis gives no position)."""
    FRONT_Z_M = 0.30
    params = (Param("stiffness_N_m", 0.0, 6.0e4, 0.0, "N/m", 1.0e4, "radial (x, y) stiffness"),
              Param("damping_N_s_m", 0.0, 800.0, 0.0, "N s/m", 150.0, "radial (x, y) damping"))

    def edit_model(self, model, p):
        if not _changed(self, p):
            return None
        k, c = p["stiffness_N_m"], p["damping_N_s_m"]
        point = np.array([0.0, 0.0, self.FRONT_Z_M])
        return model.add_element("door_gasket", TIE, point, point + model.rest_state[POS],
                                 [k, k, 0.0, c, c, 0.0, 0.0, 0.0])


class CabinetCompliance(Effect):
    id = "cabinet_compliance"
    meaning = """The cabinet (or the rig's frame and floor) is not rigid: it is a body of the
    configured cabinet mass on mounts of compliance 1/k in x (down) and y (lateral; z takes
    the lateral value).  The LVDTs then see the tub relative to the moving cabinet."""
    # within these bounds the mount resonance of the 30 kg cabinet runs from ~6.5 Hz up, through
    # the operating speeds (450-765 rpm = 7.5-12.8 Hz): the fit needs starts across the range
    params = (Param("compliance_x_m_N", 0.0, 2.0e-5, 0.0, "m/N", 1.0e-5, "vertical mount compliance", step=2e-7,
                    scan=8),
              Param("compliance_y_m_N", 0.0, 2.0e-5, 0.0, "m/N", 1.0e-5, "lateral mount compliance", step=2e-7,
                    scan=8))

    def config_overrides(self, cfg, p):
        cx, cy = (max(p[k], RIGID_CABINET_M_N) for k in ("compliance_x_m_N", "compliance_y_m_N"))
        if p["compliance_x_m_N"] <= RIGID_CABINET_M_N and p["compliance_y_m_N"] <= RIGID_CABINET_M_N:
            return {}
        damping = list(cfg.raw["cabinet"].get("mount_damping_N_s_m", [300.0, 200.0, 200.0]))
        return {"cabinet": {"compliant": True, "mount_stiffness_N_m": [1.0 / cx, 1.0 / cy, 1.0 / cy],
                            "mount_damping_N_s_m": [float(v) for v in damping]}}


class SpringNonlinearity(Effect):
    id = "spring_nonlinearity"
    meaning = """The suspension springs harden (k3 > 0) or soften (k3 < 0): tension
    k s + k3 s^3 in the stretch s instead of the thesis's linear fit (§2.3.1)."""
    # softer than -6e5 N/m^3 the tangent stiffness at the working stretch (~0.04 m) falls below
    # half of k, and further the spring buckles the suspension
    params = (Param("cubic_N_m3", -6.0e5, 4.0e6, 0.0, "N/m^3", 6.0e5, "cubic term k3"),)

    def config_overrides(self, cfg, p):
        if not _changed(self, p):
            return {}
        return {"springs": {"cubic_N_m3": cfg.springs.cubic_N_m3 + p["cubic_N_m3"]}}


class DamperDrift(Effect):
    id = "damper_drift"
    meaning = """The dampers' force-velocity law differs from eq. (2.26) beyond its Coulomb level
    (which the recalibration baseline tunes): a different viscous slope C1 and a different
    low-velocity (Stribeck) branch, its decay velocity C3 scaled."""
    params = (Param("viscous_shift_N_s_m", -45.0, 250.0, 0.0, "N s/m", 60.0, "added to C1"),
              Param("stribeck_scale", 0.3, 3.0, 1.0, "-", 0.6, "factor on C3"))

    def calibrated_overrides(self, cfg, p):
        law = cfg.dampers.law
        return {"dampers": {"law": {"C1_N_s_m": law.C1_N_s_m + p["viscous_shift_N_s_m"],
                                    "C3_m_s": law.C3_m_s * p["stribeck_scale"]}}}

    def edit_model(self, model, p):
        if not _changed(self, p):
            return None
        out = model.copy()
        idx = out.indices(DAMPER)
        out.rows[idx, DAMPER_C1] += p["viscous_shift_N_s_m"]
        out.rows[idx, DAMPER_C3] *= p["stribeck_scale"]
        return out


class UnbalanceDeviation(Effect):
    id = "unbalance_error"
    meaning = """The unbalance differs from what the run says, or moves during the run: its m*r
    (mass times radius, the only product the forcing sees) and its axial position z, both
    off by a constant and both drifting linearly from the start of the run (laundry
    redistributing as it is pressed to the drum and water leaves it: the stated unbalance is
    where the run starts, not where it ends)."""
    params = (Param("mr_scale", 0.5, 1.6, 1.0, "-", 0.2, "factor on the stated m*r"),
              Param("dz_m", -0.2, 0.2, 0.0, "m", 0.08, "shift of the axial position"),
              Param("mr_rate_per_s", -0.04, 0.04, 0.0, "1/s", 0.02, "migration: drift of m*r, fraction per s"),
              Param("z_rate_m_s", -0.01, 0.01, 0.0, "m/s", 0.005, "migration: drift of the axial position"))

    def config_overrides(self, cfg, p):
        if not _changed(self, p):
            return {}
        u = cfg.unbalance
        return {"unbalance": {"mass_kg": u.mass_kg * p["mr_scale"], "z_m": u.z_m + p["dz_m"],
                              "mr_rate_per_s": u.mr_rate_per_s + p["mr_rate_per_s"],
                              "z_rate_m_s": u.z_rate_m_s + p["z_rate_m_s"]}}


def _replace_loadcells(rig, fn):
    return dataclasses.replace(rig, loadcell={k: fn(v) for k, v in rig.loadcell.items()})


def _lowpass(values: np.ndarray, tau_s: float, rate_hz: float) -> np.ndarray:
    a = np.exp(-1.0 / (tau_s * rate_hz))
    y, _ = lfilter([1.0 - a], [1.0, -a], values, zi=[a * values[0]])
    return y


def _delay(t: np.ndarray, values: np.ndarray, delay_s: float) -> np.ndarray:
    return np.stack([np.interp(t - delay_s, t, values[:, k]) for k in range(values.shape[1])], axis=1)


def _mounted(accel: np.ndarray, mounts: np.ndarray) -> np.ndarray:
    """(N, P, 3) readings through each accelerometer's (3, 3) mounting: one (N, 3) x (3, 3) product
    per accelerometer, all in one matmul call written straight into the (N, P, 3) result (far
    faster than a batched einsum, a product per call or a copy of the products)."""
    out = np.empty_like(accel)
    np.matmul(accel.transpose(1, 0, 2), mounts[:accel.shape[1]].transpose(0, 2, 1), out=out.transpose(1, 0, 2))
    return out


class SensorDynamics(Effect):
    id = "sensor_dynamics"
    meaning = """The sensors are not ideal beyond noise: the loadcells (and their amplifiers)
    low-pass their force with time constant tau and read with a gain error, the LVDTs lag
    by a transport delay and read with a gain error.  Whole-run transforms of the readings
    (one call per run, as the diagnosis' replay uses them)."""
    params = (Param("loadcell_tau_s", 0.0, 0.03, 0.0, "s", 0.004, "loadcell first-order time constant", sensor=True),
              Param("loadcell_gain", 0.75, 1.25, 1.0, "-", 0.08, "loadcell gain", sensor=True),
              Param("lvdt_delay_s", 0.0, 0.02, 0.0, "s", 0.004, "LVDT transport delay", sensor=True),
              Param("lvdt_gain", 0.75, 1.25, 1.0, "-", 0.08, "LVDT gain", sensor=True))

    def sensor_transforms(self, p, rate_hz):
        out = []
        tau, g_lc = p["loadcell_tau_s"], p["loadcell_gain"]
        if tau > 0 or g_lc != 1.0:
            out.append(lambda rig: _replace_loadcells(
                rig, lambda v: g_lc * (_lowpass(v, tau, rate_hz) if tau > 0 else v)))
        delay, g_lv = p["lvdt_delay_s"], p["lvdt_gain"]
        if delay > 0 or g_lv != 1.0:
            out.append(lambda rig: dataclasses.replace(
                rig, lvdt=g_lv * (_delay(rig.t, rig.lvdt, delay) if delay > 0 else rig.lvdt)))
        return out


class GeometryDeviation(Effect):
    id = "geometry_error"
    meaning = """An attachment point is elsewhere than configured: the left spring's cabinet
    point in y (Table 2.5 prints -0.248 m where symmetry says -0.284 m), and the right
    dampers' tub points in x and y.  The rest pose is re-solved with the same free lengths."""
    params = (Param("spring_left_cabinet_dy_m", -0.06, 0.06, 0.0, "m", 0.025, "shift of spring_left's cabinet point"),
              Param("damper_right_tub_dx_m", -0.05, 0.05, 0.0, "m", 0.02, "shift of damper_right_* tub points, x"),
              Param("damper_right_tub_dy_m", -0.05, 0.05, 0.0, "m", 0.02, "shift of damper_right_* tub points, y"))

    def calibrated_overrides(self, cfg, p):
        # a config re-derives the spring free lengths from its geometry, this effect keeps them:
        # a moved spring point has no config expression (the dampers carry no static load)
        if p["spring_left_cabinet_dy_m"] != 0.0:
            return None
        dampers = []
        for d in cfg.dampers.elements:
            tub = list(d.tub_m)
            if d.name.startswith("damper_right_"):
                tub[0] += p["damper_right_tub_dx_m"]
                tub[1] += p["damper_right_tub_dy_m"]
            dampers.append({"name": d.name, "cabinet_m": list(d.cabinet_m), "tub_m": tub})
        return {"dampers": {"custom": dampers}}

    def edit_model(self, model, p):
        if not _changed(self, p):
            return None
        out = model.copy()
        out.cab_pts[out.index("spring_left"), 1] += p["spring_left_cabinet_dy_m"]
        for i, name in enumerate(out.element_names):
            if name.startswith("damper_right_"):
                out.tub_pts[i, 0] += p["damper_right_tub_dx_m"]
                out.tub_pts[i, 1] += p["damper_right_tub_dy_m"]
        return out


class MassDeviation(Effect):
    id = "mass_error"
    meaning = """The suspended unit's inertia differs from Table 2.5 (about x, y and z).  Its
    mass is part of the recalibration baseline (the first thing a modeller tunes), so this
    effect is credited only with what the inertia adds."""
    params = tuple(Param(f"inertia_scale_{a}", 0.5, 2.0, 1.0, "-", 0.25, f"factor on I_C{a}") for a in "xyz")

    def calibrated_overrides(self, cfg, p):
        # on the diagonal inertia of the config, sqrt(outer(s, s)) scales each principal value by s
        return {"body": {"inertia_kgm2": [i * p[f"inertia_scale_{a}"] for i, a in zip(cfg.body.inertia_kgm2, "xyz")]}}

    def edit_model(self, model, p):
        if not _changed(self, p):
            return None
        scale = np.array([p[f"inertia_scale_{a}"] for a in "xyz"])
        return model.replace(inertia=model.inertia * np.sqrt(np.outer(scale, scale)))


class DamperBushing(Effect):
    id = "damper_bushing"
    meaning = """Elastic end mounts (rubber bushings) in series with every damper, of compliance
    1/k_b: the damper force builds up at k_b * piston speed until it reaches the friction
    law's sliding level (Dahl's form of a spring in series with friction), so friction
    reverses late and part of the stroke is elastic."""
    params = (Param("compliance_m_N", 0.0, 1.0e-4, 0.0, "m/N", 2.0e-5, "bushing compliance 1/k_b", step=2e-6),)

    def edit_model(self, model, p):
        c = p["compliance_m_N"]
        if c <= RIGID_BUSHING_M_N:
            return None
        out = model.copy()
        idx = out.indices(DAMPER)
        if len(idx) > MAX_BUSHINGS:
            raise EffectError(f"damper_bushing: {len(idx)} dampers, the core carries at most {MAX_BUSHINGS} bushings")
        out.rows[idx, DAMPER_BUSHING_K] = 1.0 / c
        return out


class Recalibration(Effect):
    """Not a candidate: the nominal parameters a modeller tunes anyway (tolerances of the
    stock parts and of the sensors' calibration).  Every candidate is fitted together with
    it, and an effect is credited only with what this baseline alone cannot do."""
    id = "recalibration"
    expressed_sensor_params = ("accel_highpass_shift_hz",)
    meaning = """Tuning of the nominal parameters only: suspended mass, spring stiffness, the
    dampers' friction level (C0 and C2 scaled together), and the calibration every lab's
    sensors have: the accelerometers' gains (+-10 %, their spec is +-5 %) and mounting
    orientations (a rotation vector each, +-0.1 rad about each axis) and AC-coupling corner
    (one shift for all four, from the configured corner), and the LVDT pair's alignment (a
    rotation about z, +-0.1 rad)."""
    params = (Param("mass_scale", 0.9, 1.1, 1.0, "-", 0.02, "factor on the suspended mass"),
              Param("stiffness_scale", 0.85, 1.15, 1.0, "-", 0.03, "factor on the spring stiffness"),
              Param("friction_scale", 0.75, 1.25, 1.0, "-", 0.05, "factor on the damper friction level"),
              *(Param(f"accel_{n}_gain", 0.9, 1.1, 1.0, "-", 0.05, f"gain of accelerometer {n}", sensor=True)
                for n in "1234"),
              *(Param(f"accel_{n}_tilt_{a}_rad", -0.1, 0.1, 0.0, "rad", 0.03,
                      f"mounting rotation of accelerometer {n} about {a}", sensor=True)
                for n in "1234" for a in "xyz"),
              Param("accel_highpass_shift_hz", -1.0, 2.0, 0.0, "Hz", 0.3,
                    "shift of the accelerometers' AC-coupling corner (clipped at 0 Hz)", sensor=True),
              Param("lvdt_tilt_rad", -0.1, 0.1, 0.0, "rad", 0.02, "rotation of the LVDT axes about z", sensor=True))

    def config_overrides(self, cfg, p):
        over = {}
        if p["mass_scale"] != 1.0:
            over["body"] = {"mass_kg": cfg.body.mass_kg * p["mass_scale"]}
        if p["stiffness_scale"] != 1.0:
            over["springs"] = {"stiffness_N_m": cfg.springs.stiffness_N_m * p["stiffness_scale"]}
        if p["friction_scale"] != 1.0:
            law = cfg.dampers.law
            over["dampers"] = {"law": {"C0_N": law.C0_N * p["friction_scale"], "C2_N": law.C2_N * p["friction_scale"]}}
        return over

    def sensor_overrides(self, cfg, p):
        shift = p["accel_highpass_shift_hz"]
        if shift == 0.0:
            return {}
        return {"sensors": {"accelerometer": {"highpass_hz": max(0.0, cfg.sensors.accel_highpass_hz + shift)}}}

    def calibrated_overrides(self, cfg, p):
        # the corner is a key of the config; the accelerometer gains and orientations and the
        # LVDT alignment are the sensors' calibration, which a machine config has no keys for
        over = self.config_overrides(cfg, p)
        over.update(self.sensor_overrides(cfg, p))
        return over

    def sensor_transforms(self, p, rate_hz):
        out = []
        gains = np.array([p[f"accel_{n}_gain"] for n in "1234"])
        tilts = np.array([[p[f"accel_{n}_tilt_{a}_rad"] for a in "xyz"] for n in "1234"])
        if np.any(tilts != 0.0):
            mounts = np.stack([small_rotation(t) for t in tilts]) * gains[:, None, None]
            out.append(lambda rig: dataclasses.replace(rig, accel=_mounted(rig.accel, mounts)))
        elif np.any(gains != 1.0):
            out.append(lambda rig: dataclasses.replace(rig, accel=rig.accel * gains[None, :rig.accel.shape[1], None]))
        if p["lvdt_tilt_rad"] != 0.0:
            align = small_rotation([0.0, 0.0, p["lvdt_tilt_rad"]])[:2, :2]
            out.append(lambda rig: dataclasses.replace(rig, lvdt=rig.lvdt @ align.T))
        return out


BUILTIN = (DrumGyroscopic, DoorGasket, CabinetCompliance, SpringNonlinearity, DamperDrift, UnbalanceDeviation,
           SensorDynamics, GeometryDeviation, MassDeviation, DamperBushing)
