"""The UR5e arm from Universal Robots' public parameters: DH table, link masses and centres
of mass, joint limits; its DH forward kinematics; and the MJCF of the whole scene (arm, flat
tray on the flange, free cuboid, floor), built here with primitive geoms only.

Body frames follow the DH convention: body ``link{i}`` sits in DH frame i-1 and rotates by
joint i about its z axis; its child is placed by Tz(d_i) Tx(a_i) Rx(alpha_i). So the MJCF
flange pose equals the DH forward kinematics by construction (tests/test_scene.py checks).

World frame: the robot's base is turned by ``BASE_YAW`` (pi) about the vertical from the DH
base frame, as the ROS ``base_link`` convention does, so at shoulder pan 0 the arm reaches
along world +X. That is the frame of the authors' code and of the paper's target Euler
angles (``dnpr.targets``): no frame-mapping table is needed.

Home pose (``Q_HOME``, the authors'): pan 0, lift -pi/4, elbow pi/2, wrist 1 -pi/4; joints
2+3+4 sum to zero, which points the wrist-2 axis straight down, so the flange is horizontal
and the tray, a plate whose surface contains the flange axis and extends 0.31 m along it, is
horizontal for every joint-5 angle. At q5 = pi/2 the tray points along world +X (straight
out; its frame is then the world's), at q5 = 0 along world +Y: paper III-A-1's randomized
q5, "a perpendicular configuration, with the tray pointing along the Y-axis"
(tests/test_scene.py).
"""

from __future__ import annotations

import math

import numpy as np

from dnpr.config import EnvConfig

# --- Universal Robots UR5e, "DH parameters for calculations of kinematics and dynamics" ---
DH_D = np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996])
DH_A = np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0])
DH_ALPHA = np.array([math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0])
LINK_MASS = np.array([3.761, 8.058, 2.846, 1.37, 1.3, 0.365])  # kg
# centre of mass of link i in DH frame i [m] (same source)
LINK_COM = np.array(
    [
        [0.0, -0.02561, 0.00193],
        [0.2125, 0.0, 0.11336],
        [0.15, 0.0, 0.0265],
        [0.0, -0.0018, 0.01634],
        [0.0, 0.0018, 0.01634],
        [0.0, 0.0, -0.001159],
    ]
)
# Inertia: UR publishes no tensors; as the public ROS description does, each link is taken as
# a solid cylinder (radius, length) about its centre of mass, axis given in the body frame.
LINK_CYLINDER = [
    (0.060, 0.150, "z"),
    (0.054, 0.425, "x"),
    (0.040, 0.392, "x"),
    (0.045, 0.120, "z"),
    (0.045, 0.120, "z"),
    (0.0375, 0.0345, "z"),
]
JOINT_NAMES = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
JOINT_RANGE = np.array(
    [[-2 * math.pi, 2 * math.pi]] * 2 + [[-math.pi, math.pi]] + [[-2 * math.pi, 2 * math.pi]] * 3
)
TORQUE_LIMIT = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])  # Nm
MAX_JOINT_SPEED = math.pi  # rad/s (UR5e, every joint)
ARMATURE = 0.1  # kg m^2, reflected rotor inertia per joint (as MuJoCo Menagerie's UR5e)

