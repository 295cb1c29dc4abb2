"""The report's player in a real headless browser: load, seek, play, switch methods, and the
contour it draws equals the FAP stream at that time."""
import numpy as np
import pytest

from avmap.frontend import features
from avmap.output import browser, player, render
from avmap.report import document

pytestmark = pytest.mark.skipif(bool(browser.missing()),
                                reason=f"no headless browser here: {browser.missing()}")


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    """A page with one player: 3 s of audio, ground truth and two methods (100 fps; the page
    carries FAPU rounded to integers)."""
    rng = np.random.default_rng(0)
    n, cols = 290, ["fap51", "fap52", "fap53", "fap54", "fap59", "fap60"]
    t = np.arange(n) / 100
    truth = np.column_stack([80 * np.sin(2 * np.pi * (1 + i) * t / 3) for i in range(6)])
    truth[100:105] = np.nan                                       # invalid frames: not drawn
    tracks = {"fhmmi-middle": truth[:-3] * 0.5 + rng.normal(0, 5, (n - 3, 6)),
              "ridge": -truth[:, ::-1]}
    rate = 16000
    wav = (0.1 * np.sin(2 * np.pi * 220 * np.arange(3 * rate) / rate), rate)
    colours = document.method_colours(tracks)
    html = document.html_page([("Player", player.player_html("test: u1", cols, truth, tracks,
                                                           wav, colours, "fhmmi-middle"))],
                            "player test", scripts=player.script())
    path = tmp_path_factory.mktemp("page") / "page.html"
    path.write_text(html)
    return path, cols, truth, tracks


def _expected(cols, values, k):
    return render.control_points(dict(zip(cols, values[k:k + 1].T)))[0]


def test_player_draws_the_fap_stream_at_the_audio_time(page, tmp_path):
    path, cols, truth, tracks = page
    driver = browser.chrome()
    try:
        driver.get(path.as_uri())
        for seconds in (0.5, 2.2):
            state = browser.seek(driver, 0, seconds)
            k = int(round((seconds - features.WIN_S / 2) * 100))
            assert state["frame"] == k and state["method"] == "fhmmi-middle"
            np.testing.assert_allclose(state["points"]["ground truth"],
                                       _expected(cols, np.round(truth), k), atol=1e-3)
            np.testing.assert_allclose(state["points"]["fhmmi-middle"],
                                       _expected(cols, np.round(tracks["fhmmi-middle"]), k),
                                       atol=1e-3)
        state = browser.seek(driver, 0, 1.0237)                   # frame 101: invalid truth
        assert state["frame"] == 101 and state["points"]["ground truth"] is None
        driver.execute_script("const s = document.querySelector('.avmap-player select');"
                              "s.value = 'ridge'; s.dispatchEvent(new Event('change'));")
        state = browser.seek(driver, 0, 2.0)
        assert state["method"] == "ridge"
        np.testing.assert_allclose(state["points"]["ridge"],
                                   _expected(cols, np.round(tracks["ridge"]), state["frame"]),
                                   atol=1e-3)
        # play at half speed: the audio clock advances about half as fast as the wall clock
        driver.find_element("css selector", "button[data-rate='0.5']").click()
        start = driver.execute_script(
            "const a = document.querySelector('.avmap-player audio'); a.currentTime = 0.2;"
            "return a.play().then(() => performance.now());")
        import time
        time.sleep(0.6)
        played, wall = driver.execute_script(
            "const a = document.querySelector('.avmap-player audio'); a.pause();"
            "return [a.currentTime, performance.now()];")
        ratio = (played - 0.2) / ((wall - start) / 1000)
        assert 0.3 < ratio < 0.7, ratio
        frame = driver.execute_script("return window.avmapPlayers[0].frame;")
        assert frame == int(round((played - features.WIN_S / 2) * 100))
        el = driver.find_element("css selector", ".avmap-player")
        el.screenshot(str(tmp_path / "player.png"))
        assert (tmp_path / "player.png").stat().st_size > 5000
    finally:
        driver.quit()
