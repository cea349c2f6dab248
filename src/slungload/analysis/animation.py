"""3D animations of closed-loop runs, as GIF or MP4, from a results directory.

A results directory written by ``slungload run --out DIR`` holds one series file per run
(``series-pc-on.npz``, ``series-pc-off.npz``), logged at the simulation rate (100 Hz).
:func:`load_recordings` reads the runs it holds; :func:`render_animation` draws them:

- a 3D view per run, east-north-altitude (NED is z down: altitude = -D is drawn up), of
  both vehicles as a rotor-disc sketch (arms, the eight rotor discs, the nose in red)
  rotated by their Euler angles, both cables from hook to payload coloured by tension and
  dashed when slack (tension 0), the payload, the reference point and trails of the last
  :data:`TRAIL_S` seconds;
- beside it (below it, with two runs) the true swing angle zeta(t) and its on-board
  estimate over the whole run, with a cursor at the frame's time, and the clock.

Frames are taken from the series in real-time-scaled time: frame k shows the sample
nearest to t_0 + k * speed / fps, so a run of duration T gives ``floor(T * fps / speed)``
frames (at least one) played at ``fps``. GIFs are written with Pillow, MP4 (H.264)
through an ``ffmpeg`` on the PATH or the one the ``imageio-ffmpeg`` package ships (the
``video`` extra). The figure is a :class:`matplotlib.figure.Figure` drawn on its own Agg
canvas: nothing here selects a backend or touches pyplot.
"""

from __future__ import annotations

import math
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slungload.limits import memory_problem
from slungload.output_dir import output_file, read_marker
from slungload.params import ParameterError

__all__ = ["ANIMATION_SUFFIXES", "FIELDS", "TRAIL_S", "AnimationResult", "Recording",
           "check_animation_format", "check_animation_output", "find_ffmpeg", "frame_count",
           "frame_indices", "load_recordings", "recording_from_series",
           "render_animation"]  # fmt: skip

ANIMATION_SUFFIXES = (".gif", ".mp4")
"""The output formats: a GIF (Pillow) or an H.264 MP4 (ffmpeg)."""
TRAIL_S = 5.0
"""Length of the vehicles' and the payload's trails, simulated s."""
FIELDS = ("t_s", "r1_ned_m", "r2_ned_m", "eta_1_rad", "eta_2_rad", "r_payload_ned_m",
          "r_ref_ned_m", "tension_n", "zeta_rad", "zeta_hat_rad")  # fmt: skip
"""The logged series an animation needs (see :class:`~slungload.sim.runner.RunResult`)."""

_DPI = 100
_SIZE_IN = {1: (8.0, 4.5), 2: (10.24, 7.2)}  # even pixel sizes (H.264 needs them)
_N_DISC = 16  # points per rotor-disc circle


@dataclass(frozen=True)
class Recording:
    """One run's series for an animation (SI units, NED frame, one row per tick).

    ``key`` is ``"on"`` or ``"off"`` (payload control); ``series`` holds :data:`FIELDS`;
    ``hook_b`` (3,) is the cable's attachment point and ``rotor_positions_b`` (8, 3) the
    rotor hubs, body FRD relative to the CG, m; ``rotor_radius_m`` the propeller radius;
    ``label`` a title for the run's panel.
    """

    key: str
    series: dict[str, np.ndarray]
    hook_b: np.ndarray
    rotor_positions_b: np.ndarray
    rotor_radius_m: float
    label: str

    @property
    def duration_s(self) -> float:
        """Duration the series covers: ticks x sample time, s."""
        t = self.series["t_s"]
        return float(len(t) * self.dt_s)

    @property
    def dt_s(self) -> float:
        """Sample time of the series, s."""
        t = self.series["t_s"]
        return float(t[1] - t[0]) if len(t) > 1 else 0.01


@dataclass(frozen=True)
class AnimationResult:
    """What :func:`render_animation` wrote: ``out`` (the file), ``frames``, ``fps``,
    ``speed`` (simulated s per real s), ``render_s`` (wall-clock rendering time, s),
    ``bytes`` (file size) and ``runs`` (the run keys drawn)."""

    out: Path
    frames: int
    fps: int
    speed: float
    render_s: float
    bytes: int
    runs: tuple[str, ...]

    def to_dict(self) -> dict:
        """JSON-ready fields (``out`` as text)."""
        return {"out": str(self.out), "frames": self.frames, "fps": self.fps,
                "speed": self.speed, "render_s": self.render_s, "bytes": self.bytes,
                "runs": list(self.runs)}  # fmt: skip


