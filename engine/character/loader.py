"""Loading user characters: a folder of keyframe meshes or one ``.npz``.

Folder: every OBJ, PLY, GLB/GLTF, OFF or STL file in it, in file-name order,
is one keyframe; all must share one topology. A file with several materials
(meshes in a scene) gives one colour region per material; textures and
vertex colours are sampled into the per-vertex albedo.

``.npz``: ``vertices`` (F, V, 3), ``faces`` (T, 3); optional ``uv`` (V, 2)
with ``texture`` (H, W, 3 or 4) uint8, or ``albedo`` (V, 3) in [0, 1];
optional ``region`` per vertex (V,) or per face (T,) (per-face regions
split the vertices so each face owns its corners), ``region_names``,
``cycle_length`` (m per animation cycle) or ``fps`` (keyframes per second:
the cycle is then taken as ``NOMINAL_SPEED`` m/s times its duration).

Then the mesh is turned so ``up_axis`` becomes +Y, rotated by ``yaw_deg``
about +Y (the character should face +Z), scaled so its tallest keyframe is
``height`` metres (or by ``scale``), and moved so its feet touch y = 0 with
its vertical axis at x = z = 0. Bad input raises :class:`InvalidValueError`
naming the file. Input that loads but looks wrong gives an
:class:`AssetWarning`: a model whose longest extent is not along its up
axis (lying down), feet that swing sideways rather than along the facing
direction (facing +-X: use a yaw), an OBJ whose material library or
texture is missing, ``uv`` without a ``texture``.
"""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path

import numpy as np
import trimesh

from engine.character.model import CharacterModel
from engine.errors import AssetWarning, InvalidValueError

MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf", ".off", ".stl")
NOMINAL_SPEED = 1.3  # m/s: the walking speed a cycle given only in keyframes per second is taken at


def load_character(path: str | os.PathLike, up_axis: str = "y", height: float | None = 1.75,
                   scale: float | None = None, yaw_deg: float = 0.0,
                   cycle_length: float | None = None) -> CharacterModel:
    """Load a keyframe folder or ``.npz`` and normalise it (see the module docstring).

    ``cycle_length`` (m, after scaling) overrides what the file says.
    """
    source = Path(path)
    if source.is_dir():
        vertices, faces, albedo, region, names = _load_folder(source)
        cycle, in_file_units = 0.0, True
    elif source.suffix.lower() == ".npz" and source.is_file():
        vertices, faces, albedo, region, names, cycle, in_file_units = _load_npz(source)
    elif not source.exists():
        raise InvalidValueError(f"character {str(source)!r} does not exist")
    else:
        raise InvalidValueError(f"character {str(source)!r} is neither a folder of keyframe meshes nor an .npz file")
    vertices = _orient(vertices, up_axis, yaw_deg, str(source))
    vertices, factor = _normalise(vertices, height, scale, str(source))
    _warn_if_oriented_wrongly(vertices, str(source))
    if cycle_length is not None:
        cycle = float(cycle_length)
    elif in_file_units:
        cycle *= factor
    return CharacterModel(vertices, faces, albedo, region, names, cycle, name=source.stem or source.name)


def _warn_if_oriented_wrongly(vertices: np.ndarray, name: str) -> None:
    """AssetWarning when the model lies down, or its feet swing along x instead of z (see the module docstring)."""
    extent = vertices.reshape(-1, 3).max(axis=0) - vertices.reshape(-1, 3).min(axis=0)
    if extent[1] < max(extent[0], extent[2]):
        axis = "xz"[int(extent[2] > extent[0])]
        warnings.warn(f"character {name!r} is longest along {axis} ({extent[[0, 2]].max():.2f} m) but only "
                      f"{extent[1]:.2f} m tall: is its up axis right (option up=...)?", AssetWarning, stacklevel=3)
        return
    if vertices.shape[0] < 2:
        return
    low = vertices[0, :, 1] <= vertices[0, :, 1].min() + 0.15 * max(extent[1], 1e-9)  # feet and ankles
    swing = vertices[:, low][:, :, [0, 2]] - vertices[:, low][:, :, [0, 2]].mean(axis=0)
    spread = np.abs(swing).reshape(-1, 2).mean(axis=0)
    if spread[0] > 2.0 * spread[1] and spread[0] > 1e-3 * extent[1]:
        warnings.warn(f"character {name!r}: its feet swing along x ({spread[0]:.3f} m) more than along z "
                      f"({spread[1]:.3f} m), so it seems to face +-X; the engine expects +Z (option yaw=90 or "
                      f"yaw=-90)", AssetWarning, stacklevel=3)


