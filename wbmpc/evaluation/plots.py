"""Report figures (matplotlib, no display needed).

- ``{config}_{solver}_wall.png``: end-effector path against the reference projected on the
  wall plane (the paper's Fig. 1b), axes in the commanded frame (left / up of the initial
  heading) [m], and below it the error on the wall along each line, vertical and horizontal [mm];
- ``{config}_{solver}_errors.png``: position [mm] and rotation [deg] error over time per
  trajectory, during the recorded (scored) part;
- ``{config}_base_collision.png``: the base-collision cost over the planar end-effector
  position in the base frame, log scale, with the footprint (the paper's Fig. 1a);
- ``{config}_{trajectory}_motion.gif``: the robot over the whole trial, from the motion log
  (:func:`animate_record`);
- ``{config}_scene.png``: for a config with obstacles, a top view of the scene — each
  obstacle's footprint (its outline at the height range of the robot), and per trial the base
  and end-effector paths from the motion log, with the closest approach (:func:`plot_scene`);
- ``{config}_clearance.png``: clearance over time [mm] per trial, recomputed with coal from the
  motion log (float32 states): robot to obstacles, arm to base and arm to arm, the moving pairs
  of the validation (:func:`plot_clearances`);
- ``performance_profile.png`` (``wbmpc compare``): the share of MPC updates each solver
  solved within a factor tau of the fastest, over tau, log scale (:func:`plot_performance_profile`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_records", "plot_base_collision", "animate_record", "plot_scene", "plot_clearances",
           "plot_performance_profile"]


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(plt, fig, folder: Path, name: str) -> Path:
    """Write ``fig`` as ``folder/name`` (120 dpi, tight layout), close it, return the path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def plot_records(records: list[dict], folder: Path) -> list[Path]:
    """Wall-path and error figures, one pair per (config, solver, seed)."""
    plt = _pyplot()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        if r.get("series"):
            groups.setdefault((r["config"], r["solver"], r["seed"]), []).append(r)
    written = []
    for (config, solver, seed), group in groups.items():
        tag = _safe(f"{config}_{solver}" + (f"_seed{seed}" if seed else ""))
        fig, (ax, ax_d) = plt.subplots(2, 1, figsize=(9, 8), height_ratios=[3, 2])
        for i, r in enumerate(group):
            s = r["series"]
            frame = np.asarray(s["heading_frame"])
            origin, left, up = frame[0], frame[2], frame[3]
            ee = np.asarray(s["ee_position_m"]) - origin
            ref = np.asarray(s["reference_position_m"]) - origin
            color = f"C{i}"
            # later lines thinner, so that coinciding paths (a line and its reverse) both show
            width = 5.0 - 3.5 * i / max(len(group) - 1, 1)
            ax.plot(ref @ left, ref @ up, "--", color="k", lw=0.8)
            ax.plot(ee @ left, ee @ up, "-", color=color, lw=width, alpha=0.8,
                    label=f"{r['trajectory']} (mean error {1e3 * r['mu_pos_m']:.2f} mm)")
            # the error vector in the wall plane, along the path: what a sprayed line would show
            wall_ref = np.stack((ref @ left, ref @ up), 1)
            along = np.linalg.norm(wall_ref - wall_ref[0], axis=1)
            # its two components, signed: a path that drifts up or down shows as the solid line
            ax_d.plot(along, 1e3 * ((ee - ref) @ up), color=color, lw=1.3)
            ax_d.plot(along, 1e3 * ((ee - ref) @ left), color=color, lw=0.9, ls=":")
        ax.plot([], [], "k--", lw=0.8, label="reference")
        ax.set_xlabel("wall horizontal, left of the initial heading [m]")
        ax.set_ylabel("height above the initial end effector [m]")
        ax.set_title(f"{config}: end-effector paths on the wall ({solver}, seed {seed})")
        ax.set_aspect("equal", adjustable="datalim")
        ax.invert_xaxis()  # seen from behind the robot, facing the wall: left is left
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
        ax_d.set_xlabel("distance along the reference from its start [m]")
        ax_d.set_ylabel("error on the wall [mm]\nsolid: vertical, dotted: horizontal")
        ax_d.axhline(0.0, color="k", lw=0.6)
        ax_d.grid(alpha=0.3)
        path = folder / f"{tag}_wall.png"
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)

        fig, (ax_p, ax_r) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for i, r in enumerate(group):
            s = r["series"]
            t = np.asarray(s["time_s"])
            t = t - t[0] if len(t) else t
            ax_p.plot(t, 1e3 * np.asarray(s["position_error_m"]), color=f"C{i}", label=r["trajectory"])
            ax_r.plot(t, s["rotation_error_deg"], color=f"C{i}")
        ax_p.set_ylabel("position error [mm]")
        ax_r.set_ylabel("rotation error [deg]")
        ax_r.set_xlabel("time since the start of the scored line [s]")
        ax_p.set_title(f"{config}: tracking error over the recorded poses ({solver})")
        for ax in (ax_p, ax_r):
            ax.grid(alpha=0.3)
            ax.set_ylim(bottom=0)
        ax_p.legend(fontsize=8, ncol=2)
        path = folder / f"{tag}_errors.png"
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)
    return written


