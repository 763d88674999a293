"""eva console in a real browser: headless Chromium (Debian's chromium and chromium-driver,
driven by selenium) on the console of real missions on the real simulator.

Each test starts ``eva run`` or ``eva watch`` (free-running at twice real time), then
``eva console`` on its control endpoint, and acts through the page only: the map, the
camera, the teleop buttons, the mission buttons, the alarm list. Ground truth comes
from ``sim_truth.json``; the page's own view of the robot from ``window.evaConsole``.
"""

from __future__ import annotations

import math
import queue
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import ROOT, VG12, SimProcess, read_json, wait_until, write_world
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.actions.action_builder import ActionBuilder
from selenium.webdriver.common.by import By
from selenium.webdriver.remote.webdriver import WebDriver

SPEED = "2"  # free-running, as a real robot: the page sees it move
PAGE_TIMEOUT_S = 20
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1400,1000",
)


class ConsoleProcess:
    """``eva console`` in a child process on a free loopback port; ``url`` is what it prints."""

    def __init__(self, *connect: str, extra: tuple[str, ...] = (), host: str = "127.0.0.1") -> None:
        args = [a for endpoint in connect for a in ("--connect", endpoint)]
        self.process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "eva_missions.cli",
                "console",
                *args,
                "--http",
                f"{host}:0",
                *extra,
            ],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self._lines: queue.Queue[str] = queue.Queue()
        threading.Thread(
            target=lambda: [self._lines.put(x) for x in self.process.stdout], daemon=True
        ).start()
        self._url: str | None = None

    @property
    def url(self) -> str:
        """The page's address, once the console has reached its endpoint and serves."""
        if self._url is None:
            try:
                line = self._lines.get(timeout=60)
            except queue.Empty:
                raise AssertionError("eva console printed no address within 60 s") from None
            assert line.startswith("eva console: http://"), line
            self._url = line.split(": ", 1)[1].strip()
        return self._url

    @property
    def base(self) -> str:
        return self.url.split("/?")[0]

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        for stream in (self.process.stdout, self.process.stderr):
            if stream:
                stream.close()


