"""Registry of planar robot descriptions: which URDF, which joints, which frames, which gait.

A :class:`RobotDescription` says how to turn a robot's URDF into the planar model every other
module of pinwalk expects (:class:`pinwalk.multibody.model.Robot`):

* where the URDF is (a repository file, or a file of the installed ``example-robot-data``
  package, found offline under ``<site-packages>/cmeel.prefix/share``) and its package dirs;
* subtrees to drop (``talos_legs`` = the legs and pelvis of Talos, as example-robot-data's own
  ``talos_legs`` loader does), joints to lock (the lateral ones: hip yaw and roll, ankle roll)
  and their values; the six remaining pitch joints map onto the canonical names
  ``{left,right}_{hip,knee,ankle}``;
* the sole frame of each foot and the heel/toe offsets along it (foot length), plus frame
  aliases: frames with the canonical names (``torso``, ``pelvis``, ``left_sole``, ...) are added
  as ``OP_FRAME`` s to the reduced model where the URDF's names differ, so the controller, the
  simulator and the plant use the same names for every robot;
* the nominal CoM height h (given, or derived from a reference posture of the SRDF) and, from
  it, the desired cycle and the step limits (:func:`walker_for`, :func:`limits_for`,
  :func:`cycle_for`) by **Froude scaling** of the thesis values (h = 1 m): with the Froude number
  V²/(g h) and the proportions of the gait held constant (dynamic similarity), lengths scale
  with h, times with √(h/1 m) and speeds with √(h/1 m):
  ``L_c = 0.5 m · h/1 m``, ``T_c = 0.4 s · √(h/1 m)``, ``V_max = 3 m/s · √(h/1 m)``,
  ``T_0 = 0.05 s · √(h/1 m)``, ``L_max = min(0.75 m · h/1 m, straight-leg reach)``. Then ωT_c,
  L_c/h and every dimensionless gain of the stabilizers are those of the thesis.

Robot-specific tuning (whole-body QP weights, gait-execution parameters) also lives in the
description, so no module outside this one special-cases a robot.
"""

from __future__ import annotations

import math
import os
import pathlib
import sys
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Protocol

from pinwalk.errors import ModelError, ParameterError
from pinwalk.params import Cycle, Limits, WalkerParams


class GaitScale(Protocol):
    """What the gait functions below read of a robot model (:class:`~pinwalk.multibody.model.
    Robot` has it; the model module imports this one, so it is not imported here)."""

    com_height: float
    gravity: float
    foot_offsets: Mapping[str, tuple[float, float]]
    step_reach_m: float

__all__ = [
    "ROBOTS",
    "TALOS_LEG_ARMATURE_KGM2",
    "THESIS_H_M",
    "FootSpec",
    "RobotDescription",
    "cycle_for",
    "describe",
    "erd_share_dir",
    "froude_scale",
    "limits_for",
    "robot_names",
    "walker_for",
]

#: CoM height of the thesis walker [m] (Table 3-1), the reference of the Froude scaling.
THESIS_H_M = 1.0
#: Thesis cycle and limits at h = 1 m (Tables 3-1, 3-2).
THESIS_CYCLE = Cycle(L_c=0.5, T_c=0.4)
THESIS_LIMITS = Limits()

_REPO = pathlib.Path(__file__).resolve().parents[2]
_SIDES = ("left", "right")
_CANONICAL_JOINTS = tuple(f"{s}_{j}" for s in _SIDES for j in ("hip", "knee", "ankle"))


