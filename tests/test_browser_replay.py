"""The replay `relaff run --record` writes, opened in headless Chromium: the screenshot shows the robot
and the table, not a blank page.

"Blank" is measured, not guessed: an empty Meshcat page with the same camera is screenshotted too, and
only pixels that differ from it count. Among those, the table's beige, the robot's white links and
dark-grey joints, and the objects' saturated palette colours must each cover a real area.
Chromium is Debian's `chromium` (`.ci/run` installs it); without it the test is skipped.
"""

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pydrake")

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (apt-get install chromium)")

MODEL = str(Path(__file__).parent / "fixtures" / "planner" / "paper_model.dc")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--window-size=1024,768", "--virtual-time-budget=2500"]


def screenshot(html: Path, png: Path, profile: Path) -> np.ndarray:
    import cv2

    # Headless chromium here takes 4-7 s, but now and then never returns: one more try then.
    for attempt in range(2):
        user_dir = profile.with_name(f"{profile.name}_{attempt}")
        user_dir.mkdir()
        try:
            subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={user_dir}", f"--screenshot={png}", html.as_uri()],
                           check=True, timeout=90, capture_output=True)
            break
        except subprocess.TimeoutExpired:
            if attempt == 1:
                raise
    image = cv2.imread(str(png))
    assert image is not None, f"chromium wrote no screenshot {png}"
    return image[:, :, ::-1].astype(int)  # RGB


def classes(image: np.ndarray, blank: np.ndarray) -> dict[str, int]:
    """Pixel counts of what differs from the blank page, by colour class."""
    changed = np.abs(image - blank).max(axis=-1) > 12
    r, b = image[..., 0], image[..., 2]
    hi, lo = image.max(axis=-1), image.min(axis=-1)
    chroma = hi - lo
    return {
        "changed": int(changed.sum()),
        "table": int((changed & (r - b >= 6) & (r - b <= 40) & (hi > 140) & (chroma < 45)).sum()),
        "robot_white": int((changed & (lo > 215) & (chroma < 20)).sum()),
        "robot_dark": int((changed & (hi < 110) & (chroma < 25)).sum()),
        "objects": int((changed & (chroma > 100)).sum()),
    }


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    from pydrake.geometry import Meshcat

    from diagrams.closed_loop import CAMERA_TARGET_W, CAMERA_W
    from relaff_drake.cli import main
    from relaff_drake.scene import parse_scene, save_scene

    d = tmp_path_factory.mktemp("replay")
    scene = parse_scene({"objects": [{"id": "o1", "model": "sprism_a", "x": 10, "y": 35},
                                     {"id": "o2", "model": "bprism_a", "x": 12, "y": 55}]})
    save_scene(scene, d / "scene.json")
    replay = d / "replay.html"
    assert main(["run", str(d / "scene.json"), "--goal", "1", "--perception", "truth", "--model", MODEL,
                 "--episodes", "200", "--record", str(replay)]) == 0
    empty = Meshcat()
    empty.SetCameraPose(np.array(CAMERA_W), np.array(CAMERA_TARGET_W))
    (d / "blank.html").write_text(empty.StaticHtml())
    blank = screenshot(d / "blank.html", d / "blank.png", d / "profile_blank")
    return replay, classes(screenshot(replay, d / "replay.png", d / "profile_replay"), blank), \
        classes(blank, blank), d


def test_replay_is_a_standalone_page(shots):
    replay, *_ = shots
    text = replay.read_text()
    assert replay.stat().st_size > 500_000 and "<html" in text.lower()
    assert "http://localhost" not in text.split("<script")[0]  # everything is inline, no server needed


def test_screenshot_shows_robot_and_table(shots):
    _replay, seen, _blank, d = shots
    pixels = 1024 * 768
    assert seen["changed"] > 0.05 * pixels, seen  # not the blank page
    assert seen["table"] > 0.02 * pixels, seen    # the table top (about 8% in this view)
    assert seen["robot_white"] > 1500, seen       # torso, head, arm links
    assert seen["robot_dark"] > 1500, seen        # joints, hands, neck
    assert seen["objects"] > 300, seen            # the two boxes' palette colours


def test_the_check_tells_a_blank_page(shots):
    _replay, _seen, blank, _d = shots
    assert blank["changed"] == 0 and blank["table"] == 0 and blank["robot_white"] == 0
