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
           "fuzz_gobo_png": "color.read_image", "fuzz_gobo_exr": "color.read_image"}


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
    # A 1 KB file whose channel list claims 113 bytes for its 18: OpenEXR
    # reads a channel list up to its empty name, not by its size, so it read
    # on from another byte than cumulo's walk of the header, to a string of
    # 2 GiB (fuzz_deep_exr, in CI).
    "chlist_size_disagrees.exr": "a channel list that runs past its size",
    # A chunkCount of -2^31 + 4: OpenEXR sized its offset table by it and
    # threw std::length_error, which no catch of OpenEXR's errors took.
    "chunk_count_negative.exr": "attribute 'chunkCount' claims -2147483644 chunks",
    # 4x4 deep pixels in a 50331652x1 display window: 0.8 s to read in a
    # normal build, 15 s under the sanitizers, at 256 MiB (make fuzz's limit)
    # refused by the memory estimate.
    "display_window_50m_pixels.exr": "reading 4x4 pixels over a 50331652x1 display window would need about 768 MiB",
    # A 6x4 deep image in a display window of 4e10 pixels: no file size
    # bounds a display window, the memory estimate does (found in review).
    # Four pixels whose count table claims 10^8 samples (a 488-byte file;
    # OIIO allocated 2 GB before OpenEXR found the data short).
    "sample_counts_1e8.exr": "part 0: 100000000 deep samples of 20 bytes are more than a 488-byte file can hold",
    "display_window_200000.exr": "reading 6x4 pixels over a 200000x200000 display window would need",
    # A blosc chunk claiming 3e18 bytes, refused before it is allocated (by
    # cumulo's bloscFromStream: src/cumulo/io/openvdb_fixes.cpp).
    "blosc_block_3e18_bytes.vdb": "a blosc chunk of 3470872160632125227 bytes for 5748 bytes of data",
    "metadata_type_700mb.vdb": "entry 7 type claims 724238341 bytes",
    # A stored chunk longer than its leaf's buffer: OpenVDB 10.0.1 reads it
    # into the buffer before it compares the two (a heap overflow, found by
    # fuzz_vdb under ASan). This message is cumulo's corrected reader's, so
    # the test also shows that libopenvdb calls it from the module.
    "stored_blosc_chunk_overflow.vdb": "a stored blosc chunk of 217024972344723204 bytes where 192 were expected",
    # The second grid's metadata, which OpenVDB reads in sequence although
    # its descriptor's offsets do not fit the file (it allocated 1.8 GB before).
    "second_grid_metadata_1_8gb.vdb": "grid 'surface''s metadata, entry 7 type claims 1836412015 bytes",
    # A root node claiming 2^32 - 1 tiles and children in a 19 KB file:
    # OpenVDB went on reading the stream past its end, for minutes.
    "root_tile_count_past_end.vdb": "grid 'surface' reads past the end of the file",
    # A grid's delayed-load metadata whose blosc block claims more than its
    # 54 bytes: OpenVDB 10 decoded it past the buffer (fuzz_vdb under ASan).
    "delayed_load_blosc_overread.vdb": "(delayed load): the compressed sizes: a blosc block of 54 bytes",
    "not_utf8.csv": "not UTF-8 text (byte 20)",
    "empty_header.csv": "the header needs a name for every column",
    "text_chunk_1_9gb.png": "PNG chunk 'tEXt' at byte 54 claims 1919221867 bytes",
    # 122 bytes named .exr that OIIO, once its EXR reader refused them, read
    # as a WebP (a bare VP8L stream): 16384 pixels square, decoded in the
    # reader's open (0.5 GB), then 2 GB of floats. Only the formats cumulo
    # reads, and only as what the name says (io/open_image.h).
    "vp8l_named_exr.exr": "is a webp image; cumulo reads OpenEXR, Radiance HDR, PNG, TIFF and JPEG",
    # A ZIP EXR of 707 bytes claiming 3997704x8 RGBA halves (256 MB; OIIO's
    # converting read then allocated 256 scanlines of it, 8 GB).
    "zip_3997704x8_in_707_bytes.exr": "part 0: 3997704x8 pixels of 8 bytes are more than a 707-byte file can hold",
}


def test_there_are_regression_inputs():
    assert len(CASES) >= 8


# As `make fuzz` runs the targets (scripts/fuzz.sh): planning for 256 MiB.
FUZZ_MEMORY = "256M"


@pytest.mark.parametrize("target,path", CASES, ids=[os.path.basename(p) for _, p in CASES])
def test_found_input_is_refused_cleanly(target, path, monkeypatch):
    import cumulo
    monkeypatch.setenv("CUMULO_MEMORY_LIMIT", FUZZ_MEMORY)
    with pytest.raises(cumulo.Error) as e:
        _read(target, path)
    assert path in str(e.value)
    assert EXPECTED[os.path.basename(path)] in str(e.value)


@pytest.mark.parametrize("target,path", CASES, ids=[os.path.basename(p) for _, p in CASES])
def test_found_input_allocates_nothing_large(target, path):
    """In a child process with its address space capped at 1.5 GiB: before
    the checks, these made OpenVDB or OpenEXR allocate up to 2 GiB, or made
    OpenImageIO abort the process. Under ASan (`make test-asan`), which
    reserves terabytes of address space for itself, the cap is ASan's largest
    allocation instead: one over it is a report, and the child fails."""
    env = dict(os.environ, CUMULO_MEMORY_LIMIT=FUZZ_MEMORY)
    limit = ""
    if os.environ.get("CUMULO_SANITIZED"):
        env["ASAN_OPTIONS"] = env.get("ASAN_OPTIONS", "") + ":max_allocation_size_mb=1536"
    else:
        limit = f"import resource; resource.setrlimit(resource.RLIMIT_AS, ({3 << 29}, {3 << 29}))\n"
    code = (f"{limit}import cumulo\nfrom cumulo import color, comp, io, points\n"
            f"try:\n    {READERS[target]}({path!r})\n"
            f"except cumulo.Error as e:\n    print('refused:', e)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    # OpenVDB may warn first, on stdout in colour ("multi-buffer trees are no
    # longer supported", its log4cplus), which cumulo cannot silence.
    last = r.stdout.splitlines()[-1] if r.stdout else ""
    assert last.replace("\x1b[0m", "").startswith("refused:"), r.stdout + r.stderr[-2000:]
    assert EXPECTED[os.path.basename(path)] in r.stdout
    assert resource  # the parent's limits are untouched
