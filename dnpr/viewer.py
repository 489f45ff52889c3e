"""See a plan: a meshcat replay (live or one self-contained HTML file) and matplotlib plots.

    import dnpr
    from dnpr import viewer
    plan = dnpr.plan(dnpr.ObjectModel((0.1, 0.08, 0.06), 0.2, 0.5, 0.2), "pitch-90")
    outcome = dnpr.simulate(plan)
    vis = viewer.replay(outcome, plan=plan)          # live: open vis.url() in a browser
    viewer.save_html((plan, outcome), "replay.html")  # one file, opens with no server
    viewer.plot_joints(plan, "joints.png")
    viewer.plot_orientation_error(outcome, plan.target, "ori.png")

Command line: ``python -m dnpr replay plan.npz --html replay.html [--no-simulate]``.

What is drawn comes from the simulator's own MuJoCo model (``get_scene(EnvConfig()).mj_model``,
the model ``dnpr.simulate`` uses): every geom's type, size, colour and place in its body,
and the body poses from ``mujoco.mj_kinematics`` at each frame's joint angles. The box takes
the plan's object size (the simulator writes it into the box geom the same way). Meshcat has
no capsule, so a capsule is a cylinder with two spheres; the 6 m floor plane is drawn as a
1.5 m square patch at its height (z = -3 m, far below the arm: a dropped box lands there).

Sources accepted wherever a replay is made (``replay``, ``save_html``):

- an ``Outcome`` with ``plan=`` the Plan it came from: the arm follows the *simulated* joints
  ``outcome.q``, the box ``outcome.box_pos``/``box_rot`` (20 Hz knots; between knots the
  joints are interpolated linearly and the box position linearly, its rotation by slerp);
- a ``(plan, outcome)`` pair (either order), the same thing;
- a bare ``Plan`` (or the path of a saved plan .npz): the arm follows the *planned* joints,
  resampled from eq. (1) at the frame rate; the box is not simulated and is shown resting at
  its start pose, translucent;
- an ``Outcome`` alone: drawn with the model's default 10 cm box and no target ghost
  (a warning says so).

Where ``dnpr.simulate`` ran the plan on another object (``true_object=``), pass the same
``true_object=`` here: the box is drawn at its size.

The target is a translucent green ghost box: the target rotation (world frame, from the
box's world-aligned start) placed where the box would rest, centred, on the tray at its
final pose -- the pose the success test of ``dnpr.simulate`` compares the box with.

The animation runs in real time (``fps`` frames per second of plan time; ``fps`` must be a
multiple of the 20 Hz control rate) and plays once, holding the last frame; the meshcat
controls (top right, "Animations") replay or scrub it.
"""

from __future__ import annotations

import base64
import contextlib
import io
import os
import re
import warnings

import numpy as np

from dnpr.files import atomic_write
from dnpr.plots import plot_curves, plot_sweep  # noqa: F401  (re-exported)

ROOT = "dnpr"
FLOOR_PATCH = 1.5  # side of the drawn floor square [m]
GHOST_RGBA = (0.2, 0.8, 0.3, 0.35)
BACKGROUND = (0.96, 0.96, 0.96)  # plain light grey: the scene's colours stand out
CAMERA_TARGET = (0.15, -0.15, 0.35)  # world point the camera orbits [m]
CAMERA_OFFSET = (0.5, -0.62, 0.55)  # camera position from the target [m] (75 deg field of view)

_GEOM_PLANE, _GEOM_SPHERE, _GEOM_CAPSULE, _GEOM_ELLIPSOID, _GEOM_CYLINDER, _GEOM_BOX = 0, 2, 3, 4, 5, 6


# --------------------------------------------------------------------------- inputs
def _scene():
    """The shipped policy's scene (its base, home and target frame), as ``simulate``'s."""
    from dnpr.envs.physics import get_scene
    from dnpr.planning.api import shipped_env_config

    return get_scene(shipped_env_config())


def _model():
    return _scene().mj_model


def goal_rotations(target, tray_rot) -> np.ndarray:
    """The goal orientation [..., 3, 3] for the tray rotations ``tray_rot`` [..., 3, 3]: the
    target's rotation in the scene's target frame (turning with the tray by default)."""
    from dnpr import targets

    frame = np.asarray(_scene().target_frame(np.asarray(tray_rot, np.float32)), float)
    return frame @ targets.TARGET_ROTATION[targets.target_index(target)].astype(float)


