"""The polygon LOD chain: decimated meshes share one topology over the keyframes and are drawn by distance."""

from __future__ import annotations

import numpy as np
import pytest

from engine import InvalidValueError, World
from engine.character.decimate import THESIS_FRACTIONS, decimate, lod_chain
from engine.character.procedural import WalkerSpec, make_walker
from engine.impostor.baker import BakeParams, bake
from engine.impostor.layouts import LatLongLayout
from engine.render.crowd import RenderSettings
from engine.render.frame import SKY
from systems.rendering import RenderPlugin, main_view


@pytest.fixture(scope="module")
def walker():
    return make_walker(WalkerSpec(detail=16, keyframes=4))


def test_the_chain_keeps_the_shares_one_topology_and_the_animation(walker):
    chain = lod_chain(walker)
    shares = [m.triangles / walker.triangles for m in chain[1:]]
    for share, wanted in zip(shares, THESIS_FRACTIONS):
        assert abs(share - wanted) < 0.35 * wanted, (shares, THESIS_FRACTIONS)
    for mesh in chain[1:]:
        assert mesh.keyframes == walker.keyframes and np.isfinite(mesh.vertices).all()
        assert mesh.faces.max() < mesh.vertices.shape[1], "one face list indexes every keyframe"
        moved = np.abs(mesh.vertices[1] - mesh.vertices[0]).max()
        assert moved > 0.05, "the keyframes still differ: the walk is kept"
        for k in range(walker.keyframes):  # the decimated body stays where the full one is
            lo, hi = mesh.vertices[k].min(axis=0), mesh.vertices[k].max(axis=0)
            flo, fhi = walker.vertices[k].min(axis=0), walker.vertices[k].max(axis=0)
            assert np.abs(lo - flo).max() < 0.1 and np.abs(hi - fhi).max() < 0.1
        assert set(np.unique(mesh.region)) <= set(np.unique(walker.region))
    assert decimate(walker, 1.0) is walker
    with pytest.raises(InvalidValueError, match="fraction"):
        decimate(walker, 0.0)


def test_far_polygon_agents_use_the_coarse_meshes_and_still_show(walker):
    db = bake(walker, LatLongLayout(8, 3), BakeParams(image_size=48, distance=10.0), progress=False)
    world = World(seed=0, capacity=3)
    world.add_plugin(RenderPlugin(width=320, height=240, model=walker, db=db, palettes=2, polygon_lods=THESIS_FRACTIONS,
                                  settings=RenderSettings(activation=1e9, mesh_distances=(8.0, 16.0, 32.0))))
    camera = main_view(world).camera
    camera.eye, camera.target = np.array([0.0, 1.5, 4.0]), np.array([0.0, 1.0, -40.0])
    world.spawn(3, position=[[0.0, 0.0, 0.0], [1.0, 0.0, -10.0], [-2.0, 0.0, -40.0]])
    world.step(0.0)
    draw = main_view(world).draw
    assert draw.n_polygons == 3 and draw.lod[:3].tolist() == [0, 1, 3]
    image = main_view(world).target.read().astype(np.int64)
    sky = np.round(np.array(SKY) * 255).astype(np.int64)
    assert (np.abs(image - sky).sum(axis=2) > 6).sum() > 200
    world.close()
