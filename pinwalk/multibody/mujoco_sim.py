"""The robot in MuJoCo: the project's simulator interface on an established engine (sim-to-sim).

:class:`MujocoSimulator` is a :class:`~pinwalk.multibody.simulator.Simulator` (same ``reset``,
``step(tau, f_ext) -> StepResult``, ``q``/``v``/``t``/``fallen``/``fall_reason``, pushes, fall
checks, ``run``) whose step is integrated by MuJoCo instead of the project's exact planar NCP,
so the plant, the stabilizers and the whole-body controller run unchanged on either.

The MuJoCo model (:func:`build_mujoco_model`) is compiled by MuJoCo's own URDF parser from the
robot's URDF file (not from the Pinocchio model, so the two engines read the description
independently), then, through ``MjSpec``:

* the same planar base as :func:`pinwalk.multibody.model.load_robot`: on the root link a slide
  joint along x, one along z, then a hinge about +y (``base_x``, ``base_z``, ``base_pitch``;
  MuJoCo applies several joints of one body in order, like Pinocchio's PX -> PZ -> RY chain of
  massless links);
* the URDF joint position limits (``Robot.q_min``, ``q_max``) as MuJoCo joint limits, on when
  the shared ``SimParams.position_limits`` is (the project simulator's switch of its stops).
  Angles are radians: ``compiler.degree = False`` is set explicitly, since MjSpec's compiler
  otherwise reads ranges in degrees (a knee of [0, 2.4] rad would compile to [0, 0.042] rad).
  A MuJoCo limit is soft like its contact (``solref``, ``solimp``): a joint driven into it may
  pass it by about its speed x the time constant before it stops;
* the URDF efforts (``Robot.tau_max``) as the ``ctrlrange`` of one direct torque motor per
  actuated joint (gear 1): the torque limits are MuJoCo's clamping of the controls;
* the velocity limits as the project's actuator speed model
  (``SimParams.actuator_speed_limit``): the torque command is passed through the same
  :meth:`Simulator._applied_torque` as the project simulator's (effort clipping, then no drive
  torque along the motion of a joint at or above its rated speed ``Robot.v_max``). The hard
  speed rows of the project simulator (``SimParams.velocity_limits``, on by default there) have
  no MuJoCo counterpart (MuJoCo has no velocity constraint): a MuJoCo simulator runs with
  ``velocity_limits = False`` (its ``params`` and the run summary say so), so a joint that
  gravity, the other links or an impact drive past its rated speed gets no braking beyond the
  actuator model's; asking for the rows on the command line with ``--sim mujoco`` or ``both``
  (``--sim-param velocity_limits=true``) is a ParameterError, and so is
  ``governor_effort_cap = True`` (it caps those rows);
* contact only at the four points of :data:`~pinwalk.multibody.model.CONTACT_POINTS`: a sphere
  of radius ``point_radius_m`` whose lowest point is the heel/toe point (the sole flat), against
  a ground plane z = 0; every URDF collision geometry is excluded from collisions
  (``contype = conaffinity = 0``), as in the project's simulator, where only these points touch.
  The actuated joints' ``armature`` = ``Robot.armature`` (the reflected rotor inertia that
  Pinocchio's ``model.armature`` adds to M, so both simulators integrate the same M); no damping
  or friction loss: the URDF has none, and Pinocchio's model has none.
  Sites at the contact points and at the fall-check body points (pelvis, knees, shoulder, head
  top) give their positions.

What differs from the project's simulator, by construction: MuJoCo's contact is *soft* — a
constraint force with impedance ``solimp`` and reference dynamics ``solref`` = (time constant
tau [s], damping ratio), so a loaded point sinks a little and an impact is spread over about
tau instead of being one inelastic impulse — and its friction cone is ``cone`` (elliptic: in the
plane exactly ``|f_x| <= mu f_z``, as the project's; pyramidal: MuJoCo's default linearisation).
MuJoCo steps ``substeps`` times per project step of ``dt_s`` (timestep ``dt_s / substeps``);
the reported impulses are the sums over the substeps of each point's contact force x timestep,
so :attr:`StepResult.forces` is the mean force over the project step, as in the project's
simulator. Positions and the fall checks use the kinematics MuJoCo computed at the start of
the last substep (the start of the step when ``substeps = 1``).

Falls and numerical failures: the project's checks (:meth:`Simulator._check_fall`: a named body
point on the ground, pelvis height; blow-up, non-finite state and penetration as numerical
failures), with the penetration bound scaled to the contact model: a soft
contact of time constant tau hit at speed v sinks about ``v tau d_max / e`` (critically
damped, ``d_max`` = solimp[1]) before it stops, so the bound is ``SimParams.fall_penetration_m +
impact_speed_mps * tau`` — the rigid simulator's bound plus what a ``impact_speed_mps`` (1 m/s,
four times the aimed landing speed) impact may legitimately sink (:attr:`penetration_bound_m`).

Pushes and ``f_ext`` are mapped to the same generalized force as in the project's simulator
(``Simulator._generalized_wrench``: Pinocchio frame Jacobians at the step-start state, only on
ticks with a wrench) and passed to MuJoCo as ``qfrc_applied``.

Only robots built from a whole URDF (the seven-link robot, or a URDF file with its naming
contract) can be built: a catalogue robot whose Pinocchio model is reduced (locked joints,
pruned subtrees, frame aliases: Talos) has no MuJoCo twin here (ParameterError).

MuJoCo is an optional dependency (``pip install -e ".[mujoco]"``): this module imports without
it, and :class:`MujocoSimulator` then raises a :class:`ParameterError` naming the extra.
"""