def _geometry(scenario):
    from slungload.model.multirotor import multirotor_geometry

    sy = scenario.system
    g = multirotor_geometry(sy.vehicle, sy.rotor, sy.propeller, sy.cable)
    return np.asarray(g.hook_b, float), np.asarray(g.rotor_positions_b, float), float(
        sy.propeller.radius_m)


def recording_from_series(key: str, series: dict[str, np.ndarray], scenario, *,
                          what: str = "run") -> Recording:  # fmt: skip
    """A :class:`Recording` of one run's ``series`` (a RunResult's, or a series file's)
    and its ``scenario``; raises ParameterError naming a missing or malformed series."""
    missing = [name for name in FIELDS if name not in series]
    if missing:
        raise ParameterError(f"{what}: series {', '.join(missing)} missing (written by an "
                             "older slungload; run the scenario again)")  # fmt: skip
    data = {name: np.asarray(series[name], dtype=float) for name in FIELDS}
    n = len(data["t_s"])
    if n < 1 or data["t_s"].ndim != 1:
        raise ParameterError(f"{what}: series t_s holds no samples")
    for name, arr in data.items():
        if len(arr) != n:
            raise ParameterError(f"{what}: series {name} has {len(arr)} rows, t_s has {n}")
    hook, rotors, radius = _geometry(scenario)
    label = f"{scenario.name}, payload control {key}"
    return Recording(key, data, hook, rotors, radius, label)


def load_recordings(directory: str | Path, pc: str | None = None, *,
                    what: str = "RESULTS_DIR") -> list[Recording]:  # fmt: skip
    """The runs of the results directory ``directory`` to animate: ``pc`` ``"on"``,
    ``"off"``, ``"both"`` or None (every run it holds, off first). Raises ParameterError
    for a path that is not a results directory of ``slungload run`` or lacks the run."""
    from slungload.sim.scenario import load_scenario

    path = Path(directory)
    shown = f"{what} = {str(directory)!r}"
    if not path.is_dir():
        raise ParameterError(f"{shown}: not a directory")
    marker = read_marker(path)
    if marker is None or marker.get("kind") != "run":
        kind = "" if marker is None else f" (it holds {marker.get('kind')} results)"
        raise ParameterError(f"{shown}: not a results directory of 'slungload run'{kind}")
    held = [k for k in ("off", "on") if (path / f"series-pc-{k}.npz").is_file()]
    if pc in (None, "both"):
        keys = held
        if pc == "both" and len(held) < 2:
            raise ParameterError(f"{shown}: --pc both needs runs with and without payload "
                                 f"control; it holds {', '.join(held) or 'none'}")  # fmt: skip
    elif pc in ("on", "off"):
        keys = [pc]
        if pc not in held:
            raise ParameterError(f"{shown}: holds no run with payload control {pc} "
                                 f"(series-pc-{pc}.npz); it holds "
                                 f"{', '.join(held) or 'none'}")  # fmt: skip
    else:
        raise ParameterError(f"--pc = {pc!r}: must be on, off or both")
    if not keys:
        raise ParameterError(f"{shown}: holds no series file (series-pc-on.npz or "
                             "series-pc-off.npz)")  # fmt: skip
    try:
        scenario = load_scenario(path / "scenario.toml")
    except (OSError, ParameterError) as exc:
        raise ParameterError(f"{shown}: scenario.toml cannot be read ({exc})") from None
    out = []
    for key in keys:
        from slungload.inputs import InputFileError, load_series

        try:
            series = load_series(path / f"series-pc-{key}.npz",
                                 f"{shown}: series-pc-{key}.npz")  # fmt: skip
        except InputFileError as exc:
            raise ParameterError(str(exc)) from None
        out.append(recording_from_series(key, series, scenario,
                                         what=f"{shown}: series-pc-{key}.npz"))  # fmt: skip
    return out


def frame_count(duration_s: float, fps: int, speed: float) -> int:
    """Frames of an animation of ``duration_s`` simulated seconds at ``fps`` frames per
    second and ``speed`` simulated seconds per real second: floor(T fps / speed), >= 1."""
    return max(1, math.floor(duration_s * fps / speed + 1e-9))