@dataclass(frozen=True)
class FootSpec:
    """One foot: its sole frame and where heel and toe are along it.

    Attributes:
        sole_frame: model frame at the sole centre, on the sole plane, x forward (thesis z_i).
        heel_x_m, toe_x_m: heel and toe positions along the sole frame's x [m] (heel < 0 < toe);
            ``toe_x_m - heel_x_m`` is the foot length, and they bound the CoP (dz_min, dz_max).
        heel_frame, toe_frame: existing model frames at heel and toe; None = added as OP_FRAMEs
            at ``(heel_x_m, 0, 0)`` / ``(toe_x_m, 0, 0)`` in the sole frame.
    """

    sole_frame: str
    heel_x_m: float
    toe_x_m: float
    heel_frame: str | None = None
    toe_frame: str | None = None

    def __post_init__(self) -> None:
        if not self.heel_x_m < 0.0 < self.toe_x_m:
            raise ParameterError(f"foot {self.sole_frame!r}: need heel_x_m < 0 < toe_x_m, got "
                                 f"{self.heel_x_m}, {self.toe_x_m}")

    @property
    def length_m(self) -> float:
        return self.toe_x_m - self.heel_x_m


@dataclass(frozen=True)
class RobotDescription:
    """How to build one planar robot (see the module docstring).

    Attributes:
        name: registry key.
        urdf: URDF path; relative to the repository (``source="repo"``) or to the
            example-robot-data share directory (``source="example-robot-data"``).
        source: "repo" or "example-robot-data".
        package_dirs: extra package directories for meshes (the share dir is always added for
            ``source="example-robot-data"``).
        joints: canonical joint name (``left_hip`` ...) -> model joint name; missing = same.
        locked_joints: model joint name -> locked position [rad] (removed by
            ``pin.buildReducedModel``).
        prune_below: joints whose whole subtree (the joint, its child link and everything
            below) is deleted from the URDF before parsing (mass and geometry included).
        feet: a :class:`FootSpec` per side.
        frame_aliases: canonical frame name -> (model frame, (x, y, z) offset in it); an
            OP_FRAME is added unless the model already has the canonical name. The canonical
            joint names get an alias at their joint automatically.
        strict_urdf: the URDF itself must contain every canonical joint and frame name (the
            seven-link contract, checked on the XML before parsing).
        tau_max_Nm, v_max_radps: override of the URDF effort / velocity limits, per canonical
            joint name (missing = keep the URDF's).
        com_height_m: nominal CoM height h [m]; None = the CoM height of ``reference_posture``
            (both soles flat on the ground, side by side).
        reference_posture: (SRDF path relative like ``urdf``, group_state name), whose values
            of the six pitch joints define h when ``com_height_m`` is None.
        standing_com_height_m: CoM height of the standing posture; None = h.
        walking_step_m: step length of the walking posture; None = the Froude-scaled L_c.
        ik_seed: posture-IK seed angles for hip, knee, ankle [rad].
        ik_seed_base_below_com_m: the IK seed puts the base this far below the CoM target;
            None = shift the base so that the seed's CoM is at the target height.
        gait_step_scale, gait_time_scale: a slower gait than the Froude-scaled thesis one,
            for a robot whose joint speed limits do not allow that (:func:`cycle_for`,
            :func:`limits_for`): step length L_c × ``gait_step_scale``, times T_c and T_0 ×
            ``gait_time_scale``, V_max × step / time scale (T_min(L_c) / T_c as the thesis's);
            1, 1 = dynamically similar to the thesis walker.
        wbc: whole-body QP parameters of this robot that differ from the
            :class:`~pinwalk.multibody.wbc.WbcParams` defaults (tuned on the seven-link robot),
            as ``{field: value}``; applied by :class:`~pinwalk.plants.robot.RobotPlant`.
        plant: gait-execution parameters that differ from the
            :class:`~pinwalk.plants.robot.RobotPlantParams` defaults, as ``{field: value}``.
        armature_kgm2: reflected rotor inertia ("armature") of each actuated joint, per
            canonical joint name [kg m²]: a geared motor's rotor of inertia I_r behind a
            reduction N adds I_r N² to the joint's diagonal of the joint-space inertia M
            (Featherstone, *Rigid Body Dynamics Algorithms*, 2008, §9.8; MuJoCo's joint
            ``armature``); missing = 0. Ignored when ``rotor_params`` is given.
        rotor_params: SRDF path (relative like ``urdf``) whose ``<rotor_params>`` give each
            joint's rotor inertia (the attribute ``mass``, as ``pin.loadRotorParameters`` reads
            it) [kg m²] and gear ratio; armature = inertia × ratio² (:meth:`armature`).
        notes: provenance of the numbers (foot size source, ...).
    """

    name: str
    urdf: str
    source: str = "repo"
    package_dirs: tuple[str, ...] = ()
    joints: Mapping[str, str] = field(default_factory=dict)
    locked_joints: Mapping[str, float] = field(default_factory=dict)
    prune_below: tuple[str, ...] = ()
    feet: Mapping[str, FootSpec] = field(default_factory=dict)
    frame_aliases: Mapping[str, tuple[str, tuple[float, float, float]]] = field(
        default_factory=dict)
    strict_urdf: bool = False
    tau_max_Nm: Mapping[str, float] = field(default_factory=dict)
    v_max_radps: Mapping[str, float] = field(default_factory=dict)
    com_height_m: float | None = None
    reference_posture: tuple[str, str] | None = None
    standing_com_height_m: float | None = None
    walking_step_m: float | None = None
    ik_seed: tuple[float, float, float] = (-0.3, 0.6, -0.3)
    ik_seed_base_below_com_m: float | None = None
    gait_step_scale: float = 1.0
    gait_time_scale: float = 1.0
    wbc: Mapping[str, float] = field(default_factory=dict)
    plant: Mapping[str, float] = field(default_factory=dict)
    armature_kgm2: Mapping[str, float] = field(default_factory=dict)
    rotor_params: str | None = None
    notes: str = ""

    def __post_init__(self) -> None:
        if self.source not in ("repo", "example-robot-data"):
            raise ParameterError(f"robot {self.name!r}: source = {self.source!r}; allowed: "
                                 "repo, example-robot-data")
        missing = [s for s in _SIDES if s not in self.feet]
        if missing:
            raise ModelError(f"robot description {self.name!r} lacks the foot of side(s) "
                             f"{missing} (feet = {{side: FootSpec}})")
        bad = sorted(set(self.joints) - set(_CANONICAL_JOINTS) - {"base_x", "base_z",
                                                                   "base_pitch"})
        if bad:
            raise ParameterError(f"robot {self.name!r}: joints maps unknown canonical names "
                                 f"{bad}; allowed: {', '.join(_CANONICAL_JOINTS)}")
        for n in ("gait_step_scale", "gait_time_scale"):
            if not 0.2 <= getattr(self, n) <= 5.0:
                raise ParameterError(f"robot {self.name!r}: {n} = {getattr(self, n)}; allowed: "
                                     "0.2..5")
        if self.reference_posture is None and self.com_height_m is None:
            raise ParameterError(f"robot {self.name!r}: give com_height_m or reference_posture")
        bad = sorted(set(self.armature_kgm2) - set(_CANONICAL_JOINTS))
        if bad:
            raise ParameterError(f"robot {self.name!r}: armature_kgm2 names unknown joints "
                                 f"{bad}; allowed: {', '.join(_CANONICAL_JOINTS)}")
        for n, a in self.armature_kgm2.items():
            if not 0.0 <= a <= 100.0:
                raise ParameterError(f"robot {self.name!r}: armature_kgm2[{n!r}] = {a}; "
                                     "allowed: 0..100 kg m^2")

    def armature(self) -> dict[str, float]:
        """Canonical actuated joint -> armature [kg m²]: from the SRDF ``<rotor_params>`` if
        ``rotor_params`` is set (inertia × gear ratio², :class:`ModelError` if a joint is not
        listed there), else ``armature_kgm2`` (missing joints 0)."""
        if self.rotor_params is None:
            return {c: float(self.armature_kgm2.get(c, 0.0)) for c in _CANONICAL_JOINTS}
        p = pathlib.Path(self.rotor_params)
        path = p if p.is_absolute() else self._root() / p
        if not path.is_file():
            raise ModelError(f"robot {self.name!r}: SRDF not found: {path}")
        rows = {j.get("name"): j for rp in ET.parse(path).getroot().iter("rotor_params")
                for j in rp.iter("joint")}
        out = {}
        for c in _CANONICAL_JOINTS:
            j = rows.get(self.model_joint(c))
            if j is None:
                raise ModelError(f"{path}: <rotor_params> has no joint "
                                 f"{self.model_joint(c)!r}")
            out[c] = float(j.get("mass")) * float(j.get("gear_ratio")) ** 2
        return out

    # ------------------------------------------------------------------ files
    def _root(self) -> pathlib.Path:
        return _REPO if self.source == "repo" else erd_share_dir()

    def urdf_path(self) -> pathlib.Path:
        """Absolute URDF path (:class:`ModelError` if the package or the file is missing)."""
        p = pathlib.Path(self.urdf)
        return p if p.is_absolute() else self._root() / p

    def resolved_package_dirs(self) -> list[str]:
        dirs = [str(self._root() / d) for d in self.package_dirs]
        if self.source == "example-robot-data":
            dirs.append(str(erd_share_dir()))
        return dirs

    def model_joint(self, canonical: str) -> str:
        return self.joints.get(canonical, canonical)

    def reference_angles(self) -> dict[str, float]:
        """Canonical joint -> angle of ``reference_posture`` (read from the SRDF)."""
        if self.reference_posture is None:
            return {}
        rel, state = self.reference_posture
        path = pathlib.Path(rel) if pathlib.Path(rel).is_absolute() else self._root() / rel
        if not path.is_file():
            raise ModelError(f"robot {self.name!r}: SRDF not found: {path}")
        root = ET.parse(path).getroot()
        for gs in root.iter("group_state"):
            if gs.get("name") == state:
                vals = {j.get("name"): j.get("value") for j in gs.iter("joint")}
                break
        else:
            raise ModelError(f"{path}: no group_state {state!r}")
        out = {}
        for c in _CANONICAL_JOINTS:
            n = self.model_joint(c)
            if n not in vals:
                raise ModelError(f"{path}: group_state {state!r} has no joint {n!r}")
            out[c] = float(vals[n])
        return out


