"""A recorded trial replayed in 3D: one self-contained HTML file.

The scene is meshcat's three.js viewer (``pip install 'wbmpc[replay]'``) with everything in the
file: the viewer's script, the robot's collision geometry (placed by pinocchio's
``MeshcatVisualizer``), every obstacle of the config (primitives, meshes and their convex
parts, a point cloud's occupied voxels as one mesh), the reference, the end-effector trail (it
grows with time), and one animation of every link, the end effector and the closest pair at the
trial's motion-log rate (``recording.motion_hz``, from t = 0 to the end of the tail). The
closest pair is the closest over the arm-base, arm-arm and robot-obstacle pairs. It opens from
disk: no server, no network.

The page shows the time, the position and rotation error against the reference and the
clearance with its closest pair, and has play / pause, a time slider with the scored window
marked under it, and a speed choice (meshcat's own panel, top right, orbits and pans the
camera). A page of several trials has a trial picker. Scripts and tests use
``window.wbmpcReplay``: ``ready``, ``duration`` [s], ``seek(t)``, ``time()``, ``play()``,
``pause()``, ``eePosition()`` (world frame [m], read back from the scene), ``trailLength()``
(points of the trail drawn), ``hasObject(path)``, ``trials`` and ``trial`` (the picker's).
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import RobotModelError, WbmpcError
from ..model.robot import Robot
from ..model.self_distances import SelfDistances
from .builders import build_reference, build_robot, build_scene
from .config import ExperimentConfig
from .record_store import RecordStore, decode_motion, write_text_atomic
from .statistics import tracking_errors

__all__ = ["ReplayError", "replay_html", "select_records", "write_replays", "MISSING_VIEWER"]

MISSING_VIEWER = ("the 3D replay needs meshcat's viewer: pip install 'wbmpc[replay]' "
                  "(or pip install meshcat msgpack)")


class ReplayError(WbmpcError):
    """A run folder or a record that cannot be replayed (the message says why)."""


class _CollectingWindow:
    """Stands in for meshcat's ZMQ window: keeps every command, packed, in order. Floats are
    packed as float32 (1e-7 relative: 0.1 um at 1 m), half the bytes of meshcat's float64, so
    the page is smaller and opens faster. The packer is msgpack's compiled one (the bytes
    meshcat's pure-Python umsgpack gives, some 50x faster on an animation's thousands of
    keys); meshcat's typed arrays (``umsgpack.Ext``) become msgpack extension types."""

    def __init__(self):
        import msgpack
        import umsgpack

        def extension(obj):
            if isinstance(obj, umsgpack.Ext):
                return msgpack.ExtType(obj.type, obj.data)
            raise TypeError(f"cannot pack {type(obj).__name__}")

        self._packer = msgpack.Packer(use_single_float=True, use_bin_type=True, default=extension)
        self.commands: list[bytes] = []

    def send(self, command):
        self.commands.append(self._packer.pack(command.lower()))


class _FrameRecorder:
    """Stands in for meshcat's animation frame while pinocchio's ``MeshcatVisualizer`` places
    the robot: keeps each path's 4x4 transform per frame. :meth:`animation` then builds the
    tracks meshcat's ``Animation`` would hold, with its quaternion computed for all frames at
    once (:func:`_meshcat_quaternions`) instead of once per object and frame."""

    def __init__(self, root: str = ""):
        self.root = root
        self.transforms: dict[str, list[np.ndarray]] = {}

    def __getitem__(self, name: str) -> "_FrameRecorder":
        node = _FrameRecorder(f"{self.root}/{name}" if self.root else name)
        node.transforms = self.transforms
        return node

    def set_transform(self, matrix: np.ndarray) -> None:
        self.transforms.setdefault(self.root, []).append(np.asarray(matrix, dtype=float))

    def animation(self, visualizer, rate: float):
        """meshcat's ``Animation`` of the recorded frames (frame k at time k / rate) for the
        scene of ``visualizer``: per path a position and a quaternion track."""
        from meshcat.animation import Animation, AnimationClip, AnimationTrack

        animation = Animation(default_framerate=rate)
        for name, matrices in self.transforms.items():
            stack = np.array(matrices)
            frames = list(range(len(stack)))
            clip = AnimationClip(fps=rate)
            clip.tracks["position"] = AnimationTrack("position", "vector3", frames,
                                                     stack[:, :3, 3].tolist())
            wxyz = _meshcat_quaternions(stack)
            clip.tracks["quaternion"] = AnimationTrack("quaternion", "quaternion", list(frames),
                                                       wxyz[:, [1, 2, 3, 0]].tolist())
            animation.clips[visualizer[name].path] = clip
        return animation


