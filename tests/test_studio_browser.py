"""``anklerehab studio`` in a real browser: Debian's headless chromium driven by selenium (installed by
``tests/install_browser.sh``, which ``make test`` runs). The page loads, the 3D canvas renders,
moving the pose sliders shows the lengths ``anklerehab lengths --json`` gives, an edit followed by
Save writes a file that ``attachments validate`` accepts and whose lengths ``lengths --attachments``
reproduces, a request without the token is refused.

``python tests/test_studio_browser.py`` runs these tests and writes their screenshots to docs/
(docs/studio_model.png, studio_edit.png, studio_plan.png); the tests write them to a temporary folder.
"""
from __future__ import annotations

import io
import json
import os
import shutil
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from cli_run import run_cli

CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
# what works here: no sandbox as root, software WebGL (SwiftShader), and no background traffic that
# the closed network would refuse
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--enable-unsafe-swiftshader", "--window-size=1100,760")
WAIT_S = 30.0  # longest wait for the page to show something (every wait here is bounded)
SHOTS = Path(os.environ.get("ANKLEREHAB_STUDIO_SHOTS") or tempfile.mkdtemp(prefix="studio_shots_"))


def wait_for(condition, what: str, timeout: float = WAIT_S):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            value = condition()
        except Exception:  # the page is still changing under us (stale elements): try again
            value = None
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


@pytest.fixture(scope="module")
def studio(cli_plan):
    from anklerehab.studio.app import Studio
    from anklerehab.studio.session import StudioSession

    s = Studio(StudioSession(), plan_file=cli_plan("15,8")).start()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def browser():
    if not (os.access(CHROMIUM, os.X_OK) and os.access(CHROMEDRIVER, os.X_OK)):
        pytest.fail(f"{CHROMIUM} and {CHROMEDRIVER} are needed: run tests/install_browser.sh (as root; "
                    "'make test' does)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    profile = tempfile.mkdtemp(prefix="studio_chromium_")
    options.add_argument(f"--user-data-dir={profile}")
    driver = webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))
    driver.set_page_load_timeout(WAIT_S)
    driver.set_script_timeout(WAIT_S)
    yield driver
    driver.quit()
    shutil.rmtree(profile, ignore_errors=True)


def panel_rows(driver) -> dict:
    """The Model tab's table: element -> (L, r_a, r_s in mm, tension in N) as shown."""
    # one script call, not a WebDriver round trip per cell (each waits for a software-rendered frame)
    table = driver.execute_script("return Array.from(document.querySelectorAll('table tr')).map("
                                  "tr => Array.from(tr.querySelectorAll('td')).map(td => td.textContent))")
    return {cells[0]: tuple(float(c) for c in cells[1:]) for cells in table if len(cells) == 5}


def body_text(driver) -> str:
    return driver.execute_script("return document.body.innerText")


def tab(driver, name: str) -> None:
    """Open a tab of the control panel (a real click: Mantine's tabs ignore a script's click())."""
    driver.find_element("xpath", f"//*[@role='tab']//*[text()='{name}'] | //*[@role='tab'][text()='{name}']").click()


def visible(driver, selector: str) -> list:
    return driver.execute_script("return Array.from(document.querySelectorAll(arguments[0]))"
                                 ".filter(e => e.offsetParent !== null)", selector)


def dismiss_notices(driver) -> None:
    """Close viser's 'software WebGL' notice (it covers the scene in the screenshots)."""
    for button in driver.find_elements("css selector", ".mantine-Notification-closeButton"):
        try:
            button.click()
        except Exception:
            pass


def set_number(driver, index: int, value: float) -> None:
    """Type ``value`` into the index-th visible number box (a slider's) and confirm it."""
    from selenium.webdriver.common.keys import Keys

    box = driver.execute_script("return Array.from(document.querySelectorAll('input.mantine-NumberInput-input'))"
                                ".filter(b => b.offsetParent !== null)[arguments[0]]", index)
    box.click()
    box.send_keys(Keys.CONTROL, "a")
    box.send_keys(f"{value:g}", Keys.ENTER)


def screenshot(driver, name: str) -> np.ndarray:
    import matplotlib.image

    png = driver.get_screenshot_as_png()
    SHOTS.mkdir(parents=True, exist_ok=True)
    (SHOTS / name).write_bytes(png)
    return matplotlib.image.imread(io.BytesIO(png), format="png")


@pytest.fixture(scope="module")
def page(studio, browser):
    browser.get(studio.url)
    wait_for(lambda: len(panel_rows(browser)) == len(studio.session.model.paths), "the element panel")
    return browser


def test_page_loads_and_the_3d_canvas_renders(page, studio):
    assert page.current_url.rstrip("/").endswith(str(studio.gate.port))  # the token went into a cookie
    assert page.find_elements("css selector", "canvas")
    dismiss_notices(page)
    time.sleep(1.0)
    image = screenshot(page, "studio_model.png")
    scene = image[:, : int(0.68 * image.shape[1]), :3]  # left of the control panel
    drawn = np.any(np.abs(scene - 1.0) > 0.08, axis=2)  # not the white background
    colours = np.unique((scene[drawn] * 31).astype(int), axis=0)
    assert drawn.mean() > 0.03, f"only {drawn.mean():.2%} of the scene is drawn"
    assert len(colours) > 50  # shaded meshes, not a flat fill


