"""The real Rerun viewer renders a recording headless (lavapipe) and the picture shows it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from viz_scene import Bundle

from hsitool.viz import write_recording
from hsitool.viz.screenshot import LAVAPIPE_ICD, cli_screenshot, screenshot
from hsitool.viz.style import HUMAN_PALETTE, ROBOT_COLOUR, VARIABLE_COLOURS

pytestmark = [
    pytest.mark.skipif(
        not LAVAPIPE_ICD.is_file(),
        reason=f"no Vulkan software driver: {LAVAPIPE_ICD} missing (install mesa-vulkan-drivers)",
    ),
    # one pytest-xdist worker runs these one after the other: never two software-rendered
    # viewers at once on the suite's cores
    pytest.mark.xdist_group("rerun-viewer"),
]

# regions of the default blueprint (fractions of width, height): the world view is the left
# 2/5; the causal graph view is the first of three views in the lower half of the right 3/5
WORLD = (0.0, 0.4, 0.07, 0.95)
GRAPH = (0.4, 0.6, 0.52, 0.95)


def _pixels(png: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(png).convert("RGB")).astype(np.int16)


def _count(img: np.ndarray, region: tuple[float, float, float, float], rgb: tuple[int, ...]) -> int:
    h, w, _ = img.shape
    x0, x1, y0, y1 = region
    sub = img[int(y0 * h) : int(y1 * h), int(x0 * w) : int(x1 * w)]
    return int((np.abs(sub - np.array(rgb[:3])).max(axis=2) <= 25).sum())


def _load_failed(img: np.ndarray) -> bool:
    """No view drew anything: neither the robot nor a graph node nor a human."""
    colours = [ROBOT_COLOUR, *HUMAN_PALETTE[:2]]
    return (
        sum(_count(img, WORLD, c) for c in colours) == 0
        and _count(img, GRAPH, VARIABLE_COLOURS["v"]) == 0
    )


def _check_picture(png: Path) -> None:
    img = _pixels(png)
    assert img.std() > 10 and len(np.unique(img.reshape(-1, 3), axis=0)) > 200, "blank picture"
    assert _count(img, WORLD, ROBOT_COLOUR) > 60, "no robot in the world view"
    assert sum(_count(img, WORLD, c) for c in HUMAN_PALETTE[:2]) > 60, "no humans in the world"
    for var in ("v", "d_g"):
        assert _count(img, GRAPH, VARIABLE_COLOURS[var]) > 30, f"no node {var} in the graph view"


@pytest.fixture(scope="module")
def recording(bundle: Bundle, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("viewer") / "rec.rrd"
    return write_recording(
        bundle.log,
        out,
        features=bundle.features,
        graph=bundle.graph,
        predictions=bundle.predictions,
    )


def test_rerun_cli_headless_screenshot(
    recording: Path, tmp_path: Path, rerun_env: dict[str, str]
) -> None:
    """`rerun FILE --headless --screenshot-to PNG --window-size 1280x720 --renderer vulkan`."""
    png = tmp_path / "shot.png"
    env = dict(rerun_env, VK_ICD_FILENAMES=str(LAVAPIPE_ICD))
    # rerun 0.41's viewer now and then fails to load a file through its "viewer catalog"
    # ("Data source finished without loading a recording": an empty page); such a picture,
    # and only such, is taken again
    for _attempt in range(3):
        res = cli_screenshot(recording, png, size="1280x720", env=env)
        assert res.returncode == 0, res.stderr[-2000:]
        assert png.is_file()
        if not _load_failed(_pixels(png)):
            break
    _check_picture(png)


@pytest.mark.slow
def test_screenshot_at_a_chosen_time(
    recording: Path, tmp_path: Path, rerun_env: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    for key, value in rerun_env.items():
        monkeypatch.setenv(key, value)
    png = screenshot(recording, tmp_path / "at.png", at=12.0)
    _check_picture(png)
    # at 12 s p:7 is inside the robot's velocity obstacle: a red cone is drawn
    from hsitool.viz.style import VO_INSIDE_COLOUR

    assert _count(_pixels(png), WORLD, VO_INSIDE_COLOUR) > 100


@pytest.mark.slow
def test_connect_streams_to_a_running_viewer(
    bundle: Bundle, tmp_path: Path, rerun_env: dict[str, str]
) -> None:
    """A headless viewer we start receives the recording, blueprint included."""
    import subprocess
    import time

    from rerun.experimental import ViewerClient

    from hsitool.viz.screenshot import _free_port, rerun_executable, viewer_env

    port = _free_port()
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    proc = subprocess.Popen(
        [rerun_executable(), "--headless", "--port", str(port), "--renderer", "vulkan"],
        env=viewer_env(rerun_env),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                client = ViewerClient.connect(url)
                client.get_state()
                break
            except Exception:
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise
                time.sleep(0.3)
        out = write_recording(
            bundle.log, tmp_path / "tee.rrd", features=bundle.features, connect=url
        )
        assert out.is_file()  # the file is written too (tee)
        lines: dict[str, tuple[int, int]] = {}
        while time.monotonic() < deadline:
            state = client.get_state()
            lines = {t.name: (t.start, t.end) for r in state.recordings for t in r.timelines}
            if "time" in lines and {v.name for v in state.views} >= {"World", "v"}:
                break
            time.sleep(0.3)
        assert lines["time"] == (0, 19_900_000_000)
        assert lines["sample"] == (0, 199)
    finally:
        proc.terminate()
        proc.wait(timeout=30)


@pytest.mark.slow
def test_serve_hosts_the_recording_for_viewers(bundle: Bundle, rerun_env: dict[str, str]) -> None:
    """serve_recording (the --serve path) hosts a gRPC server a viewer can open."""
    import subprocess
    import time

    from rerun.experimental import ViewerClient

    from hsitool.viz import load_inputs, serve_recording
    from hsitool.viz.screenshot import _free_port, rerun_executable, viewer_env

    rec, uri = serve_recording(load_inputs(bundle.log, features=bundle.features), port=_free_port())
    port = _free_port()
    proc = subprocess.Popen(
        [rerun_executable(), "--headless", "--port", str(port), "--renderer", "vulkan", uri],
        env=viewer_env(rerun_env),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 60
        lines: dict[str, tuple[int, int]] = {}
        while time.monotonic() < deadline and "time" not in lines:
            try:
                state = ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy").get_state()
                lines = {t.name: (t.start, t.end) for r in state.recordings for t in r.timelines}
            except ConnectionError:
                pass
            time.sleep(0.3)
        assert lines.get("time") == (0, 19_900_000_000)
    finally:
        proc.terminate()
        proc.wait(timeout=30)
        rec.disconnect()
