"""Headless Chromium for the report: screenshots and driving the player (tests, pipeline).

Uses Debian's ``chromium`` and ``chromium-driver`` (``apt-get install chromium
chromium-driver``; ``make test`` installs them where it can) through Selenium.
"""
from __future__ import annotations

import shutil
import time
from pathlib import Path

CHROMIUM = ("chromium", "chromium-browser", "google-chrome")
DRIVER = ("chromedriver",)


class BrowserUnavailable(RuntimeError):
    """No headless Chromium on this machine (the message says what is missing)."""


def _find(names) -> str | None:
    return next((p for p in map(shutil.which, names) if p), None)


def missing() -> str:
    """What is missing for a headless browser here ("" when nothing is: it can run)."""
    absent = [what for what, names in (("chromium", CHROMIUM), ("chromedriver", DRIVER))
              if _find(names) is None]
    try:
        import selenium  # noqa: F401
    except ImportError:
        absent.append("the selenium package")
    return ", ".join(absent)


def chrome(width: int = 1280, height: int = 1600, extra_args=()):
    """A headless Chromium WebDriver (audio may play without a user gesture); ``extra_args``:
    more command-line switches (e.g. a fake microphone)."""
    absent = missing()
    if absent:
        raise BrowserUnavailable(f"no headless browser: {absent} not installed "
                                 "(apt-get install chromium chromium-driver)")
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service
    opts = Options()
    opts.binary_location = _find(CHROMIUM)
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--mute-audio",
                "--autoplay-policy=no-user-gesture-required", f"--window-size={width},{height}",
                *extra_args):
        opts.add_argument(arg)
    return webdriver.Chrome(service=Service(_find(DRIVER)), options=opts)


def fake_microphone(wav) -> tuple:
    """Chromium switches that grant the microphone and feed it the WAV file ``wav`` (once,
    not looped)."""
    return ("--use-fake-ui-for-media-stream", "--use-fake-device-for-media-stream",
            f"--use-file-for-fake-audio-capture={Path(wav).resolve()}%noloop")


def seek(driver, player: int, seconds: float, timeout: float = 5.0) -> dict:
    """Seek player ``player``'s audio to ``seconds`` and return its state once it has drawn
    that time: {"frame", "time", "method", "points": {track: 8 x 2 mm or None}}."""
    driver.execute_script("document.querySelectorAll('.avmap-player audio')[arguments[0]]"
                          ".currentTime = arguments[1];", player, seconds)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        state = driver.execute_script("return window.avmapPlayers[arguments[0]];", player)
        if state and abs(state["time"] - seconds) < 1e-3:
            return state
        time.sleep(0.02)
    raise TimeoutError(f"player {player} did not draw t = {seconds} s within {timeout} s")


def screenshots(page, top_png, player_png, seconds: float = 1.2) -> None:
    """PNG screenshots of a report page: the top of the page, and the first player at
    ``seconds``."""
    driver = chrome(height=1000)
    try:
        driver.get(Path(page).resolve().as_uri())
        driver.save_screenshot(str(top_png))
        el = driver.find_element("css selector", ".avmap-player")
        driver.execute_script("arguments[0].scrollIntoView()", el)
        seek(driver, 0, seconds)
        el.screenshot(str(player_png))
    finally:
        driver.quit()