def _finite(name, x):
    x = np.asarray(x, float)
    if not np.all(np.isfinite(x)):
        bad = np.argwhere(~np.isfinite(x.reshape(x.shape[0], -1)))[0, 0] if x.ndim else 0
        raise ValueError(f"{name} contains NaN or inf (first at row {bad}): "
                         "a diverged simulation or a corrupt plan cannot be replayed")
    return x


def _check_plan(plan):
    """A Plan checks its shapes, step and target when built (``Plan.__post_init__``); a
    NaN, which a plan may hold (a diverged policy), cannot be replayed."""
    for k in ("q", "qd", "qdd"):
        _finite(f"plan.{k}", getattr(plan, k))


def _check_outcome(outcome):
    shapes = {k: np.shape(getattr(outcome, k)) for k in ("q", "box_pos", "box_rot", "tray_pos", "tray_rot")}
    n = shapes["q"][0] if len(shapes["q"]) == 2 else -1
    want = {"q": (n, 6), "box_pos": (n, 3), "box_rot": (n, 3, 3), "tray_pos": (n, 3), "tray_rot": (n, 3, 3)}
    if n < 2 or shapes != want:
        batched = len(shapes["q"]) == 3
        raise ValueError(
            "outcome arrays have shapes " + ", ".join(f"{k} {v}" for k, v in shapes.items())
            + "; expected one unbatched Outcome with q [T+1, 6], box_pos [T+1, 3], box_rot [T+1, 3, 3]"
            + (" (a batched Outcome: pick one with jax.tree.map(lambda x: x[i], outcome))" if batched else ""))
    for k in want:
        _finite(f"outcome.{k}", getattr(outcome, k))


def _resolve(source, plan=None):
    """(plan or None, outcome or None) from any accepted source; raises on bad input."""
    from dnpr.planning.api import Outcome, Plan

    outcome = None
    if isinstance(source, (str, os.PathLike)):
        source = Plan.load(os.fspath(source))  # FileNotFoundError / ValueError naming the file
    if isinstance(source, (tuple, list)):
        if len(source) != 2:
            raise ValueError(f"a pair (plan, outcome) has two items, got {len(source)}")
        plans = [x for x in source if isinstance(x, Plan)]
        outs = [x for x in source if isinstance(x, Outcome)]
        if len(plans) != 1 or len(outs) != 1:
            raise ValueError("a pair must hold one dnpr Plan and one Outcome, got "
                             f"({type(source[0]).__name__}, {type(source[1]).__name__})")
        if plan is not None and plan is not plans[0]:
            raise ValueError("got a (plan, outcome) pair and a different plan=")
        plan, outcome = plans[0], outs[0]
    elif isinstance(source, Plan):
        if plan is not None and plan is not source:
            raise ValueError("got a Plan to replay and a different plan=")
        plan = source
    elif isinstance(source, Outcome):
        outcome = source
    else:
        raise ValueError(
            f"cannot replay a {type(source).__name__}: pass a dnpr Plan, an Outcome (with "
            "plan= the Plan it came from), a (plan, outcome) pair, or a plan .npz path")
    if plan is not None and not isinstance(plan, Plan):
        raise ValueError(f"plan= must be a dnpr Plan, got {type(plan).__name__}")
    if plan is not None:
        _check_plan(plan)
    if outcome is not None:
        _check_outcome(outcome)
        if plan is not None and np.shape(outcome.q)[0] != np.shape(plan.q)[0]:
            raise ValueError(f"the outcome has {np.shape(outcome.q)[0]} knots but the plan "
                             f"{np.shape(plan.q)[0]}: not the plan this outcome came from")
    return plan, outcome


# --------------------------------------------------------------------------- trajectory
def _quat_from_mat(R):
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, float).reshape(9))
    return q


def _mat_from_quat(q):
    import mujoco

    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(q, float))
    return R.reshape(3, 3)


def _slerp(q0, q1, u):
    d = float(np.dot(q0, q1))
    if d < 0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + u * (q1 - q0)
        return q / np.linalg.norm(q)
    th = np.arccos(d)
    return (np.sin((1 - u) * th) * q0 + np.sin(u * th) * q1) / np.sin(th)


