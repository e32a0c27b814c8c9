"""A coarse, optically thick grid at default settings against a converged
render (issue 15, item 4; bench/thick_grid.py measures the full-size one).

A fog torus 22 voxels across its tube whose density reaches 100, at K 1.9
per world unit and voxel 0.5: one voxel's optical depth is ~47 at the median
density. One jittered sample per voxel made it 19 % too dark with ~40 %
pixel noise; steps and shadow-map samples that follow the optical depth
(render/kernels/substep.h) must bring the default render within 1 % of one
marched and shadowed at 1/64 voxel.
"""
from __future__ import annotations

import numpy as np

import cumulo
from cumulo import io
from cumulo import render as rn

K, VOXEL = 1.9, 0.5


def torus():
    tube, ring, falloff, peak = 11.0, 28.0, 6.5, 100.0   # voxels, density
    n, m = 41, 13
    c, cy = np.arange(-n, n + 1, dtype=np.float64), np.arange(-m, m + 1, dtype=np.float64)
    x, y, z = np.meshgrid(c, cy, c, indexing="ij")
    depth = tube - np.hypot(np.hypot(x, z) - ring, y)
    rho = (peak * np.clip(depth / falloff, 0.0, 1.0)).astype(np.float32)
    return io.dense_to_grid(rho, origin=(-n, -m, -n), voxel_size=VOXEL), rho


def render(grid, step=1.0, dsm_step=1.0):
    scene = rn.Scene(volume=grid,
                     camera=rn.Camera(position=(0.0, 24.0, 30.0), aim=(0.0, 0.0, 0.0), fov=48.0, width=128, height=72),
                     lights=[rn.Light("key", direction=(-0.5, -0.7, -0.4), resolution=(128, 128, 128))],
                     settings=rn.RenderSettings(K=K, step=step, dsm_step=dsm_step, half=False,
                                                 **rn.THESIS_LOOK))
    return rn.render(scene).array.astype(np.float64)


def test_a_coarse_thick_grid_at_default_settings_is_within_1_percent_of_converged():
    grid, rho = torus()
    assert K * np.median(rho[rho > 0]) * VOXEL > 40   # the grid is as thick as the issue's
    out, ref = render(grid), render(grid, step=1 / 64, dsm_step=1 / 64)
    a, b = out[..., :3].sum(-1), ref[..., :3].sum(-1)
    cover = ref[..., 3] > 0.9
    assert cover.sum() > 0.2 * cover.size
    assert abs(a.sum() / b.sum() - 1) < 0.01                    # the mean
    assert np.abs(a - b).sum() / b.sum() < 0.015                # per-pixel L1
    assert np.sqrt(np.mean((a - b)[cover] ** 2)) / b[cover].mean() < 0.03   # pixel noise
    assert abs(out[..., 3].sum() / ref[..., 3].sum() - 1) < 0.005
    # Split steps are still the same image whatever the thread count.
    threads = cumulo.get_threads()
    cumulo.set_threads(1)
    try:
        assert np.array_equal(render(grid), out)
    finally:
        cumulo.set_threads(threads)
    # The light passes still sum to the beauty.
    res = rn.render(rn.Scene(volume=grid, camera=rn.Camera(position=(0.0, 24.0, 30.0), width=32, height=18),
                             lights=[rn.Light("key", direction=(-0.5, -0.7, -0.4)),
                                     rn.Light("fill", direction=(0.6, -0.2, -0.5), intensity=0.3)],
                             settings=rn.RenderSettings(K=K, half=False, **rn.THESIS_LOOK)))
    ch = res.channels
    img = res.array
    passes = sum(img[..., ch.index(f"{n}.R")] for n in ("key", "fill"))
    np.testing.assert_allclose(passes, img[..., ch.index("R")], rtol=1e-5, atol=1e-7)
