"""Labels on synthetic trajectories, with hand-worked numbers (no physics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vamos_sim.data import (
    LabelConfig,
    compute_labels,
    make_stop_fn,
    roll_pitch,
    termination_flags,
)
from vamos_sim.sim import Trajectory

DT = 0.1
T = 30  # 3 s horizon at 10 Hz


def synth(
    x: np.ndarray,
    *,
    vel: np.ndarray | None = None,
    quat: np.ndarray | None = None,
    num_steps: int = T,
    valid: bool = True,
) -> Trajectory:
    """One rollout moving along x through positions x (T+1,), level, at DT per row."""
    pos = np.zeros((1, T + 1, 3))
    pos[0, :, 0] = x
    v = np.zeros((1, T + 1, 3)) if vel is None else vel.reshape(1, T + 1, 3)
    q = np.tile([1.0, 0, 0, 0], (1, T + 1, 1)) if quat is None else quat.reshape(1, T + 1, 4)
    return Trajectory(
        control_dt=DT,
        base_pos=pos,
        base_quat=q,
        base_linvel=v,
        num_steps=np.array([num_steps]),
        valid=np.array([valid]),
        final_state=np.zeros((1, 1)),
        env_steps=0,
    )


CMD = np.array([[1.0, 0.0]])
t = np.arange(T + 1) * DT


def test_steady_progress_times_out_as_success() -> None:
    lab = compute_labels(synth(1.0 * t), CMD, LabelConfig())
    assert lab.success[0] and lab.valid[0]
    assert lab.cause[0] == "timeout"
    assert lab.returns[0] == 0.0
    assert lab.duration_s[0] == pytest.approx(3.0)
    assert lab.terminate_step[0] == -1 and lab.end_step[0] == T


def test_stop_after_one_second_is_a_wall_two_window_steps_later() -> None:
    # 1 m/s until t = 1.0 s (row 10), then stands still. Window 0.2 s = 2 rows:
    # row 11: (1.0 - 0.9) / 0.2 = 0.5 >= 0.3; row 12: (1.0 - 1.0) / 0.2 = 0 < 0.3 -> wall.
    lab = compute_labels(synth(np.minimum(t, 1.0)), CMD, LabelConfig())
    assert lab.cause[0] == "wall" and not lab.success[0]
    assert lab.terminate_step[0] == 12
    assert lab.duration_s[0] == pytest.approx(1.2)
    assert lab.returns[0] == pytest.approx(-(0.99**11))  # -0.895338...
    assert lab.returns[0] == pytest.approx(-0.8953382542587163)


def test_slow_progress_just_below_tau() -> None:
    # 0.29 m/s < tau = 0.3 from the start: the first check, at t = 0.5 s (row 5), fires.
    lab = compute_labels(synth(0.29 * t), CMD, LabelConfig())
    assert lab.cause[0] == "wall" and lab.terminate_step[0] == 5
    # 0.31 m/s is enough.
    assert compute_labels(synth(0.31 * t), CMD, LabelConfig()).cause[0] == "timeout"


def test_no_wall_check_during_grace() -> None:
    # Stands still for 0.4 s, then 1 m/s: the wall check only starts at 0.5 s. With a 0.2 s
    # window, row 5 sees (0.1 - 0.0) / 0.2 = 0.5 m/s, fine.
    x = np.maximum(t - 0.4, 0.0)
    assert compute_labels(synth(x), CMD, LabelConfig()).cause[0] == "timeout"
    # Standing until 0.5 s: row 5 sees (0.0 - 0.0) / 0.2 = 0 -> wall at exactly 0.5 s.
    lab = compute_labels(synth(np.maximum(t - 0.5, 0.0)), CMD, LabelConfig())
    assert lab.cause[0] == "wall" and lab.duration_s[0] == pytest.approx(0.5)
    # A longer grace period lets it through.
    late = LabelConfig(wall_grace_s=0.8)
    assert compute_labels(synth(np.maximum(t - 0.5, 0.0)), CMD, late).cause[0] == "timeout"


def test_wall_uses_the_projection_on_the_command_direction() -> None:
    cfg = LabelConfig(wall_window_s=0.0)  # instantaneous velocity
    cmd = np.array([[0.0, 2.0]])  # 2 m/s along +y
    vel = np.tile([1.0, 0.25, 0.0], (T + 1, 1))  # along-command speed 0.25*2/2 = 0.25 < 0.3
    assert compute_labels(synth(t, vel=vel), cmd, cfg).cause[0] == "wall"
    vel[:, 1] = 0.35  # 0.35 >= 0.3 (the 1 m/s sideways does not count)
    assert compute_labels(synth(t, vel=vel), cmd, cfg).cause[0] == "timeout"
    vel[:, 1] = -1.0  # going backwards
    assert compute_labels(synth(t, vel=vel), cmd, cfg).cause[0] == "wall"


def test_fall_by_vertical_velocity_even_during_grace() -> None:
    vel = np.zeros((T + 1, 3))
    vel[:, 0] = 1.0
    vel[7, 2] = -1.5
    lab = compute_labels(synth(t, vel=vel), CMD, LabelConfig())
    assert lab.cause[0] == "fall" and lab.terminate_step[0] == 7
    assert lab.returns[0] == pytest.approx(-(0.99**6))
    vel[7, 2] = -0.99  # not below -1
    assert compute_labels(synth(t, vel=vel), CMD, LabelConfig()).cause[0] == "timeout"


def _quat_about(axis: str, deg: float) -> np.ndarray:
    h = math.radians(deg) / 2
    q = np.array([math.cos(h), 0.0, 0.0, 0.0])
    q["xyz".index(axis) + 1] = math.sin(h)
    return q


def test_roll_pitch_hand_values() -> None:
    r, p = roll_pitch(_quat_about("x", 50.0))
    assert math.degrees(float(r)) == pytest.approx(50.0) and float(p) == pytest.approx(0.0)
    r, p = roll_pitch(_quat_about("y", -30.0))
    assert float(r) == pytest.approx(0.0, abs=1e-12) and math.degrees(float(p)) == pytest.approx(
        -30.0
    )
    r, p = roll_pitch(_quat_about("z", 170.0))  # yaw alone tilts nothing
    assert float(r) == pytest.approx(0.0, abs=1e-12) and float(p) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    ("axis", "deg", "cause"),
    [("x", 50.0, "fall"), ("x", -46.0, "fall"), ("x", 40.0, "timeout"), ("y", 46.0, "fall")],
)
def test_fall_by_tilt(axis: str, deg: float, cause: str) -> None:
    quat = np.tile([1.0, 0, 0, 0], (T + 1, 1))
    quat[20:] = _quat_about(axis, deg)
    lab = compute_labels(synth(t, quat=quat), CMD, LabelConfig())
    assert lab.cause[0] == cause
    if cause == "fall":
        assert lab.terminate_step[0] == 20


def test_fall_wins_over_wall_on_the_same_step() -> None:
    vel = np.zeros((T + 1, 3))
    vel[5, 2] = -2.0  # row 5: standing still (wall) and dropping (fall)
    lab = compute_labels(synth(np.zeros(T + 1), vel=vel), CMD, LabelConfig())
    assert lab.cause[0] == "fall" and lab.terminate_step[0] == 5


def test_invalid_is_never_labelled() -> None:
    vel = np.zeros((T + 1, 3))
    vel[3, 2] = -5.0  # would be a fall
    lab = compute_labels(synth(t, vel=vel, num_steps=4, valid=False), CMD, LabelConfig())
    assert lab.cause[0] == "invalid"
    assert not lab.success[0] and not lab.valid[0]
    assert np.isnan(lab.returns[0]) and lab.terminate_step[0] == -1
    assert lab.duration_s[0] == pytest.approx(0.4)  # the last good row


def test_rollout_cut_short_without_termination_is_an_error() -> None:
    x = t.copy()
    x[11:] = np.nan
    with pytest.raises(ValueError, match="without a termination"):
        compute_labels(synth(x, num_steps=10), CMD, LabelConfig())


def test_rows_past_num_steps_are_ignored() -> None:
    x = t.copy()
    x[13:] = np.nan  # stopped at row 12 by an early stop; rows after hold NaN
    x[12] = x[10]  # it stood still: (1.0 - 1.0) / 0.2 = 0 -> wall at row 12
    lab = compute_labels(synth(x, num_steps=12), CMD, LabelConfig())
    assert lab.cause[0] == "wall" and lab.terminate_step[0] == 12


def test_gamma_and_config_validation() -> None:
    lab = compute_labels(synth(np.zeros(T + 1)), CMD, LabelConfig(gamma=0.5))
    assert lab.returns[0] == pytest.approx(-(0.5**4))  # wall at row 5: -gamma**4 = -0.0625
    for bad in [{"gamma": 1.5}, {"wall_grace_s": -1.0}, {"horizon_s": 0.0}, {"fall_tilt_deg": 0.0}]:
        with pytest.raises(ValueError, match=next(iter(bad))):
            LabelConfig(**bad)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("window", [0.0, 0.2, 0.35])
def test_online_stop_test_equals_offline_flags(seed: int, window: float) -> None:
    """The engine's per-step stop test and the offline flags are the same conditions."""
    rng = np.random.default_rng(seed)
    n = 16
    pos = np.cumsum(rng.normal(0.03, 0.05, size=(n, T + 1, 3)), axis=1)
    vel = rng.normal(0.0, 0.8, size=(n, T + 1, 3))
    quat = rng.normal(size=(n, T + 1, 4)) * [1.0, 0.3, 0.3, 0.3]
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    traj = Trajectory(
        control_dt=DT,
        base_pos=pos,
        base_quat=quat,
        base_linvel=vel,
        num_steps=np.full(n, T),
        valid=np.ones(n, bool),
        final_state=np.zeros((n, 1)),
        env_steps=0,
    )
    cmd = rng.normal(size=(n, 2))
    cfg = LabelConfig(wall_window_s=window)
    wall, fall = termination_flags(traj, cmd, cfg)
    stop = make_stop_fn(cmd, cfg)
    rows = np.arange(n)
    for k in range(1, T + 1):
        np.testing.assert_array_equal(stop(k, rows, traj), (wall | fall)[:, k])
    assert (wall | fall).any() and not (wall | fall).all()  # the data exercises both outcomes