# ---------------------------------------------------------------------------------- files
def erd_share_dir() -> pathlib.Path:
    """The ``share`` directory holding ``example-robot-data/robots`` (installed package, offline).

    example-robot-data 6 ships data only (no Python module) under
    ``<site-packages>/cmeel.prefix/share`` (shared notes §4); it is looked for next to the
    installed ``pinocchio`` package, then under ``sys.prefix``.
    """
    import pinocchio as pin  # lazy: the catalogue's names and cycles need no Pinocchio

    cands = [pathlib.Path(os.path.normpath(os.path.join(os.path.dirname(pin.__file__),
                                                        "../../../../share"))),
             pathlib.Path(sys.prefix) / "share"]
    cands += [pathlib.Path(p) / "cmeel.prefix" / "share" for p in sys.path if p]
    for c in cands:
        if (c / "example-robot-data" / "robots").is_dir():
            return c
    raise ModelError("example-robot-data is not installed (pip install \"pinwalk[talos]\"; looked "
                     "for share/example-robot-data/robots in: "
                     + ", ".join(str(c) for c in cands[:2]) + ", <sys.path>/cmeel.prefix/share)")


# ---------------------------------------------------------------------------------- registry
#: Rotor inertia [kg m²] and gear ratio of every Talos leg actuator: example-robot-data's
#: ``talos_data/srdf/talos.srdf`` ``<rotor_params>`` (``mass="1e-5" gear_ratio="100."`` for
#: leg_{left,right}_{1..6}_joint; tests/test_armature.py re-reads them from the file).
TALOS_LEG_ROTOR_INERTIA_KGM2 = 1e-5
TALOS_LEG_GEAR_RATIO = 100.0
#: Their reflected inertia I_r N² = 0.1 kg m² per joint.
TALOS_LEG_ARMATURE_KGM2 = TALOS_LEG_ROTOR_INERTIA_KGM2 * TALOS_LEG_GEAR_RATIO ** 2