def _load_folder(folder: Path):
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES and p.is_file())
    if not files:
        raise InvalidValueError(f"folder {str(folder)!r} holds no mesh files ({', '.join(MESH_SUFFIXES)})")
    frames, first = [], None
    for file in files:
        parts = _read_mesh_parts(file)
        verts = np.concatenate([np.asarray(p.vertices, np.float64) for p in parts])
        offsets = np.cumsum([0] + [len(p.vertices) for p in parts])
        faces = np.concatenate([np.asarray(p.faces, np.int64) + o for p, o in zip(parts, offsets[:-1])])
        if first is None:
            albedo = np.concatenate([_vertex_colours(p) for p in parts])
            region = np.concatenate([np.full(len(p.vertices), i) for i, p in enumerate(parts)])
            names = tuple(_part_name(p, i) for i, p in enumerate(parts))
            first = (file, faces)
        elif verts.shape[0] != frames[0].shape[0] or not np.array_equal(faces, first[1]):
            raise InvalidValueError(
                f"keyframe {file.name!r} has {verts.shape[0]} vertices and {len(faces)} faces, but "
                f"{first[0].name!r} has {frames[0].shape[0]} and {len(first[1])}: keyframes must share one topology"
            )
        frames.append(verts)
    return np.stack(frames), first[1], albedo, region, names


def _read_mesh_parts(file: Path) -> list[trimesh.Trimesh]:
    if file.suffix.lower() == ".obj":
        _check_material_libraries(file)
    try:
        loaded = trimesh.load(str(file), process=False, maintain_order=True)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise InvalidValueError(f"cannot read mesh {str(file)!r}: {exc}") from None
    if isinstance(loaded, trimesh.Scene):
        parts = [g for g in loaded.dump(concatenate=False) if isinstance(g, trimesh.Trimesh)]
    elif isinstance(loaded, trimesh.Trimesh):
        parts = [loaded]
    else:
        parts = []
    parts = [p for p in parts if len(p.faces)]
    if not parts:
        raise InvalidValueError(f"mesh {str(file)!r} has no triangles")
    for p in parts:
        v, f = np.asarray(p.vertices), np.asarray(p.faces)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise InvalidValueError(f"mesh {str(file)!r} has vertices {v.shape} and faces {f.shape}, "
                                    f"not (V, 3) and (T, 3)")
        if f.min() < 0 or f.max() >= len(v):
            raise InvalidValueError(f"mesh {str(file)!r} has faces that index missing vertices")
    return parts


def _check_material_libraries(file: Path) -> None:
    """AssetWarning for ``mtllib`` files and ``map_Kd`` textures an OBJ names but that are not there."""
    try:
        lines = file.read_text(errors="replace").splitlines()
    except OSError:
        return
    for line in lines:
        if line.startswith("mtllib "):
            library = file.parent / line.split(None, 1)[1].strip()
            if not library.is_file():
                warnings.warn(f"{str(file)!r} names the material library {library.name!r}, which is missing: "
                              f"its colours will be white", AssetWarning, stacklevel=4)
                continue
            for entry in library.read_text(errors="replace").splitlines():
                if entry.strip().startswith("map_Kd "):
                    texture = library.parent / entry.strip().split(None, 1)[1].strip()
                    if not texture.is_file():
                        warnings.warn(f"material library {str(library)!r} names the texture {texture.name!r}, "
                                      f"which is missing: its material colour is used", AssetWarning, stacklevel=4)


