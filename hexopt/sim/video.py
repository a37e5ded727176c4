"""A video of a twin run (``hexopt level --sim --video run.mp4``), rendered headless.

:class:`VideoRecorder` hangs on the twin's per-step hook (:attr:`hexopt.sim.Twin.on_step`)
and renders a frame each time the physics passes the next frame time, ``k / fps`` s of
simulated time (:data:`FPS` = 30 frames per simulated second by default), with MuJoCo's
offscreen renderer (:class:`mujoco.Renderer`: EGL or OSMesa, no display), and pipes it to
ffmpeg (the binary of the ``imageio-ffmpeg`` package, H.264 in MP4). Nothing it does changes
the physics: it only reads ``mj_data``. The frame shows the state at the start of the step
that crossed the frame time (≤ 1 physics step, 1 ms, early).

What a frame shows:

- the robot on the tilted ground, seen along the slope's contour line (the slope in profile);
  two short lines from the body's centre: the true vertical (white) and the body's z axis
  (blue; they coincide when the body is level) and a horizontal reference line (yellow);
- two bubble levels, top right: coarse (±:data:`COARSE_RANGE_DEG`, centred on level) and fine
  (±2.5 times the band, centred on the target: level, or ``--attitude``), each with the band
  drawn as the square it is (``max(|roll|, |pitch|) ≤ tolerance``:
  :mod:`hexopt.levelling.band`), a filled dot at the twin's true roll and pitch (the paper's
  eqs. 1–2 of the true gravity-up in the model's IMU axes) and a ring at the roll and pitch
  the runner last logged (its fused IMU attitude); green inside the band, red outside;
- text: simulated time, the runner's last event and iteration, both attitudes in degrees
  (the runner logs its samples when a read returns: during the 1 s gyro calibration the
  IMU line waits for it).

Frames: one every ``1/fps`` s of simulated time from the recorder's start (``k/fps``), plus
one at the end when the runner logged rows after the physics' last step (its final events:
the clock no longer moves), so a run of T simulated seconds has ``floor(fps·T) + 1`` or ``+ 2``
frames.

The renderer needs an OpenGL library without a display: MuJoCo's EGL back end (Debian:
``libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0``) or OSMesa (``libosmesa6``, with
``MUJOCO_GL=osmesa``). :func:`require_video` checks both the renderer and the encoder before
a run starts and names what to install.
"""

from __future__ import annotations

import math
import os
from contextlib import contextmanager

import numpy as np

from hexopt.errors import HexoptError

#: Video frames per simulated second (at least 25 for a smooth video).
FPS = 30
#: Frame size, px (width, height): small enough to render in software (llvmpipe) quickly;
#: multiples of 8 for the H.264 encoder's macro blocks.
SIZE = (480, 360)
#: Half-range of the coarse bubble level, deg (the paper's slopes tilt the body up to ~8 deg).
COARSE_RANGE_DEG = 10.0
#: The fine bubble level's half-range, in bands.
FINE_RANGE_BANDS = 2.5
#: Camera distance from the body's centre, m, elevation, deg (negative: from above).
CAMERA_DISTANCE_M = 0.85
CAMERA_ELEVATION_DEG = -12.0

#: What to install for the renderer (Debian packages) and the encoder (pip).
RENDERER_PACKAGES = "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0"
ENCODER_PACKAGE = "pip install imageio-ffmpeg (the extra 'sim': pip install '.[sim]')"


class VideoUnavailableError(HexoptError):
    """The offscreen renderer or the encoder cannot start here (the message says what to
    install)."""


class VideoWriteError(HexoptError):
    """The encoder stopped taking frames (ffmpeg died, the disk is full): the message names
    the file. Raised from the twin's step, so the runner records it as a fault."""


def default_backend() -> None:
    """Headless by default: EGL, unless the caller chose (MUJOCO_GL). Only effective before
    MuJoCo is first imported, which reads it once."""
    os.environ.setdefault("MUJOCO_GL", "egl")