# --- the scene of this project ---
BASE_YAW = EnvConfig.base_yaw
"""The base's turn about the vertical from the DH base frame [rad] (``EnvConfig.base_yaw``:
pi, ROS base_link, the arm reaching along world +X at pan 0)."""
Q_HOME = np.array(EnvConfig.home)
"""The default home pose (``EnvConfig.home``, the authors'); joint 5 is replaced by the
randomized q5 at reset."""
TRAY_LENGTH = 0.30  # along the flange axis [m]
TRAY_WIDTH = 0.30
TRAY_THICKNESS = 0.03  # the plate (its inertia and what the viewer draws)
TRAY_COLLISION_DEPTH = 0.10
"""Depth of the tray's collision slab below its top surface [m]. A box-box contact pushes
the box out along the axis of least penetration, so a box of height h that sinks deeper
than (h + depth) / 2 into the slab is pushed out through its bottom: with the 3 cm plate a
5-6 cm box at e = 1 fell through from a 30 cm drop (BUILD_NOTES "Randomization"). At
0.10 m no Table I box dropped from 0.5 m does (the deepest sinks 62 mm, under (0.05 +
0.10) / 2); only the box/tray pair collides, and the tray's mass and inertia stay the
plate's. 0.15 also holds, but changed how a low-friction box slides off the edge enough
that the friction fit of tests/test_sysid_object.py missed mu 0.15 by 21%."""
BOX_COM_SENTINEL = 1e-6
"""The box's centre of mass as compiled, off its frame origin [m] (``apply_params`` sets the
object's own, 0 by default). A body compiled with its COM at its origin gets a diagonal
mass-matrix pattern for its free joint (MuJoCo's "simple" body), and MJX then drops the
coupling of translation and rotation that a COM set off the origin later brings: a free
box's spin came to depend on its COM offset (BUILD_NOTES "Physics settings")."""
TRAY_GAP = 0.01  # flange face to the tray's near edge
TRAY_MASS = 0.5  # kg
PRESCRIBED_TRAY_MASS = 1e4
"""[kg] The prescribed tray's mass (``EnvConfig.arm``): what a contact leaves of its motion
within one physics step, before the next sets it again, is 1e-5 of the box's momentum or
less. Its contacts' softness uses the arm's inverse weight at the tray instead
(``dnpr.envs.physics.Scene``), as the arm scene's do."""
FLOOR_Z = -3.0
"""The floor, far below the pedestal: no arm pose brings the tray (lowest ~ -1.1 m) within
1 m of a box lying there, so a drop always ends the episode (|z_EE - z_O| > 1 m). With the
floor at -0.75 m the first GPU policy learned to drop the box and lower the tray to stay
within 1 m of it, collecting the live reward (BUILD_NOTES.md)."""


def dh_transform(theta, d, a, alpha, xp=np):
    """Standard DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha) as a 4x4 matrix."""
    ct, st = xp.cos(theta), xp.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    zero, one = xp.zeros_like(ct), xp.ones_like(ct)
    return xp.stack(
        [
            xp.stack([ct, -st * ca, st * sa, a * ct]),
            xp.stack([st, ct * ca, -ct * sa, a * st]),
            xp.stack([zero, sa * one, ca * one, d * one]),
            xp.stack([zero, zero, zero, one]),
        ]
    )