def _vertex_colours(mesh: trimesh.Trimesh) -> np.ndarray:
    """Albedo (V, 3) in [0, 1]: texture or material colour sampled per vertex, vertex or face colours, else white."""
    visual, n = mesh.visual, len(mesh.vertices)
    if visual.kind == "texture":
        try:
            colours = visual.to_color().vertex_colors
        except Exception:  # trimesh fails on a material whose texture is missing: use its flat colour
            material = getattr(visual, "material", None)
            main = getattr(material, "main_color", None)
            if main is None:
                return np.ones((n, 3))
            colours = np.tile(np.asarray(main, np.float64)[:3], (n, 1))
    elif visual.kind == "vertex":
        colours = visual.vertex_colors
    elif visual.kind == "face":  # average the colours of the faces around each vertex
        face = np.asarray(visual.face_colors, np.float64)[:, :3]
        corners = np.asarray(mesh.faces).reshape(-1)
        count = np.maximum(np.bincount(corners, minlength=n), 1)
        colours = np.stack([np.bincount(corners, np.repeat(face[:, c], 3), minlength=n) for c in range(3)], 1)
        colours = colours / count[:, None]
    else:
        return np.ones((n, 3))
    colours = np.asarray(colours, dtype=np.float64)[:, :3] / 255.0
    return colours if colours.shape == (n, 3) else np.ones((n, 3))


def _part_name(mesh: trimesh.Trimesh, index: int) -> str:
    """Region name of one part: its material's name, else its geometry name, else ``region<i>``."""
    material = getattr(mesh.visual, "material", None)
    name = getattr(material, "name", None) or mesh.metadata.get("name")
    return str(name) if name else f"region{index}"


