"""A kidnapped robot during a mission: the divergence is an event in the report."""

from __future__ import annotations

from pathlib import Path

from conftest import read_json


def test_kidnap_during_a_mission_is_reported_as_divergence(
    tmp_path: Path, eva_run, sim_process, backend_of
) -> None:
    # kidnap is a test service of the simulator (--test-services), served on its own
    # endpoint only: never by a real backend, never through an executive.
    sim = sim_process(speed="2", extra=("--test-services",))
    run = eva_run(
        "missions/route.yaml",
        "--max-time",
        "40",
        "--param",
        "route=[[2.75, -0.8], [3.5, 0.25]]",
        "--connect",
        sim.endpoint,
        report=tmp_path,
        speed="2",
    )
    assert run.wait_for("skill_start")
    backend = backend_of(sim)
    backend.call("kidnap", {"pose": [4.5, -2.0, 2.0]})
    run.finish()
    events = read_json(tmp_path / "report.json")["events"]
    diverged = [e for e in events if e["type"] == "localisation_diverged"]
    assert diverged, [e["type"] for e in events][-20:]


def test_a_divergence_between_two_ticks_is_reported() -> None:
    from eva_missions.executive import DIVERGED, RECOVERED, divergence_events

    assert divergence_events(False, 0, False, 0) == []
    assert divergence_events(False, 0, True, 1) == [(DIVERGED, False)]
    assert divergence_events(True, 1, True, 1) == []
    assert divergence_events(True, 1, False, 1) == [(RECOVERED, False)]
    # Lost and found again between the ticks: only the count shows it.
    assert divergence_events(False, 1, False, 2) == [(DIVERGED, True), (RECOVERED, True)]
    # A backend without a count (a driver of its own) still reports the flag.
    assert divergence_events(False, 0, True, 0) == [(DIVERGED, False)]


def test_episodes_after_a_backend_restart_are_reported() -> None:
    from eva_missions.executive import DIVERGED, RECOVERED, DivergenceWatch

    watch = DivergenceWatch()
    assert watch.read(False, 3) == []  # episodes before the mission are not its
    assert watch.read(False, 4) == [(DIVERGED, True), (RECOVERED, True)]
    assert watch.read(False, 0) == []  # the backend restarted: its count starts again
    # The restarted backend's first episode, between two ticks: a count that had kept
    # the highest reading (4) would not show it.
    assert watch.read(False, 1) == [(DIVERGED, True), (RECOVERED, True)]
    assert watch.read(True, 2) == [(DIVERGED, False)]
    assert watch.read(False, 2) == [(RECOVERED, False)]


def test_the_simulator_counts_every_episode_at_every_step() -> None:
    from types import SimpleNamespace

    import numpy as np

    from sim_backend.simulator import Simulation
    from sim_backend.world import load_world

    sim = Simulation(load_world("worlds/vg12/world.yaml"), seed=0)
    readings = iter([False, True, True, False, True, False, False])
    sim.localisation = SimpleNamespace(  # type: ignore[assignment]
        update=lambda *a: None, estimate=lambda: (np.zeros(3), np.eye(3)), diverged=False
    )
    for lost in readings:
        sim.localisation.diverged = lost
        sim._localise(np.zeros(3), None, None)
    assert sim.divergences == 2 and not sim._lost


def test_a_relocalisation_counts_as_an_episode_though_the_flag_never_rose() -> None:
    # A kidnap the filter finds again within one step (a random particle lands at the
    # robot in a small room): the estimate jumps, the flag never rises. Driving 0.2 m in
    # one step with the estimate following is no jump.
    from types import SimpleNamespace

    import numpy as np

    from sim_backend.simulator import Simulation
    from sim_backend.world import load_world

    sim = Simulation(load_world("worlds/vg12/world.yaml"), seed=0)
    estimates = [(0.0, 0.0), (0.2, 0.0), (4.6, -2.0), (4.62, -2.0)]
    sim.localisation = SimpleNamespace(  # type: ignore[assignment]
        update=lambda *a: None, estimate=lambda: (np.zeros(3), np.eye(3)), diverged=False
    )
    for odom_x, (x, y) in zip([0.0, 0.2, 0.25, 0.27], estimates, strict=True):
        sim.localisation.estimate = lambda x=x, y=y: (np.array([x, y, 0.0]), np.eye(3))
        sim._localise(np.array([odom_x, 0.0, 0.0]), None, None)
    assert sim.divergences == 1 and not sim.lost


def test_a_kidnap_the_fit_hides_is_flagged_by_beams_through_walls() -> None:
    # Seed 0, carried off 1 s into a navigate goal: the measurement fit never collapsed
    # (beam skipping dropped the beams that would show it) and, before beams through
    # mapped walls counted, the filter stayed "localised" 3 m off for the whole 40 s.
    from sim_backend.simulator import Simulation
    from sim_backend.world import load_world

    sim = Simulation(load_world("worlds/vg12/world.yaml"), seed=0)
    sim.send_goal("g", "navigate", {"pose": [2.75, -0.8]})
    while sim.t < 1.0:
        sim.step(0.05)
    assert not sim.localisation.diverged
    sim.kidnap((4.5, -2.0, 2.0))
    flagged = False
    while sim.t < 21.0 and not flagged:
        sim.step(0.05)
        flagged = sim.localisation.diverged
    assert flagged


def test_a_fresh_cloud_is_not_lost_while_it_converges() -> None:
    # Seed 3, the first leg of the inspection route: the cloud of the initialisation
    # (0.05 m, 0.05 rad) fits the scans worse than the fit floor for its first 5 s, and
    # the fit test had flagged the robot lost from 0.8 s to 5.6 s though it never was.
    from sim_backend.simulator import Simulation
    from sim_backend.world import load_world

    sim = Simulation(load_world("worlds/vg12/world.yaml"), seed=3)
    sim.send_goal("g", "navigate", {"pose": [1.0, -2.3]})
    lost_at = []
    while sim.t < 8.0:
        sim.step(0.05)
        if sim.lost:
            lost_at.append(sim.t)
    assert lost_at == [] and sim.divergences == 0
    assert sim.localisation._fit_settled  # the fit did reach the floor: the test counts


def test_a_wrong_initialisation_is_flagged_within_the_grace() -> None:
    # The grace holds back the fit test only: the simulator's filter started 3 m from
    # the robot is flagged by its beams through mapped walls at once.
    from sim_backend.simulator import Simulation
    from sim_backend.world import load_world

    sim = Simulation(load_world("worlds/vg12/world.yaml"), seed=0)
    sim.localisation.initialise((4.5, -2.0, 2.0))
    sim.send_goal("g", "navigate", {"pose": [1.0, -2.3]})
    while sim.t < 5.0 and not sim.lost:
        sim.step(0.05)
    assert sim.lost, sim.t
    assert sim.localisation._sensor_updates < sim.localisation.params.fit_grace_updates