def plot_base_collision(config, folder: Path) -> Path | None:
    """The base-collision cost of ``config``'s robot and weights over the plane (Fig. 1a); None
    when the term is off (weight 0: a flat cost, nothing to draw)."""
    from matplotlib.colors import LogNorm
    from matplotlib.patches import Circle, Rectangle

    from ..costs import BaseCollision, RelaxedBarrier
    from .builders import build_robot

    plt = _pyplot()
    robot = build_robot(config)
    spec = robot.spec.base
    reach = config.base_collision.reach or spec.reach
    cost = BaseCollision(config.weights.base_collision, spec.footprint, reach,
                         RelaxedBarrier(config.barrier.delta), margin=config.base_collision.margin,
                         sigma=config.base_collision.sigma)
    extent = 1.15 * reach
    x, y = np.meshgrid(np.linspace(-extent, extent, 401), np.linspace(-extent, extent, 401))
    # the relaxed barrier is negative far from the limits (-mu ln h for h > 1): shift by the
    # minimum so that the log scale shows the whole landscape
    values = cost.planar_cost(x, y)
    shifted = values - values.min()
    if not shifted.max() > 0:
        return None
    floor = max(shifted.max() * 1e-8, 1e-12)
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    mesh = ax.pcolormesh(x, y, np.maximum(shifted, floor), norm=LogNorm(vmin=floor, vmax=shifted.max()),
                         shading="auto", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label="base-collision cost minus its minimum (log scale)")
    fx, fy = spec.footprint
    ax.add_patch(Rectangle((-fx / 2, -fy / 2), fx, fy, fill=False, ec="white", lw=1.5,
                           label="base footprint"))
    ax.add_patch(Circle((0, 0), reach, fill=False, ec="red", ls="--", lw=1.2, label="reach"))
    ax.set_xlabel("end-effector x in the base frame (forward) [m]")
    ax.set_ylabel("end-effector y in the base frame (left) [m]")
    ax.set_title(f"{config.name}: base-collision cost, {robot.spec.name}\n(of the end effector's "
                 "planar position in the base frame: the same at every height)", fontsize=9)
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=8)
    return _save(plt, fig, folder, f"{_safe(config.name)}_base_collision.png")


def _footprint(obstacle, span=3.0):
    """(N, 2) outline of an obstacle seen from above [m]: the convex hull of its projection (a
    plane: a 2*span segment of its trace on the floor, when it is vertical; a point cloud: of its
    occupied voxels)."""
    import coal

    R, c = obstacle.placement.rotation, obstacle.placement.translation
    if obstacle.kind == "plane":
        n = R[:, 2]
        along = np.array([-n[1], n[0]]) / max(np.hypot(n[0], n[1]), 1e-9)
        return np.array([c[:2] - span * along, c[:2] + span * along])
    if obstacle.kind in ("sphere", "cylinder", "capsule"):
        r = obstacle.size[0]
        half = 0.0 if obstacle.kind == "sphere" else obstacle.size[1] / 2
        theta = np.linspace(0, 2 * np.pi, 48)
        ring = np.stack([r * np.cos(theta), r * np.sin(theta), np.zeros_like(theta)], 1)
        points = np.vstack([ring + [0, 0, -half], ring + [0, 0, half]])
    elif obstacle.kind == "box":
        points = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) \
            * 0.5 * np.asarray(obstacle.size)
    elif obstacle.kind == "field":  # a point cloud: the corners of its occupied voxels
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        centres = obstacle.field.occupied_centres()
        points = (centres[:, None, :] + 0.5 * obstacle.field.voxel * corners).reshape(-1, 3)
    else:  # mesh or convex part: its hull's points
        shape = obstacle.shape()
        points = np.array(shape.points()) if isinstance(shape, coal.ConvexBase) else np.zeros((1, 3))
    world = points @ R.T + c
    from scipy.spatial import ConvexHull

    planar = world[:, :2]
    try:
        hull = ConvexHull(planar)
        outline = planar[hull.vertices]
    except Exception:  # degenerate (a flat or line-like outline)
        outline = planar
    return np.vstack([outline, outline[:1]])