from __future__ import annotations

import importlib.util
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace

import numpy as np
import pinocchio as pin

from pinwalk.errors import ParameterError, check_choice, check_range
from pinwalk.multibody.model import ACTUATED_JOINTS, BASE_JOINTS, CONTACT_POINTS, Robot
from pinwalk.multibody.simulator import BODY_CHECK_FRAMES, Push, SimParams, Simulator, StepResult
from pinwalk.params import SIMULATORS

__all__ = ["CONES", "INTEGRATORS", "PROJECT_ONLY", "MujocoParams", "MujocoSimulator",
           "build_mujoco_model", "check_mujoco_sim_params", "check_plant_tick",
           "check_sim_param_items", "check_sim_options",
           "mujoco_available",
           "params_from_options", "overrides_from_options", "simulator_name",
           "simulator_summary", "make_simulator",
           "SIMULATORS"]

CONES = ("elliptic", "pyramidal")
INTEGRATORS = ("euler", "implicitfast", "implicit", "rk4")
_SITES = CONTACT_POINTS + BODY_CHECK_FRAMES  # (BODY_CHECK_FRAMES holds the pelvis)
#: contact sensor settings (MJCF ``data="found force" reduce="netforce" num="1"``)
_CONTACT_FOUND_FORCE, _REDUCE_NETFORCE = 0b11, 3
_NF = 4 * len(CONTACT_POINTS)  # sensordata: (found, f_x, f_y, f_z) per point, then positions


def mujoco_available() -> bool:
    """True if the optional ``mujoco`` package is installed."""
    return importlib.util.find_spec("mujoco") is not None


def _mujoco():
    """The ``mujoco`` module, or a ParameterError naming the extra.

    MuJoCo's default warning handler appends to ``MUJOCO_LOG.TXT`` in the working directory;
    unless the caller installed a handler of their own, MuJoCo's warnings become Python
    ``RuntimeWarning`` s instead (a step that raises one is a fall, see
    :meth:`MujocoSimulator.step`), so a run never writes outside its output directory.
    """
    try:
        import mujoco  # lazy: the optional extra (~0.6 s to import) only for sim = "mujoco"
    except ImportError:  # pragma: no cover - depends on the install
        raise ParameterError("sim = 'mujoco' needs the optional package mujoco: "
                             "pip install -e \".[mujoco]\"") from None
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_warn_from_mujoco)
    return mujoco


def _warn_from_mujoco(msg: str) -> None:
    warnings.warn(f"MuJoCo: {msg}", RuntimeWarning, stacklevel=2)


