"""Full multiple scattering (``multiple_scattering="full"``): the renderer's
invariants with a photon-traced source.

* A thin wisp stays single-scattered; a dense cloud is brightened, with the
  same alpha (the source adds light, not density); the passes sum to the
  beauty; a light set to ``none`` keeps its single-scattered pass.
* A black gobo darkens the multiple scattering too (the photons carry it).
* The source is cached beside the DSMs, read back on the next frame, and a
  damaged entry is rebuilt, with a log line.
* Deep output flattens to the flat image; one and two threads give the same
  pixels.
* Delta-M (``ms_delta_m``) moves a sharp phase's forward peak from the
  source into the unscattered light without changing the total; an
  isotropic phase is never truncated.
* Bad settings fail before any work, naming the field.

The physics (against the analytic once-scattered fluence of a cube, and a
point light against a distant one) is tests/cpp/test_multiple_scattering.cpp;
against Mitsuba's full multiple scattering, bench/ms_validation.py.
"""
from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

import cumulo
from cumulo import render as rn

from conftest import soft_ball

N, VS = 40, 0.1
CAMERA = dict(position=(0.0, 0.4, 9.0), aim=(0.0, 0.0, 0.0), fov=35.0, width=64, height=48)
FULL = dict(multiple_scattering="full", ms_photons=60000, ms_voxel=2)


@pytest.fixture(scope="module")
def blob():
    """A soft ball of radius ~1.6 (peak density 1)."""
    return soft_ball(N, VS, 1.6, 0.4)


def sun(name="sun", **kw):
    kw.setdefault("resolution", (64, 64, 64))
    kw.setdefault("direction", (-0.5, -1.0, -0.3))
    return rn.Light(name, **kw)


def render(blob, lights, want_deep=False, **settings):
    """Single-scattered and isotropic unless the test says otherwise."""
    scene = rn.Scene(volume=blob, camera=rn.Camera(**CAMERA), lights=list(lights),
                     settings=rn.RenderSettings(**{**rn.THESIS_LOOK, **settings}))
    return rn.render(scene, want_deep=want_deep)


def test_thin_wisp_stays_single_dense_cloud_brightens_with_the_same_alpha(blob):
    thin = dict(K=0.02, cutoff=0.0)
    single = render(blob, [sun()], **thin).array.astype(np.float64)
    full = render(blob, [sun()], **thin, **FULL).array.astype(np.float64)
    lit = single[..., 3] > 1e-4
    # Scattered light is a fraction ~τ of the single scattering (τ ≤ 0.06).
    np.testing.assert_allclose(full[..., 0][lit], single[..., 0][lit], rtol=0.06)
    assert full[..., 0][lit].mean() > single[..., 0][lit].mean()
    s1 = render(blob, [sun()], K=8.0)
    s2 = render(blob, [sun()], K=8.0, **FULL)
    a1, a2 = s1.array.astype(np.float64), s2.array.astype(np.float64)
    assert a2[..., 0].mean() > 2.0 * a1[..., 0].mean()
    np.testing.assert_array_equal(a2[..., 3], a1[..., 3])   # the same march, the same alpha
    np.testing.assert_allclose(a2[..., 4:7], a2[..., 0:3], rtol=1e-6)  # the pass is the beauty
    assert any("multiple-scattering source traced" in line for line in s2.log)