def plot_scene(config, records: list[dict], folder: Path) -> Path | None:
    """Top view of ``config``'s obstacles with the base and end-effector paths of its trials
    (from their motion logs) [m]; None without obstacles or motion logs."""
    from .builders import build_robot, build_scene
    from .record_store import decode_motion

    if config.environment is None:
        return None
    mine = [r for r in records if r.get("config") == config.name and r.get("motion")]
    if not mine:
        return None
    from ..model.lie import heading_rotation
    from ..model.scene_distances import SceneDistances

    plt = _pyplot()
    robot = build_robot(config)
    fig, ax = plt.subplots(figsize=(11, 6.5))
    _, first = decode_motion(mine[0]["motion"])
    scene = build_scene(config, robot, first[0])
    for obstacle in scene.obstacles:
        outline = _footprint(obstacle)
        ax.fill(outline[:, 0], outline[:, 1], color="0.6", alpha=0.5)
        ax.plot(outline[:, 0], outline[:, 1], color="0.3", lw=1)
        ax.annotate(obstacle.name, outline.mean(axis=0), fontsize=8, ha="center")
    distances = SceneDistances(robot, scene)
    fx, fy = robot.spec.base.footprint
    corners = np.array([[fx, fy], [-fx, fy], [-fx, -fy], [fx, -fy], [fx, fy]]) / 2
    for record in mine:
        times, states = decode_motion(record["motion"])
        ee = np.array([robot.end_effector_placement(q).translation for q in states])
        style = _series_style(mine, record)
        label = f"{record['trajectory']} ({record['solver']}, seed {record['seed']})"
        ax.plot(ee[:, 0], ee[:, 1], label=label, **style)
        ax.plot(states[:, 0], states[:, 1], color=style["color"], ls=(0, (2, 2)), lw=0.8)
        # the base's footprint along its path, about every second
        every = max(1, int(round(len(times) / max(times[-1] - times[0], 1e-9))))
        for q in states[::every]:
            R = heading_rotation(q)[:2, :2]
            outline = corners @ R.T + q[:2]
            ax.plot(outline[:, 0], outline[:, 1], color=style["color"], lw=0.5, alpha=0.35)
        pairs = [distances.closest(q) for q in states]
        gaps = np.array([getattr(p, "distance", np.inf) for p in pairs])
        if np.isfinite(gaps).any():
            i = int(np.argmin(gaps))  # where and when the robot came closest
            closest = pairs[i]
            where = np.asarray(closest.point_on_robot)[:2]
            ax.plot(*where, marker="o", ms=5, mfc="none", color=style["color"])
            ax.annotate(f"closest {1e3 * gaps[i]:.0f} mm at {times[i]:.1f} s "
                        f"({closest.robot_object} / {closest.obstacle})",
                        where, xytext=(6, 6), textcoords="offset points", fontsize=7,
                        color=style["color"])
            touching = np.array([pair.point_on_robot[:2] for pair, gap in zip(pairs, gaps)
                                 if pair is not None and gap <= 0.0]).reshape(-1, 2)
            if len(touching):  # where the robot (any link, the base too) was in contact
                ax.plot(touching[:, 0], touching[:, 1], "x", color="red", ms=4,
                        label=f"{label}: contact ({len(touching)} samples, "
                              f"{times[gaps <= 0.0][0]:.1f}-{times[gaps <= 0.0][-1]:.1f} s)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("world x [m]")
    ax.set_ylabel("world y [m]")
    ax.set_title(f"{config.name}: obstacles (grey) seen from above; end effector (solid), base "
                 "centre (dotted) and footprint (outlines, about every second)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.tight_layout()
    return _save(plt, fig, folder, f"{_safe(config.name)}_scene.png")


def _series_style(records: list[dict], record: dict) -> dict:
    """Matplotlib style of one trial among ``records``: a colour per trajectory (tab20: up to
    20 distinct), a line style, width and shade per solver and seed (the first thick and light,
    the next thinner, dashed and darker), so that no two series look alike and two solvers'
    identical lines both show."""
    import matplotlib

    trajectories = list(dict.fromkeys(r["trajectory"] for r in records))
    variants = list(dict.fromkeys((r["solver"], r["seed"]) for r in records))
    colours = matplotlib.colormaps["tab20" if len(trajectories) > 10 else "tab10"]
    k = variants.index((record["solver"], record["seed"]))
    styles = ["-", "--", ":", "-."]
    colour = np.array(colours(trajectories.index(record["trajectory"]) % colours.N))
    shade = 0.55 ** min(k, 2)  # later variants darker: a thin dark dash shows on a thick line
    colour[:3] *= shade
    return {"color": tuple(colour), "ls": styles[k % len(styles)],
            "lw": 2.6 - 1.6 * k / max(len(variants) - 1, 1)}


def plot_clearances(config, records: list[dict], folder: Path) -> Path | None:
    """Clearance over time of ``config``'s trials [mm]: the closest robot-obstacle pair (with
    obstacles), the closest arm-base and arm-arm pairs that some joint moves; one line per
    trial, a dashed zero line (contact). None without motion logs or a collision model."""
    from ..errors import WbmpcError
    from ..model.scene_distances import SceneDistances
    from ..model.self_distances import SelfDistances
    from .builders import build_robot, build_scene
    from .record_store import decode_motion

    mine = [r for r in records if r.get("config") == config.name and r.get("motion")]
    if not mine or not config.validation.collision:
        return None
    robot = build_robot(config)
    try:
        checker = SelfDistances(robot)
    except WbmpcError:
        return None
    scene = None
    if config.environment is not None:
        _, first = decode_motion(mine[0]["motion"])
        scene = SceneDistances(robot, build_scene(config, robot, first[0]))
    panels = (["robot to obstacles"] if scene is not None else []) + ["arm to base", "arm to arm"]
    plt = _pyplot()
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.4 * len(panels)), sharex=True,
                             squeeze=False)
    for record in mine:
        times, states = decode_motion(record["motion"])
        closest = [checker.clearances(q) for q in states]
        series = [[c.arm_base for c in closest], [c.arm_arm for c in closest]]
        if scene is not None:
            series.insert(0, [getattr(scene.closest(q), "distance", np.inf) for q in states])
        label = f"{record['trajectory']} ({record['solver']}, seed {record['seed']})"
        style = _series_style(mine, record)
        for ax, values in zip(axes[:, 0], series):
            ax.plot(times, 1e3 * np.asarray(values), label=label, **style)
    for ax, title in zip(axes[:, 0], panels):
        ax.axhline(0.0, color="k", ls="--", lw=0.8)
        ax.set_ylabel(f"{title} [mm]", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(f"{config.name}: closest approach over time (coal, from the motion log)",
                         fontsize=9)
    axes[-1, 0].legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.35), ncol=2)
    return _save(plt, fig, folder, f"{_safe(config.name)}_clearance.png")


