"""The explorer in a real browser: headless Chromium (the OS package) driven by Selenium.

Opens the page, checks that the latent plot and the 3-D view render and that every asset
comes from the local server, points at two latent positions and checks that the 3-D view
and the readout show the decoded pose there, then synthesises a movement and checks the
played frames against an independent DMP rollout. A screenshot is saved to
``$MOTIONLATENT_ARTEFACTS`` (default: the test's temporary folder; its path is logged).

Skips, with the reason, where Chromium, chromedriver, Selenium or Dash are missing
(``.ci/run`` installs them: apt ``chromium chromium-driver``, pip ``.[dev,viewer]``).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import pytest
import torch

pytestmark = pytest.mark.browser

_CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
_DRIVER = shutil.which("chromedriver")
if _CHROMIUM is None or _DRIVER is None:
    pytest.skip("headless browser test needs the chromium and chromium-driver packages",
                allow_module_level=True)
webdriver = pytest.importorskip("selenium.webdriver", reason="needs selenium (pip)")
pytest.importorskip("dash", reason='needs the viewer extra: pip install ".[viewer]"')

from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.common.keys import Keys  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402

from motionlatent.dmp import DiscreteDMP  # noqa: E402
from motionlatent.viewer import explore  # noqa: E402

_PLOT = "document.querySelector('#{} .js-plotly-plot')"


@pytest.fixture(scope="module")
def browser():
    options = webdriver.ChromeOptions()
    options.binary_location = _CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
                 "--window-size=1400,1000", "--use-angle=swiftshader",
                 "--enable-unsafe-swiftshader", "--disable-gpu-sandbox"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=webdriver.ChromeService(executable_path=_DRIVER),
                              options=options)
    yield driver
    driver.quit()


@pytest.fixture(scope="module")
def page(planar_space, browser):
    model, robot = planar_space
    server = explore(model, robot, dt=0.02, port=0, block=False)
    assert server.url.startswith("http://127.0.0.1:")
    browser.get(server.url)
    yield browser, server
    server.shutdown()


def _wait(driver, condition, timeout: float = 60.0):
    return WebDriverWait(driver, timeout, poll_frequency=0.1).until(lambda d: condition())


def _readout(driver, element: str) -> dict:
    return json.loads(driver.find_element(By.ID, element).text or "{}")


def _point_at(driver, u: float, v: float) -> None:
    """Move the mouse to latent point (u, v) of the latent plot and click there."""
    plot = driver.find_element(By.CSS_SELECTOR, "#latent .js-plotly-plot")
    x, y = driver.execute_script(
        f"const gd = {_PLOT.format('latent')}; const L = gd._fullLayout;"
        "return [L.xaxis._offset + L.xaxis.l2p(arguments[0]),"
        "        L.yaxis._offset + L.yaxis.l2p(arguments[1])];", u, v)
    size = plot.size
    ActionChains(driver).move_to_element_with_offset(
        plot, int(x - size["width"] / 2), int(y - size["height"] / 2)).click().perform()


def _shown_points(driver) -> torch.Tensor:
    """The 3-D view's stick-figure vertices (its first trace, None breaks dropped)."""
    xyz = driver.execute_script(
        f"const d = {_PLOT.format('body3d')}.data[0]; return [d.x, d.y, d.z];")
    return torch.tensor([[a, b, c] for a, b, c in zip(*xyz) if a is not None],
                        dtype=torch.float64)