def _interp_knots(t_knot, t, pos, rot):
    """Positions (linear) and rotations (slerp) at times t from knots at t_knot."""
    idx = np.clip(np.searchsorted(t_knot, t, side="right") - 1, 0, len(t_knot) - 2)
    u = np.clip((t - t_knot[idx]) / (t_knot[idx + 1] - t_knot[idx]), 0.0, 1.0)
    p = pos[idx] + u[:, None] * (pos[idx + 1] - pos[idx])
    quats = [_quat_from_mat(R) for R in rot]
    R = np.stack([_mat_from_quat(_slerp(quats[i], quats[i + 1], ui)) for i, ui in zip(idx, u)])
    return p, R


def _frames(plan, outcome, fps, model):
    """Frame times [F], joints [F, 6], box pose ([F, 3], [F, 3, 3]) and the final tray pose."""
    import mujoco

    dt = plan.dt if plan is not None else 0.05
    n = round(fps * dt)
    if n < 1 or abs(n - fps * dt) > 1e-6:
        raise ValueError(f"fps={fps} must be a whole multiple of the {1 / dt:g} Hz control rate")
    data = mujoco.MjData(model)
    site = model.site("tray_top").id
    if outcome is not None:
        q_k = np.asarray(outcome.q, float)
        T = q_k.shape[0] - 1
        t_knot = np.arange(T + 1) * dt
        t = np.arange(T * n + 1) / fps
        q = np.stack([np.interp(t, t_knot, q_k[:, j]) for j in range(6)], -1)
        box_p, box_R = _interp_knots(t_knot, t, np.asarray(outcome.box_pos, float),
                                     np.asarray(outcome.box_rot, float))
        tray_end = (np.asarray(outcome.tray_pos[-1], float), np.asarray(outcome.tray_rot[-1], float))
        return t, q, (box_p, box_R), tray_end, True
    t, q, _, _ = plan.resample(fps)
    q = np.asarray(q, float)

    def tray(qj):
        data.qpos[:6] = qj
        mujoco.mj_kinematics(model, data)
        return np.array(data.site_xpos[site]), np.array(data.site_xmat[site]).reshape(3, 3)

    # the box at its start pose, centred on the tray (physics.Scene.initial_box_pose)
    from dnpr.envs.physics import make_params

    start, quat = (np.asarray(x, float) for x in _scene().initial_box_pose(
        make_params(plan.object.size, plan.object.mass, plan.object.friction,
                    plan.object.restitution, plan.q5)))
    R_start = np.zeros(9)
    mujoco.mju_quat2Mat(R_start, quat)
    box_p = np.repeat(start[None], len(t), 0)
    box_R = np.repeat(R_start.reshape(1, 3, 3), len(t), 0)
    return np.asarray(t), q, (box_p, box_R), tray(q[-1]), False


# --------------------------------------------------------------------------- drawing
def _hex(rgba):
    r, g, b = (int(round(255 * float(np.clip(c, 0, 1)))) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


def _material(rgba, opacity=None):
    import meshcat.geometry as g

    a = float(rgba[3]) if opacity is None else opacity
    return g.MeshLambertMaterial(color=_hex(rgba), opacity=a, transparent=a < 1.0)


def _tf(pos=(0, 0, 0), R=np.eye(3)):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = pos
    return T


_Y_TO_Z = _tf(R=np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]))  # three.js cylinders lie along y


def _draw_geom(node, model, g, size_override=None, opacity=None):
    """Draw geom g of ``model`` under ``node`` (placed in its body frame)."""
    import meshcat.geometry as mg

    typ, size, rgba = int(model.geom_type[g]), np.array(model.geom_size[g], float), model.geom_rgba[g]
    if size_override is not None:
        size = np.asarray(size_override, float)
    node.set_transform(_tf(model.geom_pos[g], _mat_from_quat(model.geom_quat[g])))
    mat = _material(rgba, opacity)
    if typ == _GEOM_BOX:
        node.set_object(mg.Box(2 * size), mat)
    elif typ == _GEOM_SPHERE:
        node.set_object(mg.Sphere(size[0]), mat)
    elif typ == _GEOM_ELLIPSOID:
        node.set_object(mg.Ellipsoid(size[:3]), mat)
    elif typ in (_GEOM_CYLINDER, _GEOM_CAPSULE):
        node["shaft"].set_object(mg.Cylinder(2 * size[1], size[0]), mat)
        node["shaft"].set_transform(_Y_TO_Z)
        if typ == _GEOM_CAPSULE:
            for end, z in (("cap0", -size[1]), ("cap1", size[1])):
                node[end].set_object(mg.Sphere(size[0]), mat)
                node[end].set_transform(_tf((0, 0, z)))
    elif typ == _GEOM_PLANE:  # a modest patch, its top surface at the plane
        side = min(FLOOR_PATCH, 2 * size[0] if size[0] > 0 else FLOOR_PATCH)
        node["patch"].set_object(mg.Box([side, side, 0.02]), mat)
        node["patch"].set_transform(_tf((0, 0, -0.01)))
    else:
        warnings.warn(f"geom {model.geom(g).name or g} of MuJoCo type {typ} is not drawn")