@dataclass(frozen=True)
class MujocoParams:
    """MuJoCo's own parameters of the robot's simulation (SI units). The time step, gravity,
    torque clipping, friction coefficient and fall bounds are the project simulator's
    :class:`~pinwalk.multibody.simulator.SimParams`, shared by both engines.

    Attributes:
        substeps: MuJoCo steps per project step; MuJoCo's timestep is ``dt_s / substeps`` [-]
            (default 1: MuJoCo steps at the project's tick; each substep costs one more
            ``mj_step``).
        solref: contact (and joint-limit) reference dynamics (time constant [s], damping
            ratio [-]) (MuJoCo's default (0.02, 1)). The default here is a stiff (3 ms),
            overdamped (3: no bounce, as the project's inelastic contact) one: among those
            measured (time constants 2-20 ms, ratios 1-4, 1-4 substeps) a balanced agreement
            with the project's walks at one substep; MuJoCo keeps the time constant >= 2
            timesteps.
        solimp: contact impedance (d_0, d_width, width [m], midpoint, power) (MuJoCo default
            (0.9, 0.95, 0.001, 0.5, 2)); d near 1 = hard.
        impratio: frictional-to-normal impedance ratio [-] (elliptic cones; > 1 reduces slip).
        cone: friction cone, "elliptic" (exact in the plane) or "pyramidal".
        mu: sliding friction coefficient [-]; None = ``SimParams.mu`` (the project's 0.8).
        integrator: MuJoCo integrator ("euler" = semi-implicit Euler, as the project's).
        point_radius_m: radius of the contact spheres at heel and toe [m].
        impact_speed_mps: impact speed the penetration bound allows for (see the module
            docstring) [m/s].
    """

    substeps: int = 1
    solref: tuple[float, float] = (0.003, 3.0)
    solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.001, 0.5, 2.0)
    impratio: float = 10.0
    cone: str = "elliptic"
    mu: float | None = None
    integrator: str = "euler"
    point_radius_m: float = 1e-3
    impact_speed_mps: float = 1.0

    def __post_init__(self) -> None:
        check_range("MujocoParams.substeps", self.substeps, 1, 100)
        if int(self.substeps) != self.substeps:
            raise ParameterError(f"MujocoParams.substeps = {self.substeps!r} must be an integer "
                                 "in [1, 100]")
        if len(self.solref) != 2:
            raise ParameterError(f"MujocoParams.solref = {self.solref!r} must be (time constant "
                                 "[s], damping ratio)")
        check_range("MujocoParams.solref[0] (time constant)", self.solref[0], 0.0, 1.0,
                    lo_open=True, unit="s")
        check_range("MujocoParams.solref[1] (damping ratio)", self.solref[1], 0.0, 100.0,
                    lo_open=True)
        if len(self.solimp) != 5:
            raise ParameterError(f"MujocoParams.solimp = {self.solimp!r} must be (d_0, d_width, "
                                 "width, midpoint, power)")
        check_range("MujocoParams.solimp[0] (d_0)", self.solimp[0], 0.0, 1.0, lo_open=True,
                    hi_open=True)
        check_range("MujocoParams.solimp[1] (d_width)", self.solimp[1], 0.0, 1.0, lo_open=True,
                    hi_open=True)
        check_range("MujocoParams.solimp[2] (width)", self.solimp[2], 0.0, 1.0, unit="m")
        check_range("MujocoParams.solimp[3] (midpoint)", self.solimp[3], 0.0, 1.0)
        check_range("MujocoParams.solimp[4] (power)", self.solimp[4], 1.0, 100.0)
        check_range("MujocoParams.impratio", self.impratio, 1.0, 1e6)
        check_choice("MujocoParams.cone", self.cone, CONES)
        check_choice("MujocoParams.integrator", self.integrator, INTEGRATORS)
        if self.mu is not None:
            check_range("MujocoParams.mu", self.mu, 0.0, 10.0, lo_open=True)
        check_range("MujocoParams.point_radius_m", self.point_radius_m, 0.0, 0.05, lo_open=True,
                    unit="m")
        check_range("MujocoParams.impact_speed_mps", self.impact_speed_mps, 0.0, 100.0,
                    unit="m/s")

    @classmethod
    def engine_defaults(cls, **kw) -> MujocoParams:
        """MuJoCo's own default contact (solref (0.02, 1), solimp (0.9, 0.95, 0.001, 0.5, 2),
        impratio 1, pyramidal cone) at the project's step (one substep): the soft contact of
        an out-of-the-box MuJoCo model, for comparison."""
        return cls(**{"substeps": 1, "solref": (0.02, 1.0),
                      "solimp": (0.9, 0.95, 0.001, 0.5, 2.0), "impratio": 1.0,
                      "cone": "pyramidal", **kw})

    def as_dict(self) -> dict:
        """JSON-ready parameters (for run summaries)."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in fields(self)}


#: the SimParams of the project simulator's contact solve and kernel, which MuJoCo does not
#: use (its contact is :class:`MujocoParams`); velocity_limits, the hard speed rows, has no
#: MuJoCo counterpart either (a MuJoCo simulator runs with it off, module docstring)
PROJECT_ONLY = ("contact_gap_m", "baumgarte", "regularization", "max_mode_solves",
                "max_iterations", "tolerance", "kernel")


def check_mujoco_sim_params(sim: SimParams, mj: MujocoParams) -> None:
    """Refuse a SimParams / MujocoParams pair MuJoCo cannot honour, with one line: a setting
    of the project's contact solver (:data:`PROJECT_ONLY`) away from its default,
    ``governor_effort_cap = True``, or a friction coefficient given differently in both
    (``velocity_limits``, on by default, is dropped by the MuJoCo simulator: module
    docstring; :func:`check_sim_param_items` refuses it asked for on the command line)."""
    if sim.governor_effort_cap:
        raise ParameterError("SimParams.governor_effort_cap = True caps the project "
                             "simulator's speed rows, which MuJoCo has not; allowed with sim = "
                             "'mujoco': False")
    for name in PROJECT_ONLY:
        v, d = getattr(sim, name), getattr(_SIM_DEFAULTS, name)
        if v != d:
            raise ParameterError(f"SimParams.{name} = {v!r} is a setting of the project "
                                 f"simulator's contact solver, unused by MuJoCo; allowed with "
                                 f"sim = 'mujoco': its default {d!r} (MuJoCo's contact is set "
                                 "by MujocoParams)")
    if mj.mu is not None and sim.mu != _SIM_DEFAULTS.mu and sim.mu != mj.mu:
        raise ParameterError(f"friction given twice: SimParams.mu = {sim.mu:g} and "
                             f"MujocoParams.mu = {mj.mu:g}; allowed: one of them (or equal)")


_SIM_DEFAULTS = SimParams()


def check_plant_tick(sim: SimParams, dt_s: float, gravity_mps2: float | None = None) -> None:
    """A SimParams' ``dt_s`` and ``gravity_mps2`` at their defaults follow the plant's tick and
    gravity; set to another value they must equal them (one-line ParameterError)."""
    for name, plant, unit in (("dt_s", dt_s, "s"), ("gravity_mps2", gravity_mps2, "m/s^2")):
        v = getattr(sim, name)
        if plant is not None and v != getattr(_SIM_DEFAULTS, name) and v != plant:
            raise ParameterError(f"SimParams.{name} = {v:g} {unit} differs from the plant's "
                                 f"{plant:g} {unit}; allowed: the plant's (or the default, "
                                 "which follows it)")


def check_sim_param_items(sim: str, items: Sequence[str] | None) -> None:
    """``--sim-param velocity_limits=true`` asked for with ``--sim mujoco`` or ``both``: one
    ParameterError line (MuJoCo has no speed rows; the default, which MuJoCo drops, is not
    refused)."""
    if sim not in ("mujoco", "both"):
        return
    for item in items or ():
        name, _, text = item.partition("=")
        if (name.strip() == "velocity_limits"
                and _option_value("--sim-param", SimParams, "velocity_limits", text)):
            raise ParameterError(f"--sim-param {item}: the hard speed rows have no MuJoCo "
                                 f"counterpart (--sim {sim}); allowed: velocity_limits=false, "
                                 "or --sim project")


def check_sim_options(plant: str, sim: str, sim_params: SimParams | None,
                      mujoco_params: MujocoParams | None) -> None:
    """The simulator options of a walk or comparison (``--sim``, ``--sim-param``,
    ``--mujoco-param``) that do not go together, as one-line ParameterErrors, before anything
    is built: parameters of a simulator for a plant without one, MuJoCo's parameters for the
    project's simulator alone, and :func:`check_mujoco_sim_params` for MuJoCo."""
    if (sim_params is not None or mujoco_params is not None) and plant != "robot":
        raise ParameterError(f"--sim-param / --mujoco-param set the multibody robot's "
                             f"simulator: they need --plant robot, got --plant {plant}")
    if mujoco_params is not None and sim not in ("mujoco", "both"):
        raise ParameterError(f"--mujoco-param sets MuJoCo's parameters: it needs --sim mujoco "
                             f"(or both), got --sim {sim}")
    if sim in ("mujoco", "both") and sim_params is not None:
        check_mujoco_sim_params(sim_params, mujoco_params or MujocoParams())