def test_explorer_poses_and_plays_in_a_real_browser(page, planar_space, capsys):
    driver, server = page
    model, robot = planar_space
    # Both plots render: the latent plot's SVG with its heat map, the 3-D view's WebGL canvas.
    _wait(driver, lambda: driver.find_elements(By.CSS_SELECTOR, "#latent .main-svg")
          and driver.find_elements(By.CSS_SELECTOR, "#latent .heatmaplayer image")
          and driver.find_elements(By.CSS_SELECTOR, "#body3d .gl-container canvas"))
    traces = driver.execute_script(f"return {_PLOT.format('latent')}.data.map(t => t.type);")
    assert traces[:3] == ["scatter", "scatter", "heatmap"] and len(traces) == 6
    # Every script, style sheet and image comes from the local server: no internet needed.
    sources = driver.execute_script(
        "return [...document.querySelectorAll('script[src], link[href], img[src]')]"
        ".map(e => e.src || e.href);")
    assert sources and all(s.startswith(server.url) for s in sources), sources

    with torch.no_grad():
        Z = model.Z.detach()
    targets = [Z[5] * 0.9, Z[70] + torch.tensor([0.01, -0.01], dtype=torch.float64)]
    shown = []
    cell = torch.tensor(driver.execute_script(
        f"const d = {_PLOT.format('latent')}.data[2]; return [d.x[1] - d.x[0], d.y[1] - d.y[0]];"),
        dtype=torch.float64)
    for u, v in targets:
        _point_at(driver, float(u), float(v))

        def pointed() -> bool:
            # The mouse passes other cells on its way (each a hover); the click poses the
            # body at the heat-map cell (its centre) under the pointer.
            readout = _readout(driver, "pose-json")
            return bool(readout) and bool(
                ((torch.tensor(readout["z"]) - torch.stack([u, v])).abs() <= 0.6 * cell).all())

        _wait(driver, pointed)
        readout = _readout(driver, "pose-json")
        z = torch.tensor(readout["z"], dtype=torch.float64)
        with torch.no_grad():
            q = model.predict(z[None])[0][0]
        torch.testing.assert_close(torch.tensor(readout["joints"], dtype=torch.float64), q)
        _wait(driver, lambda: torch.allclose(_shown_points(driver)[-1], robot.fk(q),
                                             atol=1e-9))
        shown.append(q)
    assert (shown[0] - shown[1]).abs().max() > 0.05  # two different poses

    # Synthesis: the first demonstration (the default) with a new goal, played frame by frame.
    demo = model.Z.detach()[:40]
    goal = [round(float(demo[-1, 0]) + 0.1, 4), round(float(demo[-1, 1]) - 0.05, 4)]
    for i, value in enumerate(goal):
        field = driver.find_element(By.ID, f"param-1-{i}")
        field.send_keys(Keys.CONTROL, "a")
        field.send_keys(str(value), Keys.ENTER)
    _wait(driver, lambda: [float(driver.find_element(By.ID, f"param-1-{i}")
                                 .get_attribute("value")) for i in range(2)] == goal)
    driver.find_element(By.ID, "synthesise").click()
    seen = []

    def finished() -> bool:
        readout = _readout(driver, "frame-json")
        if readout:
            seen.append(readout["frame"])
            return readout["frame"] == readout["frames"] - 1
        return False

    _wait(driver, finished, timeout=120)
    assert len(set(seen)) >= 3 and seen == sorted(seen)  # frames played in order
    readout = _readout(driver, "frame-json")
    assert readout["frames"] == 40 and readout["parameters"]["g"] == pytest.approx(goal)
    # The start field shows the demonstration's start, rounded to 4 decimals.
    z0 = torch.tensor(readout["parameters"]["z0"], dtype=torch.float64)
    torch.testing.assert_close(z0, demo[0], atol=5e-5, rtol=0)
    with torch.no_grad():
        Z_new = DiscreteDMP().fit(demo[None], dt=0.02).modulate(
            z0=z0[None], g=torch.tensor([goal], dtype=torch.float64)).rollout()[0][0]
        q_last = model.predict(Z_new[-1:])[0][0]
    torch.testing.assert_close(torch.tensor(readout["joints"], dtype=torch.float64), q_last)
    torch.testing.assert_close(_shown_points(driver)[-1], robot.fk(q_last))
    path = torch.tensor(driver.execute_script(
        f"const d = {_PLOT.format('latent')}.data[1]; return [d.x, d.y];"),
        dtype=torch.float64).T
    torch.testing.assert_close(path, Z_new)

    time.sleep(0.5)  # let the WebGL view finish its last frame before the screenshot
    folder = Path(os.environ.get("MOTIONLATENT_ARTEFACTS", "") or server_tmp())
    folder.mkdir(parents=True, exist_ok=True)
    shot = folder / "explorer.png"
    assert driver.save_screenshot(str(shot)) and shot.stat().st_size > 10_000
    with capsys.disabled():  # the artefact's path in the test log, also when it passes
        print(f"\nexplorer screenshot: {shot}")


def server_tmp() -> Path:
    import tempfile

    return Path(tempfile.gettempdir()) / "motionlatent-artefacts"