def require_video(width: int = SIZE[0], height: int = SIZE[1]) -> str:
    """Check that a frame can be rendered and encoded; returns the ffmpeg binary's path.

    Raises
    ------
    VideoUnavailableError
        No encoder (``imageio-ffmpeg`` missing or its ffmpeg absent) or no offscreen
        OpenGL context (the message names the Debian packages, and ``MUJOCO_GL``).
    """
    try:
        import imageio_ffmpeg
    except ImportError:
        raise VideoUnavailableError(f"--video needs the video encoder package 'imageio-ffmpeg', "
                                    f"which is not installed here: {ENCODER_PACKAGE}") from None
    try:
        ffmpeg = imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as exc:
        raise VideoUnavailableError(f"--video: imageio-ffmpeg has no ffmpeg binary here ({exc}): "
                                    f"reinstall it ({ENCODER_PACKAGE}) or apt-get install ffmpeg") from None
    default_backend()
    backend = os.environ.get("MUJOCO_GL", "")
    # A capability probe: whatever stops MuJoCo from rendering one frame here (its import
    # refusing MUJOCO_GL, PyOpenGL's NullFunctionError for a missing libOSMesa, EGL's
    # errors, MuJoCo's FatalError) means "no video", said in one line, never a traceback.
    try:
        import mujoco

        m = mujoco.MjModel.from_xml_string(
            f'<mujoco><visual><global offwidth="{width}" offheight="{height}"/></visual>'
            '<worldbody><geom type="sphere" size="0.1"/></worldbody></mujoco>')
        renderer = mujoco.Renderer(m, height, width)
        try:
            d = mujoco.MjData(m)
            renderer.update_scene(d)
            renderer.render()
        finally:
            renderer.close()
    except Exception as exc:  # noqa: BLE001 - see above
        raise VideoUnavailableError(renderer_error(backend, exc)) from None
    return ffmpeg


#: The values of MUJOCO_GL MuJoCo knows (its ``rendering/classic/gl_context.py``).
MUJOCO_BACKENDS = ("egl", "osmesa", "glfw")
#: Longest reason quoted from the renderer's exception, characters (cut at a word).
REASON_CHARS = 160


def short_reason(exc: BaseException, limit: int = REASON_CHARS) -> str:
    """The first sentence of ``exc``'s message on one line, cut at a word boundary (with
    ``...``) when longer than ``limit`` characters; the exception's class name when it has no
    message."""
    text = " ".join(str(exc).split()).split(". ")[0].rstrip(".")
    if not text:
        return type(exc).__name__
    if len(text) <= limit:
        return text
    cut = text[:limit].rsplit(" ", 1)[0]
    return cut.rstrip(",;:") + " ..."


def renderer_error(backend: str, exc: BaseException) -> str:
    """The one line that says the offscreen renderer cannot start under ``MUJOCO_GL=backend``
    (``exc``: what starting it raised) and what to install or set."""
    why = short_reason(exc)
    if backend and backend not in MUJOCO_BACKENDS:
        return (f"--video: MuJoCo's offscreen renderer cannot start: MUJOCO_GL={backend} is not "
                f"one of MuJoCo's back ends ({why}); set MUJOCO_GL=egl or MUJOCO_GL=osmesa, or "
                f"unset it (hexopt renders with egl by default)")
    return (f"--video: MuJoCo's offscreen renderer cannot start (MUJOCO_GL={backend or 'unset'}: "
            f"{why}); install EGL with Mesa ({RENDERER_PACKAGES}), or OSMesa "
            f"(apt-get install libosmesa6) and set MUJOCO_GL=osmesa")


def paper_roll_pitch_truth(twin) -> tuple:
    """The twin's true roll and pitch, rad: the paper's eqs. 1–2 of the true gravity-up in
    the model's IMU axes (what a perfect IMU mounted as drawn would read)."""
    from hexopt.robot.tilt import paper_roll_pitch

    up_imu = np.asarray(twin.model.imu_rotation, float).T @ twin.true_up_body()
    return paper_roll_pitch(up_imu)