def frame_indices(t_s: np.ndarray, fps: int, speed: float) -> np.ndarray:
    """Indices into the series sampled at times ``t_s`` (s, uniform) of the frames: frame
    k is the sample nearest to t_0 + k speed / fps."""
    t = np.asarray(t_s, float)
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.01
    n = frame_count(len(t) * dt, fps, speed)
    k = np.rint(np.arange(n) * speed / fps / dt).astype(int)
    return np.minimum(k, len(t) - 1)


def find_ffmpeg() -> str | None:
    """An ffmpeg executable: ``ffmpeg`` on the PATH, else the one ``imageio-ffmpeg``
    ships, else None."""
    found = shutil.which("ffmpeg")
    if found:
        return found
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:  # the wheel has no binary for this platform
        return None


def check_animation_output(out: str | Path, *, overwrite: bool = False,
                           what: str = "--out") -> Path:  # fmt: skip
    """Check ``out`` may be written (a .gif or .mp4 path, see
    :func:`~slungload.output_dir.check_file`) and, for MP4, that ffmpeg is there; return
    it absolute. Raises ParameterError (OutputPathError) before anything is drawn."""
    from slungload.output_dir import check_file

    check_animation_format(out, what=what)
    return check_file(out, suffixes=ANIMATION_SUFFIXES, overwrite=overwrite, what=what)


def check_animation_format(name: str | Path, *, what: str = "--out") -> None:
    """Raise ParameterError unless ``name`` ends in .gif or .mp4 and, for MP4, an ffmpeg
    is there (:func:`find_ffmpeg`)."""
    suffix = Path(name).suffix.lower()
    if suffix not in ANIMATION_SUFFIXES:
        raise ParameterError(f"{what} = {str(name)!r}: unknown format {suffix!r}; use one "
                             f"of {', '.join(ANIMATION_SUFFIXES)}")  # fmt: skip
    if suffix == ".mp4" and find_ffmpeg() is None:
        raise ParameterError(f"{what} = {str(name)!r}: MP4 needs ffmpeg, and there is none "
                             "on the PATH and no imageio-ffmpeg (pip install "
                             "'slungload[video]'); or write a .gif")  # fmt: skip


# --------------------------------------------------------------------------- drawing
def _dcm(eta: np.ndarray) -> np.ndarray:
    """Body-to-NED rotations (n, 3, 3) of ZYX Euler angles ``eta`` (n, 3), rad."""
    f, t, p = eta[:, 0], eta[:, 1], eta[:, 2]
    cf, sf, ct, st, cp, sp = np.cos(f), np.sin(f), np.cos(t), np.sin(t), np.cos(p), np.sin(p)
    return np.stack([
        np.stack([ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp], -1),
        np.stack([ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp], -1),
        np.stack([-st, sf * ct, cf * ct], -1),
    ], 1)  # fmt: skip


def _sketch_b(rec: Recording) -> np.ndarray:
    """The rotor-disc sketch in body FRD (m): arms and disc circles, NaN rows between."""
    nan = np.full((1, 3), np.nan)
    parts = []
    a = np.linspace(0, 2 * np.pi, _N_DISC + 1)
    circle = rec.rotor_radius_m * np.stack([np.cos(a), np.sin(a), 0 * a], 1)
    for hub in rec.rotor_positions_b:
        parts += [np.zeros((1, 3)), hub[None], nan, hub + circle, nan]
    return np.vstack(parts)


def _enu(ned: np.ndarray) -> np.ndarray:
    """NED points (..., 3) as plot coordinates (east, north, altitude), m."""
    return np.stack([ned[..., 1], ned[..., 0], -ned[..., 2]], -1)


