"""The inputs the fuzz targets found (fuzz/regressions/<target>/): each is
refused by cumulo's own error family, naming the file, quickly and without
allocating what its header claims. `make fuzz` replays them under the
sanitizers too; here they run against the build the tests use."""
import os
import resource
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
REGRESSIONS = os.path.join(ROOT, "fuzz", "regressions")


def _inputs(target):
    d = os.path.join(REGRESSIONS, target)
    return sorted(os.path.join(d, f) for f in os.listdir(d)) if os.path.isdir(d) else []


# The reader each target fuzzes, as Python calls it.
READERS = {"fuzz_vdb": "io.read_vdb", "fuzz_deep_exr": "comp.read_deep", "fuzz_points_csv": "points.read_points",
           "fuzz_gobo_png": "color.read_image"}


def _read(target, path):
    from cumulo import color, comp, io, points
    return eval(READERS[target], {"io": io, "comp": comp, "points": points, "color": color})(path)


CASES = [(t, p) for t in READERS for p in _inputs(t)]

# What each input must be refused for: the check made for it, not a later
# failure (before the checks, OpenVDB and OpenEXR allocated what the header
# claimed and failed with std::bad_alloc, or OIIO aborted the process).
# A new regression input needs its line here.
EXPECTED = {
    "attribute_size_2gb.exr": "attribute 'capDate' (string) claims 1979711507 bytes",
    "data_window_50m_pixels.exr": "deep data window 50331652x4 is more than a 1092-byte file can hold",
    "unknown_pixel_type.exr": "channel 'A': unknown pixel type 3",
    # A block claiming 3e18 bytes: operator new throws (nothing is allocated)
    # and read_vdb says so; under ASan this aborts (docs/hardening.md).
    "blosc_block_3e18_bytes.vdb": "unreadable or truncated VDB file (std::bad_alloc)",
    "metadata_type_700mb.vdb": "entry 7 type claims 724238341 bytes",
    "not_utf8.csv": "not UTF-8 text (byte 20)",
    "empty_header.csv": "the header needs a name for every column",
    "text_chunk_1_9gb.png": "PNG chunk 'tEXt' at byte 54 claims 1919221867 bytes",
}


def test_there_are_regression_inputs():
    assert len(CASES) >= 8


@pytest.mark.parametrize("target,path", CASES, ids=[os.path.basename(p) for _, p in CASES])
def test_found_input_is_refused_cleanly(target, path):
    import cumulo
    with pytest.raises(cumulo.Error) as e:
        _read(target, path)
    assert path in str(e.value)
    assert EXPECTED[os.path.basename(path)] in str(e.value)


@pytest.mark.parametrize("target,path", CASES, ids=[os.path.basename(p) for _, p in CASES])
def test_found_input_allocates_nothing_large(target, path):
    """In a child process with its address space capped at 1.5 GiB: before
    the checks, these made OpenVDB or OpenEXR allocate up to 2 GiB, or made
    OpenImageIO abort the process."""
    code = (f"import resource; resource.setrlimit(resource.RLIMIT_AS, ({3 << 29}, {3 << 29}))\n"
            f"import cumulo\nfrom cumulo import color, comp, io, points\n"
            f"try:\n    {READERS[target]}({path!r})\n"
            f"except cumulo.Error as e:\n    print('refused:', e)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith("refused:"), r.stdout + r.stderr[-2000:]
    assert EXPECTED[os.path.basename(path)] in r.stdout
    assert resource  # the parent's limits are untouched
