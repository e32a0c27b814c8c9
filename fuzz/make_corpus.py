"""Writes the fuzz targets' seed corpora (fuzz/corpus/<target>/): small valid
files of every variant each reader handles, so that the fuzzer starts from
the formats' real structure. Run once (the seeds are committed); rerun after
a reader learns a new variant:

    .venv/bin/python fuzz/make_corpus.py

The VDB and deep EXR seeds are made by cumulo itself (a small level set and
fog, a 6x4 deep render); ../shared/data's small public files join them
where present (OpenImageIO's tiny deep EXR).
"""
import os
import shutil
import struct
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
CORPUS = os.path.join(HERE, "corpus")
SHARED = os.path.join(HERE, "..", "..", "shared", "data")

CUBE_V = [(x, y, z) for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)]
CUBE_Q = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]


def put(target: str, name: str, data) -> None:
    d = os.path.join(CORPUS, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data.encode() if isinstance(data, str) else data)


def obj_seeds() -> None:
    v = "".join(f"v {x:g} {y:g} {z:g}\n" for x, y, z in CUBE_V)
    put("fuzz_obj", "quads.obj", "# cube\no cube\n" + v + "".join(
        "f " + " ".join(str(i + 1) for i in q) + "\n" for q in CUBE_Q))
    put("fuzz_obj", "slashes_negative.obj", v + "vt 0 0\nvt 1 0\nvn 0 0 1\ng side\nusemtl m\ns off\n"
        "f -8/1/1 -7/2/1 -5/1/1\nf 1//1 2//1 4//1 3//1\nf 5/1 6/2 8/1 7/2\n"
        "f 1 2 6 5 \\\n 4\n")


def ply_header(fmt: str, extra: str = "", faces: bool = True) -> str:
    h = f"ply\nformat {fmt} 1.0\ncomment cumulo fuzz seed\nelement vertex {len(CUBE_V)}\n"
    h += "property float x\nproperty float y\nproperty float z\n" + extra
    if faces:
        h += f"element face {len(CUBE_Q)}\nproperty list uchar int vertex_indices\n"
    return h + "end_header\n"


def ply_seeds(target: str, points: bool) -> None:
    extra = "property uchar red\nproperty double intensity\n" if points else ""
    body = "".join(f"{x:g} {y:g} {z:g}" + (" 200 1.5" if points else "") + "\n" for x, y, z in CUBE_V)
    body += "".join("4 " + " ".join(map(str, q)) + "\n" for q in CUBE_Q)
    put(target, "ascii.ply", ply_header("ascii", extra) + body)
    for fmt, e in (("binary_little_endian", "<"), ("binary_big_endian", ">")):
        b = bytearray(ply_header(fmt, extra).encode())
        for p in CUBE_V:
            b += struct.pack(e + "3f", *p)
            if points:
                b += struct.pack(e + "Bd", 200, 1.5)
        for q in CUBE_Q:
            b += struct.pack(e + "B4i", 4, *q)
        put(target, f"{fmt}.ply", bytes(b))


def off_seeds() -> None:
    put("fuzz_off", "cube.off", "OFF\n# cube\n%d %d 0\n" % (len(CUBE_V), len(CUBE_Q))
        + "".join(f"{x:g} {y:g} {z:g}\n" for x, y, z in CUBE_V)
        + "".join("4 " + " ".join(map(str, q)) + "\n" for q in CUBE_Q))
    put("fuzz_off", "one_line.off", "OFF 4 1 0 0 0 0 1 0 0 0 1 0 0 0 1 3 0 1 2\n")


def vdb_seeds(tmp: str) -> None:
    # Small grids (a few leaves): mutations then reach the file's structure
    # (headers, descriptors, offsets, node masks), not only compressed voxels.
    import numpy as np
    from cumulo import _core, io
    n = 10
    idx = (np.indices((n, n, n), dtype=np.float64) - (n - 1) / 2) * 0.1
    r = np.sqrt((idx ** 2).sum(axis=0))
    # At positive indices: one branch of the tree (a grid across the origin
    # has eight, and their node masks would make most of the file).
    fog = io.dense_to_grid(np.clip((0.4 - r) / 0.1, 0.0, 1.0).astype(np.float32), voxel_size=0.1, origin=(1, 1, 1))
    fog.name = "density"
    p = os.path.join(tmp, "c.vdb")
    io.write_vdb(p, [fog])
    put("fuzz_vdb", "density.vdb", open(p, "rb").read())
    ls = _core.rebuild(io.dense_to_grid((r - 0.3).astype(np.float32), voxel_size=0.1, origin=(1, 1, 1)), 3.0, 3.0)
    ls.name = "surface"
    io.write_vdb(p, [ls, fog])
    put("fuzz_vdb", "surface_density.vdb", open(p, "rb").read())