def _meshcat_quaternions(matrices: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions (w, x, y, z) of (N, 4, 4) transforms, bit for bit those of meshcat's
    ``transformations.quaternion_from_matrix`` (its general branch: the eigenvector of the
    largest eigenvalue of Bar-Itzhack's symmetric matrix K, w made non-negative), with numpy's
    ``eigh`` over the whole stack in one call."""
    M = matrices[:, :4, :4]
    m00, m01, m02 = M[:, 0, 0], M[:, 0, 1], M[:, 0, 2]
    m10, m11, m12 = M[:, 1, 0], M[:, 1, 1], M[:, 1, 2]
    m20, m21, m22 = M[:, 2, 0], M[:, 2, 1], M[:, 2, 2]
    K = np.zeros((len(M), 4, 4))
    K[:, 0, 0] = m00 - m11 - m22
    K[:, 1, 0], K[:, 1, 1] = m01 + m10, m11 - m00 - m22
    K[:, 2, 0], K[:, 2, 1], K[:, 2, 2] = m02 + m20, m12 + m21, m22 - m00 - m11
    K[:, 3, 0], K[:, 3, 1] = m21 - m12, m02 - m20
    K[:, 3, 2], K[:, 3, 3] = m10 - m01, m00 + m11 + m22
    K /= 3.0
    w, V = np.linalg.eigh(K)
    largest = np.argmax(w, axis=1)
    q = V[np.arange(len(M))[:, None], np.array([3, 0, 1, 2])[None, :], largest[:, None]]
    q[q[:, 0] < 0.0] *= -1.0
    return q


def _scene_geometry(robot: Robot):
    """``(model, collision geometry, checker or None)`` to draw: the collision model of the
    validation where the robot has one, else a sphere at every joint and the base footprint as
    a box (a robot assembled from two URDFs)."""
    try:
        checker = SelfDistances(robot)
        return checker.model, checker.geom, checker
    except RobotModelError:
        pass
    import coal

    geom = pin.GeometryModel()
    length, width = robot.spec.base.footprint
    geom.addGeometryObject(pin.GeometryObject("base_box", 1, 0, pin.SE3(
        np.eye(3), np.array([0.0, 0.0, 0.15])), coal.Box(length, width, 0.3)))
    for jid in range(2, robot.model.njoints):
        geom.addGeometryObject(pin.GeometryObject(f"joint_{robot.model.names[jid]}", jid, 0,
                                                  pin.SE3.Identity(), coal.Sphere(0.05)))
    return robot.model, geom, None


def _closest_pairs(checker: SelfDistances, states: np.ndarray):
    """Per state: the closest checked pair's index, its distance [m] and nearest points [m]."""
    index = np.zeros(len(states), int)
    distance = np.zeros(len(states))
    points = np.zeros((len(states), 2, 3))
    for k, q in enumerate(states):
        i = pin.computeDistances(checker.model, checker.data, checker.geom, checker.geom_data, q)
        result = checker.geom_data.distanceResults[i]
        index[k], distance[k] = i, result.min_distance
        points[k] = result.getNearestPoint1(), result.getNearestPoint2()
    return index, distance, points


def _se3_matrix(placement: pin.SE3, local: np.ndarray | None = None) -> np.ndarray:
    T = placement.homogeneous.copy()
    return T @ local if local is not None else T


def _draw_obstacles(vis, scene) -> list[str]:
    """Every obstacle of ``scene`` under ``wbmpc/obstacles/`` (grey, half transparent); returns
    their names. Meshcat's cylinders stand along y: turned to the obstacles' z."""
    import meshcat.geometry as g
    from scipy.spatial import ConvexHull

    material = g.MeshLambertMaterial(color=0x8c8c8c, opacity=0.35, transparent=True)
    turn = np.eye(4)
    turn[:3, :3] = pin.utils.rotate("x", np.pi / 2)
    names = []
    for obstacle in scene.obstacles:
        path = f"wbmpc/obstacles/{obstacle.name.replace('/', '_')}"
        s, placement = obstacle.size, obstacle.placement
        parts = []
        if obstacle.kind == "box":
            parts.append((g.Box(list(s)), None))
        elif obstacle.kind == "sphere":
            parts.append((g.Sphere(s[0]), None))
        elif obstacle.kind in ("cylinder", "capsule"):
            parts.append((g.Cylinder(s[1], s[0]), turn))
            if obstacle.kind == "capsule":
                for end in (-0.5, 0.5):
                    shift = np.eye(4)
                    shift[2, 3] = end * s[1]
                    parts.append((g.Sphere(s[0]), shift))
        elif obstacle.kind == "plane":  # a 6 m square of the plane, 2 mm thick, below its face
            shift = np.eye(4)
            shift[2, 3] = -0.001
            parts.append((g.Box([6.0, 6.0, 0.002]), shift))
        elif obstacle.kind == "field":  # the occupied voxels' surface, one mesh
            vertices, triangles = obstacle.field.surface_mesh()
            if len(triangles):
                parts.append((g.TriangularMeshGeometry(vertices, triangles), None))
        else:  # mesh or convex part: its hull
            points = np.array(obstacle.shape().points(), dtype=float)
            try:
                hull = ConvexHull(points)
                parts.append((g.TriangularMeshGeometry(points, hull.simplices), None))
            except Exception:  # a flat or degenerate hull: its points' box
                parts.append((g.Box(list(np.ptp(points, axis=0) + 1e-3)), None))
        for i, (geometry, local) in enumerate(parts):
            node = vis[f"{path}/{i}"]
            node.set_object(geometry, material)
            node.set_transform(_se3_matrix(placement, local))
        names.append(obstacle.name)
    return names


def _closest_overall(checker, scene_distances, states: np.ndarray):
    """Per state: the closest pair's name, distance [m] and points (2, 3) [m] over the arm-base
    and arm-arm pairs (``checker``) and the robot-obstacle pairs (``scene_distances``); and the
    closest robot-obstacle pair's name and distance alone."""
    names, distance = [], np.full(len(states), np.inf)
    points = np.zeros((len(states), 2, 3))
    if checker is not None:
        index, distance, points = _closest_pairs(checker, states)
        names = [" - ".join(checker.pairs[i]) for i in index]
    else:
        names = [""] * len(states)
    env_names, env_distance = [""] * len(states), np.full(len(states), np.inf)
    if scene_distances is not None:
        for k, q in enumerate(states):
            pair = scene_distances.closest(q)
            if pair is None:
                continue
            env_names[k], env_distance[k] = f"{pair.robot_object} - {pair.obstacle}", pair.distance
            if pair.distance < distance[k]:
                distance[k], names[k] = pair.distance, env_names[k]
                points[k] = pair.point_on_robot, pair.point_on_obstacle
    return names, distance, points, env_names, env_distance


def _translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def replay_html(record: dict, config: ExperimentConfig, robot: Robot | None = None) -> str:
    """The HTML replay of one trial record (with a motion log) of ``config``.

    Raises:
        ReplayError: the record has no motion log or its trajectory is not in the config.
        ImportError: meshcat is not installed (:data:`MISSING_VIEWER` says what to install).
    """
    return replay_page([(record, config)], {} if robot is None else {id(config): robot})


def _trial_scene(record: dict, config: ExperimentConfig, robot: Robot) -> tuple[list[bytes], dict]:
    """The viewer commands and the page data of one trial."""
    import meshcat
    import meshcat.geometry as g
    from pinocchio.visualize import MeshcatVisualizer

    from ..model.scene_distances import SceneDistances

    if not record.get("motion"):
        raise ReplayError(f"trial {_name(record)} has no motion log (run it again with "
                          "recording.motion_hz > 0)")
    trajectory = next((t for t in config.trajectories if t.name == record["trajectory"]), None)
    if trajectory is None:
        raise ReplayError(f"trial {_name(record)}: trajectory not in config {config.name!r}")
    times, states = decode_motion(record["motion"])
    rate = float(record["motion"]["rate_hz"])
    reference = build_reference(trajectory, robot, states[0])
    pos_err, rot_err, ee_pos, ref_pos = tracking_errors(robot, reference, times, states)

    window = _CollectingWindow()
    vis = meshcat.Visualizer(window=window)
    model, geom, checker = _scene_geometry(robot)
    viz = MeshcatVisualizer(model, None, geom)
    viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName="robot", visual_color=[0.75, 0.75, 0.8, 1.0])
    try:
        scene = build_scene(config, robot, states[0])
    except (WbmpcError, ValueError, OSError, ImportError):  # a cloud or mesh file gone since
        from ..model.obstacles import Scene
        scene = Scene()
    obstacles = _draw_obstacles(vis, scene) if scene else []
    path_ref, _ = reference.sample(np.linspace(0.0, reference.t_end, 600))
    vis["wbmpc/reference"].set_object(g.Line(g.PointsGeometry(path_ref.T.astype(np.float32)),
                                             g.LineBasicMaterial(color=0x2060ff, linewidth=2)))
    # the trail: the whole path, drawn up to the current frame by the page
    vis["wbmpc/ee_path"].set_object(g.Line(g.PointsGeometry(ee_pos.T.astype(np.float32)),
                                           g.LineBasicMaterial(color=0xff8000, linewidth=2)))
    vis["wbmpc/ee"].set_object(g.Sphere(0.015), g.MeshLambertMaterial(color=0xff8000))
    # where a hard constraint held the stroke: the reference of each blocked span in red
    spans = [tuple(s) for s in (record.get("series") or {}).get("blocked_spans") or []]
    for i, (start, end, _) in enumerate(spans):
        path, _ = reference.sample(np.linspace(start, max(end, start + 1e-3), 60))
        vis[f"wbmpc/blocked/{i}"].set_object(
            g.Line(g.PointsGeometry(path.T.astype(np.float32)),
                   g.LineBasicMaterial(color=0xff0000, linewidth=4)))
    scene_distances = SceneDistances(robot, scene) if scene else None
    names, clearance, points, env_names, env_clearance = _closest_overall(checker, scene_distances,
                                                                          states)
    pair_names = list(dict.fromkeys(n for n in names + env_names if n))
    closest = [pair_names.index(n) if n else 0 for n in names]
    closest_env = [pair_names.index(n) if n else -1 for n in env_names]
    has_pairs = checker is not None or scene_distances is not None
    if has_pairs:
        for end in ("a", "b"):
            vis[f"wbmpc/closest/{end}"].set_object(g.Sphere(0.02),
                                                   g.MeshLambertMaterial(color=0xff0000))

    frame = _FrameRecorder()
    viz.viewer = frame
    for k, q in enumerate(states):
        viz.display(q)
        frame["wbmpc/ee"].set_transform(_translation(ee_pos[k]))
        if has_pairs:
            frame["wbmpc/closest/a"].set_transform(_translation(points[k, 0]))
            frame["wbmpc/closest/b"].set_transform(_translation(points[k, 1]))
    viz.viewer = vis
    vis.set_animation(frame.animation(vis, rate), play=True)

    t_a, t_b, what = reference.window(config.recording.window)
    data = {
        "title": _name(record), "rate": rate, "times": np.round(times, 6).tolist(),
        "posErrMm": np.round(pos_err * 1e3, 3).tolist(), "rotErrDeg": np.round(rot_err, 4).tolist(),
        "clearanceMm": [None if not np.isfinite(c) else round(float(c) * 1e3, 2) for c in clearance],
        "closest": closest, "pairs": pair_names, "obstacles": obstacles,
        "envClearanceMm": [None if not np.isfinite(c) else round(float(c) * 1e3, 2)
                           for c in env_clearance],
        "closestEnv": closest_env,
        "status": record.get("status", ""), "scored": [round(float(t_a), 4), round(float(t_b), 4)],
        "scoredWhat": what,
        "blocked": [[round(float(a), 4), round(float(b), 4), str(by)] for a, b, by in spans],
    }
    return window.commands, data


def replay_page(trials: list[tuple[dict, ExperimentConfig]], robots: dict | None = None) -> str:
    """One HTML page of the trials ``(record, config)``: the first shown, a picker for the
    others when there are several (``robots``: built robots by ``id(config)``, reused)."""
    robots = dict(robots or {})
    scenes = []
    for record, config in trials:
        robot = robots.get(id(config))
        if robot is None:
            try:
                robot = robots[id(config)] = build_robot(config)
            except WbmpcError as err:
                raise ReplayError(f"trial {_name(record)}: {err}") from err
        scenes.append(_trial_scene(record, config, robot))
    return _page(scenes)


def _name(record: dict) -> str:
    return (f"{record.get('config')}/{record.get('trajectory')}/{record.get('solver')}/"
            f"seed {record.get('seed')}")


def _page(scenes: list[tuple[list[bytes], dict]]) -> str:
    import meshcat

    script = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")
    trials = [{"commands": [base64.b64encode(c).decode("ascii") for c in commands], "data": data}
              for commands, data in scenes]
    title = scenes[0][1]["title"] if len(scenes) == 1 else f"{len(scenes)} trials"
    return _TEMPLATE.replace("@TITLE@", _html_escape(title)) \
        .replace("@VIEWER@", script.replace("</script", "<\\/script")) \
        .replace("@TRIALS@", json.dumps(trials).replace("</", "<\\/"))


def _html_escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


_TEMPLATE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>wbmpc replay: @TITLE@</title>
<style>
body { margin: 0; font: 13px sans-serif; }
#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
#wbmpc-panel { position: absolute; left: 8px; top: 8px; padding: 6px 10px; background: rgba(255,255,255,0.85);
  border-radius: 4px; }
