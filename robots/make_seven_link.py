#!/usr/bin/env python3
"""Generate ``robots/seven_link.urdf`` from Winter's anthropometric table.

Source: D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed., Wiley, 2009,
Table 4.1 (segment mass / total mass, CoM location / segment length measured from the proximal
end, radius of gyration about the CoM / segment length) and Fig. 4.1 (segment lengths as
fractions of body height H).

Usage::

    python robots/make_seven_link.py            # rewrites robots/seven_link.urdf
    python robots/make_seven_link.py --print    # prints the URDF to stdout instead

The body is scaled by two numbers, the total mass ``MASS_KG`` and the body height ``HEIGHT_M``.
``HEIGHT_M`` is chosen so that, with the whole-body CoM at the thesis height h = 1.0 m, the legs
keep enough reach for the thesis cycle: a first choice of 1.78 m (walking-posture knees bent
12-18 deg) left the stance knee straight at D_1 ~ 0.27 m, and the whole-body controller fell at
the end of every stance; at 1.80 m it still fell within 6 steps, at 1.82 m and 1.84 m it walks
the thesis cycle (L = 0.5 m, T = 0.4 s) for 20 steps (see robots/README.md for the numbers).

Axes: x forward, z up, every joint pitches about +y. The URDF has no floating base; the code
(`pinwalk.multibody.model.load_robot`) prepends a planar base x -> z -> pitch.
"""

from __future__ import annotations

import argparse
import pathlib
from dataclasses import dataclass

# --- scale -----------------------------------------------------------------------------------
MASS_KG = 75.0  #: total body mass [kg]
HEIGHT_M = 1.84  #: body height H [m] (Winter Fig. 4.1 segment lengths are fractions of H)
FOOT_LENGTH_M = 0.22  #: heel-to-toe sole length [m] (thesis CoP range +-0.11 m about z_i)
FOOT_WIDTH_M = 0.10  #: visual only [m]
HIP_HALF_WIDTH_M = 0.09  #: lateral hip offset [m]; visual only, the dynamics is planar (x-z)

# --- Winter (2009) Table 4.1 -------------------------------------------------------------------
# segment: (mass fraction, CoM fraction from proximal end, radius of gyration about CoM fraction)
WINTER_TABLE_4_1 = {
    # HAT = head, arms and trunk; segment = greater trochanter -> glenohumeral joint
    "hat": (0.678, 0.626, 0.496),
    # thigh: greater trochanter -> femoral condyles
    "thigh": (0.100, 0.433, 0.323),
    # leg (shank): femoral condyles -> medial malleolus
    "shank": (0.0465, 0.433, 0.302),
    # foot: lateral malleolus -> head of metatarsal II
    "foot": (0.0145, 0.50, 0.475),
}
# Winter Fig. 4.1 heights / lengths as fractions of body height H
WINTER_FIG_4_1 = {
    "hip_to_shoulder": 0.818 - 0.530,  # glenohumeral height 0.818 H, greater trochanter 0.530 H
    "thigh": 0.245,  # hip -> knee
    "shank": 0.246,  # knee -> ankle
    "ankle_height": 0.039,  # ankle above the sole
    "head_above_shoulder": 1.0 - 0.818,  # visual only
}

# --- limits (robot design choice, human-size 75 kg robot) -------------------------------------
# name: (lower [rad], upper [rad], effort [N m], velocity [rad/s])
# Sign: a positive pitch rotates z toward x, so hip > 0 = extension (foot backward), knee > 0 =
# flexion, ankle > 0 = plantarflexion (toes down).
JOINT_LIMITS = {
    "hip": (-1.9, 0.7, 280.0, 8.0),
    "knee": (0.0, 2.4, 280.0, 10.0),
    "ankle": (-0.7, 0.8, 200.0, 8.0),
}


@dataclass(frozen=True)
class Segment:
    """One rigid segment of the sagittal model (lengths in m, mass in kg)."""

    name: str
    mass: float
    length: float
    com_from_proximal: float  # distance of the CoM from the proximal joint along the segment [m]
    radius_of_gyration: float  # about the CoM [m]


