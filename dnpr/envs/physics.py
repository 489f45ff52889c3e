"""The simulated scene in MJX: per-object model fields, initial state, PD-tracked stepping.

Everything here is a pure function of (model, params, data); the env and the planner's
open-loop simulator share it. Per-env randomization is a vmap over ``ObjectParams``: each
env's ``mjx.Model`` differs only in the box/tray fields that ``apply_params`` writes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct
from mujoco import mjx

from dnpr import control, targets
from dnpr.config import MATMUL_PRECISIONS, EnvConfig
from dnpr.envs import ur5e

ARM_DOF = 6
BOX_QPOS = slice(6, 13)  # box free joint: position (3), quaternion (4), after the arm's
TRAY_QPOS = slice(0, 7)  # a prescribed tray's free joint (EnvConfig.arm), then the box's
TRAY_QVEL = slice(0, 6)
BOX_QVEL = slice(6, 12)
BOX_LINEAR = slice(6, 9)  # its centre's linear velocity, in the world frame
BOX_ANGULAR = slice(9, 12)  # its angular velocity, in the box's own frame
IMPACT = 0
"""The slot of ``mjx.Data.userdata`` (the MJCF's nuserdata) that ``Scene.contact_regime``
carries from one physics step to the next: whether the box/tray contact began as an
impact (faster than the bounce threshold)."""
SPIN_RADIUS = 0.05
"""[m] The lever arm that turns the box's angular speed relative to the tray into a speed in
``Scene.contact_regime``'s tests (about a Table I box's half edge: a box rocking at w rad/s
moves its corners at about 0.05 w m/s)."""


@struct.dataclass
class ObjectParams:
    """One object model and episode set-up (leading batch axes allowed).

    size: [3] box width/length/height [m] (full edges, along world x/y/z at the start).
    mass: [] kg.  friction: [] object/tray coefficient (mu_s = mu_k).
    restitution: [] in [0, 1].  q5: [] initial wrist-2 angle [rad].  target: [] int32.
    placement: [2] offset of the box centre on the tray, tray frame x/y [m].
    com_offset: [3] centre of mass from the box centroid, box frame [m].
    yaw: [] the box's start turned about the tray's normal from aligned [rad], or None
      (aligned: every plan, evaluation and older checkpoint; ``start_rotation``). The goal
      is the target applied to the start, so a yawed box meets it turned alike.
    """

    size: jax.Array
    mass: jax.Array
    friction: jax.Array
    restitution: jax.Array
    q5: jax.Array
    target: jax.Array
    placement: jax.Array
    com_offset: jax.Array
    yaw: jax.Array | None = None


def make_params(size, mass, friction, restitution, q5=0.0, target=0, placement=(0.0, 0.0),
                com_offset=(0.0, 0.0, 0.0)) -> ObjectParams:
    f = lambda x: jnp.asarray(x, jnp.float32)
    return ObjectParams(f(size), f(mass), f(friction), f(restitution), f(q5),
                        jnp.asarray(target, jnp.int32), f(placement), f(com_offset))


def sample_target(key, weights):
    """A rotation direction (index into TARGET_LIST) with relative probabilities
    ``weights``: static (a config's; equal weights draw exactly as ``randint``, the paper's
    uniform) or an array (``following_weights``, traced); a weight of 0 is never drawn."""
    if isinstance(weights, jax.Array):
        logits = jnp.where(weights > 0, jnp.log(jnp.maximum(weights, 1e-30)), -jnp.inf)
        return jax.random.categorical(key, logits).astype(jnp.int32)
    if len(set(weights)) == 1:
        return jax.random.randint(key, (), 0, len(weights))
    w = np.asarray(weights, np.float64)
    logits = np.where(w > 0, np.log(np.maximum(w, 1e-300)), -np.inf).astype(np.float32)
    return jax.random.categorical(key, jnp.asarray(logits)).astype(jnp.int32)


def following_weights(weights, follow: float, rho):
    """Target weights [NUM_TARGETS] that follow per-direction success rho [NUM_TARGETS] in
    [0, 1]: ``weights * (1 - follow * rho)`` (``randomization.follow_success``)."""
    rho = jnp.clip(jnp.asarray(rho, jnp.float32), 0.0, 1.0)
    return jnp.asarray(weights, jnp.float32) * (1.0 - follow * rho)


def start_rotation(yaw):
    """The box's start in the target frame, turned ``yaw`` [rad] about its z from aligned:
    Rz(yaw) [3, 3], or the identity for None."""
    if yaw is None:
        return jnp.eye(3)
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    z, o = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack([jnp.stack([c, -s, z]), jnp.stack([s, c, z]), jnp.stack([z, z, o])])


def sample_params(key, cfg: EnvConfig) -> ObjectParams:
    """Draw one object and episode set-up from the ranges of ``cfg`` (Table I's by default).
    The start yaw and placement are drawn only where their ranges are not (0, 0), from
    keys of their own, so the other draws are those of a config without them."""
    r = cfg.randomization
    k = jax.random.split(key, 6)
    u = lambda kk, rng, shape=(): jax.random.uniform(kk, shape, minval=rng[0], maxval=rng[1])
    if r.mass_distribution == "log_uniform":
        mass = jnp.exp(u(k[1], (math.log(r.mass[0]), math.log(r.mass[1]))))
    else:
        mass = u(k[1], r.mass)
    return ObjectParams(
        size=u(k[0], r.size, (3,)),
        mass=mass,
        friction=u(k[2], r.friction),
        restitution=u(k[3], r.restitution),
        q5=u(k[4], r.q5),
        target=sample_target(k[5], r.target_weights),
        placement=(jnp.zeros(2) if tuple(r.placement_x) == tuple(r.placement_y) == (0.0, 0.0)
                   else jnp.stack([u(jax.random.fold_in(key, 7), r.placement_x),
                                   u(jax.random.fold_in(key, 8), r.placement_y)])),
        com_offset=jnp.zeros(3),
        yaw=None if tuple(r.yaw) == (0.0, 0.0) else u(jax.random.fold_in(key, 6), r.yaw),
    )


def batched(f, in_axes=0):
    """``jax.vmap(f, in_axes)`` for a function that simulates MJX physics, except on the
    CPU, where it maps ``f`` over the batch one element at a time (``jax.lax.map``): there
    MJX under vmap costs many times more per element than alone with XLA's CPU fusion
    emitters, and with or without them a vmapped batch of 512 stalled (BUILD_NOTES "Tests
    and CI"). Same values to float32 rounding; jit, grad and jacfwd go through either.
    ``in_axes``: 0 or None per argument (None: shared)."""
    def run(*args):
        axes = tuple(in_axes) if isinstance(in_axes, (tuple, list)) else (in_axes,) * len(args)
        if any(a not in (0, None) for a in axes) or len(axes) != len(args):
            raise ValueError(f"batched: in_axes must be 0 or None per argument, got {in_axes}")
        if jax.default_backend() != "cpu":
            return jax.vmap(f, in_axes=axes)(*args)
        mapped = tuple(a for a, ax in zip(args, axes) if ax == 0)

        def one(xs):
            it = iter(xs)
            return f(*(next(it) if ax == 0 else a for a, ax in zip(args, axes)))
        return jax.lax.map(one, mapped)
    return run


def physics_precision(cfg: EnvConfig):
    """Context to trace MJX calls in: their float32 products at ``cfg.matmul_precision``.

    A GPU of NVIDIA's Ampere generation or later computes a float32 matrix product at JAX's
    default precision in TensorFloat-32 (10 mantissa bits, relative error ~5e-4); the
    contact solver, the mass matrix and the box's rotations are float32 physics, not
    network layers, so they ask for 'highest' (full float32, as a CPU computes anyway).
    'default' leaves the backend's (and any JAX_DEFAULT_MATMUL_PRECISION's) choice.
    """
    if cfg.matmul_precision == "highest":
        return jax.default_matmul_precision("highest")
    if cfg.matmul_precision == "default":
        return contextlib.nullcontext()
    raise ValueError(f"matmul_precision: '{cfg.matmul_precision}' is not one of "
                     f"{MATMUL_PRECISIONS}")


def at_physics_precision(method):
    """Decorate a method of an object with a ``cfg`` (EnvConfig): trace it in
    ``physics_precision(self.cfg)``."""
    @functools.wraps(method)
    def traced(self, *args, **kwargs):
        with physics_precision(self.cfg):
            return method(self, *args, **kwargs)
    return traced


def contacts(data: mjx.Data):
    """The contacts MJX's JAX implementation found this step (``geom`` [ncon, 2], ``dist``
    [ncon], ...). MJX 3.3-4.2 keeps them in the implementation's part of ``mjx.Data`` and
    has no public accessor: its own deprecation warning for ``data.contact`` says to read
    ``data._impl.contact``. This is the one place dnpr does (tests/test_physics.py holds it
    to mujoco's own contact count)."""
    return data._impl.contact


def restitution_to_damping_ratio(e):
    """Coefficient of restitution -> damping ratio of the contact spring-damper.

    A linear spring-damper with damping ratio z rebounds with e = exp(-z pi / sqrt(1 - z^2));
    inverted: z = -ln e / sqrt(pi^2 + ln^2 e). e = 0 -> z = 1 (MuJoCo's default contact),
    e = 1 -> z = 0 (undamped).
    """
    log_e = jnp.log(jnp.clip(e, 1e-30, 1.0))
    return jnp.where(e > 0, -log_e / jnp.sqrt(math.pi**2 + log_e**2), 1.0)


def restitution_to_solref(e, timeconst):
    """Restitution -> MuJoCo solref in its direct (negative) form (-stiffness, -damping).

    Stiffness 1/tc^2 is fixed by the time constant; damping 2 z / tc. At e = 0 this equals
    MuJoCo's default solref (tc, 1); the stiffness does not grow as e rises (the
    positive (tc, dampratio) form would stiffen the contact as the damping ratio falls).
    """
    z = restitution_to_damping_ratio(e)
    return jnp.stack([-1.0 / timeconst**2 * jnp.ones_like(z), -2.0 * z / timeconst], -1)


class Scene:
    """The compiled scene for one EnvConfig: MuJoCo model, MJX model, ids, home data."""

    def __init__(self, cfg: EnvConfig):
        self.cfg = cfg
        self.prescribed = cfg.arm == "prescribed"
        self.mj_model = mujoco.MjModel.from_xml_string(ur5e.scene_mjcf(cfg))
        # the arm's scene: the model a prescribed tray's constants and drawing come from
        self.arm_model = (mujoco.MjModel.from_xml_string(
            ur5e.scene_mjcf(dataclasses.replace(cfg, arm="pd"))) if self.prescribed
            else self.mj_model)
        tray = self.mj_model.body("tray").id
        if self.prescribed:  # its contacts as soft as the arm's: its inverse weight at the tray
            self.mj_model.body_invweight0[tray] = self.arm_model.body_invweight0[
                self.arm_model.body("tray").id]
        adr = int(self.mj_model.jnt_qposadr[self.mj_model.joint("box").id])
        self.box_qpos = slice(adr, adr + 7)  # BOX_QPOS after the arm, 7:14 after a free tray
        self.model = mjx.put_model(self.mj_model)
        m = self.mj_model
        self.box_body = m.body("box").id
        self.box_geom = m.geom("box").id
        self.tray_geom = m.geom("tray").id
        self.tray_site = m.site("tray_top").id
        self.tray_body = tray
        self.tray_root = int(m.body_rootid[tray])
        self.pair_box_tray = m.pair("box_tray").id  # MuJoCo sorts pairs: look it up
        self.box_dof = np.arange(6, 12)
        if not np.allclose(m.body_iquat[self.box_body], [1, 0, 0, 0]):
            raise AssertionError("the box's principal axes must be its body axes")
        # tray pose at home with q5 = 0, and the wrist-2 axis it turns about as q5 changes
        m = self.arm_model
        d = mujoco.MjData(m)
        d.qpos[:6] = np.asarray(cfg.home, float)
        d.qpos[4] = 0.0
        mujoco.mj_kinematics(m, d)
        self.tray_pos0 = np.array(d.site_xpos[m.site("tray_top").id])
        self.tray_rot0 = np.array(d.site_xmat[m.site("tray_top").id]).reshape(3, 3)
        self.wrist2_point = np.array(d.xpos[m.body("link5").id])
        axis = np.array(d.xmat[m.body("link5").id]).reshape(3, 3)[:, 2]
        if abs(abs(axis[2]) - 1) > 1e-9:
            raise AssertionError("home pose must point the wrist-2 axis vertically")
        self.q5_zsign = float(np.sign(axis[2]))  # q5 turns the tray about this sign of z
        self.tray_frames = cfg.targets_frame == "tray"
        self.tray_yaw0 = float(np.arctan2(self.tray_rot0[1, 0], self.tray_rot0[0, 0]))
        # the box's start orientation in the target frame: aligned with it ('tray'), or with
        # the robot base while the frame is the world's ('world')
        self.box_offset = (np.eye(3) if self.tray_frames
                           else ur5e.base_rotation(cfg.base_yaw)).astype(np.float32)
        self.data0 = mjx.put_data(self.mj_model, mujoco.MjData(self.mj_model))
        self._base_quat = ur5e.quat_from_matrix(ur5e.base_rotation(cfg.base_yaw))

    @at_physics_precision
    def home_tray_pose(self, q5):
        """Tray top-centre position [3] and rotation [3, 3] at home for wrist-2 angle q5."""
        ang = self.q5_zsign * q5
        c, s = jnp.cos(ang), jnp.sin(ang)
        Rz = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        pos = self.wrist2_point + Rz @ (self.tray_pos0 - self.wrist2_point)
        return pos, Rz @ self.tray_rot0

    def target_frame(self, R_tray):
        """The frame of the targets [.., 3, 3] for the tray's rotation ``R_tray`` [.., 3, 3]
        (its top-centre site: x along the tray, the flange axis; z its normal): in 'tray'
        mode the tray's own (the world's at home with q5 = pi/2, the tray straight out along
        +X), in 'world' mode the identity."""
        if self.tray_frames:
            return R_tray
        return jnp.broadcast_to(jnp.eye(3, dtype=R_tray.dtype), R_tray.shape)

    def goal_rotation(self, R_tray, target, yaw=None):
        """The box orientation [3, 3] that meets ``target`` (an index into
        ``targets.TARGET_ROTATION``) while the tray is at ``R_tray``: the target's rotation
        in the target frame, applied to the box's start orientation there (turned by
        ``yaw``, ``ObjectParams.yaw``)."""
        R_target = jnp.asarray(targets.TARGET_ROTATION)[target]
        return self.target_frame(R_tray) @ R_target @ self.start_axes(yaw)

    def start_axes(self, yaw=None):
        """The box's start orientation in the target frame [3, 3]."""
        return start_rotation(yaw) @ jnp.asarray(self.box_offset)

    def apply_params(self, model: mjx.Model, p: ObjectParams) -> mjx.Model:
        """Write one object's size, mass, inertia, COM, friction and restitution into the model.

        geom_rbound (broad phase), body_inertia and the inverse weights MuJoCo uses to scale
        constraint softness follow the size and mass, so the contact behaves alike for
        every box. Friction and solref are the box/tray *pair's*: MuJoCo's max-combination
        of geom frictions does not apply to explicit pairs.
        """
        b, g = self.box_body, self.box_geom
        half = 0.5 * p.size
        inertia = p.mass / 12.0 * jnp.stack(
            [p.size[1] ** 2 + p.size[2] ** 2, p.size[0] ** 2 + p.size[2] ** 2,
             p.size[0] ** 2 + p.size[1] ** 2]
        )
        invweight = jnp.stack([1.0 / p.mass, jnp.mean(1.0 / inertia)])
        friction = jnp.stack([p.friction, p.friction, 0.005, 0.0001, 0.0001])
        solref = restitution_to_solref(p.restitution, self.cfg.contact_timeconst)
        k = self.pair_box_tray
        return model.tree_replace(
            {
                "geom_size": model.geom_size.at[g].set(half),
                "geom_rbound": model.geom_rbound.at[g].set(jnp.linalg.norm(half)),
                "body_mass": model.body_mass.at[b].set(p.mass),
                # the box is a tree of its own: its subtree is itself; the world holds all
                "body_subtreemass": model.body_subtreemass.at[b].set(p.mass).at[0].add(
                    p.mass - model.body_mass[b]),
                "body_inertia": model.body_inertia.at[b].set(inertia),
                "body_ipos": model.body_ipos.at[b].set(p.com_offset),
                "body_invweight0": model.body_invweight0.at[b].set(invweight),
                # as MuJoCo's own setConst: 1/m for the 3 translations, mean(1/I) for rotations
                "dof_invweight0": model.dof_invweight0.at[self.box_dof].set(
                    jnp.repeat(invweight, 3)
                ),
                "pair_friction": model.pair_friction.at[k].set(friction),
                "pair_solref": model.pair_solref.at[k].set(solref),
            }
        )

    def initial_box_pose(self, p: ObjectParams):
        """Box centre resting on the tray at home: position [3] and quaternion [4]: aligned
        with the tray in 'tray' mode (box x along the tray), with the robot base in 'world'
        mode."""
        pos, R = self.home_tray_pose(p.q5)
        offset = R[:, 0] * p.placement[0] + R[:, 1] * p.placement[1]
        yaw = (self.q5_zsign * p.q5 + self.tray_yaw0 if self.tray_frames
               else jnp.asarray(self.cfg.base_yaw))
        if p.yaw is not None:  # about the tray's normal, which at home is the world's z
            yaw = yaw + p.yaw
        quat = jnp.stack([jnp.cos(0.5 * yaw), 0.0 * yaw, 0.0 * yaw, jnp.sin(0.5 * yaw)])
        return pos + offset + R[:, 2] * (0.5 * p.size[2]), quat

    def home_q(self, q5):
        return jnp.asarray(self.cfg.home, jnp.float32).at[4].set(q5)

    @at_physics_precision
    def initial_data(self, model: mjx.Model, p: ObjectParams) -> mjx.Data:
        """Arm at home (q5 from params), box at rest centred on the tray; kinematics done."""
        q = self.home_q(p.q5)
        box_pos, box_quat = self.initial_box_pose(p)
        qvel = jnp.zeros(self.mj_model.nv)
        if self.prescribed:
            data = self.prescribe(self.data0.replace(qpos=jnp.concatenate(
                [jnp.zeros(7), box_pos, box_quat]), qvel=qvel), q, jnp.zeros(6))
        else:
            data = self.data0.replace(qpos=jnp.concatenate([q, box_pos, box_quat]), qvel=qvel,
                                      ctrl=self.pd_ctrl(q, jnp.zeros(6)))
        return self.kinematics(model, data)

    def _flange_pose(self, q):
        """The tray body's (the flange's) world position [3] and rotation [3, 3] at joints q
        (``ur5e.dh_fk`` turned by the base)."""
        T = ur5e.dh_fk(q, jnp)
        R = jnp.asarray(ur5e.base_rotation(self.cfg.base_yaw), T.dtype)
        return R @ T[:3, 3], R @ T[:3, :3]

    def tray_twist(self, q, qd):
        """The tray body's linear velocity [3] (world) and angular velocity [3] (its own
        frame) at joints q moving at qd: a free joint's qvel. Traceable."""
        (_, R), (dp, dR) = jax.jvp(self._flange_pose, (q,), (qd,))
        w = R.T @ dR  # skew: the angular velocity in the tray's frame
        return dp, jnp.stack([w[2, 1], w[0, 2], w[1, 0]])

    def tray_placement(self, q):
        """The tray body's position [3] and quaternion [4] (w, x, y, z) at joints q: a free
        joint's qpos (the DH chain's turns composed as quaternions). Traceable."""
        quat = jnp.asarray(self._base_quat, jnp.float32)
        for i in range(6):
            quat = _quat_mul(_quat_mul(quat, _quat_axis(q[i], 2)),
                             _quat_axis(jnp.asarray(ur5e.DH_ALPHA[i], jnp.float32), 0))
        return self._flange_pose(q)[0], quat

    def tray_motion(self, q, qd):
        """The tray body's pose and twist for joints q, qd [6] through the UR5e's forward
        kinematics: ``tray_placement``'s position and quaternion, ``tray_twist``'s linear
        and angular velocity. Traceable."""
        return (*self.tray_placement(q), *self.tray_twist(q, qd))

    def prescribe(self, data: mjx.Data, q, qd) -> mjx.Data:
        """A prescribed tray (``EnvConfig.arm``) set to where the joints q put it, moving as
        the joints' velocity qd moves it (its twist at q + qd h / 2, the middle of a
        physics step h, so the free joint's integration lands on the plan's pose)."""
        p, quat = self.tray_placement(q)
        v, w = self.tray_twist(q + 0.5 * self.mj_model.opt.timestep * qd, qd)
        return data.replace(qpos=data.qpos.at[TRAY_QPOS].set(jnp.concatenate([p, quat])),
                            qvel=data.qvel.at[TRAY_QVEL].set(jnp.concatenate([v, w])))

    def joints(self, data: mjx.Data, q):
        """The arm's joint angles [6] in ``data``, whose planned angles are q: the simulated
        joints, or for a prescribed tray the plan's own."""
        return jnp.asarray(q) if self.prescribed else data.qpos[:ARM_DOF]

    @at_physics_precision
    def kinematics(self, model: mjx.Model, data: mjx.Data) -> mjx.Data:
        """mjx.kinematics at the physics' precision (``physics_precision``)."""
        return mjx.kinematics(model, data)

    def pd_ctrl(self, q_ref, qd_ref):
        """Actuator input for PD tracking of (q_ref, qd_ref) with the config's gains."""
        return pd_ctrl(q_ref, qd_ref, self.cfg.kp, self.cfg.kd)

    def step(self, model: mjx.Model, data: mjx.Data, q, qd, qdd) -> mjx.Data:
        """One 50 ms control step from the joints' q, qd with eq. (1)'s qdd: at every
        physics sub-tick the PD targets (or a prescribed tray's motion), mjx.step."""
        data, _ = jax.lax.scan(lambda d, ref: (self.substep(model, d, *ref), None), data,
                               self.ticks(q, qd, qdd))
        return data

    def ticks(self, q, qd, qdd):
        """What ``substep`` follows at each of the step's sub-ticks [substeps, 6] each: the
        PD targets at the sub-tick's end (``control.upsample``), or for a prescribed tray
        the joints at its start and their mean velocity over it (which the free joint
        integrates to the end: the knots' tray is the plan's to O(h^2) of the forward
        kinematics' curvature, a few microns)."""
        q_end, qd_end = control.upsample(q, qd, qdd, self.cfg.ctrl_dt, self.cfg.substeps)
        if not self.prescribed:
            return q_end, qd_end
        start = lambda x, ends: jnp.concatenate([jnp.asarray(x)[None], ends[:-1]])  # noqa: E731
        # qd is linear in time over a sub-tick: its mean is that of its two ends
        return start(q, q_end), 0.5 * (start(qd, qd_end) + qd_end)

    def execute(self, model: mjx.Model, p: ObjectParams, q, qd, qdd):
        """The arm driven along the knots of a plan (q, qd [T+1, 6], qdd [T, 6]) from the
        start of ``p`` -> (the last mjx.Data, the poses at every knot: box_pos [T+1, 3],
        box_rot [T+1, 3, 3], tray_pos, tray_rot, qpos [T+1, 6]). Pure and jittable."""
        def read(d, q_knot):
            # poses of the current qpos: mjx.step leaves the kinematics of the one before
            # the last integration (1/120 s behind), which the drawn arm (q) would not match
            d = self.kinematics(model, d)
            return (*self.box_pose(d), *self.tray_pose(d), self.joints(d, q_knot))

        def body(d, knot):
            *now, q_next = knot
            d = self.step(model, d, *now)
            return d, read(d, q_next)

        data0 = self.initial_data(model, p)
        q = jnp.asarray(q)
        knots = (q[:-1], jnp.asarray(qd)[:-1], jnp.asarray(qdd), q[1:])
        d_end, traj = jax.lax.scan(body, data0, knots)
        return d_end, jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]),
                                   read(data0, q[0]), traj)

    @at_physics_precision
    def substep(self, model: mjx.Model, data: mjx.Data, q_ref, qd_ref) -> mjx.Data:
        """One physics step tracking (q_ref, qd_ref) (``ticks``: a PD target, or a prescribed
        tray's joints and velocity), with the bounce threshold and the box's gyroscopic term
        made implicit."""
        data = (self.prescribe(data, q_ref, qd_ref) if self.prescribed
                else data.replace(ctrl=self.pd_ctrl(q_ref, qd_ref)))
        data = data.replace(qfrc_applied=data.qfrc_applied.at[BOX_ANGULAR].set(
            gyroscopic_correction(model, data, self.box_body)))
        model, data = self.contact_regime(model, data)
        return mjx.step(model, data)

    def contact_regime(self, model: mjx.Model, data: mjx.Data):
        """The box/tray contact's damping for this step: e's for an impact, critical else.

        Restitution is a property of impacts (PhysX's bounce threshold): a box/tray contact
        that began with an approach slower than ``plastic_speed`` is critically damped (e =
        0) until it ends, and so is one that is shallow (< ``plastic_penetration``) and slow,
        a box resting on the tray (an underdamped contact keeps a resting box rocking). A
        contact that began faster keeps e's damping through its compression and rebound.
        Whether the current contact began as an impact is carried in ``data.userdata``.
        Returns the model with the pair's damping set and the data with the flags updated.
        """
        cfg, k = self.cfg, self.pair_box_tray
        penetration, approach, speed = self.tray_contact(data)
        # out of contact the flag follows the approach speed, so the step in which a contact
        # first acts already has its damping; in contact it keeps the value it began with
        impact = jnp.where(penetration > 0.0, data.userdata[IMPACT] > 0.5,
                           approach >= cfg.plastic_speed)
        resting = (speed < cfg.plastic_speed) & (penetration < cfg.plastic_penetration)
        critical = restitution_to_solref(jnp.zeros(()), cfg.contact_timeconst)[1]
        damping = jnp.where(impact & ~resting, model.pair_solref[k, 1], critical)
        flags = data.userdata.at[IMPACT].set(impact.astype(data.userdata.dtype))
        return (model.tree_replace({"pair_solref": model.pair_solref.at[k, 1].set(damping)}),
                data.replace(userdata=flags))

    def tray_contact(self, data: mjx.Data):
        """The box/tray contact as this step's collision found it: (deepest penetration
        [m], > 0 in contact; the box's approach speed toward the tray [m/s]: normal
        relative speed plus ``SPIN_RADIUS`` x relative spin; its whole relative speed,
        measured alike)."""
        contact = contacts(data)
        on_tray = jnp.any(contact.geom == self.tray_geom, axis=-1)
        penetration = jnp.max(jnp.where(on_tray, -contact.dist, -1.0))
        rel = self.box_velocity(data) - self.tray_velocity(data)
        spin = SPIN_RADIUS * jnp.linalg.norm(rel[3:])
        normal = data.site_xmat[self.tray_site].reshape(3, 3)[:, 2]
        approach = jnp.maximum(-rel[:3] @ normal, 0.0) + spin
        return penetration, approach, jnp.linalg.norm(rel[:3]) + spin

    # --- readings ---
    def tray_pose(self, data):
        return data.site_xpos[self.tray_site], data.site_xmat[self.tray_site].reshape(3, 3)

    def box_pose(self, data):
        return data.xpos[self.box_body], data.xmat[self.box_body].reshape(3, 3)

    def tray_velocity(self, data):
        """Tray linear and angular velocity [6] in the world frame (at the body origin)."""
        # cvel is [angular, linear] about the subtree COM of the tree's root body
        cvel = data.cvel[self.tray_body]
        offset = data.xpos[self.tray_body] - data.subtree_com[self.tray_root]
        return jnp.concatenate([cvel[3:] - jnp.cross(offset, cvel[:3]), cvel[:3]])

    def box_velocity(self, data):
        """Box linear [3] (centre, world) and angular [3] (world) velocity."""
        R = data.xmat[self.box_body].reshape(3, 3)
        return jnp.concatenate([data.qvel[BOX_LINEAR], R @ data.qvel[BOX_ANGULAR]])


