"""A model-based trot for the Spot-proxy: the base that the learned policy's residual acts on.

``TrotGait`` walks by kinematics alone, batched over N environments in numpy:

- **Phase.** One clock per episode; leg ``i`` has phase ``phi_i = (t / period + offset_i) mod 1``
  with the diagonal pairs (FL, HR) and (FR, HL) half a period apart. A leg is in stance while
  ``phi_i < duty_factor`` and swings for the rest of the period.
- **Frames.** Foot targets live in the *level frame* H: origin at the base, z up against gravity,
  x along the base heading (yaw only). They are turned into the base frame with the measured roll
  and pitch (from ``LocomotionState.projected_gravity``), less an attitude correction, and then
  into joint targets by the closed-form leg IK ``spot_foot_ik``.
- **Command.** The body-frame planar command is clipped to ``max_speed_mps`` and rate-limited
  to ``max_accel`` (a step from rest would kick the body over); above ``cruise_above_mps`` its
  speed grows at no more than ``cruise_accel`` (a soft start: the first steps are short, then
  the walk comes up to speed); ``v`` is the measured base velocity in H (from
  ``LocomotionState.lin_vel_body``).
- **Stance.** A stance foot starts where the foot really is at touchdown (FK of the measured
  joints: the swing lags its target, and a stance target ahead of the foot would brake the
  body), then moves backwards in H at the reference body velocity
  ``v_ref = v_cmd + velocity_gain * (v_cmd - v) + velocity_integral_gain * int(v_cmd - v) dt``
  and turns about the base at ``w_ref = w_cmd + yaw_rate_gain * (w_cmd - w)``: with the foot on
  the ground the body moves at ``v_ref``; the integral removes the servo-lag speed deficit.
- **Swing.** From the lift-off point to a Raibert touchdown point
  ``p_nominal + v_cmd * T_stance / 2 + raibert_gain * (v - v_cmd)`` (plus the turn of half a
  stance), re-aimed every step; horizontal progress along a cycloid (zero velocity at both ends),
  height from the lift-off height to the nominal flat-ground one plus
  ``step_height * (1 - cos 2 pi s) / 2`` (blind; the perceptive trot below replaces the
  heights). No contact sensing.
- **Perception** (``TrotGait(terrain=...)``, what ``make_trot_controller`` builds from the
  scene's hfield "terrain": the simulated equivalent of the height samples a perceptive
  controller gets). Positions are predicted in the world from the base pose plus the planned
  body motion until touchdown. (1) Body: the height reference is the mean terrain height under
  the 4 nominal feet (each averaged over +-0.1 m fore-aft) plus ``body_height_m``, rate-limited;
  the attitude loop levels the body to the pitch / roll of that terrain
  (``terrain_attitude_gain``) instead of to zero. Stance feet hold the ground height measured at
  touchdown. (2) Touchdown: the Raibert point moves fore-aft by the smallest shift (<= 0.12 m)
  that lands on a cell with no riser within ``edge_margin_m`` and with room for the shank behind
  the foot (``shank_slope``: walking down, a foot put just past the edge leaves its shank on the
  edge). From ``AIM_FREEZE`` of a swing on, a swing that steps down, or one whose re-aim would
  move the touchdown across a riser, keeps its touchdown point fixed in the world (re-aimed
  across an edge, the landing height changes by a whole step within one control step and the
  foot strikes the tread at several m/s). (3) Swing: from the lift-off ground to the touchdown
  ground, rising ahead of the fore-aft motion when it steps up (done at 70 % of the swing);
  stepping down, the fore-aft motion leads (done at 70 %), the foot rises over the edge in the
  first 30 % and then comes down in one smooth descent to ``DOWN_LAND_ABOVE_M`` above the
  lower tread (a swing found to step down keeps that profile to touchdown). A bump of at
  least ``step_height_m`` is raised (up to ``max_swing_apex_m``) until the foot clears, by
  ``swing_clearance_m``, the highest ground within a foot radius at 8 points along the rest of
  its path.
- **Attitude.** The joint targets place the feet at ``R(roll_c, pitch_c)^T p_H`` in the base
  frame with ``roll_c = (1 - attitude_gain) * roll - attitude_integral_gain * int(roll) dt -
  attitude_rate_gain * roll_rate`` (pitch alike): the stance legs push the body back toward
  level (the integral levels it on a slope), and the swing feet follow a path level in the
  world.
- **Servo lead.** The foot targets can lead the planned foot motion by ``target_lead_s`` to
  make up for the damping term of MuJoCo's position actuators (the asset's kp / kv are
  unchanged); off by default: walking down stairs, a lead carried swing feet past their
  touchdown points onto the riser edges.
- **Starting.** When the gait (re)starts, the body-height reference sits the servos' static
  deflection (``stance_preload_m``) above the base, so that the stance legs keep carrying the
  body, and a walk begun from a stand turns the body's attitude reference from level to the
  terrain's slope over ``attitude_blend_s``.
- **Standing.** An environment whose planar command is below ``stand_speed`` stands still.
  Perceptive: every foot stays where it is on the ground, the body height follows the terrain
  and the body leans ``stand_attitude_gain`` of its slope (default 0: level; feet fitted to
  uneven ground at placement stay fitted; the settle phase of a data rollout is this).
  Blind: it holds ``SPOT_STAND_POSE`` (the ``DefaultPosePD`` pose).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from numpy.typing import NDArray

from vamos_sim.robots.frames import clip, stack_last, yaw_of
from vamos_sim.robots.gait_terrain import HeightMap, Pose, terrain_from_model
from vamos_sim.robots.spot import (
    HIP_POSITIONS,
    SPOT_STAND_POSE,
    LocomotionState,
    SpotController,
    spot_foot_fk,
    spot_foot_ik,
)
from vamos_sim.terrain import Terrain

#: Phase offsets of FL, FR, HL, HR (fraction of a period): diagonal pairs in phase.
TROT_OFFSETS: tuple[float, ...] = (0.0, 0.5, 0.5, 0.0)
#: A touchdown this much higher / lower than the lift-off ground is a step up / down, metres.
STEP_DETECT_M = 0.02
#: On a step, the leading motion (vertical up, fore-aft down) is done at this swing fraction.
STEP_LEAD = 0.7
#: On a step down, the foot has risen over the edge at this swing fraction and descends after.
DOWN_RISE = 0.3
#: From this swing fraction on, the touchdown point is fixed in the world (no more re-aiming).
AIM_FREEZE = 0.4
#: A swing that steps down aims this far above the lower ground, metres: the foot arrives slower
#: and the stance that follows presses it onto the tread (walking down 0.15 m stairs, 200
#: rollouts over two seeds: 0.76 aimed at the ground, 0.855 at 0.02 above; 0.01 and 0.03: 0.79,
#: 0.77; aimed 0.02 below: 0.52).
DOWN_LAND_ABOVE_M = 0.02
#: Radius of the foot sphere, metres (``assets/spot_proxy.xml``).
FOOT_RADIUS = 0.035


@dataclass(frozen=True, kw_only=True)
class TrotGaitConfig:
    """Parameters of ``TrotGait``, tuned in MuJoCo on 0.05 m-cell heightfields (flat ground and
    ramps; measured figures in ``assets/README.md``)."""

    control_dt: float = 0.01
    """Seconds between policy evaluations (100 Hz, 2 physics steps of 5 ms; at 50 Hz the trot
    walked too, but side-stepping at 1 m/s tipped over more often)."""
    period_s: float = 0.4
    """Gait cycle, seconds (one stance plus one swing per leg)."""
    duty_factor: float = 0.5
    """Fraction of the period a leg is in stance (0.5: one diagonal pair down at a time)."""
    step_height_m: float = 0.08
    """Apex of the swing foot above its nominal height, metres."""
    body_height_m: float = 0.48
    """Nominal height of the base origin above flat ground, metres."""
    stance_x_m: float = 0.0
    """Fore-aft offset of the nominal foot from its hip, metres (+ forward)."""
    stance_y_m: float = 0.22
    """Lateral distance of the nominal foot from the body centre line, metres."""
    raibert_gain: float = 0.3
    """Fore-aft foot-placement gain on the velocity error ``v - v_cmd``, seconds (metres per
    m/s, level frame x)."""
    raibert_gain_lateral: float = 0.3
    """Sideways foot-placement gain on the velocity error, seconds (level frame y)."""
    velocity_gain: float = 0.3
    """Stance feedback on the velocity error: ``v_ref = v_cmd + k (v_cmd - v)``, dimensionless."""
    velocity_integral_gain: float = 1.0
    """Stance feedback on the integrated velocity error, 1/s: removes the steady speed bias of
    the servo lag (the integral's contribution is clipped to ``max_speed_mps / 2``)."""
    yaw_rate_gain: float = 0.3
    """Stance feedback on the yaw-rate error, dimensionless."""
    attitude_gain: float = 0.5
    """Fraction of the measured roll / pitch the legs undo each step, dimensionless (0..1)."""
    attitude_integral_gain: float = 3.0
    """Roll / pitch integral feedback, 1/s: on a slope the proportional term alone settles at
    ``slope / attitude_gain``; the integral (clipped to +-0.4 rad) levels the body there."""
    attitude_rate_gain: float = 0.02
    """Roll / pitch rate damping, seconds (rad of correction per rad/s)."""
    max_speed_mps: float = 1.2
    """Planar command speed clip, m/s."""
    max_yaw_rate: float = 1.0
    """Yaw-rate command clip, rad/s."""
    max_step_m: float = 0.25
    """Largest horizontal distance of a touchdown point from its nominal foot point, metres."""
    target_lead_s: float = 0.0
    """Foot targets lead the planned foot motion by this many seconds,
    ``p_target = p_plan + lead * dp_plan/dt``: with MuJoCo's position actuators
    (``kp (q_target - q) - kv dq``) a lead of ``kv / kp`` (10 / 400 = 0.025 s) would cancel
    the damping lag; above about 0.01 s the swing feet strike the ground hard on 0.05 m-cell
    heightfields and the trot stumbles, and 0.01 s still carries a swing foot past its
    touchdown point onto a riser's edge (walking down 0.15 m stairs: 0.62 success with 0.01,
    0.75 with 0; BENCHMARKS.md)."""
    max_accel: float = 5.0
    """Rate limit on the planar command the gait follows, m/s^2 (a step command from rest
    would otherwise kick the body over; at 3 a walk started on a 0.3 slope facing up had not
    reached the label's 0.3 m/s wall threshold at 0.5 s: 0.52 success at any heading there,
    0.88 at 5; BENCHMARKS.md)."""
    cruise_above_mps: float = 0.5
    """Above this commanded speed, m/s, the speed grows at no more than ``cruise_accel``
    (turning and slowing down keep ``max_accel``)."""
    cruise_accel: float = 1.5
    """m/s^2, see ``cruise_above_mps``. A walk started at 5 m/s^2 all the way to 1 m/s (0.2 s)
    took full-length steps before the body had settled into them: standing on a 0.3 slope
    facing down, the downhill front foot landed 0.15 s late and the body dived onto it
    (0.17 of starts succeeded straight down the ramp). 5 to 0.5 m/s, then 1.5 (1 m/s at 0.43
    s, still past the wall test's 0.3 m/s at 0.5 s): ramp at any heading 0.74 -> 0.96, a start
    on a 0.15 m staircase 0.54 -> 0.65, mounds 0.93 -> 0.97, irregular stairs 0.87 -> 0.91
    (100 rollouts each; BENCHMARKS.md, "A soft start")."""
    descent_speed_mps: float = 0.75
    """Perceptive only: the most the trot walks down ground that falls away along the command
    steeper than ``descent_slope[1]``, m/s (Spot slows down for stairs too). At 1 m/s a walk
    begun facing down a 0.15 m staircase in mid-flight pitched past the stairs' 20 deg onto its
    front legs and fell or stalled in 5 of 6 starts."""
    descent_slope: tuple[float, float] = (0.1, 0.2)
    """Slopes (rise over run, along the command, of the ground under the feet) between which
    the speed limit goes from ``max_speed_mps`` down to ``descent_speed_mps``."""
    stand_speed: float = 0.05
    """Planar commands slower than this stand still (see **Standing** above), m/s."""
    swing_clearance_m: float = 0.06
    """Perceptive only: least height of the foot sphere's bottom above the terrain along the
    swing path (sampled ahead of the foot), metres."""
    max_swing_apex_m: float = 0.15
    """Perceptive only: cap on the swing bump above the lift-off / touchdown line, metres."""
    edge_margin_m: float = 0.06
    """Perceptive only: a touchdown point within this distance (fore-aft along the heading) of
    a height change of more than ``edge_drop_m`` moves to the nearest flat spot, metres."""
    edge_drop_m: float = 0.03
    """Perceptive only: height change that marks a riser edge, metres."""
    shank_slope: float = 1.0
    """Perceptive only: a touchdown point is refused when the ground behind it rises faster
    than this slope (``HeightMap.shank_slope``): the shank, sloping up and back to the knee,
    would rest on the edge of the step the foot walks down from. 0: off (walking down 0.15 m
    stairs: 0.00 success with 0, 0.38 with 1.0; BENCHMARKS.md)."""
    terrain_attitude_gain: float = 1.0
    """Perceptive only: fraction of the terrain's fore-aft slope under the feet (front-hind
    height difference) the walking body pitches to, dimensionless (0..1)."""
    terrain_roll_gain: float = 1.0
    """Perceptive only: fraction of the terrain's side slope under the feet (left-right height
    difference) the walking body rolls to, dimensionless (0..1)."""
    body_height_rate: float = 0.4
    """Perceptive only: rate limit of the body-height reference, m/s (walking down 0.15 m
    stairs of 0.4 m treads at 1 m/s needs 0.375 on average; 0.6 let the base drop faster than
    the 1 m/s fall test when a walk began on a staircase)."""
    stand_attitude_gain: float = 0.0
    """Perceptive only: fraction of the terrain's slope the body pitches / rolls to while
    standing (planar command below ``stand_speed``), dimensionless (0..1). Standing holds the
    feet where they are and keeps the body level over them: with the body parallel to a 0.4
    side slope the centre of mass (0.5 m up) leaves the 0.35 m-wide support and the robot tips
    over; level, it stays over the middle of its feet (``scripts/stand_check.py`` measures
    both)."""

    attitude_blend_s: float = 0.3
    """Perceptive only: when a walk starts from a stand, the body's attitude reference moves
    from the standing one (level) to the walking one (the terrain's slope) over this many
    seconds, linearly (0: at once). At once, a walk started facing down a 0.15 m staircase
    turned the reference by 20 deg in one control step: the front legs folded, no foot carried
    the body for 0.1 s and it dropped faster than the 1 m/s fall test."""
    stance_preload_m: float = 0.014
    """Perceptive only: when the gait (re)starts, the body-height reference is this far above
    the base, metres: the position servos' static deflection under the robot's weight (0.0136 m
    measured standing on flat ground at kp 400). Started at the base's height, the stance
    targets equalled where the loaded feet already were, the legs let go of the body and it
    fell freely by that much at the start of every settle phase and every walk."""

    def __post_init__(self) -> None:
        checks = {
            "control_dt": 0 < self.control_dt <= 0.1,
            "period_s": 0.1 <= self.period_s <= 2.0,
            "duty_factor": 0.3 <= self.duty_factor <= 0.8,
            "step_height_m": 0 <= self.step_height_m <= 0.3,
            "body_height_m": 0.3 <= self.body_height_m <= 0.65,
            "stance_y_m": 0.1 <= self.stance_y_m <= 0.35,
            "attitude_gain": 0 <= self.attitude_gain <= 1,
            "velocity_integral_gain": self.velocity_integral_gain >= 0,
            "attitude_integral_gain": self.attitude_integral_gain >= 0,
            "max_speed_mps": self.max_speed_mps > 0,
            "max_yaw_rate": self.max_yaw_rate >= 0,
            "max_step_m": self.max_step_m > 0,
            "max_accel": self.max_accel > 0,
            "cruise_above_mps": self.cruise_above_mps >= 0,
            "cruise_accel": self.cruise_accel > 0,
            "descent_speed_mps": self.descent_speed_mps > 0,
            "descent_slope": 0 <= self.descent_slope[0] <= self.descent_slope[1],
            "stand_speed": self.stand_speed >= 0,
            "swing_clearance_m": 0 <= self.swing_clearance_m <= 0.3,
            "max_swing_apex_m": 0 <= self.max_swing_apex_m <= 0.5,
            "edge_margin_m": 0 <= self.edge_margin_m <= 0.2,
            "edge_drop_m": self.edge_drop_m > 0,
            "shank_slope": self.shank_slope >= 0,
            "terrain_attitude_gain": 0 <= self.terrain_attitude_gain <= 1,
            "terrain_roll_gain": 0 <= self.terrain_roll_gain <= 1,
            "body_height_rate": self.body_height_rate > 0,
            "stand_attitude_gain": 0 <= self.stand_attitude_gain <= 1,
            "attitude_blend_s": self.attitude_blend_s >= 0,
            "stance_preload_m": 0 <= self.stance_preload_m <= 0.05,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not (ok and np.all(np.isfinite(value))):
                raise ValueError(
                    f"TrotGaitConfig.{name}={value!r} is out of range: see the field's docstring "
                    "(control_dt in (0, 0.1] s, period_s in [0.1, 2] s, duty_factor in [0.3, 0.8],"
                    " step_height_m in [0, 0.3] m, body_height_m in [0.3, 0.65] m, stance_y_m in "
                    "[0.1, 0.35] m, attitude_gain in [0, 1], integral gains >= 0, speeds and "
                    "steps > 0)."
                )

    @property
    def nominal_feet(self) -> NDArray[np.float64]:
        """(4, 3) nominal foot-sphere centres in the level frame, metres."""
        hips = np.asarray(HIP_POSITIONS)
        y = np.sign(hips[:, 1]) * self.stance_y_m
        z = np.full(4, FOOT_RADIUS - self.body_height_m)
        return np.column_stack([hips[:, 0] + self.stance_x_m, y, z])


def leg_phase(time_s: float, cfg: TrotGaitConfig) -> NDArray[np.float64]:
    """(4,) phase of each leg in [0, 1) at ``time_s``: stance below ``duty_factor``, then swing."""
    # The tiny bias keeps k * control_dt / period from rounding just below a phase boundary.
    return np.asarray((time_s / cfg.period_s + np.asarray(TROT_OFFSETS) + 1e-9) % 1.0)


def swing_profile(s: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Swing progress ``s`` in [0, 1] -> (horizontal fraction, height fraction), both in [0, 1].

    Horizontal: a cycloid ``s - sin(2 pi s) / (2 pi)`` (starts and ends at rest). Height:
    ``(1 - cos(2 pi s)) / 2`` (0 at lift-off and touchdown, 1 at mid-swing).
    """
    s = np.asarray(s, dtype=np.float64)
    two_pi_s = 2.0 * np.pi * s
    return s - np.sin(two_pi_s) / (2.0 * np.pi), 0.5 * (1.0 - np.cos(two_pi_s))


def roll_pitch(projected_gravity: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 3) gravity direction in the base frame -> (N, 2) (roll, pitch), rad.

    Z-Y-X Euler angles with the base frame's conventions: roll > 0 left side up, pitch > 0 nose
    down (a positive rotation about the base y axis).
    """
    g = np.asarray(projected_gravity, dtype=np.float64)
    pitch = np.arcsin(clip(g[:, 0], -1.0, 1.0))
    roll = np.arctan2(-g[:, 1], -g[:, 2])
    return np.column_stack([roll, pitch])


def tilt_matrix(roll: NDArray[np.float64], pitch: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N,) roll, (N,) pitch, rad -> (N, 3, 3) ``R_y(pitch) @ R_x(roll)`` (base -> level frame)."""
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    zero = np.zeros_like(roll)
    rot = np.empty((*np.shape(roll), 3, 3))
    rot[..., 0, 0], rot[..., 0, 1], rot[..., 0, 2] = cp, sp * sr, sp * cr
    rot[..., 1, 0], rot[..., 1, 1], rot[..., 1, 2] = zero, cr, -sr
    rot[..., 2, 0], rot[..., 2, 1], rot[..., 2, 2] = -sp, cp * sr, cp * cr
    return rot


@dataclass(frozen=True, kw_only=True, eq=False)
class _Motion:
    """One control step's planar motion, level frame (``TrotGait._reference_motion``)."""

    v_cmd: NDArray[np.float64]
    """(N, 2) the rate-limited command, m/s."""
    w_cmd: NDArray[np.float64]
    """(N,) the clipped yaw-rate command, rad/s."""
    v: NDArray[np.float64]
    """(N, 2) the measured base velocity, m/s."""
    v_ref: NDArray[np.float64]
    """(N, 2) the stance's reference velocity (command plus feedback), m/s."""
    w_ref: NDArray[np.float64]
    """(N,) the stance's reference yaw rate, rad/s."""


@dataclass
class TrotGait:
    """Diagonal-pair trot with Raibert foot placement (``LocomotionPolicy``), batched.

    Holds per-environment foot targets between calls: ``reset(num_envs)`` starts new episodes,
    and the first call after it takes the feet where the joints put them. Deterministic: the
    same states and commands give the same targets.
    """

    config: TrotGaitConfig = field(default_factory=TrotGaitConfig)
    """The gait's parameters."""
    terrain: Terrain | None = None
    """The ground, for the perceptive trot (``None``: blind, flat-ground targets): its
    ``height_at`` in the world frame shifted by ``terrain_origin`` is the height map a
    perceptive controller samples around the feet."""
    terrain_origin: tuple[float, float] = (0.0, 0.0)
    """World (x, y) of the terrain frame's origin, metres."""

    def __post_init__(self) -> None:
        self._feet: NDArray[np.float64] | None = None  # (N, 4, 3) current targets, level frame
        self._was_stance = np.ones(4, dtype=bool)
        self._zero_rows(0)
        self._map: HeightMap | None = None
        if self.terrain is not None:
            self._map = HeightMap(
                terrain=self.terrain,
                origin=self.terrain_origin,
                foot_radius_m=FOOT_RADIUS,
                edge_margin_m=self.config.edge_margin_m,
                edge_drop_m=self.config.edge_drop_m,
                shank_slope=self.config.shank_slope,
            )

    @property
    def control_dt(self) -> float:
        """Seconds between policy evaluations."""
        return self.config.control_dt

    @property
    def started(self) -> bool:
        """Whether a call since the last ``reset`` has taken the feet (``restart_rows`` needs
        one; before it, the next call starts every row)."""
        return self._feet is not None

    def reset(self, num_envs: int) -> None:
        """Forget the feet of the previous episodes; ``num_envs`` is checked on the next call."""
        self._feet = None
        self._was_stance = np.ones(4, dtype=bool)
        self._zero_rows(num_envs)

    def _zero_rows(self, n: int) -> None:
        """The per-row memory of ``n`` environments, zero (the feet aside)."""
        self._liftoff = np.zeros((n, 4, 3))  # (N, 4, 3) where each swing started
        self._att_int = np.zeros((n, 2))  # (N, 2) integrated roll / pitch, rad s
        self._v_cmd = np.zeros((n, 2))  # (N, 2) rate-limited planar command, level frame
        self._v_int = np.zeros((n, 2))  # (N, 2) integrated velocity error, metres
        self._ground = np.zeros((n, 4))  # (N, 4) terrain height under each stance foot, world
        self._amp = np.zeros((n, 4))  # (N, 4) swing bump of the current swing, metres
        self._down = np.zeros((n, 4), dtype=bool)  # (N, 4) the current swing steps down
        self._aim = np.zeros((n, 4, 2))  # (N, 4, 2) touchdown point, terrain frame
        self._frozen = np.zeros((n, 4), dtype=bool)  # (N, 4) the touchdown point is frozen
        self._z_des = np.zeros(n)  # (N,) body-height reference, world z, metres
        self._walk_s = np.zeros(n)  # (N,) seconds walked since the last stand

    def restart_rows(self, state: LocomotionState, rows: NDArray[np.intp]) -> None:
        """Start ``rows`` of a running batch afresh from the measured ``state`` (all N rows),
        as the first call after ``reset`` starts every row: the feet where they are (placement
        may have bent legs), no command, no integrals, the body-height reference
        ``stance_preload_m`` above the base. A batch whose rows start new episodes at
        different times (a training environment) calls it for those rows."""
        if self._feet is None:
            raise RuntimeError("restart_rows before the first call: that call starts every row.")
        rp = roll_pitch(state.projected_gravity[rows])
        tilt = tilt_matrix(rp[:, 0], rp[:, 1])
        feet = np.einsum("nij,nkj->nki", tilt, spot_foot_fk(state.joint_pos[rows]))
        self._feet[rows] = feet
        self._liftoff[rows] = feet
        for memory in (self._att_int, self._v_cmd, self._v_int, self._amp, self._aim):
            memory[rows] = 0.0
        self._down[rows] = False
        self._frozen[rows] = False
        self._walk_s[rows] = 0.0
        if self.terrain is not None:
            yaw = yaw_of(state.base_quat[rows])
            self._ground[rows] = self._hmap.height(state.base_pos[rows], yaw, feet[:, :, :2])
            self._z_des[rows] = state.base_pos[rows, 2] + self.config.stance_preload_m

    def __call__(self, state: LocomotionState, command: NDArray[np.float64]) -> NDArray[np.float64]:
        """command: (N, 3) body-frame (vx m/s, vy m/s, yaw rate rad/s) -> (N, 12) targets, rad.

        One control step, in order: the body's attitude goal over the terrain, the reference
        motion (command limits, velocity feedback), the legs' lift-offs and touchdowns, the foot
        targets in the level frame (stance slides, swings aimed), then the joints (attitude
        correction, leg IK)."""
        cfg = self.config
        cmd = np.asarray(command, dtype=np.float64)
        n = cmd.shape[0]
        rp = roll_pitch(state.projected_gravity)
        tilt = tilt_matrix(rp[:, 0], rp[:, 1])
        if self._feet is None or self._feet.shape[0] != n:
            self._feet = np.zeros((n, 4, 3))
            self._zero_rows(n)
            self.restart_rows(state, np.arange(n))
        standing = _norm(cmd[:, :2]) < cfg.stand_speed
        pose: Pose | None = None
        att_des, ground_rp = np.zeros((n, 2)), None
        if self.terrain is not None:
            pose = self._hmap.pose(state.base_pos, yaw_of(state.base_quat))
            att_des, ground_rp = self._attitude_goal(pose, standing)
        motion = self._reference_motion(state, cmd, tilt, ground_rp)
        phase = leg_phase(state.time_s, cfg)
        stance = phase < cfg.duty_factor
        feet = self._feet
        self._phase_events(state, tilt, stance, standing, pose)
        new = self._foot_targets(pose, motion, phase, stance, standing)
        self._feet = new
        return self._joint_targets(state, rp, att_des, new, feet, standing)

    def _attitude_goal(
        self, pose: Pose, standing: NDArray[np.bool_]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Perceptive: ((N, 2) roll / pitch the body aims for, (N, 2) roll / pitch of the
        terrain under the feet); updates the body-height reference (held while standing) and
        the walk clock of the attitude blend."""
        cfg = self.config
        self._walk_s = np.where(standing, 0.0, self._walk_s + cfg.control_dt)
        blend = (
            clip(self._walk_s / cfg.attitude_blend_s, 0.0, 1.0)
            if cfg.attitude_blend_s > 0
            else (~standing).astype(np.float64)
        )
        st = cfg.stand_attitude_gain
        pitch_gain = st + blend * (cfg.terrain_attitude_gain - st)
        roll_gain = st + blend * (cfg.terrain_roll_gain - st)
        z_before = self._z_des.copy()
        ground_rp = self._body_reference(pose)
        att_des = np.column_stack([roll_gain, pitch_gain]) * ground_rp
        # A standing body keeps its height: bending the legs to lower it slides the feet a
        # little, enough to take a foot placed near a riser edge off the tread.
        self._z_des[standing] = z_before[standing]
        return att_des, ground_rp

    def _reference_motion(
        self,
        state: LocomotionState,
        cmd: NDArray[np.float64],
        tilt: NDArray[np.float64],
        ground_rp: NDArray[np.float64] | None,
    ) -> _Motion:
        """The command clipped and rate-limited (``_v_cmd``), the measured motion in the level
        frame and the stance's reference motion with the velocity feedback (``_v_int``)."""
        cfg = self.config
        v_goal, w_cmd = _clip_command(cmd, cfg)
        if ground_rp is not None:
            v_goal = _descent_limit(v_goal, ground_rp, cfg)
        v_cmd = self._v_cmd + _cap_norm(v_goal - self._v_cmd, cfg.max_accel * cfg.control_dt)
        # Soft start: above cruise_above_mps the speed grows at cruise_accel at most.
        cap = np.maximum(
            cfg.cruise_above_mps,
            _norm(self._v_cmd) + cfg.cruise_accel * cfg.control_dt,
        )
        v_cmd = _cap_norm(v_cmd, cap)
        self._v_cmd = v_cmd
        # Body velocity in the level frame (planar part) and yaw rate about the vertical.
        v = np.einsum("nij,nj->ni", tilt, state.lin_vel_body)[:, :2]
        w = np.einsum("nij,nj->ni", tilt, state.ang_vel_body)[:, 2]
        ki = cfg.velocity_integral_gain
        if ki > 0:
            lim = 0.5 * cfg.max_speed_mps / ki
            self._v_int = clip(self._v_int + cfg.control_dt * (v_cmd - v), -lim, lim)
        v_ref = v_cmd + cfg.velocity_gain * (v_cmd - v) + ki * self._v_int
        w_ref = w_cmd + cfg.yaw_rate_gain * (w_cmd - w)
        return _Motion(v_cmd=v_cmd, w_cmd=w_cmd, v=v, v_ref=v_ref, w_ref=w_ref)

    def _phase_events(
        self,
        state: LocomotionState,
        tilt: NDArray[np.float64],
        stance: NDArray[np.bool_],
        standing: NDArray[np.bool_],
        pose: Pose | None,
    ) -> None:
        """Lift-off (the swing memory starts) and touchdown (the stance foot starts where the
        foot really is, on the ground measured there) of the legs whose phase changed."""
        feet = self._feet
        assert feet is not None
        lifting = ~stance & self._was_stance
        self._liftoff[:, lifting] = feet[:, lifting]
        self._amp[:, lifting] = 0.0
        self._down[:, lifting] = False
        self._frozen[:, lifting] = False
        # Touchdown: stance starts where the foot really is (the swing lags its target; a stance
        # target ahead of the foot would push the body backwards).
        landing = stance & ~self._was_stance
        if landing.any():
            actual = np.einsum("nij,nkj->nki", tilt, spot_foot_fk(state.joint_pos))
            walking = ~standing if pose is not None else np.ones(len(feet), dtype=bool)
            land = walking[:, None] & landing[None, :]
            feet[land, :2] = actual[land, :2]
            if pose is not None:
                g_act = self._hmap.height_at(pose, actual[:, :, :2])
                self._ground[land] = g_act[land]
        self._was_stance = stance

    def _foot_targets(
        self,
        pose: Pose | None,
        motion: _Motion,
        phase: NDArray[np.float64],
        stance: NDArray[np.bool_],
        standing: NDArray[np.bool_],
    ) -> NDArray[np.float64]:
        """(N, 4, 3) the next foot targets, level frame: stance feet slide backwards (and turn)
        at the reference motion, swing feet follow their profile to the touchdown point."""
        cfg = self.config
        feet = self._feet
        assert feet is not None
        dt = cfg.control_dt
        xy = feet[:, :, :2]
        turn = stack_last([-xy[..., 1], xy[..., 0]]) * motion.w_ref[:, None, None]
        moved = xy - dt * (motion.v_ref[:, None, :] + turn)
        target = self._raibert_targets(motion)
        swing_s = (1.0 - cfg.duty_factor) * cfg.period_s
        s_sw = clip((phase - cfg.duty_factor) * cfg.period_s / swing_s + dt / swing_s, 0.0, 1.0)
        start = self._liftoff[:, :, :2]
        swing = ~stance
        new = feet.copy()
        new[:, stance, :2] = moved[:, stance]
        if pose is None:
            # Targets are held for the next dt: aim at where the swing should be at its end.
            horiz, height = swing_profile(s_sw)
            swing_xy = start + horiz[None, :, None] * (target - start)
            # Height: from the lift-off height to the nominal flat-ground one (the gait is
            # blind), plus the step-height bump.
            z0 = self._liftoff[:, :, 2]
            ground = cfg.nominal_feet[None, :, 2]
            swing_z = z0 + horiz[None, :] * (ground - z0) + cfg.step_height_m * height[None, :]
            new[:, swing, :2] = swing_xy[:, swing]
            new[:, swing, 2] = swing_z[:, swing]
            return new
        legs = np.flatnonzero(swing)
        target[:, legs] = self._aim_touchdowns(pose, motion.v_cmd, s_sw, target, legs)
        swing_z, h_frac = self._terrain_swing(pose, motion.v_cmd, s_sw, start, target, legs)
        new[:, swing, :2] = start[:, legs] + h_frac[..., None] * (target[:, legs] - start[:, legs])
        new[:, swing, 2] = swing_z
        stance_z = self._ground + FOOT_RADIUS - self._z_des[:, None]
        new[:, stance, 2] = stance_z[:, stance]
        if standing.any():
            # Standing: every foot holds its place under the body (no touchdown re-aim, so
            # nothing ratchets), the body height and attitude follow the terrain; a later
            # swing lifts off from here.
            new[standing, :, :2] = feet[standing, :, :2]
            new[standing, :, 2] = stance_z[standing]
            self._liftoff[standing] = new[standing]
            self._v_int[standing] = 0.0
        return new

    def _raibert_targets(self, motion: _Motion) -> NDArray[np.float64]:
        """(N, 4, 2) Raibert touchdown points, level frame: the nominal feet turned by half a
        stance of the yaw command, moved by half a stance of the command plus the placement
        feedback on the velocity error, at most ``max_step_m`` from the nominal points."""
        cfg = self.config
        t_stance = cfg.duty_factor * cfg.period_s
        nominal = cfg.nominal_feet
        half_turn = 0.5 * t_stance * motion.w_cmd
        c, s = np.cos(half_turn)[:, None], np.sin(half_turn)[:, None]
        nom_x, nom_y = nominal[None, :, 0], nominal[None, :, 1]
        target = stack_last([c * nom_x - s * nom_y, s * nom_x + c * nom_y])
        gain = np.array([cfg.raibert_gain, cfg.raibert_gain_lateral])
        offset = 0.5 * t_stance * motion.v_cmd + gain * (motion.v - motion.v_cmd)
        target = target + offset[:, None, :] - nominal[None, :, :2]
        norm = _norm(target, axis=-1)[..., None]
        return nominal[None, :, :2] + target * np.minimum(1.0, cfg.max_step_m / (norm + 1e-12))

    def _aim_touchdowns(
        self,
        pose: Pose,
        v_cmd: NDArray[np.float64],
        s_sw: NDArray[np.float64],
        target: NDArray[np.float64],
        legs: NDArray[np.intp],
    ) -> NDArray[np.float64]:
        """(N, L, 2) level-frame touchdown targets of the swing legs ``legs`` (L,) from their
        Raibert points ``target[:, legs]``: moved off riser edges (``avoid_edges``), or kept
        where they are in the world (``_aim``, ``_frozen``)."""
        swing_s = (1.0 - self.config.duty_factor) * self.config.period_s
        # The body moves on until touchdown: look where the foot will land in the world.
        ahead = ((1.0 - s_sw) * swing_s)[None, :, None] * v_cmd[:, None, :]
        sl = self._hmap.avoid_edges_at(pose, target[:, legs] + ahead[:, legs])
        # Late in a swing that steps down, or one whose re-aim would cross a riser, the
        # touchdown point stays where it is in the world: re-aimed across an edge it would
        # move the landing height by a whole step in one control step, and the foot would
        # strike the tread at several m/s.
        cand = pose.world(sl)
        prev = self._aim[:, legs]
        height_at = self._hmap.ground.height_at
        jump = np.abs(height_at(cand) - height_at(prev)) > STEP_DETECT_M
        late = (s_sw[legs] >= AIM_FREEZE)[None, :] & (self._down[:, legs] | jump)
        keep = self._frozen[:, legs] | late
        self._aim[:, legs] = np.where(keep[..., None], prev, cand)
        self._frozen[:, legs] = keep
        return np.asarray(pose.level(self._aim[:, legs]) - ahead[:, legs])

    def _joint_targets(
        self,
        state: LocomotionState,
        rp: NDArray[np.float64],
        att_des: NDArray[np.float64],
        new: NDArray[np.float64],
        feet: NDArray[np.float64],
        standing: NDArray[np.bool_],
    ) -> NDArray[np.float64]:
        """(N, 12) joint targets: the level-frame foot targets ``new`` (led by
        ``target_lead_s`` over the previous ``feet``) turned into the base frame with the
        attitude correction (``_att_int``), then the leg IK."""
        cfg = self.config
        dt = cfg.control_dt
        err = rp - att_des
        corr = rp - cfg.attitude_gain * err - cfg.attitude_rate_gain * state.ang_vel_body[:, :2]
        if cfg.attitude_integral_gain > 0:
            lim = 0.4 / cfg.attitude_integral_gain
            self._att_int = clip(self._att_int + dt * err, -lim, lim)
            corr = corr - cfg.attitude_integral_gain * self._att_int
        rot = tilt_matrix(corr[:, 0], corr[:, 1])
        # Lead the planned foot motion (not the attitude correction) to cancel the damping lag.
        led = new + (cfg.target_lead_s / dt) * (new - feet)
        feet_b = np.einsum("nji,nkj->nki", rot, led)  # R^T p per foot
        joints = spot_foot_ik(feet_b)
        if self.terrain is None:
            joints[standing] = np.asarray(SPOT_STAND_POSE)
        return joints

    # --- perception: terrain samples around the feet ------------------------------------------

    @property
    def _hmap(self) -> HeightMap:
        assert self._map is not None, "perceptive step without a terrain"
        return self._map

    def _body_reference(self, pose: Pose) -> NDArray[np.float64]:
        """Update the body-height reference from the terrain under the nominal feet (each
        averaged over +-0.1 m fore-aft) of the robots in ``pose``; return the (N, 2) roll /
        pitch of that terrain (the body follows a fraction of it)."""
        cfg = self.config
        nominal = cfg.nominal_feet[:, :2]
        pts = nominal[None, :, None, :] + np.array([[-0.1, 0.0], [0.0, 0.0], [0.1, 0.0]])[None]
        pts = np.broadcast_to(pts, (len(pose.cos), 4, 3, 2))
        g = self._hmap.height_at(pose, pts).mean(axis=2)  # (N, 4): FL, FR, HL, HR
        z_target = g.mean(axis=1) + cfg.body_height_m
        step = cfg.body_height_rate * cfg.control_dt
        self._z_des = self._z_des + clip(z_target - self._z_des, -step, step)
        dx = nominal[0, 0] - nominal[2, 0]
        dy = nominal[0, 1] - nominal[1, 1]
        slope_x = 0.5 * (g[:, 0] + g[:, 1] - g[:, 2] - g[:, 3]) / dx
        slope_y = 0.5 * (g[:, 0] + g[:, 2] - g[:, 1] - g[:, 3]) / dy
        return np.column_stack([np.arctan(slope_y), -np.arctan(slope_x)])

    def _terrain_swing(
        self,
        pose: Pose,
        v_cmd: NDArray[np.float64],
        s_now: NDArray[np.float64],
        start: NDArray[np.float64],
        target: NDArray[np.float64],
        legs: NDArray[np.intp],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """((N, L) heights, (N, L) horizontal fractions) of the swing feet ``legs`` (L,), level
        frame. Heights go from the lift-off ground to the touchdown ground with a bump that
        keeps the foot ``swing_clearance_m`` above the highest ground within a foot radius,
        sampled along the rest of the path. On a step up the foot rises ahead of the fore-aft
        motion (done at ``STEP_LEAD`` of the swing); on a step down the fore-aft motion leads
        (done at ``STEP_LEAD``) and the foot rises over the edge by ``DOWN_RISE`` of the swing,
        then comes down in one smooth descent to the lower tread (a short, fast drop at the end
        of the swing strikes the tread at several m/s)."""
        cfg = self.config
        s_now, start, target = s_now[legs], start[:, legs], target[:, legs]
        swing_s = (1.0 - cfg.duty_factor) * cfg.period_s
        z_des = self._z_des[:, None]
        z0 = self._ground[:, legs] + FOOT_RADIUS - z_des
        ahead = ((1.0 - s_now) * swing_s)[None, :, None] * v_cmd[:, None, :]
        z1 = self._hmap.height_at(pose, target + ahead) + FOOT_RADIUS - z_des
        # A swing found to step down keeps its descent profile to touchdown (re-aimed targets
        # move across the edge and back; a late switch drops the foot fast).
        down = self._down[:, legs] | ((z0 - z1) > STEP_DETECT_M)
        self._down[:, legs] = down
        up = ~down & ((z1 - z0) > STEP_DETECT_M)
        z1 = z1 + DOWN_LAND_ABOVE_M * down

        def shape(
            s: NDArray[np.float64], profiles: tuple[NDArray[np.float64], ...]
        ) -> tuple[NDArray[np.float64], ...]:
            """Swing progress s, (L, K) or (K,) (the same for every robot), and its
            ``_swing_profiles`` -> (horizontal fraction, line fraction, bump fraction), each
            (N, L, K): height = z0 + line (z1 - z0) + amp bump."""
            plain_h, plain_b, lead, down_bump, fall = profiles
            dn = down[..., None]
            full = (*dn.shape[:2], s.shape[-1])
            horiz = np.broadcast_to(np.where(dn, lead, plain_h), full)
            line = np.broadcast_to(np.where(up[..., None], lead, np.where(dn, fall, plain_h)), full)
            bump = np.broadcast_to(np.where(dn, down_bump, plain_b), full)
            return horiz, line, bump

        s_k = _SWING_SAMPLES
        horiz_k, line_k, bump_k = shape(s_k, _SWING_SAMPLE_PROFILES)
        drift = np.maximum(s_k[None, :] - s_now[:, None], 0.0) * swing_s  # (L, 8) seconds
        path = start[:, :, None, :] + horiz_k[..., None] * (target - start)[:, :, None]
        path = path + drift[None, :, :, None] * v_cmd[:, None, None, :]
        g_k = self._hmap.height_at(pose, path, dilated=True)  # (N, L, 8)
        # Terrain poking above the lift-off -> touchdown line needs the bump to clear it.
        base_k = z0[..., None] + line_k * (z1 - z0)[..., None]
        excess = g_k + FOOT_RADIUS - z_des[..., None] - base_k
        need = np.where(excess > 0.01, excess + cfg.swing_clearance_m, 0.0)
        amp = (need / np.maximum(bump_k, 0.05)).max(axis=-1)
        amp = clip(np.maximum(amp, cfg.step_height_m), 0.0, cfg.max_swing_apex_m)
        amp = np.maximum(self._amp[:, legs], amp)
        self._amp[:, legs] = amp
        s_col = s_now[:, None]
        horiz, line, bump = (a[..., 0] for a in shape(s_col, _swing_profiles(s_col)))
        return z0 + line * (z1 - z0) + amp * bump, horiz


def _swing_profiles(s: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Swing progress ``s`` -> the fractions ``TrotGait._terrain_swing`` combines, each shaped
    as ``s``: (plain horizontal, plain bump, leading motion of a step, bump of a step down,
    descent of a step down)."""
    plain_h, plain_b = swing_profile(s)
    lead, _ = swing_profile(clip(s / STEP_LEAD, 0.0, 1.0))
    u = clip(s / DOWN_RISE, 0.0, 1.0)
    rise = 0.5 * (1.0 - np.cos(np.pi * u))
    fall, _ = swing_profile(clip((s - DOWN_RISE) / (1.0 - DOWN_RISE), 0.0, 1.0))
    down_bump = np.where(s < DOWN_RISE, rise, 1.0 - fall)
    return plain_h, plain_b, lead, down_bump, fall


#: Swing fractions at which ``_terrain_swing`` samples the ground ahead of a swing foot, and
#: their profiles (the same every step: computed once).
_SWING_SAMPLES = np.linspace(0.15, 0.85, 8)
_SWING_SAMPLE_PROFILES = _swing_profiles(_SWING_SAMPLES)


def _norm(v: NDArray[np.float64], axis: int = 1) -> NDArray[np.float64]:
    """``np.linalg.norm(v, axis=axis)`` of a real array, its arithmetic, without its overhead."""
    return np.sqrt(np.add.reduce(v * v, axis=axis))


def _descent_limit(
    v: NDArray[np.float64], ground_rp: NDArray[np.float64], cfg: TrotGaitConfig
) -> NDArray[np.float64]:
    """(N, 2) level-frame planar velocity goals capped on ground that falls away along them:
    ``max_speed_mps`` where the ground's slope along ``v`` (from its (N, 2) roll / pitch,
    ``_body_reference``) is above -``descent_slope[0]``, ``descent_speed_mps`` below
    -``descent_slope[1]``, linear between."""
    speed = _norm(v)
    slope_x, slope_y = -np.tan(ground_rp[:, 1]), np.tan(ground_rp[:, 0])
    along = (slope_x * v[:, 0] + slope_y * v[:, 1]) / np.maximum(speed, 1e-12)
    lo, hi = cfg.descent_slope
    f = clip((-along - lo) / max(hi - lo, 1e-12), 0.0, 1.0)
    return _cap_norm(v, cfg.max_speed_mps + f * (cfg.descent_speed_mps - cfg.max_speed_mps))


def _cap_norm(v: NDArray[np.float64], cap: float | NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 2) vectors scaled down where longer than ``cap`` (a scalar or (N,)), else as given."""
    norm = _norm(v)
    return v * np.minimum(1.0, cap / np.maximum(norm, 1e-12))[:, None]


def _clip_command(
    cmd: NDArray[np.float64], cfg: TrotGaitConfig
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(N, 3) command -> ((N, 2) planar velocity, (N,) yaw rate), clipped to the config limits."""
    v = _cap_norm(cmd[:, :2], cfg.max_speed_mps)
    return v, clip(cmd[:, 2], -cfg.max_yaw_rate, cfg.max_yaw_rate)


def make_trot_controller(
    model: mujoco.MjModel, config: TrotGaitConfig | None = None, *, perceptive: bool = True
) -> SpotController:
    """The registry's default Spot controller: ``TrotGait`` behind the world-command wrapper.

    model: a compiled scene holding the Spot-proxy; config: gait parameters (default
    ``TrotGaitConfig()``); perceptive: give the gait the scene's terrain (the hfield named
    "terrain", read once here) as its height map. A model without that hfield, or
    ``perceptive=False``, gets the blind trot (flat-ground targets). For a robot that only
    stands, use ``make_spot_controller(model, DefaultPosePD())``.
    """
    cfg = config or TrotGaitConfig()
    has_terrain = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, "terrain") >= 0
    if not (perceptive and has_terrain):
        return SpotController(model, TrotGait(cfg))
    terrain, origin = terrain_from_model(model)
    return SpotController(model, TrotGait(cfg, terrain=terrain, terrain_origin=origin))


def make_blind_trot_controller(
    model: mujoco.MjModel, config: TrotGaitConfig | None = None
) -> SpotController:
    """The blind trot (no height map: swing and touchdown aimed at flat ground under the
    body), as the Spot default was before the perceptive trot."""
    return make_trot_controller(model, config, perceptive=False)
