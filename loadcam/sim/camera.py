"""The simulated camera's picture: the true state at the capture instant rendered by
:mod:`loadcam.render` (imported lazily, only when a camera is simulated).

The ground is the renderer's procedural texture under the vehicle (``vehicle_ne_m`` moves
over it), the load its dark sphere of ``load.diameter_m`` on the cable the config describes
(drawn when ``load.cable_visible``, as the detector then expects); a little sensor noise
(``NOISE_SIGMA`` grey levels, seeded per frame) keeps the detector honest. JPEG encoding
and the publish delay are the world's job (:mod:`loadcam.sim.world`)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Any

import numpy as np

from loadcam.config import Config

NOISE_SIGMA = 2.0


def make_renderer(cfg: Config) -> Callable[[dict[str, Any]], np.ndarray]:
    """A function from a capture request (``attitude``, ``gimbal_rad``, ``vehicle_pos_ned_m``,
    ``load_ned_m``, ``seq``) to a BGR image."""
    from loadcam.render import Scene, render

    seed = cfg.sim.seed

    def _render(req: dict[str, Any]) -> np.ndarray:
        q = req["vehicle_pos_ned_m"]
        lv = req["load_ned_m"]
        scene = Scene(
            attitude=req["attitude"],
            gimbal_rad=req["gimbal_rad"],
            load_ned_m=(float(lv[0]), float(lv[1]), float(lv[2])),
            height_above_ground_m=float(-q[2]),
            vehicle_ne_m=(float(q[0]), float(q[1])),
            ground_seed=seed,
            noise_sigma=NOISE_SIGMA,
            noise_seed=int(req["seq"]),
            # the cable the config describes, from the attachment point to the load's top
            # (load.cable_rgb, load.cable_diameter_m), as the detector expects to see it
            cable=cfg.load.cable_visible,
        )
        image, _truth = render(scene, cfg)
        return image

    return _render


def encode_jpeg(image: np.ndarray, quality: int) -> bytes:
    import cv2

    ok, jpeg = cv2.imencode(".jpg", image, [int(cv2.IMWRITE_JPEG_QUALITY), int(quality)])
    if not ok:
        raise ValueError("cv2.imencode failed")
    return bytes(jpeg.tobytes())


def _render_worker(cfg: Config, conn: Any) -> None:
    """The render process: capture requests in, JPEG bytes (or an error line) out."""
    render = make_renderer(cfg)
    quality = cfg.sim.jpeg_quality
    while True:
        try:
            req = conn.recv()
        except (EOFError, OSError):
            return
        if req is None:
            return
        try:
            conn.send(("ok", encode_jpeg(render(req), quality)))
        except Exception as exc:  # one bad frame is reported, the camera goes on
            conn.send(("error", f"{type(exc).__name__}: {exc}"))


class RenderProcess:
    """The simulated camera's renderer in its own process, so rendering (numpy-heavy) never
    competes with the simulator's physics, flight-controller and bus threads for the GIL.
    Calling it with a capture request returns the frame as JPEG bytes."""

    def __init__(self, cfg: Config, timeout_s: float = 5.0) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")  # never fork a process that runs Zenoh threads
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_render_worker, args=(cfg, child), daemon=True)
        self._proc.start()
        child.close()
        self._timeout_s = timeout_s

    def __call__(self, req: dict[str, Any]) -> bytes:
        self._conn.send(req)
        if not self._conn.poll(self._timeout_s):
            raise TimeoutError(f"the render process gave no frame within {self._timeout_s} s")
        kind, value = self._conn.recv()
        if kind != "ok":
            raise ValueError(str(value))
        return bytes(value)

    def close(self) -> None:
        with contextlib.suppress(BrokenPipeError, OSError):
            self._conn.send(None)
        self._proc.join(timeout=3.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=3.0)
        self._conn.close()
