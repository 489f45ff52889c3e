"""Drawing the simulator's MuJoCo model in meshcat, and the live replay (``replay``)."""

from __future__ import annotations

import warnings

import numpy as np

from dnpr.viewer.frames import animation_frames, mat_from_quat, quat_from_mat
from dnpr.viewer.sources import (drawn_box_size, check_until, scene_model, resolve_source, scene_for,
                                 warn_no_plan, goal_rotations)
from dnpr.envs.physics import ARM_DOF, BOX_QPOS

ROOT = "dnpr"
FLOOR_PATCH = 1.5  # side of the drawn floor square [m]
GHOST_RGBA = (0.2, 0.8, 0.3, 0.35)
BACKGROUND = (0.96, 0.96, 0.96)  # plain light grey: the scene's colours stand out
# The camera, for an arm that reaches along -Y (turned with the scene's reach direction):
CAMERA_FROM_TRAY = (-0.243, 0.103, -0.076)  # the point it orbits, from the tray at home [m]
CAMERA_OFFSET = (0.5, -0.62, 0.55)  # camera position from that point [m] (75 deg field of view)

_GEOM_PLANE, _GEOM_SPHERE, _GEOM_CAPSULE, _GEOM_ELLIPSOID, _GEOM_CYLINDER, _GEOM_BOX = (
    0, 2, 3, 4, 5, 6)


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
    node.set_transform(_tf(model.geom_pos[g], mat_from_quat(model.geom_quat[g])))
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


def _set_camera(vis, plan=None):
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    vis["/Background"].set_property("top_color", list(BACKGROUND))
    vis["/Background"].set_property("bottom_color", list(BACKGROUND))
    vis["/Cameras/default"].set_transform(_tf(*_camera_pose(plan)))
    x, y, z = CAMERA_OFFSET  # the camera object sits in meshcat's y-up "rotated" frame
    vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])


def _camera_pose(plan=None):
    """(point the camera orbits [3], its frame's rotation [3, 3]): CAMERA_FROM_TRAY and
    CAMERA_OFFSET turned from an arm reaching along -Y to the scene's reach direction
    (base yaw + shoulder pan), from the tray's home position at q5 = 0."""
    scene = scene_for(plan)
    yaw = scene.cfg.base_yaw + scene.cfg.home[0] - np.pi / 2
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    tray = np.asarray(scene.home_tray_pose(0.0)[0], float)
    return tray + R @ np.asarray(CAMERA_FROM_TRAY), R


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


def replay(source, vis=None, plan=None, fps: int = 60, play: bool = True, camera: bool = True,
           until: float | None = None, true_object=None):
    """Draw the scene in meshcat and animate ``source`` in real time; returns the Visualizer.

    ``source``: an Outcome (pass ``plan=`` the Plan it came from, for the box size and the
    target), a ``(plan, outcome)`` pair, a Plan, or a plan .npz path (``dnpr.viewer``'s
    docstring).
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
    plan, outcome = resolve_source(source, plan)
    warn_no_plan(plan, true_object)
    own = vis is None
    if own:
        vis = start_visualizer()
    try:
        draw_scene(vis, plan, outcome, fps, play, camera, until, drawn_box_size(plan, true_object))
    except BaseException:
        if own:
            close(vis)
        raise
    return vis


def draw_scene(vis, plan, outcome, fps, play, camera, until=None, box_size=None):
    import meshcat.animation as ma
    import meshcat.geometry as mg

    model = scene_model(plan)
    t, q, (box_p, box_R), (tray_p, tray_R), simulated = animation_frames(plan, outcome, fps, model)
    if box_size is None:
        box_size = 2 * np.array(model.geom_size[model.geom("box").id], float)
    if until is not None:
        check_until(until)
        keep = t <= until + 1e-9
        t, q, box_p, box_R = t[keep], q[keep], box_p[keep], box_R[keep]

    root = vis[ROOT]
    root.delete()
    if camera:
        _set_camera(vis, plan)

    box_body = model.body("box").id
    bodies = {}
    for g in range(model.ngeom):
        if model.geom_rgba[g][3] == 0:  # MuJoCo's invisible geoms (the tray's collision slab)
            continue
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
        R_goal = goal_rotations(plan.target, tray_R, plan)
        normal = tray_R[:, 2]
        lift = 0.5 * np.sum(np.abs(normal @ R_goal) * box_size)
        ghost = root["target"]
        ghost.set_object(mg.Box(box_size), _material(GHOST_RGBA))
        ghost.set_transform(_tf(tray_p + normal * lift, R_goal))

    # body poses per frame: mujoco's kinematics at the frame's joints; the box from its track
    import mujoco


    data = mujoco.MjData(model)
    poses = np.zeros((len(t), model.nbody, 4, 4))
    for f in range(len(t)):
        data.qpos[:ARM_DOF] = q[f]
        data.qpos[BOX_QPOS] = np.concatenate([box_p[f], quat_from_mat(box_R[f])])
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