def _set_camera(vis):
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    vis["/Background"].set_property("top_color", list(BACKGROUND))
    vis["/Background"].set_property("bottom_color", list(BACKGROUND))
    vis["/Cameras/default"].set_transform(_tf(CAMERA_TARGET))
    x, y, z = CAMERA_OFFSET  # the camera object sits in meshcat's y-up "rotated" frame
    vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])


def start_visualizer():
    """A meshcat Visualizer with its own zmq/web server subprocess; returns at once (no wait)."""
    import meshcat

    return meshcat.Visualizer()


def close(vis) -> None:
    """Stop the server subprocess that ``vis`` started (meshcat has no working close)."""
    proc = getattr(vis.window, "server_proc", None)
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait()
    sock = getattr(vis.window, "zmq_socket", None)
    if sock is not None:
        sock.close(linger=0)


def _warn_no_plan(plan, true_object=None):
    if plan is None:
        size = "the model's default size" if true_object is None else "true_object's size"
        warnings.warn(f"an Outcome without plan=: the box is drawn at {size} and the target "
                      "ghost is left out (pass plan= the Plan it came from)", stacklevel=3)


def replay(source, vis=None, plan=None, fps: int = 60, play: bool = True, camera: bool = True,
           until: float | None = None, true_object=None):
    """Draw the scene in meshcat and animate ``source`` in real time; returns the Visualizer.

    ``source``: an Outcome (pass ``plan=`` the Plan it came from, for the box size and the
    target), a ``(plan, outcome)`` pair, a Plan, or a plan .npz path (module docstring).
    ``vis``: a meshcat Visualizer to draw into (its ``dnpr`` subtree is replaced); None starts
    one with its own server subprocess and does not wait for a browser: open ``vis.url()``
    (or ``vis.jupyter_cell()`` in a notebook); ``dnpr.viewer.close(vis)`` stops that server.
    ``fps``: animation frames per second of plan time (a multiple of 20). ``play``: start
    the animation at once (it plays once and holds the last frame). ``camera``: frame the
    arm, plain background, meshcat grid and axes hidden. ``until``: end the animation at
    this plan time [s] and hold that frame (a still of one moment; the target ghost stays
    where the whole plan ends). ``true_object``: the ObjectModel simulated, where
    ``dnpr.simulate`` was given ``true_object=`` (default: the plan's object); sets the size
    of the box drawn.

    Raises ValueError for anything but a plan/outcome, or NaN/inf in a trajectory, and
    FileNotFoundError for a missing plan file.
    """
    plan, outcome = _resolve(source, plan)
    _warn_no_plan(plan, true_object)
    own = vis is None
    if own:
        vis = start_visualizer()
    try:
        _draw(vis, plan, outcome, fps, play, camera, until, _box_size(plan, true_object))
    except BaseException:
        if own:
            close(vis)
        raise
    return vis


def _check_until(until):
    if until is not None and not (np.isfinite(until) and until >= 0):
        raise ValueError(f"until must be a plan time >= 0 [s], got {until}")


def _box_size(plan, true_object):
    """Full edges [3] of the box to draw, or None for the model's default."""
    from dnpr.planning.objects import ObjectModel

    if true_object is not None:
        if not isinstance(true_object, ObjectModel):
            raise ValueError(f"true_object= must be a dnpr ObjectModel, got {type(true_object).__name__}")
        return np.asarray(true_object.size, float)
    return None if plan is None else np.asarray(plan.object.size, float)