def _urdf_source(robot: Robot) -> tuple[str, str]:
    """``(kind, text or path)`` of the robot's URDF for MuJoCo; ParameterError for a robot
    whose Pinocchio model is a reduction of its URDF."""
    desc = robot.description
    reduced = (getattr(desc, "locked_joints", None) or getattr(desc, "prune_below", None)
               or not getattr(desc, "strict_urdf", True))
    if reduced:
        raise ParameterError(f"sim = 'mujoco' builds robots from a whole URDF (seven_link or "
                             f"a URDF file with its names); robot {robot.name!r} is a "
                             f"reduced model of its URDF")
    return ("file", str(robot.urdf)) if robot.urdf != "<string>" else ("string", "")


def build_mujoco_model(robot: Robot, sim: SimParams, params: MujocoParams,
                       urdf_xml: str | None = None):
    """Compile the robot's MuJoCo model (see the module docstring).

    Args:
        robot: the robot (its URDF file is read by MuJoCo; its ``tau_max`` gives the motors'
            control ranges). sim: time step, gravity, friction (``mu``), joint limits on or off
            (``position_limits``). params: MuJoCo's parameters. urdf_xml: the URDF text when
            the robot was loaded from a string.

    Returns:
        ``mujoco.MjModel``.
    """
    mujoco = _mujoco()
    kind, src = _urdf_source(robot)
    if kind == "file":
        spec = mujoco.MjSpec.from_file(src)
    elif urdf_xml is not None:
        spec = mujoco.MjSpec.from_string(urdf_xml)
    else:
        raise ParameterError("sim = 'mujoco' needs the robot's URDF: it was loaded from a "
                             "string; pass urdf_xml")
    c = spec.compiler
    c.degree = False  # URDF angles are radians (MjSpec defaults to degrees)
    c.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE  # URDF inertials only
    c.autolimits = False  # limits exactly as set below
    o = spec.option
    o.timestep = sim.dt_s / params.substeps
    o.gravity = [0.0, 0.0, -sim.gravity_mps2]
    o.impratio = params.impratio
    o.cone = (mujoco.mjtCone.mjCONE_ELLIPTIC if params.cone == "elliptic"
              else mujoco.mjtCone.mjCONE_PYRAMIDAL)
    # numerically the same as the defaults for this model, ~25 % cheaper: nv = 9 is small for
    # sparse Jacobians; the model has no joint damping (the implicit-damping pass), springs,
    # dampers, equality constraints, friction loss or meshes, and is one kinematic tree (one
    # island). No automatic reset on a non-finite state: it is reported as a fall instead.
    o.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    D = mujoco.mjtDisableBit
    for bit in (D.mjDSBL_EULERDAMP, D.mjDSBL_SPRING, D.mjDSBL_DAMPER, D.mjDSBL_EQUALITY,
                D.mjDSBL_FRICTIONLOSS, D.mjDSBL_ISLAND, D.mjDSBL_MIDPHASE, D.mjDSBL_AUTORESET):
        o.disableflags |= bit
    o.integrator = {"euler": mujoco.mjtIntegrator.mjINT_EULER,
                    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                    "rk4": mujoco.mjtIntegrator.mjINT_RK4}[params.integrator]
    root = robot.model.frames[robot.frame_id("torso")].name
    body = spec.body(root)
    if body is None:
        raise ParameterError(f"MuJoCo's model of {robot.urdf} has no body {root!r}")
    if body.parent.name != "world":
        raise ParameterError(f"{robot.urdf}: the torso {root!r} must be the URDF's root link "
                             "for the MuJoCo planar base")
    axes = ((mujoco.mjtJoint.mjJNT_SLIDE, [1.0, 0.0, 0.0]),
            (mujoco.mjtJoint.mjJNT_SLIDE, [0.0, 0.0, 1.0]),
            (mujoco.mjtJoint.mjJNT_HINGE, [0.0, 1.0, 0.0]))
    for name, (typ, axis) in zip(BASE_JOINTS, axes, strict=True):
        body.add_joint(name=robot.joint_names[name], type=typ, axis=axis, limited=False)
    for j in spec.joints:
        j.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
        j.armature, j.frictionloss = 0.0, 0.0
        j.damping, j.stiffness = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    for k, name in enumerate(ACTUATED_JOINTS):
        jn = robot.joint_names[name]
        j = spec.joint(jn)
        j.limited = (mujoco.mjtLimited.mjLIMITED_TRUE if sim.position_limits
                     else mujoco.mjtLimited.mjLIMITED_FALSE)
        j.range = [float(robot.q_min[k]), float(robot.q_max[k])]
        j.armature = float(robot.armature[k])
        j.solref_limit, j.solimp_limit = list(params.solref), list(params.solimp)
        t = float(robot.tau_max[k])
        j.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
        j.actfrcrange = [-t, t]
        spec.add_actuator(name=name, target=jn, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE, ctrlrange=[-t, t],
                          gear=[1, 0, 0, 0, 0, 0])
    for g in spec.geoms:
        g.contype, g.conaffinity = 0, 0
    mu = sim.mu if params.mu is None else params.mu
    contact = {"friction": [mu, 0.0, 0.0], "solref": list(params.solref),
               "solimp": list(params.solimp), "condim": 3, "margin": 0.0, "gap": 0.0}
    spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE,
                            size=[0.0, 0.0, 1.0], contype=0, conaffinity=1, **contact)
    r = params.point_radius_m
    pm = robot.model
    bodies = {j.name: b for b in spec.bodies for j in b.joints}
    for name in _SITES:
        f = pm.frames[robot.frame_id(name)]
        b = bodies.get(pm.names[f.parentJoint])  # the body moved by the frame's joint
        if b is None:
            raise ParameterError(f"MuJoCo's model of {robot.urdf} has no joint "
                                 f"{pm.names[f.parentJoint]!r}")
        # the frame's placement in its joint's frame = in that MuJoCo body's frame (a URDF
        # joint sits at its child link's origin)
        pos, rot = f.placement.translation, f.placement.rotation
        b.add_site(name=f"pw_{name}", pos=pos.tolist())
        if name in CONTACT_POINTS:
            b.add_geom(name=f"pw_{name}", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                       size=[r, 0.0, 0.0], pos=(pos + rot @ [0.0, 0.0, r]).tolist(),
                       contype=1, conaffinity=0, mass=0.0, **contact)
    # sensors, so a step reads one array: per contact point the net contact force of the
    # ground on it (found, f_x, f_y, f_z; world frame, computed after the constraint solve),
    # then the world position of every site (at the step's start state)
    for name in CONTACT_POINTS:
        spec.add_sensor(name=f"pw_force_{name}", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_GEOM, objname="ground",
                        reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=f"pw_{name}",
                        intprm=[_CONTACT_FOUND_FORCE, _REDUCE_NETFORCE, 1])
    for name in _SITES:
        spec.add_sensor(name=f"pw_pos_{name}", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"pw_{name}")
    return spec.compile()


