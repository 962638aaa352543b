"""Social force model of Helbing & Molnar (1995) as a velocity-command policy.

D. Helbing and P. Molnar, "Social force model for pedestrian dynamics", Physical Review E 51,
4282-4286 (1995). Parameters are the values used in that paper:

- relaxation time ``tau = 0.5`` s of the driving term ``(v0 e - v) / tau``;
- repulsive potential ``V(b) = V0 exp(-b / sigma)`` with ``V0 = 2.1`` m^2/s^2 and
  ``sigma = 0.3`` m, where ``b`` (m) is the semi-minor axis of the ellipse through the agent
  with foci at the neighbour and at the neighbour's position one step ``s = |v_b| dt_step``
  ahead: ``2b = sqrt((|r| + |r - s e_b|)^2 - s^2)``;
- anisotropy: forces from neighbours outside the field of view ``2 phi = 200`` degrees around
  the desired direction of motion are weighted by ``c = 0.5``;
- speed cap ``v_max = 1.3 v0``.

HM1995 only says the step ``s`` is "of the order of the step width" of the neighbour; the step
duration ``dt_step = 0.4`` s (a 0.4-0.5 m step at walking speed) is the one of the reference
implementation ``socialforce`` by S. Kreiss (github.com/svenkreiss/socialforce, used in
"Deep Social Force", 2021).

Borders (the static obstacles of the environment; the world's square is not one) repel with
HM1995's potential ``U(r) = U0 exp(-|r| / R)``, ``U0 = 10`` m^2/s^2 and ``R = 0.2`` m, where
``r`` (m) is the walker's position minus the nearest point of the border
(``info["obstacle_points"]``, one per nearby edge), with no field-of-view weighting. There are
no attractions. The acceleration is integrated with forward Euler over the environment's time
step (0.01 s) into an internal model velocity, which is the commanded velocity.
"""

from __future__ import annotations

import math

import numpy as np

from recursive_crowd_env.infos import WalkerInfo

from ..base import BasePolicy
from ._command import neighbour_arrays, preferred_velocity, velocity_command

#: Relaxation time of the driving term, s.
TAU = 0.5
#: Strength of the pedestrian-pedestrian potential, m^2/s^2.
V0 = 2.1
#: Range of the pedestrian-pedestrian potential, m.
SIGMA = 0.3
#: Duration of the neighbour's step ``s = |v_b| STEP_TIME``, s.
STEP_TIME = 0.4
#: Half of the field-of-view angle (2 phi = 200 degrees), rad.
HALF_FOV = math.radians(100.0)
#: Weight of forces from neighbours outside the field of view, dimensionless.
OUT_OF_VIEW_WEIGHT = 0.5
#: Maximum speed as a multiple of the preferred speed, dimensionless.
MAX_SPEED_FACTOR = 1.3
#: Strength of the border potential, m^2/s^2.
U0 = 10.0
#: Range of the border potential, m.
BORDER_RANGE = 0.2


def border_repulsion(position: np.ndarray, border_points: np.ndarray, u0: float = U0,
                     border_range: float = BORDER_RANGE) -> np.ndarray:
    """Sum of the border accelerations ``-grad U(|r|)`` (m/s^2, (2,)) from the nearest points
    (K, 2) m of the borders around ``position`` (m)."""
    rel = np.asarray(position, dtype=float) - np.asarray(border_points, dtype=float).reshape(-1, 2)
    dist = np.hypot(rel[:, 0], rel[:, 1])
    keep = dist > 1e-9
    if not keep.any():
        return np.zeros(2)
    rel, dist = rel[keep], dist[keep]
    magnitude = u0 / border_range * np.exp(-dist / border_range)
    return (magnitude[:, None] * rel / dist[:, None]).sum(axis=0)


def repulsion(
    relative_position: np.ndarray,
    neighbour_velocity: np.ndarray,
    v0: float = V0,
    sigma: float = SIGMA,
    step_time: float = STEP_TIME,
) -> np.ndarray:
    """Repulsive acceleration (m/s^2, (2,)) ``-grad_r V(b(r))`` from one neighbour.

    ``relative_position`` (m) is the agent's position minus the neighbour's; ``neighbour_velocity``
    (m/s) sets the neighbour's step ``s e_b`` (m). Without the field-of-view weighting.

    On the segment between the neighbour and its next step the ellipse degenerates (``b = 0``,
    infinite gradient); there the force takes its peak magnitude ``V0 / sigma`` pointing
    straight away from the neighbour.
    """
    rx, ry = float(relative_position[0]), float(relative_position[1])
    sx, sy = float(neighbour_velocity[0]) * step_time, float(neighbour_velocity[1]) * step_time
    s = math.hypot(sx, sy)
    n1 = math.hypot(rx, ry)
    qx, qy = rx - sx, ry - sy
    n2 = math.hypot(qx, qy)
    if n1 < 1e-9:
        return np.zeros(2)
    total = n1 + n2
    b = 0.5 * math.sqrt(max(total * total - s * s, 0.0))
    if n2 < 1e-9 or b < 1e-6:
        magnitude = v0 / sigma
        return np.array([magnitude * rx / n1, magnitude * ry / n1])
    # grad_r b = (|r| + |r - s|) (r/|r| + (r - s)/|r - s|) / (4 b)
    gx = total * (rx / n1 + qx / n2) / (4.0 * b)
    gy = total * (ry / n1 + qy / n2) / (4.0 * b)
    magnitude = v0 / sigma * math.exp(-b / sigma)
    return np.array([magnitude * gx, magnitude * gy])


