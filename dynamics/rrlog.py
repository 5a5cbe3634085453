"""Log a :class:`~dynamics.trajectory.Trajectory` into a rerun recording stream it is given.

Entity paths and timelines come only from :mod:`dynamics.recording`. Per trajectory entity
``E`` (default ``world/truth``):

* ``E/path``         static 3D line strip of the positions (lab frame, m, z up);
* ``E/disc``         the disc as a flat ellipsoid (static), posed on the ``time`` timeline by a
                     Transform3D (translation = position, rotation = disc body -> lab);
* ``E/disc/marker``  a radial mark on the disc so its spin is visible;
* ``plots/z/<label>``, ``plots/speed/<label>``, ``plots/alpha/<label>``: height (m), speed
  (m/s) and angle of attack (deg) over ``time``.
"""

from __future__ import annotations

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from scipy.spatial.transform import Rotation

from . import recording as names
from .disc import Disc, resolve_disc
from .model import angle_of_attack
from .state import GAMMA, PHI, THETA
from .trajectory import Trajectory

#: Default colour of the true trajectory (RGB).
TRUTH_COLOR = (230, 120, 30)
_DISC_THICKNESS = 0.02  # m, visual only


def body_to_lab_rotations(states: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) taking disc-body coordinates to lab coordinates.

    The body frame spins with the disc: ``R_body = Rz(gamma) B(theta) C(phi)`` maps lab ->
    body (see :mod:`dynamics.model`), so the returned matrices are its transposes.
    """
    states = np.atleast_2d(states)
    phi, theta, gamma = states[:, PHI], states[:, THETA], states[:, GAMMA]
    cp, sp = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cg, sg = np.cos(gamma), np.sin(gamma)
    n = states.shape[0]
    R = np.empty((n, 3, 3))  # B(theta) C(phi), lab -> disc plane
    R[:, 0, 0], R[:, 0, 1], R[:, 0, 2] = ct, sp * st, -st * cp
    R[:, 1, 0], R[:, 1, 1], R[:, 1, 2] = 0.0, cp, sp
    R[:, 2, 0], R[:, 2, 1], R[:, 2, 2] = st, -sp * ct, cp * ct
    G = np.zeros((n, 3, 3))  # Rz(gamma), plane -> spinning body
    G[:, 0, 0], G[:, 0, 1], G[:, 1, 0], G[:, 1, 1], G[:, 2, 2] = cg, sg, -sg, cg, 1.0
    return np.transpose(G @ R, (0, 2, 1))


def trajectory_quantities(traj: Trajectory) -> dict[str, np.ndarray]:
    """The plotted scalars: ``z`` (m), ``speed`` (m/s), ``alpha`` (deg)."""
    speed = np.linalg.norm(traj.states[:, 3:6], axis=1)
    alpha = np.degrees([angle_of_attack(np.ascontiguousarray(s)) for s in traj.states])
    return {"z": traj.z.copy(), "speed": speed, "alpha": np.asarray(alpha, dtype=np.float64)}


def log_trajectory(rec: rr.RecordingStream, traj: Trajectory, *, entity: str = names.TRUTH,
                   disc: Disc | None = None,
                   color: tuple[int, int, int] = TRUTH_COLOR) -> None:
    """Log a trajectory (path, posed disc, scalar plots) under ``entity`` into ``rec``.

    Parameters
    ----------
    rec : rerun.RecordingStream
        Stream to log into (the caller opens and closes it, e.g. with
        :func:`dynamics.recording.open_recording`).
    traj : Trajectory
        Lab-frame states (m, m/s, rad) at times ``traj.t`` (s); logged on the ``time``
        timeline (a duration in seconds).
    entity : str
        Root entity of this trajectory, e.g. :data:`dynamics.recording.TRUTH`.
    disc : Disc, optional
        For the drawn disc radius (default :class:`Disc()`).
    color : (r, g, b)
        Colour of the path, disc and plot lines.
    """
    if len(traj) == 0:
        raise ValueError("trajectory has no samples to log")
    radius = resolve_disc(disc).radius
    label = names.trajectory_label(entity)
    rec.log(names.trajectory_line_path(entity),
            rr.LineStrips3D([traj.positions], colors=[color], radii=[0.01]), static=True)
    rec.log(names.disc_path(entity),
            rr.Ellipsoids3D(half_sizes=[[radius, radius, 0.5 * _DISC_THICKNESS]],
                            colors=[color], fill_mode="solid"), static=True)
    rec.log(names.disc_marker_path(entity),
            rr.LineStrips3D([[[0.0, 0.0, 0.6 * _DISC_THICKNESS],
                              [radius, 0.0, 0.6 * _DISC_THICKNESS]]],
                            colors=[(20, 20, 20)], radii=[0.006]), static=True)
    times = [rr.TimeColumn(names.TIME, duration=traj.t)]
    quats = Rotation.from_matrix(body_to_lab_rotations(traj.states)).as_quat()  # x y z w
    rec.send_columns(names.disc_path(entity), indexes=times,
                     columns=rr.Transform3D.columns(translation=traj.positions,
                                                    quaternion=quats))
    for quantity, values in trajectory_quantities(traj).items():
        path = names.quantity_plot_path(quantity, entity)
        rec.log(path, rr.SeriesLines(colors=[color], names=[label]), static=True)
        rec.send_columns(path, indexes=times, columns=rr.Scalars.columns(scalars=values))


def trajectory_blueprint() -> rrb.Blueprint:
    """Layout: the 3D scene beside one time-series plot per quantity (z, speed, alpha)."""
    plots = [rrb.TimeSeriesView(origin=names.plot_path(q), name=q)
             for q in names.TRAJECTORY_QUANTITIES]
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Spatial3DView(origin=names.WORLD, name="3D"), rrb.Vertical(*plots),
                       column_shares=[2, 1]),
        collapse_panels=True,
    )