def test_moving_the_sliders_shows_the_lengths_of_the_cli(page, capsys):
    set_number(page, 0, 10)
    set_number(page, 1, 5)
    wait_for(lambda: "theta_a = 10.00 deg, theta_s = 5.00 deg" in body_text(page),
             "the pose to update")
    code, out, err = run_cli(capsys, "lengths", "--ankle", "10", "--subtalar", "5", "--json")
    assert code == 0, err
    cli = json.loads(out)

    def agree():
        shown = panel_rows(page)
        return all(abs(shown[n][0] - 1e3 * v["length_m"]) < 6e-4 and abs(shown[n][1] - 1e3 * v["moment_arm_m"][0]) < 6e-4
                   for kind in ("ligaments", "muscles") for n, v in cli[kind].items())

    wait_for(agree, "the panel to show the CLI's lengths and moment arms at (10, 5) deg")


def test_edit_then_save_writes_a_valid_file_that_lengths_reproduces(page, studio, capsys, tmp_path):
    tab(page, "Edit")
    wait_for(lambda: "CFL" in body_text(page) and page.find_elements("css selector", "canvas"),
             "the Edit tab")
    # the drag: what the handle's callbacks do while it moves and when it is let go
    target = studio.session.points_G0("CFL")[1] + np.array([0.003, -0.002, 0.0])
    latency = studio.drag(1, target)
    assert 0 < latency < 5.0  # bounded (the measured latency is a benchmark: bench/bench_studio.py)
    assert studio.release(1, target) is not None
    wait_for(lambda: "moved CFL point 1" in body_text(page), "the edit to show")
    dismiss_notices(page)
    screenshot(page, "studio_edit.png")
    out = tmp_path / "edited.yaml"
    from selenium.webdriver.common.keys import Keys

    box = visible(page, "input.mantine-TextInput-input")[0]  # the Edit tab's one: "save to"
    box.send_keys(Keys.CONTROL, "a")
    box.send_keys(str(out))
    wait_for(lambda: studio.save_path.value == str(out), "the save path to reach the server")
    save = [b for b in visible(page, "button") if b.text.strip() == "Save"]
    assert len(save) == 1
    save[0].click()
    wait_for(out.exists, "the saved file")
    wait_for(lambda: f"saved {out}" in body_text(page), "the save message")
    assert "edited in studio" in out.read_text()
    code, _, err = run_cli(capsys, "attachments", "validate", str(out))
    assert code == 0, err
    code, text, err = run_cli(capsys, "lengths", "--ankle", "10", "--subtalar", "5", "--attachments", str(out), "--json")
    assert code == 0, err
    cli = json.loads(text)
    tab(page, "Model")

    def agree():
        shown = panel_rows(page)
        return all(abs(shown[n][0] - 1e3 * v["length_m"]) < 6e-4 for n, v in cli["ligaments"].items())

    wait_for(agree, "the panel to show the saved file's lengths")


def test_plan_view_animates_the_plan(page, studio):
    tab(page, "Plan")
    wait_for(lambda: "plan " in body_text(page) and studio.plan is not None, "the plan")
    t_end = float(studio.plan.t[-1])
    set_number(page, 0, round(0.5 * t_end, 2))
    q = studio.plan.q_at(round(0.5 * t_end, 2))
    want = f"theta_a = {np.degrees(q[0]):.2f} deg"
    wait_for(lambda: abs(studio.q[0] - q[0]) < 1e-9, "the foot to follow the plan's time")
    # the platform follows the foot: its drawn links have the platform's inverse-kinematics lengths at
    # the foot's orientation (XYZ Euler angles of R_G_foot, the end effector the foot is strapped to)
    from biomech.kinematics import euler_xyz_from_R_np
    from robot_interface.platform import default_platform

    R = np.asarray(studio.session.model.f_foot_rotation(studio.q))
    links = np.asarray(studio.platform_handle.points)[:4]
    drawn = np.linalg.norm(links[:, 1] - links[:, 0], axis=1)
    assert np.allclose(drawn, default_platform().lengths(euler_xyz_from_R_np(R)), atol=1e-9)
    assert np.ptp(drawn) > 1e-3                                      # a tilted platform: the links differ
    dismiss_notices(page)
    time.sleep(0.5)
    screenshot(page, "studio_plan.png")
    tab(page, "Model")
    wait_for(lambda: want in body_text(page), "the pose of the plan at half time")


def test_a_request_without_the_token_is_refused(studio, browser):
    base = f"http://127.0.0.1:{studio.gate.port}/"
    with pytest.raises(urllib.error.HTTPError) as refused:
        urllib.request.urlopen(base, timeout=5)
    assert refused.value.code == 403
    browser.delete_all_cookies()
    browser.get(base)
    assert "forbidden" in body_text(browser)
    assert not browser.find_elements("css selector", "canvas")


if __name__ == "__main__":  # regenerate the screenshots in docs/
    os.environ["ANKLEREHAB_STUDIO_SHOTS"] = str(Path(__file__).resolve().parents[1] / "docs")
    sys.exit(pytest.main([__file__, "-q", "-p", "no:randomly"]))