def _draw(vis, plan, outcome, fps, play, camera, until=None, box_size=None):
    import meshcat.animation as ma
    import meshcat.geometry as mg

    from dnpr import targets

    model = _model()
    t, q, (box_p, box_R), (tray_p, tray_R), simulated = _frames(plan, outcome, fps, model)
    if box_size is None:
        box_size = 2 * np.array(model.geom_size[model.geom("box").id], float)
    if until is not None:
        _check_until(until)
        keep = t <= until + 1e-9
        t, q, box_p, box_R = t[keep], q[keep], box_p[keep], box_R[keep]

    root = vis[ROOT]
    root.delete()
    if camera:
        _set_camera(vis)

    box_body = model.body("box").id
    bodies = {}
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        name = model.body(b).name or f"body{b}"
        bodies.setdefault(b, name)
        gname = model.geom(g).name or f"geom{g}"
        if b == box_body:
            _draw_geom(root["bodies"][name][gname], model, g, size_override=box_size / 2,
                       opacity=None if simulated else 0.5)
        else:
            _draw_geom(root["bodies"][name][gname], model, g)

    if plan is not None:  # the target ghost at the final tray's resting place
        R_goal = goal_rotations(plan.target, tray_R)
        normal = tray_R[:, 2]
        lift = 0.5 * np.sum(np.abs(normal @ R_goal) * box_size)
        ghost = root["target"]
        ghost.set_object(mg.Box(box_size), _material(GHOST_RGBA))
        ghost.set_transform(_tf(tray_p + normal * lift, R_goal))

    # body poses per frame: mujoco's kinematics at the frame's joints; the box from its track
    import mujoco

    from dnpr.envs.physics import ARM_DOF, BOX_QPOS

    data = mujoco.MjData(model)
    poses = np.zeros((len(t), model.nbody, 4, 4))
    for f in range(len(t)):
        data.qpos[:ARM_DOF] = q[f]
        data.qpos[BOX_QPOS] = np.concatenate([box_p[f], _quat_from_mat(box_R[f])])
        mujoco.mj_kinematics(model, data)
        poses[f, :, :3, :3] = np.asarray(data.xmat).reshape(-1, 3, 3)
        poses[f, :, :3, 3] = data.xpos
        poses[f, :, 3, 3] = 1.0
    moving = [b for b in bodies if not np.allclose(poses[:, b], poses[0, b], atol=1e-9)]
    for b, name in bodies.items():
        root["bodies"][name].set_transform(poses[0, b])
    anim = ma.Animation(default_framerate=fps)
    for f in range(len(t)):
        with anim.at_frame(root, f) as frame:
            for b in moving:
                frame["bodies"][bodies[b]].set_transform(poses[f, b])
    if moving:
        vis.set_animation(anim, play=play, repetitions=1)
    return vis


# --------------------------------------------------------------------------- files
def html(source, plan=None, fps: int = 60, until: float | None = None, true_object=None) -> str:
    """The replay of ``source`` (as ``replay`` takes it) as one self-contained HTML page."""
    plan, outcome = _resolve(source, plan)  # validate before starting a server
    _warn_no_plan(plan, true_object)
    return _html(plan, outcome, fps, until, _box_size(plan, true_object))


def _html(plan, outcome, fps, until=None, box_size=None):
    model = _model()
    _frames(plan, outcome, fps, model)  # bad fps or until: raise before starting a server
    _check_until(until)
    with contextlib.redirect_stdout(io.StringIO()):  # a private server: no URL to print
        vis = start_visualizer()
    try:
        _draw(vis, plan, outcome, fps, True, True, until, box_size)
        page = vis.static_html()
    finally:
        close(vis)
    if (until is None or until * fps >= 1) and "set_animation" not in _decoded_types(page):
        raise RuntimeError("meshcat returned a page without the replay's animation")
    return page


def save_html(source, path: str, plan=None, fps: int = 60, until: float | None = None,
              true_object=None) -> str:
    """Write the replay of ``source`` (as ``replay`` takes it) to ONE self-contained HTML file.

    The file carries meshcat's viewer (three.js inline), the scene and the animation; it
    opens in a browser from disk with no server and no network. ``fps``, ``until``,
    ``true_object``: as for ``replay``. Written atomically (a temp
    file beside ``path``, then a rename): on any error nothing is written, and an existing
    file is only ever replaced by a complete one. Returns the absolute path.
    """
    plan, outcome = _resolve(source, plan)
    _warn_no_plan(plan, true_object)
    folder = os.path.dirname(os.path.abspath(os.fspath(path)))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"no directory {folder} to write {os.path.basename(path)} into")
    page = _html(plan, outcome, fps, until, _box_size(plan, true_object))

    def write(tmp):
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(page)

    return atomic_write(path, write)


_BLOB = re.compile(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)')


