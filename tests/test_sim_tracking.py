"""The per-obstacle tracker, the moving-obstacle controller and the new worlds (shapes, heights,
real paints, camera noise); the serial, process and Ray runs of the same seeds agree."""

from __future__ import annotations

import dataclasses
import json
import math
import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("mujoco")

from looming import LoomingError  # noqa: E402
from looming.cli import main  # noqa: E402
from looming.core.parallel import ParallelConfig  # noqa: E402
from looming.sim import Cylinder, PerceptionConfig, SimConfig, WorldConfig, generate_world, make_world, run_episode  # noqa: E402
from looming.sim.controller import ThreatController, choose_heading  # noqa: E402
from looming.sim.episode import episode_record  # noqa: E402
from looming.sim.perception import Sighting, true_obstacle_sighting, true_sighting  # noqa: E402
from looming.sim.runs import run_episodes  # noqa: E402
from looming.sim.tracker import TrackSet  # noqa: E402
from looming.sim.world import obstacle_distances_m, world_preset  # noqa: E402


def _fly_past(center, velocity, radius, gain=1.0, seconds=4.0, every=0.4, speed=0.5):
    """Exact sightings (looming scaled by ``gain``) of one cylinder from a camera flying +x at ``speed``."""
    ts = TrackSet()
    cam_v = np.array([speed, 0.0])
    track = None
    for k in range(int(seconds / every) + 1):
        t = k * every
        p = np.array([speed * t, 0.0])
        c = np.asarray(center, float) + np.asarray(velocity, float) * t
        s = true_sighting(t, p, cam_v, c, np.asarray(velocity, float), radius)
        s = Sighting(t, s.bearing_rad, gain * s.looming_per_s, s.half_width_rad)
        track = ts.add(s, p, cam_v)
    return ts, track, seconds


# --- the tracker -------------------------------------------------------------------------
def test_track_of_a_still_obstacle_finds_its_place_and_size():
    ts, tr, t_end = _fly_past((4.0, 0.6), (0.0, 0.0), 0.3)
    assert len(ts.tracks) == 1 and tr.n_sightings == 11
    x, _ = tr.predicted(t_end)
    assert np.allclose(x[:2], [4.0, 0.6], atol=0.03) and abs(x[4] - 0.3) < 0.02
    assert np.linalg.norm(x[2:4]) < 0.02 and tr.gain == pytest.approx(1.0, abs=0.05)


def test_track_of_a_crossing_obstacle_finds_its_velocity():
    # 0.12 m/s across the course toward the vehicle's line: a static placement would miss it
    ts, tr, t_end = _fly_past((4.5, 1.2), (0.0, -0.12), 0.3)
    x, _ = tr.predicted(t_end)
    assert np.allclose(x[2:4], [0.0, -0.12], atol=0.03), x
    assert np.linalg.norm(x[:2] - [4.5, 1.2 - 0.12 * t_end]) < 0.15


def test_track_finds_a_looming_that_reads_low_from_the_growing_width():
    # every looming 25 % low: the width and the bearings still place the obstacle, and the gain is found
    ts, tr, t_end = _fly_past((4.0, 0.6), (0.0, 0.0), 0.3, gain=0.75, seconds=5.0)
    x, _ = tr.predicted(t_end)
    assert tr.gain == pytest.approx(0.75, abs=0.08)
    assert np.linalg.norm(x[:2] - [4.0, 0.6]) < 0.1 and abs(x[4] - 0.3) < 0.04
    assert ts.gain == pytest.approx(tr.gain)


def test_sightings_of_one_instant_go_to_different_tracks():
    ts = TrackSet()
    p, v = np.zeros(2), np.array([0.5, 0.0])
    for t in (0.5, 1.0):  # two cylinders, one behind the other on nearly the same bearing
        p = np.array([0.5 * t, 0.0])
        near = true_sighting(t, p, v, np.array([3.0, 0.1]), np.zeros(2), 0.3)
        far = true_sighting(t, p, v, np.array([6.0, 0.3]), np.zeros(2), 0.3)
        ts.add_many([near, far], p, v)
    assert len(ts.tracks) == 2
    xs = sorted(float(tr.x[0]) for tr in ts.tracks)
    assert xs[0] == pytest.approx(3.0, abs=0.1) and xs[1] == pytest.approx(6.0, abs=0.3)