#wbmpc-panel input[type=range] { width: 320px; vertical-align: middle; }
#wbmpc-scored { position: relative; height: 5px; width: 320px; margin-left: 52px; background: #ddd; }
#wbmpc-scored div { position: absolute; top: 0; height: 5px; background: #2a9d3a; }
</style></head>
<body>
<div id="meshcat-pane"></div>
<div id="wbmpc-panel">
  <div><select id="wbmpc-trial"></select> <b id="wbmpc-title"></b></div>
  <div><button id="wbmpc-play">play</button>
    <input id="wbmpc-time" type="range" min="0" step="0.001" value="0">
    speed <select id="wbmpc-speed"><option>0.25</option><option>0.5</option><option selected>1</option>
    <option>2</option><option>4</option><option>10</option></select></div>
  <div id="wbmpc-scored" title="the scored window"><div></div></div>
  <div id="wbmpc-readout"></div>
  <div style="color:#2060ff">&#9473; reference</div><div style="color:#ff8000">&#9473; end effector (its trail so far)</div>
  <div style="color:#2a9d3a">&#9644; the scored window of the time slider</div>
  <div style="color:#8c8c8c">&#9632; obstacles</div>
  <div style="color:#ff0000">&#9679; closest pair (arm-base, arm-arm, robot-obstacle); &#9473; reference where a hard constraint held the stroke (blocked)</div>
