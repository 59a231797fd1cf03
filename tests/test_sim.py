"""The closed loop in MuJoCo (looming.sim): geometry checks, one short episode per
perception mode, the Gymnasium environment, determinism, the CLI's errors."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("mujoco")

from looming import LoomingError  # noqa: E402
from looming.cli import main  # noqa: E402
from looming.sim import Cylinder, PerceptionConfig, SimConfig, WorldConfig, generate_world, make_world, run_episode  # noqa: E402
from looming.sim.controller import choose_heading, obstacle_from_sighting, segment_clearance_m  # noqa: E402
from looming.sim.perception import textured_runs, true_sighting  # noqa: E402
from looming.sim.runs import record_episode  # noqa: E402
from looming.sim.vehicle import integrate_twist, quat_from_yaw, yaw_from_quat  # noqa: E402


def _backend_ok() -> bool:
    try:
        from looming.sim.simulator import CourseSim

        sim = CourseSim(make_world([Cylinder(3.0, 0.0, 0.3)]))
        sim.render()
        sim.close()
        return True
    except LoomingError:
        return False


needs_gl = pytest.mark.skipif(not _backend_ok(), reason="no headless OpenGL (install libegl1 libegl-mesa0 libgl1-mesa-dri)")

# A short course with one cylinder squarely on the straight line: `none` must hit it.
SHORT = SimConfig(world=WorldConfig(course_length_m=6.0), time_limit_s=25.0)
BLOCKED = make_world([Cylinder(3.5, 0.05, 0.3)], goal_xy_m=(6.0, 0.0))


# --- pure parts ----------------------------------------------------------------
def test_integrate_twist_follows_the_circle_of_a_constant_twist():
    # v = 0.5 m/s forward with yaw rate 0.25 rad/s: a circle of radius 2 m; after 2 s
    # the heading has turned 0.5 rad and the position is (R sin a, R (1 - cos a)).
    p, q = integrate_twist(np.zeros(3), quat_from_yaw(0.0), np.array([0.5, 0, 0, 0, 0, 0.25]), 2.0)
    R, a = 2.0, 0.5
    assert np.allclose(p, [R * math.sin(a), R * (1 - math.cos(a)), 0.0], atol=1e-12)
    assert yaw_from_quat(q) == pytest.approx(a, abs=1e-12)


def test_true_sighting_looming_is_minus_range_rate_over_range():
    # camera at the origin moving +x at 0.5 m/s, cylinder (r = 0.3) at 3.3 m: R = 3 m, L = 0.5 / 3.
    s = true_sighting(0.0, np.zeros(2), np.array([0.5, 0.0]), np.array([3.3, 0.0]), np.zeros(2), 0.3)
    assert s.looming_per_s == pytest.approx(0.5 / 3.0, rel=1e-12)
    assert s.bearing_rad == pytest.approx(0.0)
    assert math.sin(s.half_width_rad) == pytest.approx(0.3 / 3.3)
    # ... and the controller inverts it exactly: R = v cos(beta) / L, D = R / (1 - sin alpha)
    xy, r = obstacle_from_sighting(s, np.zeros(2), 0.5, 0.0)
    assert np.allclose(xy, [3.3, 0.0]) and r == pytest.approx(0.3)


def test_choose_heading_clears_an_obstacle_ahead_by_the_clearance():
    centers, radii = np.array([[2.0, 0.0]]), np.array([0.3])
    th, clr = choose_heading(np.zeros(2), 0.0, np.array([6.0, 0.0]), centers, radii, 0.2, SimConfig().controller)
    assert abs(th) > 0.05 and clr >= SimConfig().controller.clearance_m - 1e-9
    p1 = 3.0 * np.array([math.cos(th), math.sin(th)])
    assert segment_clearance_m(np.zeros(2), p1, centers, radii + 0.2)[0] >= 0.3 - 1e-9
    # an empty map: straight to the goal
    assert choose_heading(np.zeros(2), 1.0, np.array([0.0, 5.0]), np.zeros((0, 2)), np.zeros(0), 0.2)[0] == pytest.approx(math.pi / 2)


def test_textured_runs_split_a_near_cylinder_from_a_far_one_by_its_silhouette():
    has_edge = np.zeros(100, bool)
    has_edge[10:40:3] = True
    has_edge[42:90:3] = True
    bright = np.full(100, 0.62)  # grey background
    bright[10:40] = 0.95
    bright[40:42] = 0.6  # the near cylinder's grazing-lit edge
    bright[42:90] = 0.95
    runs = textured_runs(has_edge, bright)
    assert len(runs) == 2 and runs[0][0] >= 5 and runs[1][1] <= 95


def test_generated_worlds_are_seeded_and_impossible_ones_are_refused():
    a, b = generate_world(WorldConfig(n_obstacles=5), 7), generate_world(WorldConfig(n_obstacles=5), 7)
    assert a == b and len(a.cylinders) == 5
    for c in a.cylinders:  # the start stays clear
        assert math.hypot(c.x_m, c.y_m) - c.radius_m >= WorldConfig().start_clear_m - 1e-9
    with pytest.raises(LoomingError, match="do not fit|could place only"):
        generate_world(WorldConfig(n_obstacles=40), 0)
    with pytest.raises(LoomingError, match="overlaps the start"):
        make_world([Cylinder(0.3, 0.0, 0.3)])
    with pytest.raises(LoomingError, match="overlap"):
        make_world([Cylinder(3.0, 0.0, 0.3), Cylinder(3.2, 0.0, 0.3)])


def test_clearance_agrees_with_mujoco_geom_distance():
    from looming.sim.simulator import CourseSim

    sim = CourseSim(generate_world(WorldConfig(n_obstacles=4), 1))
    sim.step(np.array([0.5, 0.1, 0.0, 0.0, 0.0, 0.2]), 2.0)
    assert np.allclose(sim.clearances_m(), sim.geom_distances_m(), atol=1e-6)
    sim.close()


# --- one short episode per mode ----------------------------------------------------
def test_none_collides_with_the_cylinder_on_the_line():
    r = run_episode(SimConfig(world=SHORT.world, perception=PerceptionConfig(mode="none"), time_limit_s=25.0), world=BLOCKED)
    assert r.collided and not r.reached_goal and r.min_clearance_m < 0


def test_oracle_passes_the_cylinder_with_clearance(tmp_path):
    r = record_episode(SimConfig(world=SHORT.world, perception=PerceptionConfig(mode="oracle"), time_limit_s=25.0), world=BLOCKED, plot_path=tmp_path / "top.png")
    assert r.reached_goal and not r.collided
    assert r.min_clearance_m > 0.1 and 1.0 < r.path_ratio < 1.5
    assert (tmp_path / "top.png").stat().st_size > 1000


@needs_gl
def test_measured_perception_passes_the_cylinder_from_the_images(tmp_path):
    cfg = SimConfig(world=SHORT.world, perception=PerceptionConfig(mode="measured"), time_limit_s=25.0)
    r = record_episode(cfg, world=BLOCKED, video_path=tmp_path / "view.mp4")
    assert r.reached_goal and not r.collided, r.to_dict()
    assert r.min_clearance_m > 0.0 and r.n_fixations >= 3
    assert any(s["valid"] for s in r.sightings)
    assert (tmp_path / "view.mp4").stat().st_size > 10000
    d = r.to_dict()
    assert json.loads(json.dumps(d))["outcome"] == "goal"


# --- the Gymnasium environment ------------------------------------------------------
def test_env_passes_gymnasiums_checker():
    import gymnasium
    from gymnasium.utils.env_checker import check_env

    import looming.sim  # noqa: F401  (registers the id)

    env = gymnasium.make("looming/Avoidance-v0", perception="oracle", n_obstacles=3)
    check_env(env.unwrapped)
    env.close()


@needs_gl
def test_env_same_seed_and_actions_give_the_same_observations():
    from looming.sim import LoomingAvoidanceEnv

    env = LoomingAvoidanceEnv(perception="measured", n_obstacles=3, include_image=True)

    def rollout():
        obs, _ = env.reset(seed=11)
        rng = np.random.default_rng(5)
        seq = [obs]
        for i in range(12):
            a = env.expert_action() if i % 2 else rng.uniform(-1, 1, 6).astype(np.float32)
            obs, rew, term, trunc, info = env.step(a)
            seq.append(obs)
            if term or trunc:
                break
        return seq

    a, b = rollout(), rollout()
    assert len(a) == len(b)
    for oa, ob in zip(a, b):
        for k in oa:
            assert np.array_equal(oa[k], ob[k]), k
    env.close()


# --- command line -------------------------------------------------------------------
def test_cli_simulate_json(capsys):
    code = main(["simulate", "--episodes", "2", "--obstacles", "3", "--perception", "oracle", "--seed", "4", "--time-limit", "1.5", "--json"])
    out = capsys.readouterr().out
    assert code == 0
    d = json.loads(out.strip().splitlines()[-1])
    # the wall-clock figures under one key, the rest a function of the seeds
    assert set(d) == {"episodes", "successes", "collisions", "success_rate", "min_clearance_m", "mean_path_ratio", "timing", "episode_results"}
    assert d["timing"]["steps_per_s"] > 0 and d["episodes"] == 2
    assert [e["seed"] for e in d["episode_results"]] == [4, 5] and all("wall_s" not in e for e in d["episode_results"])


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--perception", "psychic"], "--perception"),
        (["--obstacles", "99"], "more than the course holds"),
        (["--obstacles", "3-x"], "--obstacles"),
        (["--episodes", "0"], "--episodes"),
        (["--method", "nope"], "unknown method"),
        (["--obstacles", "30", "--perception", "none"], "fit"),
        (["--workers", "0"], "--workers"),
        (["--ray", "--workers", "0"], "--workers"),
        (["--world", "moon"], "unknown world"),
        (["--camera-noise", "-1"], "noise_grey_levels"),
    ],
)
def test_cli_bad_arguments_one_line_exit_2(capsys, argv, needle):
    code = main(["simulate", "--episodes", "1", *argv] if "--episodes" not in argv else ["simulate", *argv])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and needle in err


def test_missing_rendering_backend_is_one_line_naming_the_packages():
    env = dict(os.environ, MUJOCO_GL="no-such-backend")
    p = subprocess.run(
        [sys.executable, "-c", "import sys; from looming.cli import main; sys.exit(main(['simulate','--episodes','1','--perception','measured']))"],
        env=env, capture_output=True, text=True, timeout=120,
    )
    assert p.returncode == 2
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and "libegl1 libegl-mesa0 libgl1-mesa-dri" in err[0], p.stderr


def test_core_does_not_import_mujoco_and_sim_does_not_import_the_cli():
    code = (
        "import sys, looming; assert 'mujoco' not in sys.modules, 'core imported mujoco'; "
        "import looming.sim; assert 'mujoco' not in sys.modules, 'looming.sim imported mujoco at import'; "
        "assert 'looming.cli' not in sys.modules and 'typer' not in sys.modules, 'sim imported the CLI'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


@needs_gl
def test_demo_episode_writes_its_top_view(tmp_path):
    from looming.sim import run_demo_episode

    d = run_demo_episode(tmp_path, time_limit_s=1.5)  # the plumbing; `make demo` flies the whole course
    assert (tmp_path / "sim_topview.png").stat().st_size > 1000 and d["plot"].endswith("sim_topview.png")
    assert d["perception"] == "measured" and d["outcome"] in ("goal", "collision", "timeout")