def _limb_link(name: str, seg: Segment, radius_m: float, rgba: str) -> str:
    """A thigh or shank: a cylinder hanging from its proximal joint, Winter inertia about
    its CoM (radius of gyration ρ for pitch and roll, 0.3 ρ about the long axis)."""
    r = seg.radius_of_gyration
    return (f'  <link name="{name}">\n'
            + _inertial(seg.mass, (0.0, 0.0, -seg.com_from_proximal), seg.mass * r**2,
                        seg.mass * r**2, seg.mass * (0.3 * r) ** 2)
            + _vis_col((0.0, 0.0, -seg.length / 2),
                       f'<cylinder radius="{radius_m:g}" length="{seg.length:.6f}"/>', rgba)
            + "  </link>\n")


def segments(mass: float = MASS_KG, height: float = HEIGHT_M) -> dict[str, Segment]:
    """Scale Winter's fractions to a body of ``mass`` kg and ``height`` m."""
    out: dict[str, Segment] = {}
    lengths = {
        "hat": WINTER_FIG_4_1["hip_to_shoulder"] * height,
        "thigh": WINTER_FIG_4_1["thigh"] * height,
        "shank": WINTER_FIG_4_1["shank"] * height,
    }
    ankle_h = WINTER_FIG_4_1["ankle_height"] * height
    # foot segment (Winter): lateral malleolus -> head of metatarsal II; the metatarsal head sits
    # at 80 % of the sole length from the heel, on the sole.
    x_met = -FOOT_LENGTH_M / 2 + 0.8 * FOOT_LENGTH_M
    lengths["foot"] = (x_met**2 + ankle_h**2) ** 0.5
    for name, (mf, cf, rf) in WINTER_TABLE_4_1.items():
        length = lengths[name]
        out[name] = Segment(name, mf * mass, length, cf * length, rf * length)
    return out


def _inertial(m: float, xyz: tuple[float, float, float], iyy: float, ixx: float, izz: float) -> str:
    x, y, z = xyz
    return (
        f'    <inertial>\n      <origin xyz="{x:.6f} {y:.6f} {z:.6f}" rpy="0 0 0"/>\n'
        f'      <mass value="{m:.6f}"/>\n'
        f'      <inertia ixx="{ixx:.6f}" ixy="0" ixz="0" iyy="{iyy:.6f}" iyz="0"'
        f' izz="{izz:.6f}"/>\n'
        f"    </inertial>\n"
    )


def _shape(kind: str, xyz: tuple[float, float, float], geom: str, rgba: str | None) -> str:
    x, y, z = xyz
    mat = ""
    if rgba:
        name = "c" + rgba.replace(" ", "_")
        mat = f'      <material name="{name}"><color rgba="{rgba}"/></material>\n'
    return (
        f"    <{kind}>\n      <origin xyz=\"{x:.6f} {y:.6f} {z:.6f}\" rpy=\"0 0 0\"/>\n"
        f"      <geometry>{geom}</geometry>\n" + mat + f"    </{kind}>\n"
    )


def _vis_col(xyz: tuple[float, float, float], geom: str, rgba: str) -> str:
    return _shape("visual", xyz, geom, rgba) + _shape("collision", xyz, geom, None)


def _fixed_frame(name: str, parent: str, xyz: tuple[float, float, float]) -> str:
    x, y, z = xyz
    return (
        f'  <link name="{name}"/>\n'
        f'  <joint name="{name}_joint" type="fixed">\n'
        f'    <parent link="{parent}"/>\n    <child link="{name}"/>\n'
        f'    <origin xyz="{x:.6f} {y:.6f} {z:.6f}" rpy="0 0 0"/>\n  </joint>\n'
    )


def _revolute(
    name: str, parent: str, child: str, xyz: tuple[float, float, float], kind: str
) -> str:
    lo, hi, effort, vel = JOINT_LIMITS[kind]
    x, y, z = xyz
    return (
        f'  <joint name="{name}" type="revolute">\n'
        f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
        f'    <origin xyz="{x:.6f} {y:.6f} {z:.6f}" rpy="0 0 0"/>\n'
        f'    <axis xyz="0 1 0"/>\n'
        f'    <limit lower="{lo}" upper="{hi}" effort="{effort}" velocity="{vel}"/>\n'
        f"  </joint>\n"
    )