def _seven_link() -> RobotDescription:
    ident = ("torso", "pelvis", "shoulder", "head_top") + tuple(
        f"{s}_{k}" for s in _SIDES for k in ("thigh", "shank", "foot"))
    return RobotDescription(
        name="seven_link",
        urdf="robots/seven_link.urdf",
        source="repo",
        feet={s: FootSpec(f"{s}_sole", -0.11, 0.11, f"{s}_heel", f"{s}_toe") for s in _SIDES},
        frame_aliases={n: (n, (0.0, 0.0, 0.0)) for n in ident},
        strict_urdf=True,
        com_height_m=1.0,
        standing_com_height_m=1.03,
        walking_step_m=0.5,
        ik_seed_base_below_com_m=0.1,
        # the URDF has no actuator data: its six joints are taken to be driven by Talos's leg
        # actuators (rotor 1e-5 kg m² behind a 100:1 reduction, talos.srdf), 0.1 kg m² each —
        # 21x the foot's own 4.9e-3 kg m² about the ankle
        armature_kgm2=MappingProxyType({c: TALOS_LEG_ARMATURE_KGM2 for c in _CANONICAL_JOINTS}),
        notes=("Winter (2009) anthropometry, robots/README.md; thesis h = 1 m; actuators "
               "(armature) Talos's leg actuators (example-robot-data talos.srdf)."),
    )


