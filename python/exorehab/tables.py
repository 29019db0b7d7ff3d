"""Published and assumed parameters of the three robots, as plain data.

This module is the single source of the numbers in ``models/*.urdf`` (the
URDF files are generated from it by ``tools/make_models.py``) and of the
modified-DH table that ``exorehab.robots.ets_marse_dh()`` feeds to
``Robot.from_dh``. Every value says where it comes from; values marked
ASSUMED are not in the documents and the reason for the choice is given.

Document numbers: 000 = Wu et al. 2019 (NUAA 7-DOF, NABSMC), 001 = Chen et al.
2020 (4-DOF PAM exoskeleton), 002 = Brahmi 2019 (ETS-MARSE thesis). See
``../shared/reference/protocols.md`` and ``errata.md``.
"""

from __future__ import annotations

import math

DEG = math.pi / 180.0

# Radius of the solid cylinder used for every link whose inertia tensor is not
# published (ASSUMED: 0.04 m, the order of an exoskeleton link's cross
# section; errata 002 asks for slender-cylinder inertias).
LINK_RADIUS = 0.04

# --------------------------------------------------------------------------
# ETS-MARSE (002): Table 2.2 (modified DH), Table 2.1 (ranges), Table 4.3
# (mass, centre of mass, link length).
D_S, D_E, D_W = 0.145, 0.25, 0.267  # Table 2.2 / 4.3: d_s, d_e, d_w (m)

# ASSUMED: handle (F/T sensor, "mounted on the tip") 0.10 m from the wrist
# centre along the hand axis; the thesis gives no tool offset.
ETS_MARSE_HANDLE = 0.10

# ASSUMED motors. The thesis names Maxon EC-90 and EC-45 flat motors with
# harmonic drives, 120:1 on motors 1, 2, 4 and 100:1 on 3, 5-7 (ch. 4). We
# take EC-90 flat 90 W (nominal torque 0.444 N·m, nominal speed ~2590 rpm)
# for the shoulder joints 1, 2, and EC-45 flat 70 W (0.128 N·m, ~4800 rpm)
# elsewhere; effort limit = nominal torque x ratio (continuous rating, no
# efficiency derating), velocity limit = nominal speed / ratio.
# Joint 4 check: forearm + hand exoskeleton gravity at 90 deg elbow is about
# 7.9 N·m, inside its 15.4 N·m.
EC90 = dict(torque=0.444, speed_rpm=2590.0, rotor_inertia=3.06e-4)
EC45 = dict(torque=0.128, speed_rpm=4800.0, rotor_inertia=1.81e-5)
_ets_motor = [EC90, EC90, EC45, EC45, EC45, EC45, EC45]
_ets_ratio = [120.0, 120.0, 100.0, 120.0, 100.0, 100.0, 100.0]

# Table 2.1 ranges (deg), as [lower, upper].
_ets_range = [(0, 140), (0, 140), (-85, 75), (0, 120), (-85, 85), (-30, 20), (-50, 60)]
# Table 4.3: mass (kg) and distance of the COM from the joint along the link (m).
_ets_mass = [3.475, 3.737, 0.0, 2.066, 0.0, 0.779, 0.496]
_ets_com = [0.0984, 0.1959, 0.0, 0.163, 0.0, 0.121, 0.0622]
# Modified DH (Craig): alpha(i-1), a(i-1), d(i), theta offset.
_ets_dh = [
    (0.0, 0.0, D_S, 0.0),
    (-math.pi / 2, 0.0, 0.0, 0.0),
    (math.pi / 2, 0.0, D_E, 0.0),
    (-math.pi / 2, 0.0, 0.0, 0.0),
    (math.pi / 2, 0.0, D_W, 0.0),
    (-math.pi / 2, 0.0, 0.0, -math.pi / 2),
    (-math.pi / 2, 0.0, 0.0, 0.0),
]
ETS_MARSE_JOINTS = [
    "shoulder_horizontal_fe",
    "shoulder_vertical_fe",
    "shoulder_ie",
    "elbow_fe",
    "forearm_ps",
    "wrist_ur",
    "wrist_fe",
]
# ASSUMED friction of a harmonic drive joint, of the order of a few percent
# of the rated torque (Coulomb N·m, viscous N·m·s/rad); the nominal model
# ignores friction, the simulated plant uses it.
_ets_coulomb = [1.0, 1.0, 0.3, 0.4, 0.3, 0.3, 0.3]
_ets_viscous = [0.8, 0.8, 0.2, 0.3, 0.2, 0.2, 0.2]