def base_rotation(yaw):
    """The base's rotation [3, 3] in the world: ``yaw`` about the vertical (numpy)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def dh_fk(q, xp=np):
    """Flange pose in the DH base frame from the DH table: q [6] -> 4x4 (numpy or jax.numpy);
    the world pose is ``base_rotation(cfg.base_yaw)`` times it."""
    T = xp.eye(4)
    for i in range(6):
        T = T @ dh_transform(q[i], DH_D[i], DH_A[i], DH_ALPHA[i], xp)
    return T


def _rot_x(alpha):
    c, s = math.cos(alpha), math.sin(alpha)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def quat_from_matrix(R):
    """Rotation matrix [3, 3] -> MuJoCo quaternion (w, x, y, z), numpy."""
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, float).reshape(9))
    return q


def matrix_from_quat(q):
    """MuJoCo quaternion (w, x, y, z) -> rotation matrix [3, 3], numpy."""
    import mujoco

    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(q, float))
    return R.reshape(3, 3)


def _fmt(v):
    return " ".join(f"{x:.9g}" for x in np.ravel(v))


def _cylinder_inertia(m, r, length, axis):
    i_axis = 0.5 * m * r**2
    i_perp = m * (3 * r**2 + length**2) / 12
    return np.array([i_axis if a == axis else i_perp for a in "xyz"])


def _link_visuals(i):
    """Capsules (fromto in the body frame) that draw link i; visual only (no contacts)."""
    if i == 0:
        return [((0, 0, 0), (0, 0, DH_D[0]), 0.06), ((0, 0, DH_D[0]), (0, -0.14, DH_D[0]), 0.06)]
    if i == 1:  # upper arm, offset 0.138 m along the shoulder axis like the real UR5e
        return [((0, 0, 0.0), (0, 0, 0.138), 0.06), ((0, 0, 0.138), (DH_A[1], 0, 0.138), 0.054)]
    if i == 2:
        return [((0, 0, 0.138), (0, 0, 0.007), 0.05), ((0, 0, 0.007), (DH_A[2], 0, 0.007), 0.04)]
    if i == 3:
        return [((0, 0, 0.007), (0, 0, DH_D[3]), 0.04), ((0, 0, DH_D[3]), (0, -0.06, DH_D[3]), 0.045)]
    if i == 4:
        return [((0, 0, 0), (0, 0, DH_D[4]), 0.045)]
    return [((0, 0, 0), (0, 0, DH_D[5] - 0.005), 0.0375)]


def tray_site_in_flange():
    """Tray top-centre frame in the flange frame: (pos [3], R [3,3]).

    Site x = flange z (the tray's pointing direction), site z = flange y (surface normal).
    """
    pos = np.array([0.0, 0.0, TRAY_GAP + TRAY_LENGTH / 2])
    R = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    return pos, R


def scene_mjcf(cfg) -> str:
    """MJCF of arm + tray + box + floor for an ``EnvConfig`` (physics options from it); with
    ``cfg.arm`` 'prescribed' the tray is a free body of PRESCRIBED_TRAY_MASS (with gravity
    compensated) and the scene has no arm and no actuators."""
    bodies_open, bodies_close = [], []
    for i in range(6):
        R_const = _rot_x(DH_ALPHA[i])
        p_const = np.array([DH_A[i], 0.0, DH_D[i]])
        com = R_const @ LINK_COM[i] + p_const  # COM from DH frame i into body frame
        r, length, axis = LINK_CYLINDER[i]
        inertia = _cylinder_inertia(LINK_MASS[i], r, length, axis)
        parent_pos = (0, 0, 0) if i == 0 else np.array([DH_A[i - 1], 0.0, DH_D[i - 1]])
        parent_quat = (quat_from_matrix(base_rotation(cfg.base_yaw)) if i == 0
                       else quat_from_matrix(_rot_x(DH_ALPHA[i - 1])))
        lo, hi = JOINT_RANGE[i]
        geoms = "".join(
            f'<geom type="capsule" fromto="{_fmt(a)} {_fmt(b)}" size="{rad}" class="visual"/>'
            for a, b, rad in _link_visuals(i)
        )
        bodies_open.append(
            f'<body name="link{i + 1}" pos="{_fmt(parent_pos)}" quat="{_fmt(parent_quat)}" '
            f'gravcomp="{1 if cfg.gravity_compensation else 0}">'
            f'<inertial pos="{_fmt(com)}" mass="{LINK_MASS[i]}" diaginertia="{_fmt(inertia)}"/>'
            f'<joint name="{JOINT_NAMES[i]}" axis="0 0 1" range="{lo} {hi}" armature="{ARMATURE}" '
            f'actuatorfrcrange="{-TORQUE_LIMIT[i]} {TORQUE_LIMIT[i]}" actuatorgravcomp="true"/>'
            f"{geoms}"
        )
        bodies_close.append("</body>")
    site_pos, site_R = tray_site_in_flange()
    plate_pos = site_pos + np.array([0.0, -TRAY_THICKNESS / 2, 0.0])
    plate_size = np.array([TRAY_WIDTH / 2, TRAY_THICKNESS / 2, TRAY_LENGTH / 2])
    slab_pos = site_pos + np.array([0.0, -TRAY_COLLISION_DEPTH / 2, 0.0])
    slab_size = np.array([TRAY_WIDTH / 2, TRAY_COLLISION_DEPTH / 2, TRAY_LENGTH / 2])
    plate_inertia = TRAY_MASS / 12 * np.array(
        [
            (2 * plate_size[1]) ** 2 + (2 * plate_size[2]) ** 2,
            (2 * plate_size[0]) ** 2 + (2 * plate_size[2]) ** 2,
            (2 * plate_size[0]) ** 2 + (2 * plate_size[1]) ** 2,
        ]
    )
    prescribed = cfg.arm == "prescribed"
    if prescribed:  # a free body the physics cannot move: its pose is set every step
        tray_mass, plate_inertia = PRESCRIBED_TRAY_MASS, plate_inertia * (
            PRESCRIBED_TRAY_MASS / TRAY_MASS)
        tray_open = '<body name="tray" gravcomp="1"><freejoint name="tray"/>'
    else:
        tray_mass = TRAY_MASS
        tray_open = (f'<body name="tray" pos="0 0 {DH_D[5]}" '
                     f'gravcomp="{1 if cfg.gravity_compensation else 0}">')
    tray = (
        tray_open +
        f'<inertial pos="{_fmt(plate_pos)}" mass="{tray_mass}" diaginertia="{_fmt(plate_inertia)}"/>'
        f'<geom name="tray" type="box" pos="{_fmt(slab_pos)}" size="{_fmt(slab_size)}" '
        f'rgba="0 0 0 0"/>'  # collision only: alpha 0, the viewer skips it
        f'<geom name="tray_plate" type="box" pos="{_fmt(plate_pos)}" size="{_fmt(plate_size)}" '
        f'class="visual" rgba="0.75 0.75 0.8 1"/>'
        f'<site name="flange" pos="0 0 0" size="0.01"/>'
        f'<site name="tray_top" pos="{_fmt(site_pos)}" '
        f'quat="{_fmt(quat_from_matrix(site_R))}" size="0.01"/>'
        f"</body>"
    )
    arm = tray if prescribed else f'{"".join(bodies_open)}{tray}{"".join(reversed(bodies_close))}'
    actuators = "" if prescribed else "".join(
        f'<general name="{n}" joint="{n}" gaintype="fixed" biastype="affine" gainprm="{kp}" biasprm="0 {-kp} {-kd}" '
        f'ctrlrange="-1e4 1e4" ctrllimited="false"/>'
        for n, kp, kd in zip(JOINT_NAMES, cfg.kp, cfg.kd)
    )
    return f"""
<mujoco model="dnpr_ur5e_tray">
  <compiler angle="radian" autolimits="true"/>
  <size nuserdata="1"/>
  <option timestep="{cfg.physics_dt:.9g}" iterations="{cfg.solver_iterations}"
          ls_iterations="{cfg.ls_iterations}" integrator="implicitfast" cone="{cfg.cone}"/>
  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="visual"><geom rgba="0.35 0.55 0.85 1" density="0"/></default>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" pos="0 0 {FLOOR_Z}" size="3 3 0.1" rgba="0.9 0.9 0.9 1"/>
    <geom name="pedestal" type="cylinder" fromto="0 0 {FLOOR_Z} 0 0 0" size="0.08" rgba="0.3 0.3 0.3 1"/>
    <body name="base"><geom type="cylinder" fromto="0 0 0 0 0 0.09" size="0.075" class="visual"/></body>
    {arm}
    <body name="box" pos="0.4 0 0.5">
      <freejoint name="box"/>
      <inertial pos="{BOX_COM_SENTINEL} 0 0" mass="0.2" diaginertia="3.3e-4 3.3e-4 3.3e-4"/>
      <geom name="box" type="box" size="0.05 0.05 0.05" rgba="0.85 0.45 0.15 1"/>
    </body>
  </worldbody>
  <contact>
    <pair name="box_tray" geom1="box" geom2="tray" condim="3"/>
    <pair name="box_floor" geom1="box" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
  </contact>
  <actuator>{actuators}</actuator>
</mujoco>
"""