class VideoRecorder:
    """Renders a twin run to an MP4 file (see the module).

    Parameters
    ----------
    twin : hexopt.sim.Twin
        Hooked at once (:attr:`Twin.on_step`); the first frame is the twin as it is now.
    path : str
        The MP4 file.
    tolerance : float
        The band, rad (drawn on the bubble levels).
    target : (float, float), optional
        ``hexopt level --attitude``: the commanded paper roll and pitch, rad; the band is
        around it (``|roll − roll_t|, |pitch − pitch_t| ≤ tolerance``:
        :mod:`hexopt.levelling.attitude`) and the fine bubble level is centred on it. None:
        level.
    fps : float, optional
        Frames per simulated second.
    size : (int, int), optional
        Width, height, px (multiples of 8).

    Attributes
    ----------
    frames : int
        Frames written so far.
    error : str or None
        Why the file is incomplete, once it is.
    render_s : float
        Wall-clock time spent rendering and encoding, s (the cost of the video).

    Raises
    ------
    VideoUnavailableError
        The renderer or the encoder cannot start.
    """

    def __init__(self, twin, path, *, tolerance: float, target=None, fps: float = FPS, size=SIZE):
        import time

        self._perf = time.perf_counter
        t0 = self._perf()
        ffmpeg = require_video(*size)
        import imageio_ffmpeg
        import mujoco

        self._mujoco = mujoco
        self.twin, self.path = twin, str(path)
        self.tolerance, self.fps = float(tolerance), float(fps)
        self.target = (0.0, 0.0) if target is None else (float(target[0]), float(target[1]))
        self.width, self.height = int(size[0]), int(size[1])
        self.frames = 0
        self.render_s = 0.0
        self.error = None
        self._stale = False  # rows logged since the last frame was rendered
        self._closed = False
        self._t0 = float(twin.time)
        # the runner's view, from the log rows (a RunLog sink): last fused attitude, event
        self._measured = (math.nan, math.nan)
        self._event, self._iteration = "", 0
        # software OpenGL (llvmpipe) on a loaded 2-core machine: shadows ~40-300 ms a frame,
        # 4x multisampling ~50 ms, without either ~20 ms (visual settings only: no physics)
        twin.mj_model.vis.quality.offsamples = 0
        try:  # require_video rendered a frame; this context can still fail (see there)
            self._renderer = mujoco.Renderer(twin.mj_model, self.height, self.width)
        except Exception as exc:  # noqa: BLE001 - a capability failure, said in one line
            raise VideoUnavailableError(renderer_error(os.environ.get("MUJOCO_GL", ""), exc)) from None
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
            self._renderer.scene.flags[flag] = 0
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.distance = CAMERA_DISTANCE_M
        self._camera.elevation = CAMERA_ELEVATION_DEG
        self._body = twin.mj_model.body("body").id
        os.environ.setdefault("IMAGEIO_FFMPEG_EXE", ffmpeg)
        try:  # a file that cannot be written is said so here, not by ffmpeg mid-run
            open(self.path, "wb").close()
        except OSError as exc:
            self._renderer.close()
            raise VideoWriteError(f"cannot write the video {self.path}: {exc.strerror or exc}") from None
        self._writer = imageio_ffmpeg.write_frames(
            self.path, (self.width, self.height), fps=self.fps, macro_block_size=8, quality=6,
            ffmpeg_log_level="quiet")  # its failures come back as one error line (VideoWriteError)
        self._writer.send(None)
        self._font = _GlyphFont(13)
        self._small = _GlyphFont(11)
        self._frame = None
        try:
            self._emit()  # the first frame: the twin as it is now
        except VideoWriteError:
            self._renderer.close()
            raise
        twin.on_step = self.on_step
        self.render_s += self._perf() - t0

    # -- the hooks -----------------------------------------------------------------------

    def on_step(self, twin) -> None:
        """The twin's per-step hook: a frame for every frame time the physics has passed."""
        due = self._t0 + self.frames / self.fps
        if twin.time + 1e-9 < due or self.error is not None:  # after an error: no more frames
            return
        t0 = self._perf()
        self._frame = None  # render once, repeat it if a step passed several frame times
        while twin.time + 1e-9 >= self._t0 + self.frames / self.fps:
            self._emit()
        self.render_s += self._perf() - t0

    def write(self, t, roll, pitch, iteration, knees, hips, event, detail="", sample=None,
              joints=None) -> None:
        """A :class:`hexopt.record.RunLog` sink: remember what the runner logged last."""
        if math.isfinite(roll) and math.isfinite(pitch):
            self._measured = (roll, pitch)
        if event != "sample":
            self._event = event
        self._iteration = int(iteration)
        self._stale = True

    # -- frames --------------------------------------------------------------------------

    def _emit(self) -> None:
        if self._frame is None:
            self._frame = self._render()
            self._stale = False
        try:
            self._writer.send(self._frame)
        except OSError as exc:  # BrokenPipeError: ffmpeg is gone
            self.error = f"cannot write the video {self.path}: ffmpeg stopped taking frames ({_why(exc)})"
            raise VideoWriteError(self.error) from None
        self.frames += 1

    def _render(self) -> np.ndarray:
        mujoco, twin = self._mujoco, self.twin
        d = twin.mj_data
        centre = d.xpos[self._body].copy()
        n = twin.ground_normal()
        down = np.array([n[0], n[1]])  # the normal leans downhill
        along = math.degrees(math.atan2(down[1], down[0])) if np.hypot(*down) > 1e-9 else 0.0
        cam = self._camera
        cam.lookat[:] = centre
        cam.azimuth = along + 90.0  # look along the contour line: the slope in profile
        r = self._renderer
        r.update_scene(d, camera=cam)
        R = d.xmat[self._body].reshape(3, 3)
        h = np.array([math.cos(math.radians(along)), math.sin(math.radians(along)), 0.0])
        self._line(centre, centre + np.array([0.0, 0.0, 0.14]), (1.0, 1.0, 1.0, 1.0), 0.0025)
        self._line(centre, centre + 0.14 * R[:, 2], (0.2, 0.5, 1.0, 1.0), 0.0025)
        self._line(centre - 0.22 * h, centre + 0.22 * h, (1.0, 0.85, 0.1, 1.0), 0.0015)
        rgb = r.render()
        truth = paper_roll_pitch_truth(twin)
        return _overlay(rgb, twin.time - self._t0, truth, self._measured, self.tolerance,
                        self._event, self._iteration, self._font, self._small, self.target)

    def _line(self, a, b, rgba, width) -> None:
        mujoco, scn = self._mujoco, self._renderer.scene
        if scn.ngeom >= scn.maxgeom:
            return
        g = scn.geoms[scn.ngeom]
        capsule = mujoco.mjtGeom.mjGEOM_CAPSULE
        mujoco.mjv_initGeom(g, capsule, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                            np.asarray(rgba, np.float32))
        mujoco.mjv_connector(g, capsule, width, np.asarray(a, float), np.asarray(b, float))
        scn.ngeom += 1

    def close(self) -> None:
        """Finish the file and detach from the twin (idempotent). When the runner logged rows
        after the last frame (its last events come after the physics' last step: the clock
        stands still), one more frame shows them: the end state, 1/fps after the last."""
        if self._closed:
            return
        self._closed = True
        if self.twin.on_step == self.on_step:
            self.twin.on_step = None
        t0 = self._perf()
        try:
            if self._stale and self.error is None:  # the run's last rows came after its last step
                self._frame = None
                self._emit()
            self._writer.close()
        except VideoWriteError:
            pass  # self.error says it
        except (OSError, RuntimeError) as exc:  # ffmpeg could not finish the file
            self.error = self.error or f"cannot write the video {self.path}: {_why(exc)}"
        finally:
            self._renderer.close()
            self.render_s += self._perf() - t0

    def report(self) -> dict:
        """What the video cost: ``{"path", "frames", "fps", "simulated_s", "render_s",
        "error"}`` (``render_s``: wall-clock seconds spent rendering and encoding; ``error``:
        why the file is incomplete, or None)."""
        return {"path": self.path, "frames": self.frames, "fps": self.fps,
                "simulated_s": float(self.twin.time - self._t0), "render_s": self.render_s,
                "error": self.error}