class MujocoSimulator(Simulator):
    """The robot on flat ground in MuJoCo, behind :class:`Simulator`'s interface.

    Args:
        robot: the robot. params: the shared :class:`SimParams` (time step ``dt_s``, gravity,
            ``mu``, ``clip_torques``, ``position_limits``, ``actuator_speed_limit``, fall
            bounds; ``kernel`` and the NCP solver's settings are unused;
            ``velocity_limits = True`` is refused). mj_params: :class:`MujocoParams`. pushes,
            q0, v0: as :class:`Simulator`.
        urdf_xml: the URDF text of a robot loaded from a string.

    Attributes:
        mj_model, mj_data: MuJoCo's model and data (read them, do not step them).
        mj_params: the :class:`MujocoParams`. penetration_bound_m: the scaled fall bound [m].
        kernel: "mujoco".
    """

    def __init__(self, robot: Robot, params: SimParams | None = None,
                 mj_params: MujocoParams | None = None, *, pushes: Sequence[Push] = (),
                 q0: np.ndarray | None = None, v0: np.ndarray | None = None,
                 urdf_xml: str | None = None) -> None:
        self._mj = mujoco = _mujoco()
        sp = params if params is not None else SimParams()
        mp = mj_params if mj_params is not None else MujocoParams()
        check_mujoco_sim_params(sp, mp)
        sp = replace(sp, velocity_limits=False)  # no speed rows in MuJoCo (module docstring)
        self.mj_params = mp
        self.penetration_bound_m = sp.fall_penetration_m + mp.impact_speed_mps * mp.solref[0]
        self.mj_model = build_mujoco_model(robot, sp, mp, urdf_xml)
        self.mj_data = mujoco.MjData(self.mj_model)
        self._applied = False  # qfrc_applied holds a wrench of the last step
        self._mj_index(robot)
        super().__init__(robot, params=replace(sp, fall_penetration_m=self.penetration_bound_m),
                         pushes=pushes, q0=q0, v0=v0)
        self.kernel = "mujoco"
        p = self.params
        self._screen = (p.fall_max_speed, p.fall_penetration_m, p.fall_pelvis_height_m,
                        p.fall_body_clearance_m)
        if self.mj_data.sensordata.shape != (_NF + 3 * len(_SITES),):
            raise ParameterError(f"MuJoCo sensor layout {self.mj_data.sensordata.shape} is not "
                                 "the expected one")
        self._h = float(self.mj_model.opt.timestep)

    #: the views into MuJoCo's arrays and the module's handles, re-made by :meth:`_bind_views`
    _VIEWS = Simulator._VIEWS + ("_mj", "_mj_step", "_qpos", "_qvel", "_ctrl", "_niter",
                                 "_qfrc_applied", "_warn", "_sensed_f", "_sensed_found",
                                 "_sensed_pos", "_sensed_z", "mj_data")

    def _bind_views(self, source: Simulator | None = None) -> None:
        """The base's views, then views of MuJoCo's arrays (fixed size, fetched once); on a
        copy of ``source`` (:meth:`Simulator.__deepcopy__`) first a new MjData with the
        contents of the source's (``mj_copyData``: state, warm start, contacts, sensors), so
        the copy steps on bit for bit as the source."""
        if source is not None:
            self._mj = source._mj
            self.mj_data = self._mj.MjData(self.mj_model)
            self._mj.mj_copyData(self.mj_data, self.mj_model, source.mj_data)
        super()._bind_views(source)
        d = self.mj_data
        sd = d.sensordata
        self._qpos, self._qvel, self._ctrl, self._niter = d.qpos, d.qvel, d.ctrl, d.solver_niter
        self._qfrc_applied = d.qfrc_applied
        self._warn = d.warning.number  # per mjtWarning: how often it was raised
        sensed = sd[:_NF].reshape(len(CONTACT_POINTS), 4)  # (found, f_x, f_y, f_z) per point
        self._sensed_f, self._sensed_found = sensed[:, 1:4:2], sensed[:, 0]
        self._mj_step, self._n = self._mj.mj_step, self.mj_params.substeps
        self._sensed_pos = sd[_NF: _NF + 3 * len(CONTACT_POINTS)].reshape(-1, 3)
        # the fall check of Simulator reads these: live views of the sensed site positions
        self._body_pos = [sd[_NF + 3 * k: _NF + 3 * k + 3]
                          for k in range(len(CONTACT_POINTS), len(_SITES))]
        self._pelvis_pos = self._body_pos[BODY_CHECK_FRAMES.index("pelvis")]
        self._sensed_z = sd[_NF + 2::3]  # z of every site, contact points first
        self._pelvis_k = len(CONTACT_POINTS) + BODY_CHECK_FRAMES.index("pelvis")

    def _mj_index(self, robot: Robot) -> None:
        """Index maps between Pinocchio's (q, v) and MuJoCo's (qpos, qvel), the site, contact
        geom and actuator ids."""
        mujoco = self._mj
        m = self.mj_model
        pm = robot.model
        perm = np.empty(pm.nq, dtype=np.intp)
        for j in range(1, pm.njoints):
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, pm.names[j])
            if jid < 0:
                raise ParameterError(f"MuJoCo's model has no joint {pm.names[j]!r}")
            perm[pm.joints[j].idx_q] = m.jnt_qposadr[jid]
        if m.nq != pm.nq or m.nv != pm.nv or sorted(perm.tolist()) != list(range(pm.nq)):
            raise ParameterError(f"MuJoCo's model has nq = {m.nq}, nv = {m.nv}; Pinocchio's "
                                 f"{pm.nq}, {pm.nv}: the URDF has joints the robot does not use")
        self._perm = perm  # MuJoCo index of each Pinocchio coordinate (nq = nv, scalar joints)
        self._identity = bool(np.array_equal(perm, np.arange(pm.nq)))
        self._site_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"pw_{n}")
                          for n in _SITES]
        geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"pw_{n}")
                 for n in CONTACT_POINTS]
        if min(geoms) < 0:
            raise ParameterError("MuJoCo's model lacks a contact sphere")
        self._ctrl_order = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n)
                                     for n in ACTUATED_JOINTS])
        # per MuJoCo joint id: (its ACTUATED_JOINTS index, qpos address, range midpoint) of the
        # limited joints, to sort a limit row into its lower or upper side
        self._lim_joint = {}
        for k, name in enumerate(ACTUATED_JOINTS):
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, robot.joint_names[name])
            self._lim_joint[jid] = (k, int(m.jnt_qposadr[jid]), float(m.jnt_range[jid].mean()))
        self._cnstr_limit = int(mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT)
        self._ctrl_identity = bool(np.array_equal(self._ctrl_order, np.arange(m.nu)))

    # ------------------------------------------------------------------ state
    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None,
              t: float = 0.0) -> None:
        """Set the state (default ``robot.q_standing`` at rest) and clear the fall flag."""
        super().reset(q, v, t)
        m, d = self.mj_model, self.mj_data
        mujoco = self._mj
        mujoco.mj_resetData(m, d)
        self._applied = False
        d.qpos[self._perm] = self.q
        d.qvel[self._perm] = self.v
        d.time = self.t
        mujoco.mj_forward(m, d)

    def _read_state(self) -> None:
        if self._identity:
            self.q, self.v = self._qpos.copy(), self._qvel.copy()
        else:
            self.q, self.v = self._qpos[self._perm], self._qvel[self._perm]

    # ------------------------------------------------------------------ stepping
    def step(self, tau: np.ndarray, f_ext: Mapping[str, Sequence[float]] | None = None
             ) -> StepResult:
        """Advance one project step of ``dt_s`` (``substeps`` MuJoCo steps); see
        :meth:`Simulator.step` for the arguments and the result. ``solver`` is "mujoco",
        ``iterations`` MuJoCo's solver iterations summed over the substeps."""
        dt = self.params.dt_s
        tau = self._applied_torque(tau)  # effort clipping and the actuator speed model
        if self.fallen:
            return self._result_fallen(tau)
        m, d = self.mj_model, self.mj_data
        if self._ctrl_identity:
            self._ctrl[:] = tau
        else:
            self._ctrl[self._ctrl_order] = tau
        if self._pushes or f_ext:
            pm, pd = self.model, self.data
            pin.computeJointJacobians(pm, pd, self.q)
            pin.updateFramePlacements(pm, pd)
            gen = self._generalized_wrench(f_ext)
            self._qfrc_applied[:] = 0.0
            if gen is not None:
                self._qfrc_applied[self._perm] = gen
            self._applied = True
        elif self._applied:
            self._qfrc_applied[:] = 0.0
            self._applied = False
        mj_step, niter, h = self._mj_step, self._niter, self._h
        q_start = self.q
        lim = np.zeros((len(ACTUATED_JOINTS), 2))
        mj_step(m, d)
        iters = int(niter[0])
        if d.nl:
            self._add_limit_impulses(lim)
        if self._n == 1:
            lam = self._sensed_f * h  # (f_x, f_z) x timestep [N s]
            found = self._sensed_found.tolist()
        else:  # summed over the substeps
            f, found = self._sensed_f.copy(), self._sensed_found.copy()
            for _ in range(self._n - 1):
                mj_step(m, d)
                iters += int(niter[0])
                if d.nl:
                    self._add_limit_impulses(lim)
                f += self._sensed_f
                found += self._sensed_found
            lam = f * h
            found = found.tolist()
        act = (found[0] > 0.0, found[1] > 0.0, found[2] > 0.0, found[3] > 0.0)
        P = self._sensed_pos.copy()
        self._read_state()
        self.t += dt
        self.step_count += 1
        # a MuJoCo warning: it met a non-finite value and zeroed the controls or reset its data
        # (a silent "recovery" the project's simulator never does)
        if any(self._warn.tolist()):
            fall = ("numerical_failure", self._mujoco_warning())
        elif self._suspect():
            fall = self._check_fall(self.v, P[:, 2].tolist(), q_start, lim)
        else:
            fall = None
        if fall is not None:
            self.fallen = True
            self.fall_kind, self.fall_reason = fall
        return StepResult(self.t, dt, self.fallen, self.fall_reason, lam, P, act, tau,
                          "mujoco", iters, lim, self.fall_kind)

    def _add_limit_impulses(self, lim: np.ndarray) -> None:
        """Add the last MuJoCo step's joint-limit impulses [N m s] to ``lim`` (6, 2) (lower,
        upper side per :data:`ACTUATED_JOINTS` joint, each >= 0, as the project simulator's
        :attr:`StepResult.limit_impulses`); a row's side is the half of the range its joint
        is in."""
        d, h = self.mj_data, self._h
        typ, ids, frc, qpos = d.efc_type, d.efc_id, d.efc_force, self._qpos
        for r in range(d.nefc):
            if typ[r] == self._cnstr_limit:
                k, adr, mid = self._lim_joint[int(ids[r])]
                lim[k, 0 if qpos[adr] < mid else 1] += float(frc[r]) * h

    def _mujoco_warning(self) -> str:
        """The fall reason of a MuJoCo warning (bad controls / state / acceleration)."""
        names = {int(w): k.removeprefix("mjWARN_").lower()
                 for k, w in self._mj.mjtWarning.__members__.items()}
        got = ", ".join(names.get(i, str(i)) for i, c in enumerate(self._warn.tolist()) if c)
        self._warn[:] = 0
        return (f"numerical_failure: non-finite state (MuJoCo warning: {got}) at "
                f"t = {self.t:.4f} s")

    def _suspect(self) -> bool:
        """Cheap screen of :meth:`Simulator._check_fall` (which then words the reason): False
        when no fall condition can hold (state finite and slow, no deep penetration, pelvis
        high, body points clear)."""
        vmax, pen, pelvis, clear = self._screen
        z = self._sensed_z.tolist()
        vl = self.v.tolist()
        return not (max(vl) <= vmax and -min(vl) <= vmax and math.isfinite(sum(vl) + sum(z))
                    and min(z[:4]) >= -pen and z[self._pelvis_k] >= pelvis
                    and min(z[4:]) >= clear)

    def __repr__(self) -> str:
        mp = self.mj_params
        ps = ", ".join(f"{f.name}={getattr(mp, f.name)!r}" for f in fields(MujocoParams))
        return (f"MujocoSimulator(t={self.t:.4f} s, fallen={self.fallen}, dt_s={self.params.dt_s}"
                f", penetration_bound_m={self.penetration_bound_m:.4g}, "
                f"params=MujocoParams({ps}))")