def make_urdf(mass: float = MASS_KG, height: float = HEIGHT_M) -> str:
    """Return the URDF text of the seven-link biped."""
    seg = segments(mass, height)
    ankle_h = WINTER_FIG_4_1["ankle_height"] * height
    head_len = WINTER_FIG_4_1["head_above_shoulder"] * height
    hat, thigh, shank, foot = seg["hat"], seg["thigh"], seg["shank"], seg["foot"]
    s = []
    s.append('<?xml version="1.0"?>\n')
    s.append("<!-- GENERATED by robots/make_seven_link.py: do not edit by hand. -->\n")
    s.append(
        f"<!-- Planar seven-link biped, Winter (2009) Table 4.1 scaled to M = {mass:g} kg, "
        f"H = {height:g} m. x forward, z up, joints pitch about +y. -->\n"
    )
    s.append('<robot name="seven_link">\n')
    # torso = HAT (head + arms + trunk incl. pelvis); link origin at the hip joint centre
    r = hat.radius_of_gyration
    s.append('  <link name="torso">\n')
    s.append(_inertial(hat.mass, (0.0, 0.0, hat.com_from_proximal), hat.mass * r**2,
                       hat.mass * r**2, hat.mass * (0.5 * r) ** 2))
    s.append(_vis_col((0.0, 0.0, hat.length / 2), f'<box size="0.20 0.32 {hat.length:.6f}"/>',
                      "0.55 0.55 0.6 1"))
    s.append(_vis_col((0.0, 0.0, hat.length + head_len / 2),
                      f'<cylinder radius="0.09" length="{head_len:.6f}"/>', "0.85 0.7 0.55 1"))
    s.append("  </link>\n")
    s.append(_fixed_frame("pelvis", "torso", (0.0, 0.0, 0.0)))
    s.append(_fixed_frame("shoulder", "torso", (0.0, 0.0, hat.length)))
    s.append(_fixed_frame("head_top", "torso", (0.0, 0.0, hat.length + head_len)))
    for side, sy, rgba in (("left", 1.0, "0.2 0.4 0.9 1"), ("right", -1.0, "0.9 0.35 0.2 1")):
        y = sy * HIP_HALF_WIDTH_M
        s.append(_limb_link(f"{side}_thigh", thigh, 0.06, rgba))
        s.append(_revolute(f"{side}_hip", "torso", f"{side}_thigh", (0.0, y, 0.0), "hip"))
        s.append(_limb_link(f"{side}_shank", shank, 0.045, rgba))
        s.append(_revolute(f"{side}_knee", f"{side}_thigh", f"{side}_shank",
                           (0.0, 0.0, -thigh.length), "knee"))
        # foot: ankle directly above the sole centre (robot design choice, see README)
        r = foot.radius_of_gyration
        x_met = -FOOT_LENGTH_M / 2 + 0.8 * FOOT_LENGTH_M
        s.append(f'  <link name="{side}_foot">\n')
        s.append(_inertial(foot.mass, (0.5 * x_met, 0.0, -0.5 * ankle_h), foot.mass * r**2,
                           foot.mass * (0.5 * r) ** 2, foot.mass * r**2))
        s.append(_vis_col((0.0, 0.0, -ankle_h / 2),
                          f'<box size="{FOOT_LENGTH_M:.6f} {FOOT_WIDTH_M:.6f} {ankle_h:.6f}"/>',
                          rgba))
        s.append("  </link>\n")
        s.append(_revolute(f"{side}_ankle", f"{side}_shank", f"{side}_foot",
                           (0.0, 0.0, -shank.length), "ankle"))
        s.append(_fixed_frame(f"{side}_heel", f"{side}_foot", (-FOOT_LENGTH_M / 2, 0.0, -ankle_h)))
        s.append(_fixed_frame(f"{side}_toe", f"{side}_foot", (FOOT_LENGTH_M / 2, 0.0, -ankle_h)))
        s.append(_fixed_frame(f"{side}_sole", f"{side}_foot", (0.0, 0.0, -ankle_h)))
    s.append("</robot>\n")
    return "".join(s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--print", action="store_true", help="print to stdout instead of writing")
    ap.add_argument("--mass", type=float, default=MASS_KG, help="total mass [kg]")
    ap.add_argument("--height", type=float, default=HEIGHT_M, help="body height H [m]")
    args = ap.parse_args()
    text = make_urdf(args.mass, args.height)
    if args.print:
        print(text, end="")
        return
    out = pathlib.Path(__file__).with_name("seven_link.urdf")
    out.write_text(text)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