def _ets_com_axis(i: int) -> tuple[float, float, float]:
    """Direction of link i's length in its own frame (COM placement, errata 002).

    Link 1 (carried by the vertical joint 1) lies on the joint-1 axis between
    the base and the shoulder (the d_s segment), so its COM is at -z1. The
    upper arm (link 2) points along z3, which is -y2; the forearm (link 4)
    along z5 = -y4; the hand links 6, 7 continue the forearm, which in
    frames 6 and 7 at zero angles is +x6 and +x7 (computed from the table).
    """
    return [(0, 0, -1), (0, -1, 0), (0, 0, 1), (0, -1, 0), (0, 0, 1), (1, 0, 0), (1, 0, 0)][i]


def ets_marse_rows() -> list[dict]:
    """The ETS-MARSE modified-DH table with inertials, limits and drives."""
    rows = []
    for i in range(7):
        alpha, a, d, off = _ets_dh[i]
        m, c = _ets_mass[i], _ets_com[i]
        axis = _ets_com_axis(i)
        motor = _ets_motor[i]
        rows.append(
            dict(
                joint=ETS_MARSE_JOINTS[i],
                link=f"link{i + 1}",
                alpha=alpha,
                a=a,
                d=d,
                theta_offset=off,
                mass=m,
                com=[c * x for x in axis],
                inertia=cylinder_inertia(m, 2.0 * c, LINK_RADIUS, axis) if m > 0 else [[0.0] * 3] * 3,
                lower=_ets_range[i][0] * DEG,
                upper=_ets_range[i][1] * DEG,
                velocity=motor["speed_rpm"] * 2 * math.pi / 60 / _ets_ratio[i],
                effort=round(motor["torque"] * _ets_ratio[i], 3),
                gear_ratio=_ets_ratio[i],
                # Reflected rotor inertia (rotor x ratio^2, Maxon datasheet):
                # 4.41 kg·m² on the shoulder's EC-90s, 0.18-0.26 on the EC-45s,
                # far above the links' own inertia on most joints. A
                # manufacturer's model has it, so the nominal model does; the
                # plant adds the harmonic drives' unlisted wave-generator
                # inertia (crates/core/src/world/scenario.rs).
                armature=round(motor["rotor_inertia"] * _ets_ratio[i] ** 2, 6),
                coulomb=_ets_coulomb[i],
                viscous=_ets_viscous[i],
            )
        )
    return rows


def cylinder_inertia(mass, length, radius, axis) -> list[list[float]]:
    """Inertia about the COM of a solid cylinder along a coordinate axis."""
    axial = mass * radius**2 / 2.0
    transverse = mass * (3.0 * radius**2 + length**2) / 12.0
    d = [transverse] * 3
    d[[abs(x) for x in axis].index(1)] = axial
    return [[d[0], 0.0, 0.0], [0.0, d[1], 0.0], [0.0, 0.0, d[2]]]