@contextmanager
def record_video(twin, path, log=None, tolerance: float = math.radians(0.3), target=None):
    """Record ``twin`` into ``path`` while the block runs (nothing when ``path`` is None).

    ``log``: a :class:`hexopt.record.RunLog` whose rows the frames show (the recorder is its
    sink while the block runs). ``target``: see :class:`VideoRecorder`. The file is finished
    however the block ends (a fault, Ctrl-C).

    Yields
    ------
    VideoRecorder or None
    """
    if not path:
        yield None
        return
    recorder = VideoRecorder(twin, path, tolerance=tolerance, target=target)
    if log is not None:
        log.sinks.append(recorder)
    try:
        yield recorder
    finally:
        if log is not None and recorder in log.sinks:
            log.sinks.remove(recorder)
        recorder.close()


def _why(exc) -> str:
    """An encoder error in one short line (imageio-ffmpeg appends the whole ffmpeg command)."""
    return " ".join(str(exc).split("FFMPEG COMMAND")[0].split())[:160]


class _GlyphFont:
    """Text drawn from cached glyphs (PIL's own text layout costs ~3 ms a line, most of a
    frame's overlay; a cached glyph is one masked paste). No kerning."""

    def __init__(self, size: int):
        from PIL import ImageFont

        try:
            self.font = ImageFont.load_default(size=size)
        except TypeError:  # Pillow < 10.1: one bitmap size
            self.font = ImageFont.load_default()
        _, top, _, bottom = self.font.getbbox("Ag|")
        self.height = int(bottom) + 2
        self._glyphs = {}

    def _glyph(self, ch):
        glyph = self._glyphs.get(ch)
        if glyph is None:
            from PIL import Image, ImageDraw

            advance = self.font.getlength(ch)
            mask = Image.new("L", (int(math.ceil(advance)) + 2, self.height))
            ImageDraw.Draw(mask).text((0, 0), ch, fill=255, font=self.font)
            glyph = self._glyphs[ch] = (mask, advance)
        return glyph

    def draw(self, img, x, y, text, colour) -> None:
        """Paint ``text`` into the PIL image ``img`` with its top-left at (x, y), px."""
        pen = float(x)
        for ch in text:
            mask, advance = self._glyph(ch)
            if ch != " ":
                img.paste(colour, (int(round(pen)), int(y)), mask)
            pen += advance


