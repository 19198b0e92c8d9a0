"""Compare every dataset of two HDF5 files bit for bit: names, dtypes, shapes and bytes.

    python3 tests/h5_same.py A.h5 B.h5 [--skip PREFIX ...]

Exits 1 and names the datasets that differ (at most 20).
"""
import sys

import h5py
import numpy as np


def datasets(path, skip):
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and not name.startswith(skip):
                a = obj[()]
                raw = a.tobytes() if isinstance(a, np.ndarray) else repr(a).encode()
                out[name] = (obj.dtype.str, obj.shape, raw)
        f.visititems(visit)
    return out


def main(argv):
    files, skip = argv[:2], tuple(argv[argv.index("--skip") + 1:]) if "--skip" in argv else ()
    a, b = (datasets(p, skip) for p in files)
    differ = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
    for k in differ[:20]:
        print("differs:", k, a.get(k, ("missing",))[:2], b.get(k, ("missing",))[:2])
    print(f"{len(a)} datasets in {files[0]}, {len(b)} in {files[1]}, {len(differ)} differ")
    return 1 if differ or not a else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