# --- the moving-obstacle controller ----------------------------------------------------
def test_choose_heading_sees_a_crossing_obstacle_that_a_static_check_misses():
    # an obstacle 1.2 m left of the line, 2 m ahead, crossing at 0.15 m/s: the straight path is clear now...
    centers, radii, vel = np.array([[2.0, 1.2]]), np.array([0.3]), np.array([[0.0, -0.15]])
    cfg = SimConfig().controller
    th_static, _ = choose_heading(np.zeros(2), 0.0, np.array([6.0, 0.0]), centers, radii, 0.2, cfg)
    assert th_static == pytest.approx(0.0)
    # ... but not by the time the vehicle gets there
    th, clr = choose_heading(np.zeros(2), 0.0, np.array([6.0, 0.0]), centers, radii, 0.2, cfg, velocities_m_s=vel, speed_m_s=0.5)
    assert abs(th) > 0.05 and clr >= cfg.clearance_m - 1e-9


def test_a_collision_course_below_the_looming_threshold_is_a_threat():
    # an obstacle on a course that meets the vehicle's, with the looming threshold out of reach:
    # the collision course alone makes it a threat
    ctl = ThreatController(dataclasses.replace(SimConfig().controller, looming_threshold_per_s=5.0), SimConfig().vehicle)
    v = np.array([0.5, 0.0])
    for t in np.arange(0.0, 2.01, 0.25):
        p = np.array([0.5 * t, 0.0])
        s = true_sighting(t, p, v, np.array([4.0, 2.4]) + np.array([0.0, -0.3]) * t, np.array([0.0, -0.3]), 0.3)
        ctl.map.add_many([s], p, v)
    d = ctl.decide(np.array([1.0, 0.0]), 0.0, np.array([9.0, 0.0]), 0.5, t_s=2.0)
    assert 0 < d.top_looming_per_s < 5.0
    assert d.avoiding and d.threats == [ctl.map.tracks[0].id]


CROSSING = make_world([Cylinder(3.6, -1.4, 0.3, velocity_m_s=(0.0, 0.18))], goal_xy_m=(6.5, 0.0))
SHORT = SimConfig(world=WorldConfig(course_length_m=6.5), time_limit_s=25.0)


def test_a_crossing_obstacle_hits_none_and_the_tracker_avoids_it_oracle():
    none = run_episode(dataclasses.replace(SHORT, perception=PerceptionConfig(mode="none")), world=CROSSING)
    assert none.collided
    r = run_episode(dataclasses.replace(SHORT, perception=PerceptionConfig(mode="oracle")), world=CROSSING)
    assert r.reached_goal and r.min_clearance_m > 0.1, r.to_dict()


# --- the new worlds -----------------------------------------------------------------------
def test_mixed_worlds_are_seeded_and_hold_every_shape_height_and_paint():
    cfg = dataclasses.replace(world_preset("mixed"), n_obstacles=7)
    a, b = generate_world(cfg, 5), generate_world(cfg, 5)
    assert a == b
    obs = [o for s in range(8) for o in generate_world(cfg, s).obstacles]
    assert {o.shape for o in obs} == {"cylinder", "box", "pole"}
    assert {o.texture for o in obs} >= {"brick", "grass", "gravel"} and "blobs" not in {o.texture for o in obs}
    heights = [o.height_m for o in obs]
    assert min(heights) == pytest.approx(cfg.low_height_m) and max(heights) > 2.0
    assert all(o.radius_m <= cfg.pole_radius_m[1] for o in obs if o.shape == "pole")
    # the paper's worlds are unchanged by the new knobs
    assert all(o.shape == "cylinder" and o.texture == "blobs" and o.height_m == 2.0 for o in generate_world(WorldConfig(n_obstacles=5), 3).obstacles)


def test_brodatz_plates_are_left_out_where_absent(monkeypatch):
    import looming.sim.world as world_mod

    monkeypatch.setattr(world_mod, "brodatz_dir", lambda: None)
    w = generate_world(dataclasses.replace(world_preset("mixed"), n_obstacles=7), 2)
    assert all(not o.texture.startswith("D") for o in w.obstacles)
    with pytest.raises(LoomingError, match="none of the textures D4 is available"):
        generate_world(WorldConfig(textures=("D4",)), 0)


def test_impossible_new_worlds_are_one_line_errors():
    with pytest.raises(LoomingError, match="shapes must be"):
        WorldConfig(shapes=("sphere",))
    with pytest.raises(LoomingError, match="unknown texture"):
        generate_world(WorldConfig(textures=("no-such-paint",)), 0)
    with pytest.raises(LoomingError, match="height_m must be"):
        WorldConfig(height_m=(2.0, 1.0))
    with pytest.raises(LoomingError, match="unknown world"):
        world_preset("moon")