def test_passes_sum_to_beauty_and_a_light_can_stay_single(blob):
    fill = rn.Light("fill", type="spot", position=(4.0, 1.0, 4.0), direction=(-4.0, -1.0, -4.0), cone=25.0,
                    color=(0.5, 0.6, 1.0), resolution=(64, 64, 64))
    bulb = rn.Light("bulb", type="point", position=(0.2, 0.1, 0.0), shadow="box", decay="quadratic",
                    intensity=0.3, multiple_scattering="none")
    single = render(blob, [sun(), fill, bulb], K=6.0).array.astype(np.float64)
    full = render(blob, [sun(), fill, bulb], K=6.0, **FULL).array.astype(np.float64)
    beauty = full[..., 0:3]
    passes = full[..., 4:7] + full[..., 7:10] + full[..., 10:13]
    np.testing.assert_allclose(beauty, passes, rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(full[..., 10:13], single[..., 10:13])  # bulb: single-scattered
    for sl in (slice(4, 7), slice(7, 10)):   # sun and spot: brighter
        assert full[..., sl].mean() > 1.5 * single[..., sl].mean()
    # The spot's scattered light stays inside its cone's reach: where its
    # single scattering is 0 far from the cone, so is most of its source.
    dark = single[..., 7] == 0
    assert full[..., 7][dark].mean() < 0.2 * full[..., 7][~dark].mean()


def test_a_black_gobo_takes_the_scattered_light_too(blob, tmp_path):
    from cumulo import _core
    arr = np.zeros((8, 8, 4), np.float32)
    o = _core.ExrOptions()
    o.half = False
    _core.write_exr(str(tmp_path / "black.exr"), _core.Image(arr, ["R", "G", "B", "A"]), o)
    open_ = render(blob, [sun()], K=6.0, **FULL).array
    shut = render(blob, [sun(gobo=str(tmp_path / "black.exr"))], K=6.0, **FULL).array
    assert open_[..., 0].max() > 0.05
    assert shut[..., 0].max() == 0.0


def test_source_is_cached_read_back_and_a_damaged_entry_rebuilt(blob, tmp_path):
    cache = tmp_path / "cache"
    a = render(blob, [sun()], K=6.0, dsm_cache=str(cache), **FULL)
    entries = sorted(cache.glob("ms_*.vdb"))
    assert len(entries) == 1
    b = render(blob, [sun()], K=6.0, dsm_cache=str(cache), **FULL)
    assert any("multiple-scattering source read from cache" in line for line in b.log), b.log
    np.testing.assert_array_equal(a.array, b.array)
    # A different albedo is another source.
    render(blob, [sun()], K=6.0, dsm_cache=str(cache), color=(0.9, 0.9, 0.9), **FULL)
    assert len(sorted(cache.glob("ms_*.vdb"))) == 2
    # A flipped byte in the middle of the entry: never rendered from.
    data = bytearray(entries[0].read_bytes())
    data[len(data) // 2] ^= 0x5A
    entries[0].write_bytes(bytes(data))
    c = render(blob, [sun()], K=6.0, dsm_cache=str(cache), **FULL)
    assert any("not used" in line and "rebuilt" in line for line in c.log), c.log
    np.testing.assert_array_equal(a.array, c.array)

def test_direction_bins_are_cached_beside_the_entry_and_a_damaged_bins_file_rebuilt(blob, tmp_path):
    # A phase that reads the bins (isotropic reads M alone): the frame is
    # the same without a cache, traced into one, and read back from it.
    cache = tmp_path / "cache"
    dual = dict(FULL, phase="dual")
    none = render(blob, [sun()], K=6.0, **dual)
    a = render(blob, [sun()], K=6.0, dsm_cache=str(cache), **dual)
    bins = sorted(cache.glob("ms_*.bins"))
    assert len(bins) == 1 and bins[0].with_suffix(".vdb").exists()
    b = render(blob, [sun()], K=6.0, dsm_cache=str(cache), **dual)
    assert any("multiple-scattering source read from cache" in line for line in b.log), b.log
    np.testing.assert_array_equal(none.array, a.array)
    np.testing.assert_array_equal(a.array, b.array)
    good = bins[0].read_bytes()
    # A flipped byte among the bins, a truncated file, a missing one: each
    # time rebuilt (a log line saying why), never rendered from.
    flipped = bytearray(good)
    flipped[len(flipped) - len(flipped) // 3] ^= 0x5A
    for damage, why in ((bytes(flipped), "not what was written"), (good[: len(good) // 2], "bytes"), (None, "no bins")):
        if damage is None:
            bins[0].unlink()
        else:
            bins[0].write_bytes(damage)
        c = render(blob, [sun()], K=6.0, dsm_cache=str(cache), **dual)
        assert any("not used" in line and "rebuilt" in line and why in line for line in c.log), c.log
        np.testing.assert_array_equal(a.array, c.array)
        assert bins[0].read_bytes() == good


def test_deep_output_flattens_to_the_flat_image(blob):
    r = render(blob, [sun()], want_deep=True, K=6.0, half=False, **FULL)
    d = r.deep
    ch = list(d.channels)
    S = np.asarray(d.samples, dtype=np.float64)
    cnt, off = np.asarray(d.counts).ravel(), np.asarray(d.offsets).ravel()
    comp = np.zeros((cnt.size, 4))
    for p in np.nonzero(cnt)[0]:
        T = 1.0
        for s in S[off[p]:off[p] + cnt[p]]:
            comp[p] += T * s[[ch.index(c) for c in "RGBA"]]
            T *= 1.0 - s[ch.index("A")]
        comp[p, 3] = 1.0 - T
    flat = r.array.reshape(-1, r.array.shape[-1])
    for i, c in enumerate("RGBA"):
        np.testing.assert_allclose(comp[:, i], flat[:, r.channels.index(c)], atol=3e-5)


def test_one_and_two_threads_identical(blob, reset_threads):
    out = []
    for n in (1, 2):
        reset_threads(n)
        out.append(render(blob, [sun()], K=6.0, **FULL).array)
    np.testing.assert_array_equal(out[0], out[1])


def test_the_defaults_are_the_cloud_look_and_the_thesis_one_setting_away():
    s = rn.RenderSettings()
    assert (s.multiple_scattering, s.phase, s.phase_g, s.phase_g2, s.phase_w) == ("full", "dual", 0.8, -0.4, 0.3)
    t = rn.RenderSettings(**rn.THESIS_LOOK)
    assert (t.multiple_scattering, t.phase) == ("none", "isotropic")


@pytest.mark.parametrize("K, cell", [(2.0, 4), (4.0, 2), (10.0, 2)])
def test_the_default_cell_is_about_three_quarters_of_a_mean_free_path(blob, K, cell):
    """ms_voxel 0 (the default) picks round(0.75 / (K · max density ·
    voxel)) voxels within [2, 8]: here peak density 1 and voxel 0.1, so K 2
    gives 3.75 → 4, K 4 gives 1.9 → 2 and K 10 0.75, raised to 2. The
    source, its log line and the image are those of the cell given by
    hand."""
    assert rn.RenderSettings().ms_voxel == 0
    base = dict(K=K, multiple_scattering="full", ms_photons=20000)
    auto = render(blob, [sun()], **base)
    given = render(blob, [sun()], **base, ms_voxel=cell)
    other = render(blob, [sun()], **base, ms_voxel=cell + 1)
    np.testing.assert_array_equal(auto.array, given.array)
    assert not np.array_equal(auto.array, other.array)
    def cells(r):
        return [re.search(r"\(\d+x\d+x\d+ cells", m).group(0) for m in r.log if "multiple-scattering source" in m]
    assert cells(auto) and cells(auto) == cells(given) != cells(other)


@pytest.mark.parametrize("settings, want", [
    (dict(multiple_scattering="twice"), "multiple_scattering 'twice' (use none, octaves or full)"),
    (dict(multiple_scattering="full", ms_photons=10), "ms_photons must be a whole number in [1000, 1e10]"),
    (dict(multiple_scattering="full", ms_voxel=-1), "ms_voxel must be 1..32"),
    (dict(multiple_scattering="full", ms_voxel=33), "ms_voxel must be 1..32"),
    (dict(multiple_scattering="full", ms_max_bounces=0), "ms_max_bounces must be 1..16777216"),
    (dict(multiple_scattering="full", ms_delta_m=-1.0), "ms_delta_m must be in [0, 30] (degrees)"),
])
def test_bad_settings_fail_before_any_work(blob, settings, want, tmp_path):
    scene = rn.Scene(volume=blob, camera=rn.Camera(**CAMERA), lights=[sun()],
                     settings=rn.RenderSettings(**{"dsm_cache": str(tmp_path / "cache"), **settings}),
                     exr=str(tmp_path / "x.exr"))
    with pytest.raises(cumulo.InputError) as e:
        rn.render(scene)
    assert want in str(e.value)
    assert not (tmp_path / "cache").exists() and not (tmp_path / "x.exr").exists()


def test_a_light_may_ask_for_full_in_a_single_scattered_render(blob):
    single = render(blob, [sun()], K=6.0).array
    own = render(blob, [dataclasses.replace(sun(), multiple_scattering="full")], K=6.0,
                 ms_photons=60000, ms_voxel=2).array
    assert own[..., 0].mean() > 1.5 * single[..., 0].mean()


def test_delta_m_keeps_the_total_light_and_leaves_isotropic_alone(blob):
    """Delta-M cuts Mie's forward cap (f = 0.457 of it at 3°) out of the
    photons' phase; that light must fly on in the march's single scattering
    through exp(−(1 − f) K τ). Back-lit (the forward lobe toward the camera,
    where the single scattering is a large share), the cloud's light stays
    what it was within 2.5 %. Forgetting either half, emulated with the
    light's dsm_k, moves it by 6 %: the check can tell."""
    back = (0.3, -0.4, 0.87)   # travelling toward the camera, ~30° off its axis

    def mean(light=None, **kw):
        a = render(blob, [sun(direction=back, **(light or {}))], K=8.0, **FULL, phase="mie", **kw).array
        a = a.astype(np.float64)
        lit = a[..., 3] > 0.05
        return a[..., 0][lit].mean()

    f = 0.457
    off, on = mean(ms_delta_m=0.0), mean(ms_delta_m=3.0)
    assert on == pytest.approx(off, rel=0.025)
    no_beam = mean({"dsm_k": 8.0 / (1 - f)}, ms_delta_m=3.0)      # the beam at the full K
    no_walk = mean({"dsm_k": 8.0 * (1 - f)}, ms_delta_m=0.0)      # the cap counted twice
    assert no_beam < off * 0.96 and no_walk > off * 1.04
    iso0 = render(blob, [sun()], K=8.0, **FULL, ms_delta_m=0.0).array
    iso3 = render(blob, [sun()], K=8.0, **FULL, ms_delta_m=3.0).array
    np.testing.assert_array_equal(iso0, iso3)


def test_xml_sets_ms_delta_m(tmp_path):
    xml = tmp_path / "s.xml"
    xml.write_text('<render><volume file="x.vdb"/><camera position="0 0 5" aim="0 0 0"/>'
                   '<light name="sun" type="distant" direction="0 -1 0"/>'
                   '<settings multiple_scattering="full" ms_delta_m="1.5"/></render>')
    assert rn.load_scene(xml).settings.ms_delta_m == 1.5
    assert rn.RenderSettings().ms_delta_m == 3.0
    xml.write_text(xml.read_text().replace('ms_delta_m="1.5"', 'ms_delta_m="45"'))
    with pytest.raises(cumulo.ParseError, match="ms_delta_m"):
        rn.load_scene(xml)