def test_termination_predicates_by_hand() -> None:
    """The rules every user calls (labels, settle phase, PPO env, closed loop), on numbers."""
    from vamos_sim.data import along_command, fell, off_map, stalled

    cfg = LabelConfig()
    tilt = np.radians([0.0, 44.0, 46.0, 0.0, 0.0])
    assert fell(np.array([0.0, 0.0, 0.0, -1.01, -0.99]), tilt, 0 * tilt, cfg).tolist() == [
        False, False, True, True, False
    ]  # fmt: skip
    assert fell(np.zeros(2), np.zeros(2), np.radians([-46.0, 44.0]), cfg).tolist() == [True, False]
    v = np.array([[0.2, 5.0], [0.4, 0.0], [-1.0, 0.0]])
    along = along_command(v, np.array([[2.0, 0.0]] * 3))
    np.testing.assert_allclose(along, [0.2, 0.4, -1.0])
    assert along_command(np.array([[1.0, 1.0]]), np.zeros((1, 2))).tolist() == [0.0]
    t = np.array([0.6, 0.6, 0.4])
    assert stalled(along, t, cfg).tolist() == [True, False, False]  # grace 0.5 s, tau 0.3
    gated = LabelConfig(wall_min_command_mps=0.5)
    speed = np.array([0.4, 0.6, 0.6])
    assert stalled(along, t, gated, command_speed=speed).tolist() == [False, False, False]
    assert stalled(np.zeros(2), np.ones(2), gated, command_speed=np.array([0.4, 0.6])).tolist() == [
        False, True
    ]  # fmt: skip
    xy = np.array([[0.5, 1.0], [0.7, 1.0], [1.0, 9.5], [np.nan, 1.0]])
    assert off_map(xy, (0.6, 0.6, 9.4, 9.4)).tolist() == [True, False, True, False]
    assert not off_map(xy, None).any()
    with pytest.raises(ValueError, match="wall_min_command_mps"):
        LabelConfig(wall_min_command_mps=-1.0)
