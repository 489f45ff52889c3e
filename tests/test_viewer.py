"""The meshcat replay viewer and its plots: headless, CPU, one shared simulate call.

The browser test renders a saved replay in headless Chromium (software WebGL, network cut
off) and checks the screenshot shows the scene; it is skipped only where Chromium is not
installed (Debian package ``chromium``).
"""

import dataclasses
import os
import shutil
import tempfile
import time

import numpy as np
import pytest

import dnpr
from dnpr import viewer

BOX = dnpr.ObjectModel((0.1, 0.08, 0.06), 0.2, 0.5, 0.2)
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def plan():
    return dnpr.plan(BOX, "pitch-90")


@pytest.fixture(scope="module")
def outcome(plan):
    return dnpr.simulate(plan)  # the one simulate call of this file (~35 s compile on a CPU)


def _animation(cmds):
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    return {a["path"].split("/")[-1]: {t["name"].lstrip("."): np.array([k["value"] for k in t["keys"]])
                                       for t in a["clip"]["tracks"]}
            for a in anim["animations"]}, anim


def _quat_xyzw_to_mat(q):
    import mujoco

    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.array([q[3], q[0], q[1], q[2]], float))
    return R.reshape(3, 3)


def test_replay_starts_its_own_server_without_blocking(plan, outcome):
    t0 = time.perf_counter()
    vis = viewer.replay(outcome, plan=plan)
    try:
        assert time.perf_counter() - t0 < 30, "replay must not wait for a browser"
        proc = vis.window.server_proc
        assert proc is not None and proc.poll() is None
        assert vis.url().startswith("http://")
        page = vis.static_html()
    finally:
        viewer.close(vis)
    assert proc.poll() is not None, "close() stops the server it started"
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "p.html")
        with open(path, "w") as f:
            f.write(page)
        cmds = viewer.embedded_commands(path)
    tracks, anim = _animation(cmds)
    assert set(tracks) == {"link1", "link2", "link3", "link4", "link5", "link6", "tray", "box"}
    assert anim["options"]["play"] and anim["animations"][0]["clip"]["fps"] == 60
    # real time: 60 frames/s of plan time, a 20 Hz knot every 3rd frame
    n = plan.qdd.shape[0]
    assert len(tracks["box"]["position"]) == 3 * n + 1
    # what is drawn is what was simulated: box track = outcome.box_pos/box_rot at the knots,
    # and the tray body drawn from the simulated joints carries the simulated tray site
    np.testing.assert_allclose(tracks["box"]["position"][::3], outcome.box_pos, atol=1e-5)
    for k in (0, n // 2, n):
        np.testing.assert_allclose(_quat_xyzw_to_mat(tracks["box"]["quaternion"][3 * k]),
                                   outcome.box_rot[k], atol=1e-4)
    m = viewer.scene_model()
    site = m.site("tray_top")
    for k, tol in ((0, 1e-5), (n // 3, 1e-5), (n, 1e-5)):
        R = _quat_xyzw_to_mat(tracks["tray"]["quaternion"][3 * k])
        p = tracks["tray"]["position"][3 * k] + R @ m.site_pos[site.id]
        np.testing.assert_allclose(p, outcome.tray_pos[k], atol=tol)
    # every model geom is drawn (capsules as a cylinder + two spheres), the floor as a patch
    objects = [c for c in cmds if c["type"] == "set_object"]
    kinds = [c["object"]["geometries"][0]["type"] for c in objects]
    assert kinds.count("SphereGeometry") == 2 * int(np.sum(m.geom_type == 3))
    patch = [c for c in objects if c["path"].endswith("floor/patch")][0]["object"]["geometries"][0]
    assert patch["width"] <= 2.0 and patch["height"] <= 2.0
    ghost = [c for c in objects if c["path"].endswith("dnpr/target")][0]
    assert ghost["object"]["materials"][0]["transparent"]


def test_replay_of_a_bare_plan_moves_the_arm_and_rests_the_box(plan, outcome):
    vis = viewer.replay(plan, fps=20)
    try:
        page = vis.static_html()
        with pytest.warns(UserWarning, match="default size"):  # an Outcome without its plan
            assert viewer.replay(outcome, vis=vis) is vis  # redraws into a given Visualizer
    finally:
        viewer.close(vis)
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "p.html")
        open(path, "w").write(page)
        tracks, _ = _animation(viewer.embedded_commands(path))
    assert "box" not in tracks, "an unsimulated box stays at its start pose"
    # link6 at the last knot: mujoco kinematics of plan.q[-1]
    import mujoco

    m = viewer.scene_model()
    d = mujoco.MjData(m)
    d.qpos[:6] = plan.q[-1]
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(tracks["link6"]["position"][-1], d.xpos[m.body("link6").id], atol=1e-5)


def test_save_html_is_one_self_contained_file_with_the_animation(plan, outcome, tmp_path):
    path = viewer.save_html((plan, outcome), str(tmp_path / "replay.html"))
    assert os.listdir(tmp_path) == ["replay.html"], "no temp file left beside it"
    page = open(path, encoding="utf-8").read()
    assert "MeshCat.Viewer" in page and "handle_command_bytearray" in page
    assert "<script src" not in page and "<link" not in page, "three.js/meshcat must be inline"
    cmds = viewer.embedded_commands(path)
    tracks, _ = _animation(cmds)
    assert "box" in tracks and len(tracks["link1"]["position"]) == 3 * plan.qdd.shape[0] + 1
    box = [c for c in cmds if c["type"] == "set_object" and c["path"].endswith("box/box")]
    dims = box[0]["object"]["geometries"][0]
    assert (dims["width"], dims["height"], dims["depth"]) == pytest.approx(BOX.size)
    # the object simulated, where dnpr.simulate got true_object=, sets the size drawn
    other = dnpr.ObjectModel((0.12, 0.1, 0.04), 0.3, 0.5, 0.0)
    cmds = viewer.page_commands(viewer.html(outcome, plan=plan, true_object=other))
    box = [c for c in cmds if c["type"] == "set_object" and c["path"].endswith("box/box")]
    dims = box[0]["object"]["geometries"][0]
    assert (dims["width"], dims["height"], dims["depth"]) == pytest.approx(other.size)


def _nan_plan(plan):
    q = plan.q.copy()
    q[7, 2] = np.nan
    return dataclasses.replace(plan, q=q)


def test_bad_inputs_raise_named_errors_and_leave_no_file(plan, outcome, tmp_path):
    out = tmp_path / "r.html"
    nan_box = outcome.replace(box_pos=np.where(np.arange(outcome.box_pos.shape[0])[:, None] == 9,
                                               np.nan, outcome.box_pos))
    cases = [
        ({"q": [0.0]}, ValueError, "cannot replay a dict"),
        (None, ValueError, "cannot replay a NoneType"),
        (42, ValueError, "cannot replay a int"),
        (_nan_plan(plan), ValueError, r"plan\.q contains NaN"),
        ((plan, nan_box), ValueError, r"outcome\.box_pos contains NaN"),
        (str(tmp_path / "missing.npz"), FileNotFoundError, "no file at .*a dnpr plan"),
        ((plan, plan), ValueError, "one dnpr Plan and one Outcome"),
    ]
    for src, err, msg in cases:
        with pytest.raises(err, match=msg):
            viewer.save_html(src, str(out))
        assert not out.exists()
        assert os.listdir(tmp_path) == []
    with pytest.raises(FileNotFoundError, match="no directory"):
        viewer.save_html(plan, str(tmp_path / "nodir" / "r.html"))
    with pytest.raises(ValueError, match="fps"):
        viewer.save_html(plan, str(out), fps=25)
    with pytest.raises(ValueError, match="until"):
        viewer.save_html(plan, str(out), until=-1.0)
    with pytest.raises(ValueError, match="plan= must be a dnpr Plan"):
        viewer.save_html(outcome, str(out), plan="plan.npz")
    # an existing file is only replaced by a complete one
    out.write_text("old")
    with pytest.raises(ValueError):
        viewer.save_html(_nan_plan(plan), str(out))
    assert out.read_text() == "old" and os.listdir(tmp_path) == ["r.html"]
    with pytest.raises(ValueError, match="NaN"):
        viewer.replay(_nan_plan(plan))


def test_plots_write_pngs(plan, outcome, tmp_path):
    j = viewer.plot_joints(plan, str(tmp_path / "joints.png"))
    o = viewer.plot_orientation_error(outcome, plan.target, str(tmp_path / "ori.png"))
    for p in (j, o):
        with open(p, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
        assert os.path.getsize(p) > 10_000
    with open(viewer.plot_joints(plan, str(tmp_path / "joints.pdf")), "rb") as f:
        assert f.read(5) == b"%PDF-"  # the suffix the command line accepts is the format
    err = viewer.orientation_error(outcome, plan.target)
    assert err.shape == (plan.q.shape[0],)
    np.testing.assert_allclose(err[-1], outcome.ori_error, atol=1e-3)
    assert err[0] == pytest.approx(np.pi / 2, abs=1e-3)  # pitch-90 from the world-aligned start
    from dnpr import plots

    assert viewer.plot_curves is plots.plot_curves  # learning curves: re-exported, not copied
    # per-target curves are smoothed over the last n updates, skipping updates with no episode
    v = np.array([1.0, np.nan, 3.0, 5.0, np.nan, 7.0])
    np.testing.assert_allclose(plots.running_mean(v, 2), [1, 1, 3, 4, 5, 7])
    assert np.isnan(plots.running_mean(np.array([np.nan, 2.0]), 1)[0])
    # episode statistics: weighted by the episodes that ended, the warm-up after a resume out
    m = {"update": np.arange(1.0, 7.0), "warmup": np.array([1, 0, 0, 1, 0, 0.0]),
         "episodes": np.array([5, 10, 30, 2, 90, 10.0]), "lr": np.ones(6),
         "episode_success": np.array([0, 0.5, 1, 0, 0.9, 0.1]), "env/ori": np.full(6, 0.5)}
    s = plots.settled(m)
    assert np.isnan(s["episode_success"][3]) and np.isnan(s["env/ori"][0]) and s["lr"][0] == 1
    np.testing.assert_allclose(plots.smoothed(s, "episode_success", 3)[[2, 5]],
                               [(5 + 30) / 40, (81 + 1) / 100])
    np.testing.assert_allclose(plots.smoothed(s, "env/ori", 3)[-1], 0.5)


def test_replay_command_writes_the_replay_of_a_saved_plan(plan, outcome, tmp_path, capsys):
    from dnpr import cli

    path = plan.save(str(tmp_path / "plan.npz"))
    cli.main(["replay", path, "--html", str(tmp_path / "replay.html"), "--no-simulate",
              "--joints", str(tmp_path / "j.png")])
    assert "replay:" in capsys.readouterr().out
    assert (tmp_path / "replay.html").stat().st_size > 500_000 and (tmp_path / "j.png").exists()
    with pytest.raises(SystemExit, match="no file at .*a dnpr plan"):
        cli.main(["replay", str(tmp_path / "nope.npz"), "--html", str(tmp_path / "x.html")])
    assert not (tmp_path / "x.html").exists()


def _screenshot(html_path, png, budget_ms=None, timeout_ms=None):
    """``viewer.screenshot`` (headless Chromium), read back as an RGB array."""
    r = viewer.screenshot(html_path, png, CHROMIUM, budget_ms, timeout_ms)
    assert os.path.exists(png), f"chromium wrote no screenshot:\n{r.stderr[-2000:]}"
    from PIL import Image

    return np.asarray(Image.open(png).convert("RGB")).astype(int)


def _colours(img):
    """Pixel counts by hue: the box (orange), the arm (blue), the target ghost (green)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return {"orange": int(np.sum((r > g + 50) & (g > b + 30))),
            "blue": int(np.sum((b > r + 60) & (b > g + 20))),
            "green": int(np.sum((g > r + 40) & (g > b + 40)))}


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")
def test_saved_html_renders_the_scene_in_headless_chromium(plan, outcome, tmp_path):
    # the animated bare plan: which frame is on screen depends on how fast the page loaded
    # (arm 5k-34k px over four screenshots, once the ghost hidden behind it)
    img = _screenshot(viewer.save_html(plan, str(tmp_path / "plan.html")), str(tmp_path / "a.png"), 200)
    bg = np.array(viewer.BACKGROUND) * 255
    assert np.sum(np.abs(img - bg).max(-1) < 8) > 0.5 * img.shape[0] * img.shape[1], "mostly background"
    assert _colours(img)["blue"] > 2000
    # the bare plan held at its first frame: translucent box on the tray, arm, target ghost
    img = _screenshot(viewer.save_html(plan, str(tmp_path / "still.html"), until=0.0),
                      str(tmp_path / "s.png"), timeout_ms=15000)
    c = _colours(img)
    assert c["orange"] > 300 and c["blue"] > 2000 and c["green"] > 300, c
    # the simulated replay held at its first frame (until=0), so the frame on screen does not
    # depend on how fast the page loaded (the animated page's does: arm 5k-34k px, box 0-3k
    # px over four screenshots, and once the arm hid the ghost): the arm and the box, opaque
    # now; the ghost (checked above) sits where the tray ends, here behind the box's start
    img = _screenshot(viewer.save_html((plan, outcome), str(tmp_path / "sim.html"), until=0.0),
                      str(tmp_path / "b.png"), timeout_ms=15000)
    c = _colours(img)
    assert c["orange"] > 2000 and c["blue"] > 2000, c
