"""Seeing a trial: the motion log, the 3D replay (in a real headless Chromium) and the report's
animations."""

import io
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from wbmpc.cli import main
from wbmpc.evaluation.record_store import RecordStore, decode_motion, encode_motion
from wbmpc.resources import configs_dir

#: The first line of the paper experiment (41.5 s simulated) in the kinematic plant.
AIRBRUSH = yaml.safe_load((configs_dir() / "airbrush.yaml").read_text())


def _first_line(motion_hz: float) -> dict:
    data = json.loads(json.dumps(AIRBRUSH))
    data["trajectories"] = data["trajectories"][:1]
    data["solvers"] = ["riccati"]
    data["simulation"]["engine"] = "kinematic"
    data["recording"]["motion_hz"] = motion_hz
    return data


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The same trial with the motion log at 25 Hz (plots, replays, GIF) and without it."""
    root = tmp_path_factory.mktemp("replay")
    out = {}
    for name, hz, plots in (("with", 25.0, True), ("without", 0.0, False)):
        cfg = root / f"{name}.yaml"
        cfg.write_text(yaml.safe_dump(_first_line(hz)))
        args = ["evaluate", str(cfg), "--out", str(root / name)] + ([] if plots else ["--no-plots"])
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 0, result.output
        out[name] = root / name
    return out


def _record(folder: Path) -> dict:
    (record,) = RecordStore(folder / "trials.jsonl").read()
    return record


def test_the_motion_log_covers_the_whole_trial_and_leaves_the_loop_alone(runs):
    with_log, without = _record(runs["with"]), _record(runs["without"])
    assert without["motion"] is None
    times, states = decode_motion(with_log["motion"])
    t_end = with_log["sim_time_s"]
    assert times[0] == 0.0 and len(times) == int(np.floor(t_end * 25 + 1e-9)) + 1
    np.testing.assert_allclose(np.diff(times), 0.04, atol=1e-9)
    assert states.shape == (len(times), 13) and np.all(np.isfinite(states))
    # the base drives and the arm moves: the log is not a constant
    assert np.ptp(states[:, 1]) > 0.1 and np.ptp(states[:, 7:], axis=0).max() > 0.05
    # logging the true state never touches the closed loop: the scored series are identical
    for key in ("position_error_m", "rotation_error_deg", "ee_position_m"):
        assert with_log["series"][key] == without["series"][key], key


def test_the_motion_log_at_most_doubles_a_record(runs):
    """The issue's budget: the records of trials.jsonl at most 2x their size without a log."""
    size_with = len((runs["with"] / "trials.jsonl").read_bytes())
    size_without = len((runs["without"] / "trials.jsonl").read_bytes())
    assert size_with <= 2.0 * size_without, (size_with, size_without)


def test_motion_encoding_round_trips_to_float32_precision():
    rng = np.random.default_rng(0)
    times = np.arange(50) / 25.0
    states = rng.uniform(-3, 3, (50, 13))
    data = json.loads(json.dumps(encode_motion(25.0, times, states)))
    back_t, back_q = decode_motion(data)
    np.testing.assert_allclose(back_t, times, atol=1e-9)
    np.testing.assert_allclose(back_q, states, rtol=1e-6, atol=1e-6)


def test_the_report_links_a_replay_and_an_animation_per_trajectory(runs):
    report = (runs["with"] / "report.md").read_text()
    record = _record(runs["with"])
    page = f"replays/airbrush_{record['trajectory']}_riccati_seed0.html"
    gif = f"plots/airbrush_{record['trajectory']}_motion.gif"
    assert f"[3D replay]({page})" in report and f"[animation]({gif})" in report
    from PIL import Image
    with Image.open(runs["with"] / gif) as image:
        assert image.n_frames >= 20
        image.seek(0)
        first = np.asarray(image.convert("RGB"), dtype=int)
        image.seek(image.n_frames - 1)
        last = np.asarray(image.convert("RGB"), dtype=int)
    assert np.abs(first - last).sum() > 0  # the robot moved between the first and last frame


def test_the_replay_of_a_40_s_trial_is_one_file_under_5_mb(runs):
    page = next((runs["with"] / "replays").glob("*.html"))
    html = page.read_text()
    assert page.stat().st_size <= 5e6, page.stat().st_size
    assert "<script src" not in html and "http://" not in html.split("<script>")[0]
    assert "window.wbmpcReplay" in html