def _quat_mul(a, b):
    """Hamilton product of quaternions (w, x, y, z) [4]."""
    w1, x1, y1, z1 = a[0], a[1], a[2], a[3]
    w2, x2, y2, z2 = b[0], b[1], b[2], b[3]
    return jnp.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                      w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _quat_axis(angle, axis: int):
    """The quaternion [4] of a turn by ``angle`` about coordinate axis ``axis`` (0 x, 2 z)."""
    half = 0.5 * jnp.asarray(angle, jnp.float32)
    return jnp.zeros(4).at[0].set(jnp.cos(half)).at[1 + axis].set(jnp.sin(half))


def _skew(v):
    return jnp.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def gyroscopic_correction(model: mjx.Model, data: mjx.Data, body: int, dofs=BOX_ANGULAR):
    """Torque [3] (box frame) that turns MJX's explicit gyroscopic update into a linearized
    backward-Euler one.

    MJX's implicitfast integrates the free box's gyroscopic term -w x (I w) explicitly, which
    gains energy at high spin (measured: x1.045 per second at 50 rad/s, x1.8 at 100 rad/s at
    120 Hz; then the spin runs away to NaN, as after a drop onto the floor). MuJoCo's C
    implicitfast treats it implicitly for standalone free bodies; this does the same by
    solving (I + h D) a = f, f = -w x (I w), D = d(w x I w)/dw = [w]x I - [I w]x, and
    applying I a - f on the box's rotational dofs (``dofs``: its free joint's angular
    velocity, in the body frame), so that MJX's explicit step I dw = h (f + torque) gives
    dw = h a. Contacts keep MJX's own treatment. Exact for the box's COM at its frame
    origin; with a COM offset the rotational block alone is treated (the offsets in use
    are a few cm). ``scripts/gyroscopic_drift.py`` (at commit 11f9db3) printed the figures above.
    """
    inertia = model.body_inertia[body]
    w = data.qvel[dofs]
    f = -jnp.cross(w, inertia * w)
    h = model.opt.timestep
    jac = _skew(w) * inertia[None, :] - _skew(inertia * w)
    acc = jnp.linalg.solve(jnp.diag(inertia) + h * jac, f)
    return inertia * acc - f


def pd_ctrl(q_ref, qd_ref, kp, kd):
    """Actuator input for PD tracking of (q_ref, qd_ref) with gains kp, kd [6] (traceable).

    The general actuators apply kp*ctrl - kp*q - kd*qd, so ctrl = q_ref + kd/kp qd_ref
    gives tau = kp (q_ref - q) + kd (qd_ref - qd); the -kd*qd part is integrated
    implicitly (implicitfast), which keeps the stiff gains stable at 120 Hz.
    """
    return q_ref + jnp.asarray(kd) / jnp.asarray(kp) * qd_ref


@functools.lru_cache(maxsize=8)
def get_scene(cfg: EnvConfig) -> Scene:
    """One compiled Scene per (hashable, frozen) EnvConfig."""
    return Scene(cfg)