# --------------------------------------------------------------------------
# NUAA 7-DOF (000). Joint order as published: shoulder internal/external
# rotation, abduction/adduction, flexion/extension, elbow flexion/extension,
# forearm pronation/supination, wrist flexion/extension, wrist ulnar/radial
# deviation. The paper publishes no kinematic or inertial parameter
# (errata 000); everything below is ASSUMED and plausible for the device:
# links adjustable for 1.6-1.9 m wearers, set here for a 1.75 m wearer with
# Drillis-Contini proportions (upper arm 0.186 H, forearm 0.146 H), motors
# off-board (Bowden cables) so the links are light, wrist coreless motors on
# the forearm.
NUAA7_HEIGHT = 1.75
NUAA7_UPPER_ARM = round(0.186 * NUAA7_HEIGHT, 3)  # 0.326 m
NUAA7_FOREARM = round(0.146 * NUAA7_HEIGHT, 3)  # 0.256 m
NUAA7_HANDLE = 0.08  # wrist centre to handle (m)
NUAA7_JOINTS = [
    "shoulder_ie",
    "shoulder_aa",
    "shoulder_fe",
    "elbow_fe",
    "forearm_ps",
    "wrist_fe",
    "wrist_ur",
]
# World frame at the shoulder centre: x forward, y left, z up; zero posture =
# arm hanging, elbow straight, palm facing the thigh (right arm).
# (joint, origin xyz in the parent joint frame, axis, mass, com, length for
#  the cylinder inertia, lower, upper (deg), effort (N·m), velocity (rad/s),
#  Coulomb, viscous). Effort: AC servo through Bowden cable for the shoulder
# and elbow, a coreless gear motor (JG-37) for the wrist (ASSUMED ratings).
# Coulomb/viscous: Bowden-cable friction is large (ASSUMED 1.0 N·m).
NUAA7_SPEC = [
    ("shoulder_ie", (0, 0, 0), (0, 0, 1), 0.8, (0, 0, 0.05), 0.10, -75, 90, 30.0, 3.0, 1.0, 0.3),
    ("shoulder_aa", (0, 0, 0), (-1, 0, 0), 0.7, (0, -0.06, 0), 0.12, -10, 120, 30.0, 3.0, 1.0, 0.3),
    ("shoulder_fe", (0, 0, 0), (0, -1, 0), 1.4, (0, 0, -0.15), 0.30, -45, 170, 30.0, 3.0, 1.0, 0.3),
    ("elbow_fe", (0, 0, -NUAA7_UPPER_ARM), (0, -1, 0), 0.6, (0, 0, -0.06), 0.12, 0, 130, 20.0, 3.0, 0.8, 0.2),
    ("forearm_ps", (0, 0, -0.10), (0, 0, -1), 0.6, (0, 0, -0.08), 0.16, -80, 80, 4.0, 4.0, 0.3, 0.05),
    ("wrist_fe", (0, 0, -(NUAA7_FOREARM - 0.10)), (1, 0, 0), 0.25, (0, 0, -0.02), 0.04, -60, 60, 2.0, 5.0, 0.1, 0.02),
    ("wrist_ur", (0, 0, 0), (0, 1, 0), 0.2, (0, 0, -0.05), 0.10, -25, 35, 2.0, 5.0, 0.1, 0.02),
]

# --------------------------------------------------------------------------
# PAM 4-DOF (001): shoulder Z-Y-X Euler (intersecting axes J1 abd/add,
# J2 flex/ext, J3 int/ext rotation) + elbow J4 about y2. N-frame: Z_N along
# J1, Y_N along J2, X_N along J3 (the upper arm) at the initial configuration,
# arm hanging: X_N = world -z, Y_N = world y, Z_N = world x.
PAM4_M = (1.26, 0.63)  # m1, m2 (kg), arm + wearer
PAM4_I = (0.1134, 0.0252)  # I1, I2 (kg·m^2) about A_i, transverse to the segment
PAM4_L = (0.3, 0.2)  # l1, l2 (m)
PAM4_PULLEY = (0.06, 0.06, 0.06, 0.03)  # joint radii r_i (m)
# ASSUMED: COM at mid-segment (d_i = l_i/2 along x_i; the paper's d_i is not
# given) and a longitudinal moment m r^2/2 with r = LINK_RADIUS (the paper's
# scalar I_i is read as the two transverse moments about A_i).
# Range: one muscle per joint pulls one way with contraction
# eps = r_i*theta_i/l0 in [0, 0.25] (errata 001), so theta_i in
# [0, 0.25*l0/r_i]: 71.6 deg for J1-J3, 143.2 deg for J4.
PAM4_L0 = 0.30
PAM4_MAX_CONTRACTION = 0.25
PAM4_JOINTS = ["shoulder_aa", "shoulder_fe", "shoulder_ie", "elbow_fe"]
# Festo MAS-20: r0 = 0.01 m (errata: the printed 2 cm is a diameter),
# theta0 = 25 deg, alpha = 3/tan^2(theta0), beta = 1/sin^2(theta0) (eq. 1);
# ASSUMED u_max = 6 bar, the MAS-20's rated maximum pressure (the regulator
# spans 0-10 bar, the muscle is rated to 6).
PAM_R0 = 0.01
PAM_THETA0 = 25.0 * DEG
PAM_U_MAX_BAR = 6.0


def pam_alpha_beta() -> tuple[float, float]:
    return 3.0 / math.tan(PAM_THETA0) ** 2, 1.0 / math.sin(PAM_THETA0) ** 2


def pam4_effort(i: int) -> float:
    """Largest joint torque of muscle i: at zero contraction and u_max."""
    alpha, beta = pam_alpha_beta()
    return PAM4_PULLEY[i] * math.pi * PAM_R0**2 * PAM_U_MAX_BAR * 1e5 * (alpha - beta)