#: the SimParams the MuJoCo backend uses besides dt_s, gravity and mu (its summary names them)
_SHARED = ("clip_torques", "position_limits", "velocity_limits", "actuator_speed_limit",
           "fall_pelvis_height_m", "fall_body_clearance_m", "fall_max_speed")


def simulator_name(sim: Simulator) -> str:
    """``"mujoco"`` or ``"project"``: which engine a robot plant's simulator is."""
    return "mujoco" if isinstance(sim, MujocoSimulator) else "project"


def simulator_summary(sim: Simulator) -> dict:
    """Name and parameters of a simulator, for run summaries."""
    if isinstance(sim, MujocoSimulator):
        p = sim.params
        return {"name": "mujoco", "version": sim._mj.__version__, "dt_s": p.dt_s,
                "timestep_s": float(sim.mj_model.opt.timestep),
                "penetration_bound_m": sim.penetration_bound_m, **sim.mj_params.as_dict(),
                "mu": sim.mj_params.mu if sim.mj_params.mu is not None else p.mu,
                **{k: getattr(p, k) for k in _SHARED}}
    out = {"name": "project", "kernel": sim.kernel}
    out.update({f.name: getattr(sim.params, f.name) for f in fields(SimParams)
                if f.name != "kernel"})
    return out



def make_simulator(robot: Robot, sim: SimParams | MujocoParams | str | None, dt_s: float,
                   gravity_mps2: float, sim_params: SimParams | None = None) -> Simulator:
    """The robot's simulator.

    Args:
        sim: the engine: ``None``, ``"project"`` or a :class:`SimParams` = the project's
            :class:`Simulator`; ``"mujoco"`` or a :class:`MujocoParams` = :class:`MujocoSimulator`.
        dt_s, gravity_mps2: the plant's tick and gravity (the simulator steps once per tick).
        sim_params: the shared :class:`SimParams` of either engine (joint-limit and torque
            switches, fall bounds, friction; with MuJoCo the project solver's settings must
            stay at their defaults, :func:`check_mujoco_sim_params`); default
            ``SimParams()``. Its ``dt_s`` and ``gravity_mps2`` at their defaults follow the
            plant's; set to another value they must equal it (ParameterError otherwise).
            Not together with ``sim`` a SimParams (give it once).
    """
    if isinstance(sim, str):
        check_choice("sim", sim, SIMULATORS)
        sim = MujocoParams() if sim == "mujoco" else None
    if isinstance(sim, SimParams):
        if sim_params is not None:
            raise ParameterError("sim is a SimParams and sim_params is given: give the "
                                 "SimParams once (sim = 'project', sim_params = SimParams(...))")
        sim, sim_params = None, sim
    if sim is not None and not isinstance(sim, MujocoParams):
        raise ParameterError(f"sim = {sim!r} is not a simulator; allowed: "
                             f"{', '.join(SIMULATORS)}, a SimParams or a MujocoParams")
    if sim_params is not None and not isinstance(sim_params, SimParams):
        raise ParameterError(f"sim_params = {sim_params!r} is not a SimParams")
    shared = sim_params if sim_params is not None else SimParams()
    check_plant_tick(shared, dt_s, gravity_mps2)
    shared = replace(shared, dt_s=dt_s, gravity_mps2=gravity_mps2)
    if isinstance(sim, MujocoParams):
        return MujocoSimulator(robot, shared, sim)
    return Simulator(robot, params=shared)