@pytest.fixture
def console() -> Iterator:
    started: list[ConsoleProcess] = []

    def start(*connect: str, extra: tuple[str, ...] = ()) -> ConsoleProcess:
        process = ConsoleProcess(*connect, extra=extra)
        started.append(process)
        return process

    yield start
    for process in started:
        process.stop()


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[WebDriver]:
    chromium, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if chromium is None or driver is None:
        pytest.fail("chromium and chromium-driver are needed: run tools/install-test-deps")
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for flag in (*CHROMIUM_FLAGS, f"--user-data-dir={tmp_path_factory.mktemp('chromium')}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    browser = webdriver.Chrome(options=options, service=Service(driver))
    browser.set_page_load_timeout(PAGE_TIMEOUT_S)
    browser.set_script_timeout(PAGE_TIMEOUT_S)
    yield browser
    browser.quit()


def console_then_run(console, eva_run, monkeypatch, *args: str, **kwargs) -> tuple:
    """Start the console first, on the control endpoint the run will listen on, so that it
    is linked before the mission publishes anything (a question is published once)."""
    import eva_missions.transport.session as session_module

    control = session_module.free_loopback_endpoint()
    page = console(control)
    with monkeypatch.context() as patch:  # eva_run's helper picks the endpoint this way
        patch.setattr(session_module, "free_loopback_endpoint", lambda: control)
        run = eva_run(*args, **kwargs)
    assert run.control == control
    return page, run


def open_page(browser: WebDriver, url: str) -> None:
    """Load the console and wait until it shows the map and the robot."""
    browser.get("about:blank")  # the previous page stops asking its (stopped) console
    browser.get_log("browser")  # and its messages are forgotten
    browser.get(url)
    assert wait_until(
        lambda: browser.execute_script(
            "return !!(window.evaConsole && evaConsole.ready() && evaConsole.robotPose())"
        ),
        PAGE_TIMEOUT_S,
    ), "the page never showed the map and the robot"


def errors(browser: WebDriver) -> list[dict]:
    return [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]


def pose(browser: WebDriver) -> list[float]:
    return browser.execute_script("return evaConsole.robotPose()")


def near(shown: list[float] | None, point: tuple[float, float], within: float = 0.2) -> bool:
    return shown is not None and math.dist(shown[:2], point) < within


def click_world(browser: WebDriver, x: float, y: float) -> None:
    point = browser.execute_script(
        "return evaConsole.worldToClient(arguments[0], arguments[1])", x, y
    )
    actions = ActionBuilder(browser)
    actions.pointer_action.move_to_location(round(point["x"]), round(point["y"])).click()
    actions.perform()


def text_of(browser: WebDriver, element_id: str) -> str:
    return browser.find_element(By.ID, element_id).text


def click(browser: WebDriver, element_id: str) -> None:
    browser.find_element(By.ID, element_id).click()


def start_obstacle_mapping(endpoint: str) -> None:
    """Start a simulator's obstacle mapping (what a mission's ``detect_obstacles`` does)."""
    from eva_missions.backend import Backend
    from eva_missions.transport.session import open_session

    with open_session(connect=[endpoint]) as session:
        backend = Backend(session)
        try:
            backend.connect(30.0)
            answer = backend.call("perception", {"op": "start"}, timeout_s=60.0)
        finally:
            backend.close()
    assert answer.get("ok"), answer


HIDDEN_AT = "evaPagehide"  # where the page notes, in its own storage, when it went away


def speeds_after_closing(browser: WebDriver, control: str) -> list[tuple[float, float, float]]:
    """Navigate away from the page; ``(wall epoch s, robot s, |linear| + |angular|)`` from
    the robot's state, sampled from just before until it has stood still for a while (at
    most 5 wall s). The page notes the wall clock of its ``pagehide`` in localStorage."""
    from eva_missions.monitor import open_tool_session
    from eva_missions.transport.rpc import RpcClient

    browser.execute_script(
        "addEventListener('pagehide', () => localStorage.setItem(arguments[0],"
        " String((performance.timeOrigin + performance.now()) / 1000)))",
        HIDDEN_AT,
    )
    samples: list[tuple[float, float, float]] = []
    with open_tool_session(control, mode="client") as session:
        rpc = RpcClient(session, 3.0)

        def sample() -> None:
            state = rpc.call("eva/eva/srv/state")
            v = state.get("velocity", {})
            speed = abs(v.get("linear", 0.0)) + abs(v.get("angular", 0.0))
            samples.append((time.time(), state["t"], speed))

        navigate = threading.Thread(target=browser.get, args=("about:blank",))
        sample()
        navigate.start()  # sample while the browser leaves the page
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            sample()
            if not navigate.is_alive() and all(s == 0.0 for _, _, s in samples[-10:]):
                break
            time.sleep(0.02)
        navigate.join(10)
    return samples


def robot_time_at(samples: list[tuple[float, float, float]], wall: float) -> float:
    """The robot's clock at wall time ``wall``: that of the last sample taken before it."""
    before = [t for w, t, _ in samples if w <= wall]
    assert before, "no state sample before the page went away"
    return before[-1]


def test_teleop_camera_pause_and_capture_from_the_page(
    tmp_path: Path, eva_run, console, browser
) -> None:
    report = tmp_path / "report"
    run = eva_run("missions/teleop.yaml", report=report, speed=SPEED)
    page = console(run.control)
    open_page(browser, page.url)
    assert errors(browser) == []
    assert wait_until(lambda: "teleop" in text_of(browser, "mission-state"), 15)

    # camera frames arrive and change while the robot turns under teleop
    camera = browser.find_element(By.ID, "camera")
    first_frames, first_image = int(camera.get_attribute("data-frames")), camera.screenshot_as_png
    start = pose(browser)
    click(browser, "takeover")
    for button in ("tele-up", "tele-left"):  # 0.125 m/s forward, 0.5 rad/s left
        click(browser, button)
    assert wait_until(lambda: math.dist(pose(browser)[:2], start[:2]) > 0.15, 15), pose(browser)
    # frames keep coming while it turns (on a loaded machine, slower than the 5 fps figure)
    assert wait_until(lambda: int(camera.get_attribute("data-frames")) >= first_frames + 5, 15), (
        camera.get_attribute("data-frames")
    )
    assert camera.screenshot_as_png != first_image
    assert "TELEOP" in text_of(browser, "teleop-cmd")
    assert wait_until(lambda: "(taken over)" in text_of(browser, "mission-state"), 10)

    # closing the page stops the robot within 0.5 s of robot time (the console releases
    # at once; the robot's own dead-man would stop it 0.5 s after the last command)
    samples = speeds_after_closing(browser, run.control)
    assert samples[-1][2] == 0.0, samples[-5:]
    open_page(browser, page.url)
    hidden = float(browser.execute_script("return localStorage.getItem(arguments[0])", HIDDEN_AT))
    went_away = robot_time_at(samples, hidden)
    moving = [round(t - went_away, 3) for _, t, speed in samples if speed > 1e-6]
    assert max(moving) <= 0.5, moving  # robot s after the page went away, still moving

    # pause and resume from the page: the mission's own journal says so
    click(browser, "pause")
    assert run.wait_for("mission_paused", 15)
    assert wait_until(lambda: "paused" in text_of(browser, "mission-state"), 10)
    click(browser, "resume")
    assert run.wait_for("mission_resumed", 15)
    assert wait_until(lambda: "running" in text_of(browser, "mission-state"), 10)

    click(browser, "capture")
    assert wait_until(lambda: any((report / "photos").glob("frame-*.png")), 15)
    assert errors(browser) == []
    # a click goal the mission refuses (it has no goto_queue) says so, not "sending..."
    click_world(browser, 0.5, 0.0)
    assert wait_until(lambda: "refused" in text_of(browser, "goal-status"), 10)
    assert "goto_queue" in text_of(browser, "goal-status"), text_of(browser, "goal-status")
    click(browser, "cancel")
    returncode, stderr = run.finish(30)
    assert returncode == 130, stderr[-2000:]


CLICK_MISSION = """\
mission: click_to_go
root:
  sequence:
    - wait: 8
    - ask_operator: {question: drive by clicks?, options: [go, stop], timeout: 300,
                     default: stop}
    - goto_queue: {idle_s: 300}
"""


def test_a_click_on_the_map_drives_the_robot_there(
    tmp_path: Path, eva_run, console, browser, monkeypatch, sim_process
) -> None:
    mission = tmp_path / "click.yaml"
    mission.write_text(CLICK_MISSION)
    report = tmp_path / "report"
    # the simulator apart, so that its obstacle mapping is started before the mission
    # connects: its first start loads the perception code, which takes longer than the
    # executive's 2 s call timeout on a busy machine
    world = ROOT / "worlds" / "vg12_obstacles" / "world.yaml"  # a box, a cylinder, a leak
    sim = sim_process(world, SPEED, ("--truth", str(tmp_path / "truth.json")))
    start_obstacle_mapping(sim.endpoint)
    page, run = console_then_run(
        console,
        eva_run,
        monkeypatch,
        str(mission),
        "--connect",
        sim.endpoint,
        report=report,
        speed=SPEED,
    )
    open_page(browser, page.url)
    # the question appears with its options; the answer lets the mission go on
    button = "#questions [data-answer=go]"
    assert wait_until(lambda: browser.find_elements(By.CSS_SELECTOR, button), 60), (
        run.journal_text()[-1500:]
    )
    browser.find_element(By.CSS_SELECTOR, button).click()
    assert run.wait_for("operator_answer", 15)
    assert '"text": "go"' in run.journal_text()
    assert wait_until(lambda: not browser.find_elements(By.CSS_SELECTOR, button), 10)
    assert wait_until(
        lambda: (
            browser.find_elements(By.CSS_SELECTOR, "#tree li[data-status=RUNNING]")
            and "GotoQueue) RUNNING" in text_of(browser, "tree")
        ),
        15,
    ), text_of(browser, "tree")
    goal = (1.0, -2.3)
    on_page = browser.execute_script(
        "var p = evaConsole.worldToClient(1.0, -2.3);return evaConsole.clientToWorld(p.x, p.y);"
    )
    assert math.dist((on_page["x"], on_page["y"]), goal) < 1e-6
    click_world(browser, *goal)
    start = pose(browser)
    assert wait_until(lambda: math.dist(pose(browser)[:2], start[:2]) > 0.3, 30), (
        text_of(browser, "goal-status"),
        run.journal_text()[-2000:],
    )
    status = browser.find_element(By.ID, "goal-status")
    assert wait_until(lambda: status.get_attribute("data-state") == "reached", 90), (
        status.text,
        run.journal_text()[-2500:],
    )
    shown = pose(browser)
    assert math.dist(shown[:2], goal) < 0.3, shown
    assert browser.find_elements(By.CSS_SELECTOR, "#tree li[data-status=RUNNING]")

    # on the way the map gained the box the LiDAR found and the gas readings with their map
    def page_state(part: str):
        return browser.execute_script(f"return evaConsole.state().{part}")

    assert wait_until(
        lambda: any(
            math.dist((o["x"], o["y"]), (2.0, -1.7)) < 0.3 for o in page_state("obstacles")
        ),
        30,  # snapshots every 5 s, every 20 s once they stop changing
    ), page_state("obstacles")
    assert page_state("gas.length") >= 10
    assert wait_until(lambda: page_state("gasMap") is not None, 10)
    assert errors(browser) == []  # before the end: then the camera's backend goes away
    click(browser, "cancel")
    returncode, stderr = run.finish(30)
    assert returncode == 130, stderr[-2000:]
    sim.stop()  # it writes the truth as it exits
    truth = read_json(tmp_path / "truth.json")
    assert math.dist(truth["final_pose"][:2], goal) < 0.3, truth["final_pose"]


def test_an_alarm_under_eva_watch_appears_with_its_outcome(
    tmp_path: Path, eva_run, console, browser, monkeypatch
) -> None:
    # the detector spikes at t = 8 s with no gas around: the robot goes, measures, dismisses
    world = write_world(
        tmp_path / "world",
        "map: map.yaml\ndock: [-0.5, 2.4, 0.0]\ngas_detectors:\n"
        "  - {id: gd-1, position: [0.15, 0.84],\n"
        "     fault: {type: spike, at: 8.0, duration: 30.0, value: 45.0}}\n",
    )
    page, run = console_then_run(
        console,
        eva_run,
        monkeypatch,
        "missions/patrol.yaml",
        "missions/gas_alarm_response.yaml",
        "--world",
        str(world),
        report=tmp_path / "report",
        speed=SPEED,
        command="watch",
    )
    open_page(browser, page.url)
    rows = "#alarm-table tbody tr[data-detector=gd-1]"
    assert wait_until(lambda: browser.find_elements(By.CSS_SELECTOR, rows), 60), "no alarm"
    row_text = f"return document.querySelector('{rows}').textContent"  # rows are redrawn
    assert wait_until(lambda: "dismissed" in browser.execute_script(row_text), 180), (
        browser.execute_script(row_text)
    )
    assert errors(browser) == []


def test_the_selector_switches_between_live_robots(tmp_path: Path, console, browser) -> None:
    bob_world = write_world(tmp_path / "bob", "map: map.yaml\nrobot: {start: [1.0, -2.3, 0.0]}\n")
    eva_world = write_world(tmp_path / "eva", "map: map.yaml\n")
    sims = [SimProcess(bob_world, "1", ("--robot", "bob")), SimProcess(eva_world, "1")]
    try:
        # with a token the page works as well, and takes the token out of the address bar;
        # the printed address carries a token with '&', '#' and '+' whole
        token = "0123456789&ab#c+d"
        page = console(*(sim.endpoint for sim in sims), extra=("--token", token))
        assert "token=0123456789%26ab%23c%2Bd" in page.url, page.url
        open_page(browser, page.url)
        assert "token" not in browser.current_url
        select = browser.find_element(By.ID, "robot-select")

        def names() -> list[str]:
            options = select.find_elements(By.TAG_NAME, "option")
            return sorted(o.get_attribute("value") for o in options if "offline" not in o.text)

        assert wait_until(lambda: names() == ["bob", "eva"], 20), names()
        assert near(pose(browser), (0.0, 0.0))  # eva first, at the origin
        select.find_element(By.CSS_SELECTOR, "option[value=bob]").click()
        assert wait_until(lambda: near(pose(browser), (1.0, -2.3)), 20), pose(browser)
        assert select.get_attribute("value") == "bob"
        assert errors(browser) == [], errors(browser)
        # a wrong token says so, instead of "console link lost, retrying..." for ever
        browser.get("about:blank")
        browser.get(f"{page.base}/?robot=eva&token=wrongwrongwrongwrong")
        assert wait_until(lambda: "token missing or invalid" in text_of(browser, "links"), 20)
    finally:
        for sim in sims:
            sim.stop()


def journal_events(run, kind: str) -> list[dict]:
    import json

    lines = run.journal_text().splitlines()
    return [e for e in map(json.loads, filter(None, lines)) if e["type"] == kind]


def closest_approach(truth: dict, point: tuple[float, float]) -> float:
    """How near the true robot came to ``point`` over the whole run (sim_truth.json)."""
    return min(math.dist((x, y), point) for _, x, y, _ in truth["trajectory"])


def page_value(browser: WebDriver, expression: str):
    return browser.execute_script(f"return {expression}")


REPLACE_MISSION = """\
mission: click_replace
root:
  sequence:
    - ask_operator: {question: drive by clicks?, options: [go, stop], timeout: 300,
                     default: stop}
    - goto_queue: {idle_s: 300}
"""


def test_a_second_click_replaces_the_first_goal_and_the_plan_is_drawn(
    tmp_path: Path, eva_run, console, browser, sim_process
) -> None:
    mission = tmp_path / "replace.yaml"
    mission.write_text(REPLACE_MISSION)
    sim = sim_process(VG12, SPEED, ("--truth", str(tmp_path / "truth.json")))
    run = eva_run(str(mission), "--connect", sim.endpoint, report=tmp_path / "r", speed=SPEED)
    # the question is asked before the console exists: the page shows it all the same
    assert run.wait_for("operator_question", 30), run.journal_text()[-1500:]
    page = console(run.control)
    open_page(browser, page.url)
    button = "#questions [data-answer=go]"
    assert wait_until(lambda: browser.find_elements(By.CSS_SELECTOR, button), 10)
    browser.find_element(By.CSS_SELECTOR, button).click()
    assert wait_until(lambda: "GotoQueue) RUNNING" in text_of(browser, "tree"), 15)

    first, second = (1.0, -2.3), (-0.3, 0.5)
    start = pose(browser)
    click_world(browser, *first)
    # the plan of the navigate goal is drawn, and leads to the click
    assert wait_until(lambda: page_value(browser, "evaConsole.drawn().plan") >= 2, 10), page_value(
        browser, "evaConsole.state().plan"
    )
    plan = page_value(browser, "evaConsole.state().plan.points")
    assert math.dist(plan[-1], first) < 0.2, plan
    assert wait_until(lambda: math.dist(pose(browser)[:2], start[:2]) > 0.3, 15)
    click_world(browser, *second)  # replaces the first, on its way
    status = browser.find_element(By.ID, "goal-status")
    assert wait_until(lambda: status.get_attribute("data-state") == "reached", 30), (
        status.text,
        run.journal_text()[-2000:],
    )
    goals = page_value(browser, "[...evaConsole.state().goals.values()]")
    assert [g["state"] for g in goals] == ["replaced", "reached"], goals
    assert near(goals[0]["goal"], first, 0.05) and near(goals[1]["goal"], second, 0.05)
    replaced, reached = (journal_events(run, k) for k in ("goto_replaced", "goto_reached"))
    assert len(replaced) == 1 and near(replaced[0]["detail"]["goal"], first, 0.05)
    assert len(reached) == 1 and near(reached[0]["detail"]["goal"], second, 0.05)
    assert not journal_events(run, "skill_failure")
    assert errors(browser) == []
    click(browser, "cancel")
    returncode, stderr = run.finish(30)
    assert returncode == 130, stderr[-2000:]
    sim.stop()  # it writes the truth as it exits
    truth = read_json(tmp_path / "truth.json")
    assert math.dist(truth["final_pose"][:2], second) < 0.3, truth["final_pose"]
    assert closest_approach(truth, first) > 0.3  # the first goal was never reached


ROUTE_MISSION = """\
mission: route_then_clicks
root:
  sequence:
    - wait: 2  # the console links to the fresh executive first: events are not replayed
    - follow_route: {waypoints: [[0.5, 0.0], [30.0, 30.0], [0.5, -0.6]],
                     on_unreachable: skip}
    - goto_queue: {idle_s: 300}
"""


def test_route_checkpoints_are_drawn_and_esc_stops_a_click_goal(
    tmp_path: Path, eva_run, console, browser, monkeypatch, sim_process
) -> None:
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys

    mission = tmp_path / "route.yaml"
    mission.write_text(ROUTE_MISSION)
    sim = sim_process(VG12, SPEED, ("--truth", str(tmp_path / "truth.json")))
    page, run = console_then_run(
        console,
        eva_run,
        monkeypatch,
        str(mission),
        "--connect",
        sim.endpoint,
        report=tmp_path / "r",
        speed=SPEED,
    )
    open_page(browser, page.url)
    # checkpoints: numbered, current while driven to, then visited; the one off the map
    # is skipped (its marker is drawn wherever it is, off the canvas)
    seen: set[str] = set()

    def route_done() -> bool:
        drawn = page_value(browser, "evaConsole.drawn().checkpoints")
        seen.update(drawn)
        return drawn.get("visited", 0) == 2 and drawn.get("skipped", 0) == 1

    assert wait_until(route_done, 90), (  # 30 s was short for a loaded run at 2x
        seen,
        page_value(browser, "[...evaConsole.state().checkpoints.values()]"),
    )
    assert "current" in seen, seen
    shown = page_value(browser, "[...evaConsole.state().checkpoints.values()]")
    assert [(c["index"], c["state"]) for c in shown] == [
        (0, "visited"),
        (1, "skipped"),
        (2, "visited"),
    ]
    assert shown[1]["reason"] == "invalid_goal"
    assert wait_until(lambda: "GotoQueue) RUNNING" in text_of(browser, "tree"), 15)

    goal = (1.0, -2.3)
    start = pose(browser)
    click_world(browser, *goal)
    assert wait_until(lambda: math.dist(pose(browser)[:2], start[:2]) > 0.3, 15)
    ActionChains(browser).send_keys(Keys.ESCAPE).perform()
    status = browser.find_element(By.ID, "goal-status")
    assert wait_until(lambda: status.get_attribute("data-state") == "cancelled", 10), (
        status.text,
        run.journal_text()[-2000:],
    )
    cancelled = journal_events(run, "goto_cancelled")
    assert len(cancelled) == 1 and near(cancelled[0]["detail"]["goal"], goal, 0.05), cancelled

    def still() -> bool:  # the robot stands: the pose shown does not change for 1 s
        before = pose(browser)
        time.sleep(1.0)
        return math.dist(before[:2], pose(browser)[:2]) < 0.01

    assert wait_until(still, 10)
    assert "GotoQueue) RUNNING" in text_of(browser, "tree")  # the skill goes on, idle
    assert page_value(browser, "evaConsole.state().plan") is None  # no goal, no plan
    assert errors(browser) == []
    click(browser, "cancel")
    returncode, stderr = run.finish(30)
    assert returncode == 130, stderr[-2000:]
    sim.stop()
    truth = read_json(tmp_path / "truth.json")
    assert closest_approach(truth, goal) > 0.3, truth["final_pose"]
