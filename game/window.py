"""The interactive window: glfw, an orbit camera and a fly camera, toggles, screenshots.

The keys are declared once in :mod:`game.keys` (H prints them); this
module binds each action name to what it does. Orbit camera: drag with the
left button to turn, scroll to zoom; fly camera: W A S D to move, Q E
down/up, drag to look, Shift to run. The title shows fps, agents, visible
impostors and polygons, the culling counts (frustum culled, occluded,
drawn) and the culler's ms, and the slowest systems.
"""

from __future__ import annotations

import math
import time
import warnings
from pathlib import Path

import glfw
import moderngl
import numpy as np
from PIL import Image

from engine.city.model import City
from engine.render.crowd import RenderSettings
from engine.render.lighting import Sunlight
from engine.render.lighting_gpu import LightingSettings
from engine.render.shadow_gpu import ShadowSettings
from engine.render.sun_position import parse_time, solar_direction
from game.keys import KEYS, help_text
from game.scene import SceneOptions, build_scene
from systems.rendering import main_view


def display_available() -> bool:
    """Whether glfw can open the demo's window here (quietly: no display is an expected answer)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", glfw.GLFWError)
        if not glfw.init():
            return False
        return _probe_window()


def _context_hints(visible: bool) -> None:
    """The window the demo needs: an OpenGL 3.3 core context."""
    glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
    glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
    glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
    glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
    glfw.window_hint(glfw.VISIBLE, glfw.TRUE if visible else glfw.FALSE)


def _probe_window() -> bool:
    _context_hints(visible=False)
    probe = glfw.create_window(16, 16, "probe", None, None)
    if not probe:
        glfw.terminate()
        return False
    glfw.destroy_window(probe)
    return True


class CameraController:
    """Orbit (yaw, pitch, distance around a target) or fly (position, yaw, pitch) camera."""

    def __init__(self, size: float) -> None:
        self.mode = "orbit"
        self.target = np.zeros(3)
        self.yaw, self.pitch, self.distance = 0.6, 0.5, 0.5 * size
        self.position = np.array([0.0, 1.7, -0.3 * size])

    def forward(self) -> np.ndarray:
        cp = math.cos(self.pitch)
        return np.array([cp * math.sin(self.yaw), -math.sin(self.pitch), cp * math.cos(self.yaw)])

    def apply(self, camera: Camera) -> None:
        if self.mode == "orbit":
            camera.eye = self.target - self.distance * self.forward()
            camera.target = self.target.copy()
        else:
            camera.eye = self.position.copy()
            camera.target = self.position + self.forward()


def run_window(options: SceneOptions, dt: float = 1 / 30, screenshots: Path = Path("out")) -> int:
    """Open the window and run until it is closed."""
    _context_hints(visible=True)
    window = glfw.create_window(options.width, options.height, "Throng city demo", None, None)
    if not window:
        raise RuntimeError("glfw could not open a window")
    glfw.make_context_current(window)
    glfw.swap_interval(0)
    ctx = moderngl.create_context()
    width, height = glfw.get_framebuffer_size(window)
    options.width, options.height = width, height
    world, _, _ = build_scene(options, ctx=ctx, framebuffer=ctx.detect_framebuffer())
    view, settings = main_view(world), world.resource(RenderSettings)
    lighting = world.resource(LightingSettings) if world.has(LightingSettings) else LightingSettings()
    shadows = world.resource(ShadowSettings) if world.has(ShadowSettings) else ShadowSettings()
    camera, draw, target = view.camera, view.draw, view.target
    controller = CameraController(max(world.resource(City).size))
    state = {"drag": None, "shots": 0, "hours": parse_time(options.sun_time) if options.sun_time else 17.5}

    def move_sun(minutes: float) -> None:
        state["hours"] = min(max(state["hours"] + minutes / 60.0, 0.0), 24.0)
        world.resource(Sunlight).direction = solar_direction(state["hours"], options.latitude, options.date)
        print(f"sun at {int(state['hours']):02d}:{int(round(state['hours'] % 1 * 60)) % 60:02d} solar time")

    def toggle(name: str, of=settings):
        return lambda: setattr(of, name, not getattr(of, name))

    def switch_camera() -> None:
        if controller.mode == "orbit":
            controller.position = camera.eye.copy()
        controller.mode = "fly" if controller.mode == "orbit" else "orbit"

    def screenshot() -> None:
        screenshots.mkdir(parents=True, exist_ok=True)
        Image.fromarray(target.read()).save(screenshots / f"screenshot_{state['shots']:03d}.png")
        state["shots"] += 1

    actions = {"help": lambda: print(help_text()), "camera": switch_camera, "impostors": toggle("impostors"),
               "polygons": toggle("polygons"), "blend": toggle("blend"), "depth": toggle("per_pixel_depth"),
               "antialias": toggle("antialias"),
               "lamps": toggle("lamps", lighting), "per_pixel": toggle("per_pixel", lighting),
               "ambient_map": toggle("ambient_map", lighting), "shadows": toggle("enabled", shadows),
               "sun_earlier": lambda: move_sun(-15), "sun_later": lambda: move_sun(15),
               "screenshot": screenshot, "quit": lambda: glfw.set_window_should_close(window, True)}
    bindings = {getattr(glfw, f"KEY_{k.key}"): actions[k.action] for k in KEYS}

    def on_key(win, key, scancode, action, mods):
        if action == glfw.PRESS and key in bindings:
            bindings[key]()

    def on_button(win, button, action, mods):
        if button == glfw.MOUSE_BUTTON_LEFT:
            state["drag"] = glfw.get_cursor_pos(win) if action == glfw.PRESS else None

    def on_move(win, x, y):
        if state["drag"] is not None:
            x0, y0 = state["drag"]
            controller.yaw -= (x - x0) * 0.005
            controller.pitch = float(np.clip(controller.pitch + (y - y0) * 0.005, -1.5, 1.5))
            state["drag"] = (x, y)

    def on_scroll(win, dx, dy):
        controller.distance = float(np.clip(controller.distance * (0.9 ** dy), 2.0, 5000.0))

    glfw.set_key_callback(window, on_key)
    glfw.set_mouse_button_callback(window, on_button)
    glfw.set_cursor_pos_callback(window, on_move)
    glfw.set_scroll_callback(window, on_scroll)
    last, frames, fps = time.perf_counter(), 0, 0.0
    while not glfw.window_should_close(window):
        glfw.poll_events()
        if controller.mode == "fly":
            speed = (20.0 if glfw.get_key(window, glfw.KEY_LEFT_SHIFT) == glfw.PRESS else 5.0) * dt
            f = controller.forward()
            right = np.array([-f[2], 0.0, f[0]]) / max(math.hypot(f[0], f[2]), 1e-9)
            for key, move in ((glfw.KEY_W, f), (glfw.KEY_S, -f), (glfw.KEY_D, -right), (glfw.KEY_A, right),
                              (glfw.KEY_E, np.array([0.0, 1.0, 0.0])), (glfw.KEY_Q, np.array([0.0, -1.0, 0.0]))):
                if glfw.get_key(window, key) == glfw.PRESS:
                    controller.position = controller.position + speed * move
        controller.apply(camera)
        world.step(dt)
        glfw.swap_buffers(window)
        frames += 1
        now = time.perf_counter()
        if now - last > 0.5:
            fps, last, frames = frames / (now - last), now, 0
            slowest = sorted(world.timings.items(), key=lambda kv: -kv[1])[:3]
            glfw.set_window_title(window, f"Throng | {fps:.1f} fps | {world.agents.count} agents | "
                                  f"{draw.n_impostors} impostors {draw.n_polygons} polygons | "
                                  f"frustum culled {draw.frustum_culled} occluded {draw.occluded} "
                                  f"drawn {draw.n_impostors + draw.n_polygons} culling {draw.culling_ms:.1f}ms | "
                                  + " ".join(f"{k} {v:.1f}ms" for k, v in slowest))
    world.close()
    glfw.terminate()
    return 0