def field_of_view_weight(
    desired_direction: np.ndarray, force: np.ndarray, half_fov: float = HALF_FOV,
    out_of_view_weight: float = OUT_OF_VIEW_WEIGHT,
) -> float:
    """HM1995's ``w(e, -f)``: 1 if the source of ``force`` lies within ``half_fov`` (rad) of ``e``.

    The source is in the direction ``-force``; outside the view the weight is
    ``out_of_view_weight``.
    """
    norm = math.hypot(float(force[0]), float(force[1]))
    if norm == 0.0:
        return 1.0
    along = -(float(desired_direction[0]) * float(force[0])
              + float(desired_direction[1]) * float(force[1]))
    return 1.0 if along >= norm * math.cos(half_fov) else out_of_view_weight


def social_force(
    position: np.ndarray,
    velocity: np.ndarray,
    desired_velocity: np.ndarray,
    neighbours_pos: np.ndarray,
    neighbours_vel: np.ndarray,
    tau: float = TAU,
    v0: float = V0,
    sigma: float = SIGMA,
    step_time: float = STEP_TIME,
    half_fov: float = HALF_FOV,
    out_of_view_weight: float = OUT_OF_VIEW_WEIGHT,
) -> np.ndarray:
    """Total social-force acceleration (m/s^2, (2,)) on one agent.

    ``position`` (m), ``velocity`` (m/s), ``desired_velocity`` ``v0 e`` (m/s) are (2,);
    ``neighbours_pos`` (K, 2) m, ``neighbours_vel`` (K, 2) m/s. The desired direction ``e``
    used for the field of view is that of ``desired_velocity`` (or of ``velocity`` when it is
    zero).
    """
    position = np.asarray(position, dtype=float)
    velocity = np.asarray(velocity, dtype=float)
    desired_velocity = np.asarray(desired_velocity, dtype=float)
    force = (desired_velocity - velocity) / tau
    direction = desired_velocity if np.any(desired_velocity) else velocity
    norm = float(np.hypot(direction[0], direction[1]))
    direction = direction / norm if norm > 0 else np.zeros(2)
    for pos_b, vel_b in zip(np.asarray(neighbours_pos, float).reshape(-1, 2),
                            np.asarray(neighbours_vel, float).reshape(-1, 2), strict=True):
        f = repulsion(position - pos_b, vel_b, v0=v0, sigma=sigma, step_time=step_time)
        force = force + field_of_view_weight(direction, f, half_fov, out_of_view_weight) * f
    return force


class SocialForcePolicy(BasePolicy):
    """Helbing & Molnar (1995) social-force walker on the shared policy interface.

    The model velocity starts, after each reset, at the walker's measured ``velocity`` and is
    then advanced by ``dt`` (s) per call with the social-force acceleration; it is capped at
    ``max_speed_factor * preferred_speed`` (m/s) and sent as the trunk command. The desired
    velocity points at the goal at the preferred speed, slowing down on arrival (see
    ``policies.baselines._command.preferred_velocity``). Keyword arguments override the
    module-level HM1995 constants (units as documented there).

    HM1995 pedestrians are points with a soft potential: two of them meeting head on pass with
    their centres about 0.3 m apart, which the environment's 0.25 m discs register as contact.
    That is the published model's behaviour, kept as is for a faithful baseline.
    """

    name = "social_force"

    def __init__(
        self,
        dt: float = 0.01,
        tau: float = TAU,
        v0: float = V0,
        sigma: float = SIGMA,
        step_time: float = STEP_TIME,
        half_fov: float = HALF_FOV,
        out_of_view_weight: float = OUT_OF_VIEW_WEIGHT,
        max_speed_factor: float = MAX_SPEED_FACTOR,
        u0: float = U0,
        border_range: float = BORDER_RANGE,
    ) -> None:
        super().__init__()
        self.dt = dt
        self.tau = tau
        self.v0 = v0
        self.sigma = sigma
        self.step_time = step_time
        self.half_fov = half_fov
        self.out_of_view_weight = out_of_view_weight
        self.max_speed_factor = max_speed_factor
        self.u0 = u0
        self.border_range = border_range
        self._velocity: np.ndarray | None = None

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._velocity = None

    def act(self, observation: np.ndarray, info: WalkerInfo) -> np.ndarray:
        self.explanation = None
        if self._velocity is None:
            self._velocity = np.asarray(info["velocity"], dtype=float).copy()
        speed = float(info["preferred_speed"])
        neighbours_pos, neighbours_vel = neighbour_arrays(info)
        acceleration = social_force(
            np.asarray(info["position"], dtype=float), self._velocity,
            preferred_velocity(info, speed), neighbours_pos, neighbours_vel,
            tau=self.tau, v0=self.v0, sigma=self.sigma, step_time=self.step_time,
            half_fov=self.half_fov, out_of_view_weight=self.out_of_view_weight,
        )
        borders = info.get("obstacle_points")
        if borders is not None and len(borders):
            acceleration = acceleration + border_repulsion(info["position"], borders, self.u0,
                                                           self.border_range)
        velocity = self._velocity + self.dt * acceleration
        cap = self.max_speed_factor * speed
        norm = float(np.hypot(velocity[0], velocity[1]))
        if norm > cap:
            velocity *= cap / norm
        self._velocity = velocity
        return velocity_command(velocity, float(info["heading"]))