def _commands(page: str) -> list[dict]:
    """The meshcat commands (base64 msgpack blobs) embedded in a static page, decoded."""
    import umsgpack

    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in _BLOB.findall(page)]


def _decoded_types(page: str) -> set[str]:
    return {c.get("type", "") for c in _commands(page)}


def embedded_commands(path: str) -> list[dict]:
    """The meshcat commands (decoded dicts) embedded in a saved replay HTML file."""
    with open(path, encoding="utf-8") as f:
        return _commands(f.read())


# --------------------------------------------------------------------------- plots
def _figure(**kw):
    """A matplotlib Figure on the Agg canvas: no pyplot state, no GUI, notebook backend kept."""
    from matplotlib.figure import Figure

    return Figure(**kw)


def _save_fig(fig, path, dpi=110):
    return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))


def plot_joints(plan, path: str, hz: float = 120) -> str:
    """q, qd, qdd of the 6 joints against time (resampled at ``hz`` from eq. (1)) -> PNG path.

    The UR5e joint speed limit (+-pi rad/s, ``dnpr.control.UR5E_MAX_JOINT_SPEED``) is drawn
    on the velocity panel.
    """
    from dnpr import control
    from dnpr.envs.ur5e import JOINT_NAMES

    plan, _ = _resolve(plan)
    if plan is None:
        raise ValueError("plot_joints takes a Plan (an Outcome does not carry accelerations)")
    t, q, qd, qdd = plan.resample(hz)
    fig = _figure(figsize=(8, 7.5))
    axes = fig.subplots(3, 1, sharex=True)
    vmax = float(control.UR5E_MAX_JOINT_SPEED)
    for ax, y, label in zip(axes, (q, qd, qdd), ("q [rad]", "qd [rad/s]", "qdd [rad/s$^2$]")):
        for j in range(6):
            ax.plot(t, y[:, j], lw=1.1, label=JOINT_NAMES[j])
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for s in (1, -1):
        axes[1].axhline(s * vmax, color="k", ls="--", lw=1.0,
                        label="UR5e speed limit" if s > 0 else None)
    fig.suptitle(f"plan for {plan.target}: joints at {hz:g} Hz (eq. 1)", fontsize=10)
    handles, labels = axes[1].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, ncol=7, loc="upper center", bbox_to_anchor=(0.5, 0.96))
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return _save_fig(fig, path)


def orientation_error(outcome, target) -> np.ndarray:
    """Angle [rad] from the box rotation to the target's, at every 20 Hz knot."""
    R_goal = goal_rotations(target, outcome.tray_rot)
    R = np.asarray(outcome.box_rot, float)
    cos = (np.einsum("tij,tij->t", R, R_goal) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def plot_orientation_error(outcome, target, path: str, dt: float = 0.05) -> str:
    """Angle between the box and the target orientation over time -> PNG path.

    ``target``: a target name or index, or the Plan (its target and step are used). The
    success threshold (each of the box's z and y axes within 60 degrees) is drawn.
    """
    from dnpr.config import RewardConfig
    from dnpr.planning.api import Plan

    if isinstance(target, Plan):
        target, dt = target.target, target.dt
    _, outcome = _resolve(outcome)
    if outcome is None:
        raise ValueError("plot_orientation_error takes an Outcome (a Plan has no box motion)")
    err = np.degrees(orientation_error(outcome, target))
    t = np.arange(len(err)) * dt
    thr = np.degrees(np.arccos(RewardConfig().axis_cos_threshold))
    fig = _figure(figsize=(7, 3.2))
    ax = fig.subplots()
    ax.plot(t, err, lw=1.4, color="tab:orange", label="box to target")
    ax.axhline(thr, color="k", ls="--", lw=1.0, label=f"success threshold ({thr:.0f} deg)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("orientation error [deg]")
    ax.set_ylim(0, 185)
    ax.set_title(f"angle to {target}", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save_fig(fig, path)


# --------------------------------------------------------------------------- command line
def main(argv=None) -> int:
    """``python -m dnpr replay PLAN.npz --html replay.html [--no-simulate] [--joints PNG]``
    (the command lives in ``dnpr.cli``); returns its exit status."""
    from dnpr.cli import replay as replay_command

    return replay_command(argv)


__all__ = ["replay", "save_html", "html", "start_visualizer", "close", "plot_joints",
           "plot_orientation_error", "orientation_error", "plot_curves", "plot_sweep", "embedded_commands", "main"]


if __name__ == "__main__":
    main()
