"""Coverage-guided fuzzing (atheris: libFuzzer for Python) of the text inputs
cumulo parses in Python: model settings XML, render scene XML, camera tracks
(cumulo track v1 and Nuke .chan) and CSV points files.

    python fuzz/python/fuzz_text.py TARGET [libFuzzer flags] [corpus dirs]

TARGET is one of TARGETS. Each input is written to a file (the readers take
paths, as the CLI does) and read. cumulo.Error (IoError, ParseError,
InputError: a message naming the file and the field) is the expected
refusal; any other exception is a finding and stops the run with the input
saved (libFuzzer's crash-<hash> file). `make fuzz` runs every target.
"""
import atexit
import os
import sys
import tempfile

import atheris

# Every module imported in the block is instrumented, the ones these import
# too (cumulo.settings, the XML layer of the two XML targets).
with atheris.instrument_imports():
    import cumulo
    from cumulo import model, points, render, tracks

TARGETS = {
    "fuzz_model_xml": (".xml", model.load_settings),
    "fuzz_scene_xml": (".xml", render.load_scene),
    "fuzz_track": (".track", tracks.read_track),
    "fuzz_chan": (".chan", tracks.read_chan),
    "fuzz_points_csv": (".csv", points.read_points),
}


def main() -> None:
    if len(sys.argv) < 2 or sys.argv[1] not in TARGETS:
        sys.exit(f"usage: {sys.argv[0]} {{{','.join(TARGETS)}}} [libFuzzer flags] [corpus dirs]")
    ext, read = TARGETS[sys.argv.pop(1)]
    fd, path = tempfile.mkstemp(suffix=ext, prefix="cumulo-fuzz-", dir="/dev/shm" if os.access("/dev/shm", os.W_OK)
                                else None)
    os.close(fd)

    def one(data: bytes) -> None:
        with open(path, "wb") as f:
            f.write(data)
        try:
            read(path)
        except cumulo.Error:
            pass

    atexit.register(os.remove, path)   # atheris.Fuzz() ends the process itself
    atheris.Setup(sys.argv, one)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
