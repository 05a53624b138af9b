"""Interactive 3D replay of a mission as one standalone HTML file (Meshcat).

:func:`write_replay` draws the desired path as a line, each vehicle as an
ellipsoid (and its trace as a thin line), records the motion as a Meshcat
animation and saves ``Meshcat.StaticHtml()``: a single file with the viewer
(three.js) and the recorded scene inlined, which opens offline in a browser,
with play / pause / time controls in the Meshcat panel ("Animations").

Meshcat runs headless on ``localhost`` while the file is written and is
closed afterwards; nothing is served.

Frames: the study works in NED (x north, y east, z down) with ZYX Euler
angles (roll, pitch, yaw).  Meshcat's world is z up, so positions are shown
as (x, -y, -z) and orientations as F R F with F = diag(1, -1, -1) (a half
turn about north): north stays north, depth is drawn downwards, and a
positive yaw turns the vehicle clockwise seen from above, as in NED.
"""

from __future__ import annotations

import html
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

__all__ = ["VehicleTrack", "write_replay", "ned_to_meshcat_position", "ned_to_meshcat_rotation"]

_FLIP = np.diag([1.0, -1.0, -1.0])
#: The desired path (black, as the dotted "desired" curve of the report's figures).
_PATH_COLOUR = (0.05, 0.05, 0.05, 1.0)
_COLOURS = ((0.90, 0.45, 0.10, 1.0), (0.55, 0.20, 0.70, 1.0), (0.15, 0.60, 0.25, 1.0), (0.80, 0.15, 0.15, 1.0))


@dataclass(frozen=True)
class VehicleTrack:
    """One vehicle's motion: ``position`` (N, 3) NED [m], ``attitude`` (N, 3)
    roll, pitch, yaw [rad], sampled at the replay's times ``t``."""

    label: str
    position: np.ndarray
    attitude: np.ndarray


def ned_to_meshcat_position(position) -> np.ndarray:
    """(N, 3) or (3,) NED positions to Meshcat's z-up world: (x, -y, -z)."""
    return np.asarray(position, dtype=float) @ _FLIP


def ned_to_meshcat_rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Body-to-world rotation of ZYX Euler angles in NED, expressed in Meshcat's world."""
    from pydrake.math import RollPitchYaw
    R = RollPitchYaw(roll, pitch, yaw).ToRotationMatrix().matrix()
    return _FLIP @ R @ _FLIP


def _check_series(name: str, values, n: int) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.shape != (n, 3):
        raise ValueError(f"{name} must have shape ({n}, 3) (one row per time), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains non-finite values")
    return array


def _hex_rgba(text: str) -> tuple:
    """``"#rrggbb"`` -> (r, g, b, 1) in [0, 1]."""
    text = text.lstrip("#")
    if len(text) != 6:
        raise ValueError(f"colour {text!r} is not #rrggbb")
    return tuple(int(text[i:i + 2], 16) / 255.0 for i in (0, 2, 4)) + (1.0,)


def _resample(t: np.ndarray, values: np.ndarray, times: np.ndarray, angles: bool = False) -> np.ndarray:
    if angles:
        values = np.unwrap(values, axis=0)
    return np.column_stack([np.interp(times, t, values[:, k]) for k in range(values.shape[1])])


