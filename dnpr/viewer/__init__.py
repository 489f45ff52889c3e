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

from dnpr.plots import plot_curves, plot_sweep  # noqa: F401  (re-exported)
from dnpr.viewer.html import (page_commands, embedded_commands, html, save_html,  # noqa: F401
                                screenshot)
from dnpr.viewer.plan_figures import orientation_error, plot_joints, plot_orientation_error  # noqa: F401
from dnpr.viewer.scene import BACKGROUND, close, replay, start_visualizer  # noqa: F401
from dnpr.viewer.frames import animation_frames  # noqa: F401
from dnpr.viewer.sources import scene_model, goal_rotations  # noqa: F401

__all__ = ["replay", "save_html", "html", "start_visualizer", "close", "plot_joints",
           "plot_orientation_error", "orientation_error", "plot_curves", "plot_sweep",
           "embedded_commands", "screenshot"]