class _Scene:
    """One run's 3D view and swing panel, updated frame by frame."""

    def __init__(self, fig, ax3, axz, rec: Recording, norm, cmap):
        from matplotlib.ticker import MaxNLocator

        s = rec.series
        self.rec, self.norm, self.cmap, self.ax3 = rec, norm, cmap, ax3
        self.dcm = [_dcm(s["eta_1_rad"]), _dcm(s["eta_2_rad"])]
        self.pos = [s["r1_ned_m"], s["r2_ned_m"]]
        self.hooks = [p + d @ rec.hook_b for p, d in zip(self.pos, self.dcm, strict=True)]
        self.sketch = _sketch_b(rec)
        self.trail = max(1, round(TRAIL_S / rec.dt_s))
        pts = _enu(np.vstack([s["r1_ned_m"], s["r2_ned_m"], s["r_payload_ned_m"],
                              s["r_ref_ned_m"]]))  # fmt: skip
        # margin about the scene: 1.5 vehicle half-spans (3 m for the paper's octarotor)
        span = 1.5 * (np.abs(rec.rotor_positions_b[:, :2]).max() + rec.rotor_radius_m)
        lo, hi = pts.min(0) - span, pts.max(0) + span
        ax3.set_xlim(lo[0], hi[0])
        ax3.set_ylim(lo[1], hi[1])
        ax3.set_zlim(lo[2], hi[2])
        ax3.set_box_aspect(tuple(hi - lo))
        ax3.set_xlabel("east [m]")
        ax3.set_ylabel("north [m]")
        ax3.set_zlabel("altitude [m]")
        ax3.set_title(rec.label, fontsize=9)
        ax3.view_init(elev=18, azim=-60)
        for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
            axis.set_major_locator(MaxNLocator(4))
            axis.label.set_fontsize(8)
        ax3.tick_params(labelsize=7)
        # Okabe-Ito colours (colour-blind safe); every marker and trail in the legend
        self.bodies = [ax3.plot([], [], [], color="0.15", lw=0.8,
                                label="vehicle (arms)" if v == 0 else None)[0]
                       for v in range(2)]  # fmt: skip
        self.noses = [ax3.plot([], [], [], color="#D55E00", lw=1.6,
                               label="vehicle nose (heading)" if v == 0 else None)[0]
                      for v in range(2)]  # fmt: skip
        self.cables = [ax3.plot([], [], [], lw=1.8)[0] for _ in range(2)]
        self.trails = [ax3.plot([], [], [], color=c, lw=0.8, alpha=0.7,
                                label=f"{name} trail ({TRAIL_S:g} s)")[0]
                       for c, name in (("#0072B2", "vehicle 1"), ("#E69F00", "vehicle 2"),
                                       ("#009E73", "payload"))]  # fmt: skip
        self.payload = ax3.plot([], [], [], "s", color="#009E73", ms=6, label="payload")[0]
        self.ref = ax3.plot([], [], [], "x", color="#CC79A7", ms=7, mew=2,
                            label="reference point")[0]  # fmt: skip
        ax3.legend(fontsize=6, loc="upper right", framealpha=0.8)
        self.clock = ax3.text2D(0.02, 0.95, "", transform=ax3.transAxes, fontsize=9)
        t = s["t_s"]
        step = max(1, len(t) // 2000)
        self.axz = axz
        axz.plot(t[::step], np.degrees(s["zeta_rad"][::step]), lw=1, color="k",
                 label="zeta (true)")  # fmt: skip
        if np.isfinite(s["zeta_hat_rad"]).any():
            axz.plot(t[::step], np.degrees(s["zeta_hat_rad"][::step]), lw=1, ls="--",
                     color="#E69F00", label="zeta estimate")  # fmt: skip
        axz.set_xlim(t[0], t[-1])
        axz.set_xlabel("t [s]")
        axz.set_ylabel("swing angle zeta [deg]")
        axz.grid(alpha=0.3)
        axz.legend(fontsize=7, loc="upper right")
        self.cursor = axz.axvline(t[0], color="k", lw=0.8)
        self.artists = [*self.trails, *self.cables, *self.bodies, *self.noses, self.payload,
                        self.ref, self.clock, self.cursor]  # fmt: skip
        for artist in self.artists:
            artist.set_animated(True)  # drawn per frame over the cached background

    def update(self, i: int) -> None:
        s = self.rec.series
        for v in range(2):
            body = _enu(self.pos[v][i] + self.sketch @ self.dcm[v][i].T)
            self.bodies[v].set_data_3d(body[:, 0], body[:, 1], body[:, 2])
            nose = _enu(self.pos[v][i] + np.array([[0, 0, 0], [2.0, 0, 0]]) @ self.dcm[v][i].T)
            self.noses[v].set_data_3d(nose[:, 0], nose[:, 1], nose[:, 2])
            cable = _enu(np.vstack([self.hooks[v][i], s["r_payload_ned_m"][i]]))
            self.cables[v].set_data_3d(cable[:, 0], cable[:, 1], cable[:, 2])
            tension = float(s["tension_n"][i, v])
            self.cables[v].set_color(self.cmap(self.norm(tension)))
            self.cables[v].set_linestyle("-" if tension > 0 else "--")
        j = slice(max(0, i - self.trail), i + 1)
        for line, name in zip(self.trails, ("r1_ned_m", "r2_ned_m", "r_payload_ned_m"),
                              strict=True):  # fmt: skip
            tr = _enu(s[name][j])
            line.set_data_3d(tr[:, 0], tr[:, 1], tr[:, 2])
        p, r = _enu(s["r_payload_ned_m"][i]), _enu(s["r_ref_ned_m"][i])
        self.payload.set_data_3d([p[0]], [p[1]], [p[2]])
        self.ref.set_data_3d([r[0]], [r[1]], [r[2]])
        t = float(s["t_s"][i])
        zeta = math.degrees(float(s["zeta_rad"][i]))
        self.clock.set_text(f"t = {t:6.2f} s   zeta = {zeta:+5.2f} deg")
        self.cursor.set_xdata([t, t])


def _figure(recs: Sequence[Recording]):
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    fig = Figure(figsize=_SIZE_IN[len(recs)], dpi=_DPI)
    FigureCanvasAgg(fig)
    peak = max(float(np.nanmax(r.series["tension_n"])) for r in recs)
    norm, cmap = Normalize(0.0, max(peak, 1.0)), colormaps["plasma"]
    if len(recs) == 1:
        grid = fig.add_gridspec(1, 2, width_ratios=(1.5, 1), left=0.0, right=0.97,
                                bottom=0.16, top=0.93, wspace=0.22)  # fmt: skip
        places = [(grid[0, 0], grid[0, 1])]
        cax, orientation = fig.add_axes((0.1, 0.1, 0.38, 0.022)), "horizontal"
    else:
        grid = fig.add_gridspec(2, 2, height_ratios=(2.2, 1), left=0.07, right=0.9,
                                bottom=0.08, top=0.95, wspace=0.2, hspace=0.18)  # fmt: skip
        places = [(grid[0, k], grid[1, k]) for k in range(2)]
        cax, orientation = fig.add_axes((0.92, 0.5, 0.012, 0.38)), "vertical"
    scenes = []
    for rec, (g3, gz) in zip(recs, places, strict=True):
        scenes.append(_Scene(fig, fig.add_subplot(g3, projection="3d"), fig.add_subplot(gz),
                             rec, norm, cmap))  # fmt: skip
    if len(scenes) > 1:  # the runs' swing panels on one scale, so they compare at a glance
        lo = min(sc.axz.get_ylim()[0] for sc in scenes)
        hi = max(sc.axz.get_ylim()[1] for sc in scenes)
        for sc in scenes:
            sc.axz.set_ylim(lo, hi)
    bar = fig.colorbar(ScalarMappable(norm, cmap), cax=cax, orientation=orientation)
    bar.set_label("cable tension [N] (dashed: slack)", fontsize=7)
    bar.ax.tick_params(labelsize=7)
    return fig, scenes


class _RawFrames:
    """Frames of the figure into a GIF (Pillow) or an ffmpeg pipe.

    The static part (axes, panes, the swing curves) is drawn once and cached; each frame
    restores it and draws only the scenes' moving artists on top. GIF frames share one
    palette, made from the first frame and the tension colour map."""

    def __init__(self, fig, scenes, path: Path, fps: int, ffmpeg: str | None):
        self.fig, self.path, self.fps = fig, path, fps
        self.artists = [a for scene in scenes for a in scene.artists]
        self.cmap = scenes[0].cmap
        fig.canvas.draw()
        self.background = fig.canvas.copy_from_bbox(fig.bbox)
        self.w, self.h = fig.canvas.get_width_height()
        self.frames: list = []
        self.palette = None
        self.proc = None
        if ffmpeg is not None:
            import subprocess

            cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-vcodec", "rawvideo",
                   "-s", f"{self.w}x{self.h}", "-pix_fmt", "rgba", "-r", str(fps), "-i", "-",
                   "-an", "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-movflags",
                   "+faststart", "-f", "mp4", str(path)]  # fmt: skip
            self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)

    def grab(self) -> None:
        canvas = self.fig.canvas
        canvas.restore_region(self.background)
        for artist in self.artists:
            self.fig.draw_artist(artist)
        buf = canvas.buffer_rgba()
        if self.proc is not None:
            self.proc.stdin.write(bytes(buf))
            return
        from PIL import Image

        image = Image.frombuffer("RGBA", (self.w, self.h), buf, "raw", "RGBA", 0, 1)
        image = image.convert("RGB")
        if self.palette is None:
            strip = np.asarray(self.cmap(np.linspace(0, 1, 64))[:, :3] * 255, np.uint8)
            band = np.repeat(np.repeat(strip[None], 8, 0), 8, 1)
            sample = np.vstack([np.asarray(image)[:, : band.shape[1]], band])
            self.palette = Image.fromarray(sample).quantize(colors=255)
        self.frames.append(image.quantize(palette=self.palette, dither=Image.Dither.NONE))

    def finish(self) -> None:
        if self.proc is not None:
            _, err = self.proc.communicate()
            if self.proc.returncode != 0:
                text = " ".join(err.decode(errors="replace").split())[-300:]
                raise RuntimeError(f"ffmpeg failed (exit {self.proc.returncode}): {text}")
            return
        first, *rest = self.frames
        first.save(self.path, format="GIF", save_all=True, append_images=rest,
                   duration=round(1000 / self.fps), loop=0, disposal=1)  # fmt: skip

    def abort(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def render_animation(recordings: Sequence[Recording], out: str | Path, *, fps: int = 10,
                     speed: float = 1.0, overwrite: bool = False, progress: bool = False,
                     what: str = "--out", on_frame: Callable[[int, int], None] | None = None,
                     ) -> AnimationResult:  # fmt: skip
    """Draw ``recordings`` (one run, or two side by side) into ``out`` (.gif or .mp4),
    ``fps`` frames per second at ``speed`` simulated seconds per real second; written
    atomically (``overwrite``: replace an existing file). ``progress``: a tqdm bar on
    stderr; ``on_frame(k, n)`` is called after each frame. Raises ParameterError for a bad
    output path, a missing ffmpeg for MP4 or a GIF that would not fit in memory."""
    recs = list(recordings)
    if not 1 <= len(recs) <= 2:
        raise ParameterError(f"recordings: {len(recs)} runs given; animate one or two")
    if not (isinstance(fps, int) and fps >= 1) or not (math.isfinite(speed) and speed > 0):
        raise ParameterError(f"fps = {fps!r}, speed = {speed!r}: need a whole fps >= 1 and "
                             "a finite speed > 0")  # fmt: skip
    path = check_animation_output(out, overwrite=overwrite, what=what)
    ffmpeg = find_ffmpeg() if path.suffix.lower() == ".mp4" else None
    longest = max(recs, key=lambda r: len(r.series["t_s"]))
    index = frame_indices(longest.series["t_s"], fps, speed)
    n = len(index)
    w, h = (round(x * _DPI) for x in _SIZE_IN[len(recs)])
    if ffmpeg is None:
        problem = memory_problem(n * w * h * 1.2, f"a GIF of {n} frames of {w}x{h} pixels")
        if problem:
            raise ParameterError(f"{problem}; lower --fps, raise --speed or write an .mp4")
    start = time.perf_counter()
    fig, scenes = _figure(recs)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="frame", desc=f"animating {path.name}", leave=False)
    try:
        with output_file(path, overwrite=overwrite, what=what,
                         suffixes=ANIMATION_SUFFIXES) as tmp:  # fmt: skip
            sink = _RawFrames(fig, scenes, tmp, fps, ffmpeg)
            try:
                for k, i in enumerate(index):
                    for scene in scenes:
                        scene.update(min(int(i), len(scene.rec.series["t_s"]) - 1))
                    sink.grab()
                    if bar is not None:
                        bar.update(1)
                    if on_frame is not None:
                        on_frame(k + 1, n)
                sink.finish()
            except BaseException:
                sink.abort()
                raise
    finally:
        if bar is not None:
            bar.close()
    render_s = time.perf_counter() - start
    return AnimationResult(out=path, frames=n, fps=fps, speed=float(speed),
                           render_s=render_s, bytes=path.stat().st_size,
                           runs=tuple(r.key for r in recs))  # fmt: skip