def _overlay(rgb, t, truth, measured, tolerance, event, iteration, font, small,
             target=(0.0, 0.0)) -> np.ndarray:
    """The bubble levels and the text, drawn into a copy of the frame (RGB uint8); ``font``,
    ``small``: :class:`_GlyphFont`."""
    from PIL import Image, ImageDraw

    top = 2 * 52 + 30  # the overlay's band at the top of the frame (drawing costs per pixel)
    img = Image.fromarray(np.ascontiguousarray(rgb[:top]))
    draw = ImageDraw.Draw(img, "RGBA")
    w, _ = img.size
    tol = math.degrees(tolerance)
    t_roll, t_pitch = (math.degrees(v) for v in truth)
    aim = tuple(math.degrees(v) for v in target)
    inside = max(abs(t_roll - aim[0]), abs(t_pitch - aim[1])) <= tol
    colour = (60, 220, 90, 255) if inside else (235, 70, 60, 255)
    radius = 52
    labels = []
    for i, (span, label) in enumerate(((COARSE_RANGE_DEG, f"+-{COARSE_RANGE_DEG:g} deg"),
                                       (FINE_RANGE_BANDS * tol, f"+-{FINE_RANGE_BANDS * tol:.2g} deg"))):
        cx, cy = w - radius - 10 - (1 - i) * (2 * radius + 14), radius + 10
        _bubble(draw, cx, cy, radius, span, tol, (t_roll, t_pitch),
                tuple(math.degrees(v) for v in measured), colour, aim, centred=i == 1)
        labels.append((cx - radius, cy + radius + 3, label))
    m_roll, m_pitch = (math.degrees(v) for v in measured)
    lines = [f"t = {t:6.2f} s (simulated)",
             f"{event or '-'}   iteration {iteration}",
             f"truth  roll {t_roll:+7.3f}  pitch {t_pitch:+7.3f} deg",
             "IMU    " + ("-" if not math.isfinite(m_roll) else
                          f"roll {m_roll:+7.3f}  pitch {m_pitch:+7.3f} deg"),
             f"band   +-{tol:g} deg" + ("" if aim == (0.0, 0.0) else
                                        f" of ({aim[0]:+.2f}, {aim[1]:+.2f})")
             + ": truth " + ("inside" if inside else "outside")]
    draw.rectangle((4, 4, 236, 8 + 17 * len(lines)), fill=(0, 0, 0, 140))
    for x, y, label in labels:
        small.draw(img, x, y, label, (255, 255, 255))
    for k, text in enumerate(lines):
        font.draw(img, 9, 7 + 17 * k, text, colour[:3] if k == 4 else (255, 255, 255))
    out = np.array(rgb)
    out[:top] = np.asarray(img)
    return out