def _talos_legs() -> RobotDescription:
    side_j = {}
    for s in _SIDES:
        side_j.update({f"{s}_hip": f"leg_{s}_3_joint", f"{s}_knee": f"leg_{s}_4_joint",
                       f"{s}_ankle": f"leg_{s}_5_joint"})
    locked = {f"leg_{s}_{k}_joint": 0.0 for s in _SIDES for k in (1, 2, 6)}
    # Foot: the collision box of leg_*_6_link in talos_reduced_box.urdf, 0.21 x 0.13 x 0.02 m
    # centred under the ankle (origin (0, 0, -0.1)), i.e. heel/toe at -/+0.105 m along the sole
    # (tests/test_talos.py re-reads it from the file).
    feet = {s: FootSpec(f"{s}_sole_link", -0.105, 0.105) for s in _SIDES}
    aliases = {
        "torso": ("base_link", (0.0, 0.0, 0.0)),
        # hip-joint centre in the sagittal plane (y = 0): the left hip pitch joint, shifted
        # by its lateral offset (0.085 m)
        "pelvis": ("leg_left_3_joint", (0.0, -0.085, 0.0)),
        # talos_legs has no upper body: the fall detector's shoulder / head points are the top
        # of the pelvis body (where torso_1_joint was, 0.0722 m above base_link)
        "shoulder": ("base_link", (0.0, 0.0, 0.0722)),
        "head_top": ("base_link", (0.0, 0.0, 0.0722)),
    }
    for s in _SIDES:
        aliases[f"{s}_thigh"] = (f"leg_{s}_3_link", (0.0, 0.0, 0.0))
        aliases[f"{s}_shank"] = (f"leg_{s}_4_link", (0.0, 0.0, 0.0))
        aliases[f"{s}_foot"] = (f"leg_{s}_6_link", (0.0, 0.0, 0.0))
    return RobotDescription(
        name="talos_legs",
        urdf="example-robot-data/robots/talos_data/robots/talos_reduced.urdf",
        source="example-robot-data",
        joints=side_j,
        locked_joints=locked,
        prune_below=("torso_1_joint",),
        feet=feet,
        frame_aliases=aliases,
        reference_posture=("example-robot-data/robots/talos_data/srdf/talos.srdf",
                           "half_sitting"),
        ik_seed=(-0.4, 0.85, -0.45),
        rotor_params="example-robot-data/robots/talos_data/srdf/talos.srdf",
        # tuned here (tests/test_talos.py, robots/README.md): the legs are 72 % of the mass, so
        # the swing leg's angular momentum is large; a strong angular-momentum task (the
        # seven-link's w_ang = 600) tilts the light pelvis, none lets the CoP saturate at the heel
        wbc=MappingProxyType({"w_ang": 60.0, "w_torso": 1.0}),
        plant=MappingProxyType({"kd_angular": 5.0}),
        notes=("PAL Talos legs + pelvis (example-robot-data talos_reduced.urdf pruned below "
               "torso_1_joint, like example-robot-data's talos_legs); lateral joints locked at "
               "0; foot 0.21 m from the collision box of leg_*_6_link in "
               "talos_reduced_box.urdf; h = CoM height of the SRDF half_sitting."),
    )