def write_replay(t, position, attitude, path_xyz, out_path, *, label: str = "proposed",
                 others: Mapping[str, tuple] | None = None, colours: Mapping[str, str] | None = None,
                 names: Mapping[str, str] | None = None, frames_per_second: float = 10.0,
                 vehicle_length_m: float = 4.4, vehicle_diameter_m: float = 1.1, vehicle_scale: float = 3.0,
                 title: str = "3D path following replay") -> Path:
    """Record a Meshcat animation of a mission and save it as standalone HTML.

    Parameters
    ----------
    t : array_like, shape (N,)
        Increasing sample times [s].
    position : array_like, shape (N, 3)
        NED position (x north, y east, z down) [m].
    attitude : array_like, shape (N, 3)
        Roll, pitch, yaw (ZYX Euler angles) [rad].
    path_xyz : array_like, shape (M, 3)
        Desired path, NED [m], drawn as a line.
    out_path : str or Path
        The HTML file to write.
    label : str
        Name of the main vehicle (shown in the caption and the scene tree).
    others : mapping, optional
        ``{label: (position, attitude)}`` of further vehicles on the same
        times ``t`` (e.g. ANFSMC), each drawn in its own colour.
    names : mapping, optional
        ``{label: name}`` shown in the legend (e.g. the figures' legend labels); default the labels.
    colours : mapping, optional
        ``{label: "#rrggbb"}``: the colour of each vehicle (e.g. the report's
        :data:`study.report.figures.CONTROLLER_STYLES`, so a controller has one colour
        everywhere); labels not given take the default palette.
    frames_per_second : float
        Animation frame rate; the motion is linearly interpolated onto it
        (10 Hz over 600 s is about 3 MB of HTML).
    vehicle_length_m, vehicle_diameter_m : float
        Hull size of the ellipsoid (INFANTE is about 4.4 m by 1.1 m).
    vehicle_scale : float
        Drawing scale of the hull (> 1 keeps it visible on a 200 m circle;
        stated in the caption).
    title : str
        Caption shown over the viewer.

    Returns
    -------
    Path
        ``out_path``.

    Raises
    ------
    ValueError
        On inconsistent shapes, non-increasing times or non-finite values.
    """
    from pydrake.geometry import Ellipsoid, Meshcat, MeshcatParams, Rgba
    from pydrake.math import RigidTransform, RotationMatrix

    t = np.asarray(t, dtype=float).reshape(-1)
    if t.size < 2 or not np.all(np.diff(t) > 0) or not np.all(np.isfinite(t)):
        raise ValueError("t must hold at least two finite, strictly increasing times")
    if not (frames_per_second > 0 and vehicle_scale > 0):
        raise ValueError("frames_per_second and vehicle_scale must be positive")
    tracks = [VehicleTrack(label, _check_series("position", position, t.size),
                           _check_series("attitude", attitude, t.size))]
    for other_label, (other_position, other_attitude) in (others or {}).items():
        tracks.append(VehicleTrack(other_label, _check_series(f"{other_label} position", other_position, t.size),
                                   _check_series(f"{other_label} attitude", other_attitude, t.size)))
    path_xyz = np.asarray(path_xyz, dtype=float)
    if path_xyz.ndim != 2 or path_xyz.shape[1] != 3 or path_xyz.shape[0] < 2:
        raise ValueError(f"path_xyz must have shape (M >= 2, 3), got {path_xyz.shape}")
    if not np.all(np.isfinite(path_xyz)):
        raise ValueError("path_xyz contains non-finite values")

    rgba = [_hex_rgba(colours[tr.label]) if colours and tr.label in colours else _COLOURS[i % len(_COLOURS)]
            for i, tr in enumerate(tracks)]

    params = MeshcatParams()
    params.host = "localhost"
    meshcat = Meshcat(params)
    try:
        meshcat.SetLine("/path/desired", ned_to_meshcat_position(path_xyz).T, 2.0, Rgba(*_PATH_COLOUR))
        frame_times = np.arange(t[0], t[-1] + 1e-9, 1.0 / frames_per_second)
        half = 0.5 * vehicle_scale
        for index, track in enumerate(tracks):
            colour = Rgba(*rgba[index])
            meshcat.SetLine(f"/trace/{track.label}", ned_to_meshcat_position(track.position).T, 1.0, colour)
            meshcat.SetObject(f"/vehicles/{track.label}",
                              Ellipsoid(half * vehicle_length_m, half * vehicle_diameter_m,
                                        half * vehicle_diameter_m), colour)
        positions = {tr.label: ned_to_meshcat_position(_resample(t, tr.position, frame_times)) for tr in tracks}
        attitudes = {tr.label: _resample(t, tr.attitude, frame_times, angles=True) for tr in tracks}
        meshcat.StartRecording(frames_per_second=frames_per_second, set_visualizations_while_recording=False)
        for k, time in enumerate(frame_times):
            for track in tracks:
                roll, pitch, yaw = attitudes[track.label][k]
                pose = RigidTransform(RotationMatrix(ned_to_meshcat_rotation(roll, pitch, yaw)),
                                      positions[track.label][k])
                meshcat.SetTransform(f"/vehicles/{track.label}", pose, time_in_recording=float(time - t[0]))
        meshcat.StopRecording()
        meshcat.PublishRecording()
        # Frame the whole scene: look at the path's centre from the south-west, above.
        points = np.vstack([ned_to_meshcat_position(path_xyz)] + list(positions.values()))
        centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
        extent = float(np.max(points.max(axis=0) - points.min(axis=0))) or 10.0
        camera = Meshcat.PerspectiveCamera(fov=50.0, aspect=1.0, near=0.5, far=20.0 * extent, zoom=1.0)
        meshcat.SetCamera(camera)
        meshcat.SetCameraPose(centre + np.array([-0.6, -0.6, 0.55]) * extent, centre)
        page = meshcat.StaticHtml()
    finally:
        del meshcat
    def swatch(index: int) -> str:
        r, g, b, _ = (int(255 * c) for c in rgba[index])
        return f'<span style="display:inline-block;width:18px;height:4px;background:rgb({r},{g},{b})"></span>'

    legend = ", ".join(f"{swatch(i)} {html.escape((names or {}).get(tr.label, tr.label))}"
                       for i, tr in enumerate(tracks))
    caption = (f'<div style="position:fixed;top:8px;left:8px;z-index:10;background:rgba(255,255,255,0.85);'
               f'padding:6px 10px;font:13px sans-serif;border-radius:4px;max-width:45vw">'
               f"<b>{html.escape(title)}</b><br>black line: desired path; traces and hulls: "
               f"{legend} (hull drawn ×{vehicle_scale:g}). NED shown with depth downwards. "
               f"Play the recording from Open Controls → Animations.</div>")
    page = page.replace("<body>", "<body>\n" + caption, 1)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(page, encoding="utf-8")
    return out_path