def test_replay_command_and_its_bad_inputs(runs, tmp_path):
    runner = CliRunner()
    result = runner.invoke(main, ["replay", str(runs["with"]), "--trial", "horizontal_mid",
                                  "--out", str(tmp_path / "one.html")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "one.html").stat().st_size > 1e5 and "one.html" in result.output
    result = runner.invoke(main, ["replay", str(runs["with"]), "--trial", "nope"])
    assert result.exit_code == 2 and "no trial 'nope'" in result.output
    assert "airbrush/horizontal_mid/riccati/0" in result.output  # the valid names listed
    result = runner.invoke(main, ["replay", str(runs["without"])])
    assert result.exit_code == 2 and "no trial has a motion log" in result.output
    result = runner.invoke(main, ["replay", str(tmp_path)])
    assert result.exit_code == 2 and "trials.jsonl: not found" in result.output


# ------------------------------------------------------------------ in a real browser
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")


@pytest.fixture(scope="module")
def browser():
    if not (CHROMIUM and CHROMEDRIVER):
        if os.environ.get("WBMPC_REQUIRE_BROWSER"):
            pytest.fail("WBMPC_REQUIRE_BROWSER is set but chromium / chromedriver are not installed")
        pytest.skip("no Chromium here (apt-get install chromium chromium-driver); .ci/run installs it")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader", "--window-size=1000,700"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    yield driver
    driver.quit()


def _screenshot(driver) -> np.ndarray:
    from PIL import Image
    return np.asarray(Image.open(io.BytesIO(driver.get_screenshot_as_png())).convert("RGB"), dtype=int)


def test_the_replay_plays_in_a_headless_browser_and_its_scene_matches_the_record(runs, browser):
    """No console error; the picture changes where the robot moved; the end effector read back
    from the page's own scene at recorded times equals the recorded positions to 1 mm."""
    page = next((runs["with"] / "replays").glob("*.html"))
    browser.get(page.resolve().as_uri())
    deadline = time.monotonic() + 60
    while not browser.execute_script("return !!(window.wbmpcReplay && window.wbmpcReplay.ready)"):
        assert time.monotonic() < deadline, "the replay never became ready"
        time.sleep(0.1)
    record = _record(runs["with"])
    duration = browser.execute_script("return wbmpcReplay.duration")
    assert duration == pytest.approx(record["sim_time_s"], abs=0.05)

    shots = []
    keep = os.environ.get("WBMPC_SCREENSHOT_DIR")  # to look at what the test saw
    for t in (2.0, 20.0):
        browser.execute_script(f"wbmpcReplay.seek({t})")
        time.sleep(0.5)
        shots.append(_screenshot(browser))
        if keep:
            browser.save_screenshot(str(Path(keep) / f"replay_t{t:g}.png"))
    changed = np.abs(shots[0] - shots[1]).sum(axis=2) > 30
    assert changed.sum() > 500, changed.sum()  # pixels where the robot (and the readout) moved
    panel = changed[:120, :720].sum()  # the readout text at the top left changes too, but
    assert changed.sum() - panel > 300  # most of the change is in the 3D scene

    series = record["series"]
    times, positions = np.array(series["time_s"]), np.array(series["ee_position_m"])
    for i in (0, len(times) // 2, len(times) - 1):
        browser.execute_script(f"wbmpcReplay.seek({times[i]})")
        in_scene = np.array(browser.execute_script("return wbmpcReplay.eePosition()"))
        assert np.linalg.norm(in_scene - positions[i]) < 1e-3, (times[i], in_scene, positions[i])

    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, errors


def test_without_meshcat_replay_is_exit_2_naming_the_extra_and_the_report_says_so(runs, tmp_path,
                                                                                  monkeypatch):
    import sys

    from wbmpc.evaluation.report import rebuild_report

    copy = tmp_path / "run"
    shutil.copytree(runs["with"], copy)
    shutil.rmtree(copy / "replays")
    monkeypatch.setitem(sys.modules, "meshcat", None)  # as if it were not installed
    result = CliRunner().invoke(main, ["replay", str(copy)])
    assert result.exit_code == 2 and "pip install 'wbmpc[replay]'" in result.output
    assert not (copy / "replays").exists()
    rebuild_report(copy)
    report = (copy / "report.md").read_text()
    assert "[animation](plots/" in report and "[3D replay]" not in report
    assert "3D replays need meshcat" in report


def test_the_batched_animation_is_meshcats_own_bit_for_bit():
    """The replay records pinocchio's per-frame transforms and builds meshcat's tracks for all
    frames at once (quaternions by one stacked eigh); the lowered animation and its packed
    bytes equal what meshcat's Animation and umsgpack make frame by frame."""
    meshcat = pytest.importorskip("meshcat")
    umsgpack = pytest.importorskip("umsgpack")
    import pinocchio as pin
    from meshcat.animation import Animation
    from meshcat.commands import SetAnimation

    from wbmpc.evaluation.replay import _CollectingWindow, _FrameRecorder

    rng = np.random.default_rng(4)
    paths = ["robot/collisions/a", "robot/collisions/b", "wbmpc/ee"]
    frames = []
    for _ in range(40):
        T = {}
        for name in paths:
            M = pin.SE3.Random().homogeneous
            M[:3, :3] *= rng.uniform(0.5, 2.0, 3)  # a mesh scale, as pinocchio applies it
            T[name] = M
        frames.append(T)
    vis = meshcat.Visualizer(window=_CollectingWindow())
    reference = Animation(default_framerate=25.0)
    recorder = _FrameRecorder()
    for k, T in enumerate(frames):
        with reference.at_frame(vis, k) as frame:
            for name in paths:
                frame[name].set_transform(T[name])
                recorder[name].set_transform(T[name])
    ours = recorder.animation(vis, 25.0)
    assert ours.lower() == reference.lower()
    command = SetAnimation(ours)
    assert _CollectingWindow()._packer.pack(command.lower()) == \
        umsgpack.packb(SetAnimation(reference).lower(), force_float_precision="single")


def test_the_views_made_in_worker_processes_are_those_made_in_one(runs, tmp_path):
    """Two trajectories' GIFs and replays made by two forked processes: the same links, and
    the same GIF bytes, as one process makes."""
    pytest.importorskip("meshcat")
    from wbmpc.evaluation.report import _write_views

    record = _record(runs["with"])
    config_map = json.loads((runs["with"] / "configs.json").read_text())
    dump = json.loads(json.dumps(config_map[record["config_hash"]]))
    twin = dict(dump["trajectories"][0], name="twin")
    dump["trajectories"].append(twin)
    config_map = {record["config_hash"]: dump}
    records = [record, dict(record, trajectory="twin")]
    links = {}
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        links[workers] = _write_views(out, records, config_map, workers)()
        assert len(links[workers]["trials"]) == 2
    assert links[1] == links[2]
    for entry in links[1]["trials"].values():
        one, two = tmp_path / "w1" / entry["animation"], tmp_path / "w2" / entry["animation"]
        assert one.read_bytes() == two.read_bytes()
        assert (tmp_path / "w2" / entry["replay"]).stat().st_size > 100_000


def test_the_replay_marks_a_blocked_span_and_names_what_held_it(runs, browser, tmp_path):
    """A record with a blocked span (as a hard collision constraint leaves it): the reference
    over the span is drawn in red in the scene, and the readout says blocked, and by what,
    inside the span only."""
    folder = tmp_path / "run"
    shutil.copytree(runs["with"], folder, ignore=shutil.ignore_patterns("replays", "plots"))
    record = _record(folder)
    record["series"]["blocked_spans"] = [[10.0, 15.0, "FOREARM_0 / board"]]
    (folder / "trials.jsonl").write_text(json.dumps(record) + "\n")
    result = CliRunner().invoke(main, ["replay", str(folder), "--out", str(tmp_path / "b.html")])
    assert result.exit_code == 0, result.output
    browser.get((tmp_path / "b.html").resolve().as_uri())
    deadline = time.monotonic() + 60
    while not browser.execute_script("return !!(window.wbmpcReplay && window.wbmpcReplay.ready)"):
        assert time.monotonic() < deadline, "the replay never became ready"
        time.sleep(0.1)
    assert browser.execute_script('return wbmpcReplay.hasObject(["wbmpc", "blocked", "0"])')
    assert not browser.execute_script('return wbmpcReplay.hasObject(["wbmpc", "blocked", "1"])')
    assert browser.execute_script('return wbmpcReplay.hasObject(["wbmpc", "reference"])')
    readouts = {}
    for t in (5.0, 12.0):
        browser.execute_script(f"wbmpcReplay.seek({t})")
        time.sleep(0.3)
        readouts[t] = browser.find_element("id", "wbmpc-readout").text
    assert "blocked" not in readouts[5.0]
    assert "blocked (held by FOREARM_0 / board)" in readouts[12.0]


def test_a_folder_replays_as_one_page_with_a_picker_the_wall_the_trail_and_the_scored_window(browser, tmp_path):
    """The committed kinematic paper experiment: `--trial lateral` (a prefix of two trials) with
    --out is one page with a picker; the wall is in the scene; the closest robot-obstacle pair
    when lateral_long drives along the wall is the base and the wall; the trail grows with time;
    the scored window lies inside the trial."""
    folder = Path(__file__).resolve().parent.parent / "results" / "airbrush_kinematic"
    out = tmp_path / "lateral.html"
    result = CliRunner().invoke(main, ["replay", str(folder), "--trial", "lateral", "--out", str(out)])
    assert result.exit_code == 0, result.output

    def load(url):
        browser.get(url)
        deadline = time.monotonic() + 60
        while not browser.execute_script("return !!(window.wbmpcReplay && window.wbmpcReplay.ready)"):
            assert time.monotonic() < deadline, "the replay never became ready"
            time.sleep(0.1)

    load(out.resolve().as_uri())
    assert browser.execute_script("return wbmpcReplay.trials") == [
        "airbrush/lateral_long/riccati/seed 0", "airbrush/lateral_long/slq/seed 0"]
    assert browser.execute_script("return wbmpcReplay.obstacles") == ["wall"]
    assert browser.execute_script('return wbmpcReplay.hasObject(["wbmpc", "obstacles", "wall", "0"])')
    lengths = []
    for t in (2.0, 20.0):
        browser.execute_script(f"wbmpcReplay.seek({t})")
        lengths.append(browser.execute_script("return wbmpcReplay.trailLength()"))
    assert 0 < lengths[0] < lengths[1]
    series_times = np.array(json.loads((folder / "trials.jsonl").read_text().splitlines()[-2])["series"]["time_s"])
    browser.execute_script("wbmpcReplay.seek(33.5)")
    pair = browser.execute_script("return wbmpcReplay.closestObstaclePair()")
    assert "wall" in pair and "base_link" in pair, pair
    keep = os.environ.get("WBMPC_SCREENSHOT_DIR")
    if keep:
        browser.save_screenshot(str(Path(keep) / "replay_lateral_long_wall.png"))
    a, b = browser.execute_script("return wbmpcReplay.scored")
    duration = browser.execute_script("return wbmpcReplay.duration")
    assert 0 < a < b <= duration + 1e-6 and len(series_times) > 0
    load(out.resolve().as_uri() + "#trial=1")
    assert browser.execute_script("return wbmpcReplay.trial") == 1
    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, errors


def test_replay_trial_names_match_a_unique_prefix_or_list_the_candidates(runs, tmp_path):
    runner = CliRunner()
    result = runner.invoke(main, ["replay", str(runs["with"]), "--trial", "airbrush/horiz",
                                  "--out", str(tmp_path / "p.html")])
    assert result.exit_code == 0, result.output
    result = runner.invoke(main, ["replay", str(runs["with"]), "--trial", "vert"])
    assert result.exit_code == 2 and "no trial 'vert'" in result.output
    assert "airbrush/horizontal_mid/riccati/0" in result.output


def test_the_html_report_is_one_page_with_sortable_tables_figures_and_the_replay(runs, browser):
    """report.html opens from disk: its tables sort by a clicked column, every figure is
    embedded and drawn, and the embedded replay becomes ready inside its frame."""
    page = runs["with"] / "report.html"
    html_text = page.read_text()
    assert "<script src" not in html_text.split("srcdoc")[0] and 'src="plots/' not in html_text
    browser.get(page.resolve().as_uri())
    deadline = time.monotonic() + 30
    while not browser.execute_script("return !!(window.wbmpcReport && window.wbmpcReport.ready)"):
        assert time.monotonic() < deadline
        time.sleep(0.1)
    assert browser.execute_script("return wbmpcReport.tables") >= 2
    images = browser.execute_script(
        "return Array.from(document.images).map((i) => [i.alt, i.complete && i.naturalWidth])")
    assert len(images) >= 3 and all(width > 100 for _, width in images), images
    # sort the timing or Table I column of the first table both ways
    first = browser.execute_script("""
        const table = document.querySelector("table");
        const th = table.querySelectorAll("thead th");
        const column = Array.from(th).findIndex((h) => h.textContent.includes("μ pos"));
        const read = () => Array.from(table.tBodies[0].rows).map((r) => parseFloat(r.cells[column].textContent));
        th[column].click(); const up = read();
        th[column].click(); const down = read();
        return [column, up, down];""")
    column, up, down = first
    assert column >= 0 and up == sorted(up) and down == sorted(down, reverse=True)
    frame = browser.find_element("css selector", "iframe.replay")
    browser.switch_to.frame(frame)
    try:
        deadline = time.monotonic() + 60
        while not browser.execute_script("return !!(window.wbmpcReplay && window.wbmpcReplay.ready)"):
            assert time.monotonic() < deadline, "the embedded replay never became ready"
            time.sleep(0.1)
        assert browser.execute_script("return wbmpcReplay.duration") > 30
    finally:
        browser.switch_to.default_content()
    keep = os.environ.get("WBMPC_SCREENSHOT_DIR")
    if keep:
        browser.save_screenshot(str(Path(keep) / "report_html.png"))
    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, errors