#: SRDF ``half_sitting`` of example-robot-data's talos.srdf: the upper-body joints of the full
#: Talos (``talos``) are locked at these values (tests/test_talos.py re-reads them from the file);
#: the grippers, absent from the SRDF, at 0.
TALOS_HALF_SITTING_UPPER = {
    "torso_1_joint": 0.0, "torso_2_joint": 0.006761,
    "head_1_joint": 0.0, "head_2_joint": 0.0,
    "arm_left_1_joint": 0.25847, "arm_left_2_joint": 0.173046, "arm_left_3_joint": -0.0002,
    "arm_left_4_joint": -0.525366, "arm_left_5_joint": 0.0, "arm_left_6_joint": 0.0,
    "arm_left_7_joint": 0.1,
    "arm_right_1_joint": -0.25847, "arm_right_2_joint": -0.173046, "arm_right_3_joint": 0.0002,
    "arm_right_4_joint": -0.525366, "arm_right_5_joint": 0.0, "arm_right_6_joint": 0.0,
    "arm_right_7_joint": 0.1,
}
TALOS_GRIPPERS = ("gripper_left_joint", "gripper_right_joint")


def _talos() -> RobotDescription:
    """Full Talos (example-robot-data's ``talos``: talos_reduced.urdf, 90.3 kg) with the upper
    body kept as one rigid body with the pelvis: torso, head and arm joints locked at the SRDF
    half_sitting, grippers at 0, the lateral leg joints at 0 as for ``talos_legs``."""
    legs = _talos_legs()
    locked = {**legs.locked_joints, **TALOS_HALF_SITTING_UPPER,
              **{n: 0.0 for n in TALOS_GRIPPERS}}
    aliases = dict(legs.frame_aliases)
    # the upper body exists here: the shoulder point is the arm_*_1 joint height on the
    # sagittal plane (0.232 m above torso_2_link), the head point the head's RGB-D camera
    aliases["shoulder"] = ("torso_2_link", (0.0, 0.0, 0.232))
    aliases["head_top"] = ("rgbd_link", (0.0, 0.0, 0.0))
    return replace(
        legs,
        name="talos",
        locked_joints=locked,
        prune_below=(),
        frame_aliases=aliases,
        # tuned here (robots/README.md, issue 9): with the upper body in the model, 61 % of the
        # mass is above the hips, as on the seven-link robot, so its QP weights carry over
        # (w_ang 600, torso 0.3/100/20); the plant adds angular-momentum damping kd_angular = 5
        # (the first steps from standing and the push are pitch-limited without it) and the
        # swing apex and landing speed Froude-scaled from the seven-link's 0.06 m / -0.25 m/s
        # (x h, x sqrt(h), h = 0.877 m)
        wbc=MappingProxyType({}),
        plant=MappingProxyType({"kd_angular": 5.0, "clearance_m": 0.053,
                                "v_touchdown": -0.234}),
        # a slower gait than the Froude-scaled one (L_c 0.44 m in T_c 0.375 s needs the hips
        # at up to 2.3 x their 5.8 rad/s): 0.7 x the step in 1.3 x the time, L_c 0.307 m,
        # T_c 0.487 s — S1–S4 and the optimal controller walk 20 steps from standing with
        # no tick beyond a position or velocity limit; of the two tried, 0.6 / 1.5 made S2
        # and S4 fall and left the optimal controller without an executable step
        gait_step_scale=0.7,
        gait_time_scale=1.3,
        notes=("PAL Talos, whole model (example-robot-data talos_reduced.urdf, the file of its "
               "talos loader): torso, head and arms locked at the SRDF half_sitting (grippers "
               "0), lateral leg joints locked at 0; the upper-body mass stays in the "
               "dynamics. Foot and h as talos_legs (h from the whole-body half_sitting)."),
    )