def _bubble(draw, cx, cy, radius, span_deg, tol_deg, truth, measured, colour, aim=(0.0, 0.0),
            centred=False) -> None:
    """One bubble level: roll to the right, pitch up; ``span_deg`` at the rim (a value beyond
    it sits on the rim); the band square around ``aim`` (deg), which is the centre when
    ``centred`` (else level is)."""
    if centred:
        truth = (truth[0] - aim[0], truth[1] - aim[1])
        measured = (measured[0] - aim[0], measured[1] - aim[1])
        aim = (0.0, 0.0)
    draw.ellipse((cx - radius, cy - radius, cx + radius, cy + radius), fill=(0, 0, 0, 120),
                 outline=(255, 255, 255, 220), width=2)
    draw.line((cx - radius, cy, cx + radius, cy), fill=(255, 255, 255, 70))
    draw.line((cx, cy - radius, cx, cy + radius), fill=(255, 255, 255, 70))
    def at(roll, pitch):
        x, y = roll / span_deg, pitch / span_deg
        s = max(1.0, math.hypot(x, y))
        return cx + radius * x / s, cy - radius * y / s

    b = max(1.5, radius * tol_deg / span_deg)
    bx, by = at(*aim)
    draw.rectangle((bx - b, by - b, bx + b, by + b), outline=(60, 220, 90, 255), width=2)

    if all(math.isfinite(v) for v in measured):
        mx, my = at(*measured)
        draw.ellipse((mx - 7, my - 7, mx + 7, my + 7), outline=(255, 255, 255, 255), width=2)
    tx, ty = at(*truth)
    draw.ellipse((tx - 5, ty - 5, tx + 5, ty + 5), fill=colour)


def still(video, png, times, colours: int = 128) -> None:
    """Frames of ``video`` at ``times`` (simulated s from its start; negative: from its end),
    side by side, as a small palette PNG (the README's still).

    Raises
    ------
    VideoUnavailableError
        No imageio-ffmpeg.
    HexoptError
        A time outside the video.
    """
    try:
        import imageio_ffmpeg
    except ImportError:
        raise VideoUnavailableError(f"needs 'imageio-ffmpeg': {ENCODER_PACKAGE}") from None
    from PIL import Image

    reader = imageio_ffmpeg.read_frames(str(video))
    meta = next(reader)
    w, h = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]
    picked = []
    for t in times:
        i = (int(round(t * meta["fps"])) if math.copysign(1.0, t) > 0
             else len(frames) - 1 + int(round(t * meta["fps"])))  # -0: the last frame
        if not 0 <= i < len(frames):
            raise HexoptError(f"{video}: no frame at {t:g} s (it has {len(frames)} frames at "
                              f"{meta['fps']:g} per second)")
        picked += [frames[i], np.full((h, 6, 3), 255, np.uint8)]
    img = Image.fromarray(np.concatenate(picked[:-1], axis=1))
    img.quantize(colors=colours, method=Image.Quantize.MEDIANCUT,
                 dither=Image.Dither.NONE).save(png, optimize=True)


def main(argv=None) -> int:
    """``python -m hexopt.sim.video --check``: exit 0 when a video can be made here, else
    print one ``error: ...`` line saying what is wrong and what to install, and exit 2
    (``make demo`` asks this, and prints that line as its reason for making no video).
    ``python -m hexopt.sim.video --still run.mp4 still.png --at 1.97 --at -0``: frames side by
    side as a PNG."""
    import argparse
    import sys

    p = argparse.ArgumentParser(prog="python -m hexopt.sim.video")
    p.add_argument("--check", action="store_true", help="can a video be made here?")
    p.add_argument("--still", nargs=2, metavar=("MP4", "PNG"))
    p.add_argument("--at", type=float, action="append", metavar="S",
                   help="simulated time of a frame (negative: from the end; repeatable)")
    args = p.parse_args(argv)
    try:
        if args.still:
            still(args.still[0], args.still[1], args.at or [-0.0])
            print(f"wrote {args.still[1]}")
            return 0
        require_video()
    except HexoptError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print("video: MuJoCo's offscreen renderer (MUJOCO_GL=%s) and ffmpeg are available"
          % os.environ.get("MUJOCO_GL", ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