</div>
<script>@VIEWER@</script>
<script>
(function () {
  const started = performance.now();
  const viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  const viewerReady = performance.now();
  function bytes(text) {
    const raw = atob(text);
    const out = new Uint8Array(raw.length);
    for (let i = 0; i < raw.length; i++) { out[i] = raw.charCodeAt(i); }
    return out;
  }
  const TRIALS = @TRIALS@;
  const picked = parseInt((location.hash.match(/trial=([0-9]+)/) || [0, "0"])[1], 10);
  const index = picked >= 0 && picked < TRIALS.length ? picked : 0;
  for (const c of TRIALS[index].commands) { viewer.handle_command_bytearray(bytes(c)); }
  const sceneReady = performance.now();
  const D = TRIALS[index].data;
  document.getElementById("wbmpc-title").textContent = D.title;
  const picker = document.getElementById("wbmpc-trial");
  TRIALS.forEach((t, i) => {
    const o = document.createElement("option");
    o.value = i; o.textContent = t.data.title; o.selected = i === index; picker.appendChild(o);
  });
  picker.style.display = TRIALS.length > 1 ? "" : "none";
  picker.onchange = () => { location.hash = "trial=" + picker.value; };
  window.addEventListener("hashchange", () => location.reload());  // another trial: a fresh scene
  const anim = viewer.animator;
  anim.pause();
  anim.seek(0);
  const THREE = MeshCat.THREE;
  const slider = document.getElementById("wbmpc-time");
  const readout = document.getElementById("wbmpc-readout");
  const play = document.getElementById("wbmpc-play");
  const duration = D.times.length ? D.times[D.times.length - 1] : 0;
  slider.max = duration;
  const band = document.querySelector("#wbmpc-scored div");
  if (duration > 0) {
    band.style.left = (100 * D.scored[0] / duration) + "%";
    band.style.width = (100 * (D.scored[1] - D.scored[0]) / duration) + "%";
  }
  function trailLine() {
    const node = viewer.scene_tree.find(["meshcat", "wbmpc", "ee_path"]);
    let line = null;
    node.object.traverse((o) => { if (o.geometry && !line) { line = o; } });
    return line;
  }
  const trail = trailLine();
  function now() { return anim.actions.reduce((acc, a) => Math.max(acc, a.time), 0); }
  function frameAt(t) { return Math.max(0, Math.min(D.times.length - 1, Math.round(t * D.rate))); }
  function show() {
    const t = now();
    const k = frameAt(t);
    let text = "t = " + t.toFixed(2) + " s of " + duration.toFixed(2) + " s; position error " +
      D.posErrMm[k].toFixed(2) + " mm; rotation error " + D.rotErrDeg[k].toFixed(3) + " deg";
    if (D.clearanceMm[k] !== null) {
      text += "; clearance " + D.clearanceMm[k].toFixed(1) + " mm (" + D.pairs[D.closest[k]] + ")";
    }
    if (D.envClearanceMm[k] !== null && D.closestEnv[k] !== D.closest[k]) {
      text += "; to the obstacles " + D.envClearanceMm[k].toFixed(1) + " mm (" + D.pairs[D.closestEnv[k]] + ")";
    }
    for (const [a, b, by] of D.blocked) {
      if (t >= a && t <= b) { text += "; blocked" + (by ? " (held by " + by + ")" : ""); }
    }
    text += (t >= D.scored[0] && t <= D.scored[1]) ? "; scored" : "; not scored";
    readout.textContent = text;
    if (trail) { trail.geometry.setDrawRange(0, k + 1); }
    if (anim.playing) { slider.value = t; }
    play.textContent = anim.playing ? "pause" : "play";
    requestAnimationFrame(show);
  }
  play.onclick = () => { if (anim.playing) { anim.pause(); } else { anim.play(); } };
  slider.oninput = () => { anim.pause(); anim.seek(parseFloat(slider.value)); };
  document.getElementById("wbmpc-speed").onchange = (e) => { anim.mixer.timeScale = parseFloat(e.target.value); };
  window.wbmpcReplay = {
    duration: duration,
    time: now,
    seek: (t) => {
      anim.pause(); anim.seek(t); slider.value = t;
      if (trail) { trail.geometry.setDrawRange(0, frameAt(t) + 1); }
      viewer.render();
    },
    trailLength: () => (trail ? Math.min(trail.geometry.drawRange.count, D.times.length) : 0),
    trials: TRIALS.map((t) => t.data.title),
    trial: index,
    obstacles: D.obstacles,
    closestPair: () => D.pairs[D.closest[frameAt(now())]] || "",
    closestObstaclePair: () => (D.closestEnv[frameAt(now())] >= 0 ? D.pairs[D.closestEnv[frameAt(now())]] : ""),
    readout: () => readout.textContent,
    scored: D.scored,
    play: () => anim.play(),
    pause: () => anim.pause(),
    eePosition: () => {
      viewer.scene.updateMatrixWorld(true);
      const v = new THREE.Vector3();
      viewer.scene_tree.find(["meshcat", "wbmpc", "ee"]).object.getWorldPosition(v);
      v.applyMatrix4(new THREE.Matrix4().copy(viewer.scene.matrixWorld).invert());
      return [v.x, v.y, v.z];
    },
    // whether the scene holds an object at a path under meshcat/ (e.g. ["wbmpc", "blocked", "0"])
    hasObject: (path) => {
      const node = viewer.scene_tree.find(["meshcat"].concat(path));
      return node.object.children.length > 0;
    },
    ready: true,
    loadMs: performance.now(),
    timing: { scriptStartMs: started, viewerMs: viewerReady - started, sceneMs: sceneReady - viewerReady },
  };
  show();
})();
</script>
</body>
</html>
"""


def _names(record: dict) -> tuple[str, ...]:
    """The names a trial answers to: its trajectory, config/trajectory, config/trajectory/solver
    and config/trajectory/solver/seed."""
    config, trajectory, solver = record.get("config"), record.get("trajectory"), record.get("solver")
    return (str(trajectory), f"{config}/{trajectory}", f"{config}/{trajectory}/{solver}",
            f"{config}/{trajectory}/{solver}/{record.get('seed')}")


def select_records(records: list[dict], trial: str | None = None) -> list[dict]:
    """The records to replay: those one of whose names (:func:`_names`) is ``trial``, else
    those one of whose names starts with it; without ``trial``, the first of each (config,
    trajectory). Only records with a motion log count."""
    with_motion = [r for r in records if r.get("motion")]
    if trial is not None:
        exact = [r for r in with_motion if trial in _names(r)]
        return exact or [r for r in with_motion if any(n.startswith(trial) for n in _names(r))]
    seen, out = set(), []
    for r in with_motion:
        key = (r.get("config"), r.get("trajectory"))
        if key not in seen:
            seen.add(key)
            out.append(r)
    return out


def replay_file_name(record: dict) -> str:
    """``CONFIG_TRAJECTORY_SOLVER_seedN.html``."""
    return (f"{record.get('config')}_{record.get('trajectory')}_{record.get('solver')}_"
            f"seed{record.get('seed')}.html")


def write_replays(run_dir: Path, trial: str | None = None, out: Path | None = None) -> list[Path]:
    """Write the replays of a run folder (``trials.jsonl``, ``configs.json``): one file per
    trajectory, or per trial matching ``trial``, into ``run_dir/replays/``; with ``out``, one
    page of every chosen trial with a trial picker (``trial`` or not: the whole folder).

    Raises:
        ReplayError: no trials.jsonl / configs.json, no record with a motion log, no record
            named ``trial`` (the message lists the names), a trial whose config is missing.
        ImportError: meshcat is not installed.
    """
    run_dir = Path(run_dir)
    store, configs_file = run_dir / "trials.jsonl", run_dir / "configs.json"
    for needed in (store, configs_file):
        if not needed.is_file():
            raise ReplayError(f"{needed}: not found (replay reads a folder written by wbmpc evaluate)")
    records = RecordStore(store).read()
    try:
        config_map = {h: ExperimentConfig.model_validate(c)
                      for h, c in json.loads(configs_file.read_text(encoding="utf-8")).items()}
    except (ValueError, TypeError) as err:
        raise ReplayError(f"{configs_file}: not a configs.json of wbmpc: {err}") from err
    if not any(r.get("motion") for r in records):
        raise ReplayError(f"{store}: no trial has a motion log (written since recording.motion_hz; "
                          "run the experiment again)")
    if out is not None and trial is None:
        chosen = [r for r in records if r.get("motion")]  # one page of the whole folder
    else:
        chosen = select_records(records, trial)
    if not chosen:
        names = sorted({_names(r)[-1] for r in records if r.get("motion")})
        raise ReplayError(f"no trial {trial!r} in {store}; trials: {', '.join(names)}")
    pairs = []
    for record in chosen:
        config = config_map.get(record.get("config_hash"))
        if config is None:
            raise ReplayError(f"trial {_name(record)}: its config is not in {configs_file}")
        pairs.append((record, config))
    robots: dict = {}
    if out is not None:
        html = replay_page(pairs, robots)  # first: a missing viewer leaves no file
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(html, Path(out))
        return [Path(out)]
    written = []
    for record, config in pairs:
        html = replay_page([(record, config)], robots)
        target = run_dir / "replays" / replay_file_name(record)
        target.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(html, target)
        written.append(target)
    return written