def exr_seeds(tmp: str) -> None:
    import subprocess
    vdb = os.path.join(CORPUS, "fuzz_vdb", "density.vdb")
    out = os.path.join(tmp, "r")
    subprocess.run([sys.executable, "-m", "cumulo", "render", vdb, "--deep", out + ".deep.exr", "-o", out + ".exr",
                    "--set", "camera.width=6", "--set", "camera.height=4", "--quiet"], check=True)
    put("fuzz_deep_exr", "cumulo_deep.exr", open(out + ".deep.exr", "rb").read())
    put("fuzz_deep_exr", "cumulo_flat.exr", open(out + ".exr", "rb").read())
    small = os.path.join(SHARED, "exr", "oiio_tinydeep.exr")
    if os.path.exists(small):
        shutil.copy(small, os.path.join(CORPUS, "fuzz_deep_exr", "oiio_tinydeep.exr"))


def gobo_seeds(tmp: str) -> None:
    # oiiotool (openimageio-tools) writes them: 8-bit grey, RGB and RGBA PNGs,
    # a half-float RGBA EXR.
    import subprocess
    for name, args in (("grey.png", ["--pattern", "checker:width=2:height=2", "8x8", "1", "-d", "uint8"]),
                       ("rgb.png", ["--pattern", "fill:top=0,0,0:bottom=1,1,1", "8x8", "3", "-d", "uint8"]),
                       ("rgba.png", ["--pattern", "constant:color=1,0.5,0.2,0.5", "4x4", "4", "-d", "uint8"]),
                       ("rgba.exr", ["--pattern", "fill:top=1,1,1,1:bottom=0,0,0,0", "8x8", "4", "-d", "half"])):
        out = os.path.join(tmp, name)
        subprocess.run(["oiiotool", *args, "-o", out], check=True)
        put("fuzz_gobo_" + name.rsplit(".", 1)[1], name, open(out, "rb").read())


def text_seeds() -> None:
    ex = os.path.join(HERE, "..", "examples")
    put("fuzz_model_xml", "model_thesis.xml", open(os.path.join(ex, "model_thesis.xml"), "rb").read())
    put("fuzz_model_xml", "cumulus.xml", '<model preset="cumulus" voxel_size="0.05" flat_base="true">\n'
        '  <layer amplitude="0.3" frequency="2" octaves="3.5"/>\n'
        '  <advection strength="0.5" time="1" shear="0.2" wind="1,0,0"/>\n</model>\n')
    put("fuzz_scene_xml", "demo_render.xml", open(os.path.join(ex, "demo_render.xml"), "rb").read())
    put("fuzz_track", "track.track", "# cumulo track v1\nframe px py pz ax ay az hfov\n"
        "1 0 1 10 0 1 0 40\n2 0.1 1 10 0 1 0 40.5\n# end\n")
    put("fuzz_chan", "camera.chan", "1 0 1 10 -5 0 0 30\n2 0.1 1 10 -5 1 0 30\n\n# comment\n3 0.2 1 10 -5 2 0 31\n")
    put("fuzz_chan", "seven.chan", "1\t0\t1\t10\t-5\t0\t0\n")
    put("fuzz_points_csv", "interior_lights.csv", open(os.path.join(ex, "interior_lights.csv"), "rb").read())
    put("fuzz_points_csv", "small.csv", "x,y,z,r,g,b,intensity\n0,1,2,1,0.5,0.2,3\n1e-3,-2,3.5,0,0,0,0\n")


def main() -> None:
    import tempfile
    obj_seeds()
    ply_seeds("fuzz_ply", points=False)
    ply_seeds("fuzz_points_ply", points=True)
    off_seeds()
    text_seeds()
    with tempfile.TemporaryDirectory() as tmp:
        vdb_seeds(tmp)
        exr_seeds(tmp)
        gobo_seeds(tmp)
    for t in sorted(os.listdir(CORPUS)):
        files = os.listdir(os.path.join(CORPUS, t))
        print(f"{t}: {len(files)} seeds, {sum(os.path.getsize(os.path.join(CORPUS, t, f)) for f in files)} bytes")


if __name__ == "__main__":
    main()