def test_box_pole_and_low_box_clearances_agree_with_mujoco():
    from looming.sim.simulator import CourseSim

    w = make_world(
        [
            Cylinder(3.0, 0.8, 0.3, 1.6, shape="box", yaw_rad=0.5, texture="brick"),
            Cylinder(2.5, -0.6, 0.1, 2.0, shape="pole", texture="grass"),
            Cylinder(4.0, 0.0, 0.3, 0.25, shape="box", yaw_rad=0.2, texture="gravel"),
        ]
    )
    sim = CourseSim(w)
    for _ in range(6):
        sim.step(np.array([0.6, 0.05, 0.0, 0.0, 0.0, 0.05]), 1.0)
        assert np.allclose(sim.clearances_m(), sim.geom_distances_m(), atol=1e-6)
    # flying over the low box at 0.6 m: 0.6 - 0.25 - 0.2 of free space above it
    assert obstacle_distances_m(np.array([4.0, 0.0, 0.6]), w, 0.0)[2] == pytest.approx(0.35)
    sim.close()


def test_camera_noise_is_seeded_and_blur_smooths():
    from looming.sim.config import CameraConfig
    from looming.sim.simulator import CourseSim

    w = make_world([Cylinder(2.5, 0.0, 0.3, texture="gravel")])
    imgs = {}
    for key, cam in {"clean": CameraConfig(), "noisy": CameraConfig(noise_grey_levels=4.0), "blur": CameraConfig(blur_sigma_px=1.5)}.items():
        sim = CourseSim(w, camera=cam)
        sim.set_head(0.0, math.radians(9.0))
        imgs[key] = sim.render().astype(float)
        sim.reset()
        sim.set_head(0.0, math.radians(9.0))
        imgs[key + "2"] = sim.render().astype(float)
        sim.close()
    assert np.array_equal(imgs["noisy"], imgs["noisy2"])  # the same world, the same noise
    assert 3.0 < np.std(imgs["noisy"] - imgs["clean"]) < 5.0
    grad = lambda im: np.abs(np.diff(im[..., 0], axis=1)).mean()  # noqa: E731
    assert grad(imgs["blur"]) < 0.8 * grad(imgs["clean"])


def test_oracle_sighting_of_a_box_bounds_its_corners():
    box = Cylinder(3.0, 0.0, 0.3, shape="box", yaw_rad=math.pi / 4)
    s = true_obstacle_sighting(0.0, np.zeros(2), np.array([0.5, 0.0]), box, np.array([3.0, 0.0]))
    # a diamond seen corner-on: the nearest point is the corner at 3 - 0.3 sqrt(2)
    assert s.looming_per_s == pytest.approx(0.5 / (3.0 - 0.3 * math.sqrt(2)), rel=1e-4)
    assert math.tan(s.half_width_rad) == pytest.approx(0.3 * math.sqrt(2) / 3.0, rel=1e-6) and s.bearing_rad == pytest.approx(0.0, abs=1e-12)


# --- serial = processes = Ray ---------------------------------------------------------------
FAST = SimConfig(world=WorldConfig(course_length_m=6.5), time_limit_s=0.7)  # 14 steps, a sighting in each episode


def _records(parallel, perception="measured", n=2):
    base = dataclasses.replace(FAST, perception=PerceptionConfig(mode=perception), world=dataclasses.replace(world_preset("mixed"), course_length_m=6.5, moving=True))
    res, summary = run_episodes(base, n, 20, (3, 4), parallel=parallel)
    summary.pop("timing")
    return [episode_record(r) for r in res], summary


def test_serial_and_ray_give_the_same_episodes():
    pytest.importorskip("ray")
    serial = _records(ParallelConfig(), perception="oracle")
    assert all(r["steps"] > 10 for r in serial[0]) and serial[0][0]["n_sightings"] >= 1
    # a local Ray (2 CPUs): the same episodes, the same summary (Ray's start-up, about 10
    # CPU-seconds, is most of this test's time; serial = local processes with the images'
    # perception is the next test's, through the CLI)
    assert _records(ParallelConfig(workers=2, ray=True), perception="oracle") == serial


def test_cli_simulate_workers_json_equals_serial(capsys):
    outs = []
    for extra in ([], ["--workers", "2"]):
        code = main(
            ["simulate", "--episodes", "2", "--obstacles", "4", "--perception", "measured", "--moving", "--world", "mixed", "--seed", "7", "--time-limit", "0.7", "--json", *extra]
        )
        assert code == 0
        d = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert set(d["timing"]) >= {"steps_per_s", "wall_s", "backend"}
        d.pop("timing")
        outs.append(d)
    assert outs[0] == outs[1] and len(outs[0]["episode_results"]) == 2
    # the images were measured: a looming from them within the episodes' 0.7 s
    assert any(e["n_sightings"] >= 1 and e["method"] == "robust" for e in outs[0]["episode_results"])