def _load_npz(file: Path):
    try:
        with np.load(file, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as exc:  # zip and format errors
        raise InvalidValueError(f"cannot read character {str(file)!r}: {exc}") from None
    for key in ("vertices", "faces"):
        if key not in arrays:
            raise InvalidValueError(f"character {str(file)!r} lacks the array {key!r}")
    vertices = np.asarray(arrays["vertices"], np.float64)
    faces = np.asarray(arrays["faces"])
    if vertices.ndim == 2:
        vertices = vertices[None]
    if vertices.ndim != 3 or vertices.shape[-1] != 3 or vertices.shape[0] == 0 or vertices.shape[1] == 0:
        raise InvalidValueError(f"character {str(file)!r}: vertices must be (keyframes, V, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.dtype.kind not in "iu":
        raise InvalidValueError(f"character {str(file)!r}: faces must be integer (T, 3), got {faces.shape} {faces.dtype}")
    n_vertices = vertices.shape[1]
    albedo = np.ones((n_vertices, 3))
    if "albedo" in arrays:
        albedo = np.asarray(arrays["albedo"], np.float64)
    elif "uv" in arrays and "texture" in arrays:
        albedo = _sample_texture(np.asarray(arrays["uv"], np.float64), np.asarray(arrays["texture"]), str(file))
    elif "uv" in arrays or "texture" in arrays:
        have, lack = ("uv", "texture") if "uv" in arrays else ("texture", "uv")
        warnings.warn(f"character {str(file)!r} has {have!r} but no {lack!r}: its albedo is white",
                      AssetWarning, stacklevel=3)
    region = np.asarray(arrays.get("region", np.zeros(n_vertices, np.int64)))
    if region.ndim != 1 or region.dtype.kind not in "iu" or len(region) not in (n_vertices, len(faces)):
        raise InvalidValueError(f"character {str(file)!r}: region must be integers per vertex ({n_vertices}) "
                                f"or per face ({len(faces)}), got {region.shape} {region.dtype}")
    if len(region) == len(faces) and len(region) != n_vertices:  # per face: give each face its own corners
        corners = faces.reshape(-1)
        vertices, albedo = vertices[:, corners], albedo[corners] if len(albedo) == n_vertices else albedo
        region = np.repeat(region, 3)
        faces = np.arange(len(corners)).reshape(-1, 3)
    count = int(region.max()) + 1 if len(region) else 1
    names = tuple(str(n) for n in arrays["region_names"]) if "region_names" in arrays else tuple(
        f"region{i}" for i in range(count))
    cycle, in_file_units = 0.0, True
    if "cycle_length" in arrays:
        cycle = float(arrays["cycle_length"])
    elif "fps" in arrays:
        fps = float(arrays["fps"])
        if not (math.isfinite(fps) and fps > 0):
            raise InvalidValueError(f"character {str(file)!r}: fps must be a positive number, got {fps!r}")
        cycle, in_file_units = NOMINAL_SPEED * vertices.shape[0] / fps, False  # already metres
    if not (math.isfinite(cycle) and cycle >= 0):
        raise InvalidValueError(f"character {str(file)!r}: cycle_length must be finite and >= 0, got {cycle!r}")
    return vertices, faces, albedo, region, names, cycle, in_file_units


def _sample_texture(uv: np.ndarray, texture: np.ndarray, name: str) -> np.ndarray:
    """Bilinear texture colours (V, 3) in [0, 1] at ``uv`` (V, 2), v = 0 at the image's bottom row."""
    if texture.ndim != 3 or texture.shape[2] not in (3, 4) or texture.dtype != np.uint8:
        raise InvalidValueError(f"character {name!r}: texture must be (H, W, 3 or 4) uint8, got {texture.shape}")
    if uv.ndim != 2 or uv.shape[1] != 2 or not np.isfinite(uv).all():
        raise InvalidValueError(f"character {name!r}: uv must be finite (V, 2), got {uv.shape}")
    h, w = texture.shape[:2]
    x = np.mod(uv[:, 0], 1.0) * w - 0.5
    y = (1.0 - np.mod(uv[:, 1], 1.0)) * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    img = texture[..., :3].astype(np.float64) / 255.0

    def at(yy, xx):
        return img[np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)]

    return ((at(y0, x0) * (1 - fx) + at(y0, x0 + 1) * fx) * (1 - fy)
            + (at(y0 + 1, x0) * (1 - fx) + at(y0 + 1, x0 + 1) * fx) * fy)


def _orient(vertices: np.ndarray, up_axis: str, yaw_deg: float, name: str) -> np.ndarray:
    turns = {"y": np.eye(3), "z": np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]]),
             "x": np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])}
    if up_axis not in turns:
        raise InvalidValueError(f"up_axis must be one of {sorted(turns)}, got {up_axis!r}")
    if not math.isfinite(yaw_deg):
        raise InvalidValueError(f"yaw_deg must be finite, got {yaw_deg!r}")
    if not np.isfinite(vertices).all():
        raise InvalidValueError(f"character {name!r} has NaN or infinite vertex positions")
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    yaw = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return vertices @ (yaw @ turns[up_axis]).T


def _normalise(vertices: np.ndarray, height: float | None, scale: float | None, name: str) -> tuple[np.ndarray, float]:
    span = float((vertices[:, :, 1].max(axis=1) - vertices[:, :, 1].min(axis=1)).max())  # the tallest keyframe
    if scale is not None and height is not None:
        raise InvalidValueError("give either height or scale, not both")
    if scale is not None:
        if not (math.isfinite(scale) and scale > 0):
            raise InvalidValueError(f"scale must be a positive number, got {scale!r}")
        factor = float(scale)
    elif height is not None:
        if not (math.isfinite(height) and height > 0):
            raise InvalidValueError(f"height must be a positive number of metres, got {height!r}")
        if span <= 0:
            raise InvalidValueError(f"character {name!r} is flat along its up axis: it cannot be scaled to a height")
        factor = float(height) / span
    else:
        factor = 1.0
    vertices = vertices * factor
    lo, hi = vertices[0].min(axis=0), vertices[0].max(axis=0)
    vertices[..., 0] -= 0.5 * (lo[0] + hi[0])
    vertices[..., 2] -= 0.5 * (lo[2] + hi[2])
    vertices[..., 1] -= vertices[..., 1].min()
    return vertices, factor