#: name -> factory of its description
ROBOTS = {"seven_link": _seven_link, "talos_legs": _talos_legs, "talos": _talos}


def robot_names() -> tuple[str, ...]:
    return tuple(ROBOTS)


def describe(name: str) -> RobotDescription:
    """The registered description ``name``; :class:`ModelError` listing the available ones."""
    try:
        return ROBOTS[name]()
    except (KeyError, TypeError):
        raise ModelError(f"robot = {name!r} is not a known robot; available: "
                         f"{', '.join(ROBOTS)}") from None


# ---------------------------------------------------------------------------------- gait
def froude_scale(h_m: float) -> float:
    """√(h / 1 m): the time and speed factor from the thesis walker to CoM height ``h_m``."""
    return math.sqrt(h_m / THESIS_H_M)


def walker_for(robot: GaitScale) -> WalkerParams:
    """:class:`WalkerParams` of a robot: its gravity and nominal CoM height h."""
    return WalkerParams(g=robot.gravity, h=robot.com_height)


def _gait_scales(robot: GaitScale) -> tuple[float, float]:
    """(step, time) factors of the robot's description on top of the Froude scaling."""
    d = getattr(robot, "description", None)
    return (getattr(d, "gait_step_scale", 1.0), getattr(d, "gait_time_scale", 1.0))


def cycle_for(robot: GaitScale) -> Cycle:
    """Thesis cycle (0.5 m, 0.4 s) Froude-scaled to the robot's h: (0.5 h, 0.4 √h), times the
    description's ``gait_step_scale`` / ``gait_time_scale`` (1 unless its joints need a
    slower gait)."""
    h = robot.com_height
    a, b = _gait_scales(robot)
    return Cycle(L_c=THESIS_CYCLE.L_c * h / THESIS_H_M * a,
                 T_c=THESIS_CYCLE.T_c * froude_scale(h) * b)


def limits_for(robot: GaitScale) -> Limits:
    """Step limits of a robot: Froude-scaled thesis limits, the CoP range from its foot.

    ``L_max = min(0.75 m · h, straight-leg reach)`` (reach: :attr:`Robot.step_reach_m`),
    ``V_max = 3 m/s · √h · a / b``, ``T_0 = 0.05 s · √h · b`` (a, b: the description's
    ``gait_step_scale``, ``gait_time_scale``), ``(dz_min, dz_max)`` = the heel/toe offsets of
    the sole (the same for both feet).
    """
    h = robot.com_height
    a, b = _gait_scales(robot)
    s = froude_scale(h)
    lim = THESIS_LIMITS
    heel = max(robot.foot_offsets[side][0] for side in _SIDES)
    toe = min(robot.foot_offsets[side][1] for side in _SIDES)
    L_max = min(lim.L_max * h / THESIS_H_M, robot.step_reach_m)
    return replace(lim, L_max=L_max, V_max=lim.V_max * s * a / b, T_0=lim.T_0 * s * b,
                   dz_min=heel, dz_max=toe)