def _option_value(option: str, cls, name: str, text: str):
    """``text`` as the type of ``cls``'s field ``name`` (its default's: bool, int, float, str,
    a tuple of numbers written with commas; None-default fields: a number or ``none``)."""
    d = getattr(cls(), name)
    t = text.strip()
    where = f"{option} {name}={text}"
    if d is not None and not isinstance(d, (bool, int, float, str, tuple)):
        raise ParameterError(f"{where}: {name} ({type(d).__name__}) is not settable from the "
                             "command line; allowed: its fields that are numbers, switches, "
                             "words or tuples of numbers")
    try:
        if isinstance(d, bool):
            if t.lower() not in ("true", "false", "1", "0", "on", "off"):
                raise ValueError
            return t.lower() in ("true", "1", "on")
        if isinstance(d, tuple):
            v = tuple(float(x) for x in t.split(","))
            if len(v) != len(d):
                raise ParameterError(f"{where}: {len(v)} numbers; allowed: {len(d)} numbers "
                                     f"separated by commas, e.g. {','.join(f'{x:g}' for x in d)}")
            return v
        if isinstance(d, int):
            return int(t)
        if isinstance(d, float) or d is None:
            return None if d is None and t.lower() == "none" else float(t)
        return t
    except ParameterError:
        raise
    except ValueError:
        kind = ("true or false" if isinstance(d, bool) else "a whole number"
                if isinstance(d, int) else "a number" + (" or none" if d is None else ""))
        raise ParameterError(f"{where}: {text!r} is not {kind}") from None


def overrides_from_options(cls, items: Sequence[str] | None, option: str) -> dict:
    """``{name: value}`` of the parameter dataclass ``cls`` from command-line ``NAME=VALUE``
    items (empty when there are none): unknown names, fields that are not a number, switch,
    word or tuple of numbers, and bad values are one-line ParameterErrors, and so is a value
    outside its range (checked by building ``cls`` with them)."""
    if not items:
        return {}
    names = [f.name for f in fields(cls)]
    kw = {}
    for item in items:
        name, eq, text = item.partition("=")
        name = name.strip()
        if not eq or name not in names:
            raise ParameterError(f"{option} {item!r}: allowed NAME=VALUE with NAME one of "
                                 f"{', '.join(names)}")
        kw[name] = _option_value(option, cls, name, text)
    cls(**kw)  # the dataclass's own range checks
    return kw


def params_from_options(cls, items: Sequence[str] | None, option: str):
    """A :class:`SimParams` or :class:`MujocoParams` from command-line ``NAME=VALUE`` items
    (None when there are none): :func:`overrides_from_options` over the defaults."""
    kw = overrides_from_options(cls, items, option)
    return cls(**kw) if kw else None