def animate_record(record: dict, robot, reference, path: Path, frames: int = 24) -> Path:
    """A short GIF of one trial, rendered off-screen with matplotlib 3D: the kinematic chain
    (base origin, every joint origin, the end effector) as a stick figure, the base footprint
    at its pose, the reference path and the end-effector trail; ``frames`` frames spread
    evenly over the motion log (time in the title) at 6 frames per second."""
    import pinocchio as pin
    from PIL import Image

    from .record_store import decode_motion

    plt = _pyplot()
    times, states = decode_motion(record["motion"])
    picks = np.unique(np.linspace(0, len(times) - 1, min(frames, len(times))).round().astype(int))
    data = robot.model.createData()
    chains, ees, bases = [], [], []
    length, width = robot.spec.base.footprint
    corners = np.array([[length, width, 0], [length, -width, 0], [-length, -width, 0],
                        [-length, width, 0], [length, width, 0]]) / [2, 2, 1]
    for k in picks:
        q = states[k]
        pin.forwardKinematics(robot.model, data, q)
        pin.updateFramePlacements(robot.model, data)
        joints = [data.oMi[j].translation.copy() for j in range(1, robot.model.njoints)]
        ee = data.oMf[robot.ee_frame_id].translation.copy()
        chains.append(np.array(joints + [ee]))
        ees.append(ee)
        base = data.oMi[1]
        bases.append((base.rotation @ corners.T).T + base.translation)
    ref, _ = reference.sample(np.linspace(0.0, reference.t_end, 300))
    everything = np.vstack([np.vstack(chains), ref, np.vstack(bases)])
    centre = (everything.max(0) + everything.min(0)) / 2
    half = max(float((everything.max(0) - everything.min(0)).max()) / 2, 0.3)

    fig = plt.figure(figsize=(4.8, 4.0))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*ref.T, color="tab:blue", lw=1, label="reference")
    trail, = ax.plot([], [], [], color="tab:orange", lw=1.5, label="end effector")
    footprint, = ax.plot([], [], [], color="0.3", lw=1.5)
    chain, = ax.plot([], [], [], "-o", color="0.2", ms=3, lw=2)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(max(0.0, centre[2] - half), max(0.0, centre[2] - half) + 2 * half)
    ax.set_xlabel("x [m]", fontsize=7)
    ax.set_ylabel("y [m]", fontsize=7)
    ax.set_zlabel("z [m]", fontsize=7)
    ax.grid(False)  # the 3D grid is most of a frame's drawing time
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(plt.MaxNLocator(3))
        axis.set_tick_params(labelsize=6)
    ax.legend(loc="upper left", fontsize=7)
    title = fig.text(0.5, 0.94, "", ha="center", va="top", fontsize=9)  # redrawn every frame

    def draw(i):
        points = np.array(ees[:i + 1])
        trail.set_data_3d(points[:, 0], points[:, 1], points[:, 2])
        footprint.set_data_3d(bases[i][:, 0], bases[i][:, 1], bases[i][:, 2])
        chain.set_data_3d(chains[i][:, 0], chains[i][:, 1], chains[i][:, 2])
        title.set_text(f"{record['trajectory']} ({record['solver']}): t = {times[picks[i]]:.1f} s")
        return trail, footprint, chain, title

    images = []
    fig.set_dpi(70)
    # the axes, the reference and the legend drawn once; each frame restores them and draws
    # only what moves (a full 3D draw per frame took 0.15 s)
    moving = (trail, footprint, chain, title)
    for artist in moving:
        artist.set_animated(True)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    for i in range(len(picks)):
        draw(i)
        fig.canvas.restore_region(background)
        for artist in moving:
            ax.draw_artist(artist)
        images.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3]).quantize(64))
    plt.close(fig)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / 6), loop=0)
    return path


def plot_performance_profile(tau: np.ndarray, profile: dict[str, np.ndarray], folder: Path,
                             title: str = "") -> Path | None:
    """The performance profile of :func:`~wbmpc.evaluation.evaluate.performance_profile`:
    one line per solver, tau (ratio to the fastest solver's QP time) on a log axis, the share
    of problems within it; a line that stays low failed or was slow on many updates."""
    if not profile or all(np.all(np.isnan(v)) for v in profile.values()):
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    order = sorted(profile, key=lambda s: -np.nan_to_num(profile[s]).mean())
    for solver in order:
        ax.step(tau, profile[solver], where="post", label=solver, linewidth=1.4)
    ax.set_xscale("log")
    ax.set_xlim(1, tau[-1])
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("tau: QP time / fastest solver's on the same MPC update")
    ax.set_ylabel("share of MPC updates within tau")
    ax.set_title(title or "Performance profile of the QP times")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="lower right")
    return _save(plt, fig, folder, "performance_profile.png")
