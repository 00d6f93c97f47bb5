"""Write the seed corpus of python/tests/test_robustness.py: a valid 8³ volume in every
reader's format, and the damaged inputs a fuzzing run found (each must give one sentence).

    .venv/bin/python testdata/fuzz/make_seeds.py
"""

from __future__ import annotations

import gzip
import io
import json
from pathlib import Path

import h5py
import nibabel
import nrrd
import numpy as np

HERE = Path(__file__).resolve().parent


def main() -> None:
    v = (np.arange(8 ** 3).reshape(8, 8, 8) * 37 % 251).astype(np.uint8)
    valid, bad = HERE / "valid", HERE / "bad"
    for d in (valid, bad):
        d.mkdir(exist_ok=True)
        for f in d.iterdir():
            f.unlink()
    np.save(valid / "v.npy", v)
    nrrd.write(str(valid / "v.nrrd"), v)
    img = nibabel.Nifti1Image(v, np.eye(4))
    nibabel.save(img, str(valid / "v.nii"))
    nibabel.save(img, str(valid / "v.nii.gz"))
    (valid / "v_8x8x8_uint8.raw").write_bytes(v.tobytes())
    npy, nr, ni, gz = ((valid / n).read_bytes() for n in ("v.npy", "v.nrrd", "v.nii", "v.nii.gz"))
    (bad / "empty.npy").write_bytes(b"")
    (bad / "header_cut.npy").write_bytes(npy[:40])
    (bad / "data_cut.npy").write_bytes(npy[:200])
    buf = io.BytesIO()
    np.savez(buf, a=v)
    (bad / "archive.npy").write_bytes(buf.getvalue())
    (bad / "object.npy").write_bytes(npy.replace(b"'|u1'", b"'|O'"))
    (bad / "empty.nrrd").write_bytes(b"")
    (bad / "magic.nrrd").write_bytes(b"NRRX0004" + nr[8:])
    (bad / "no_sizes.nrrd").write_bytes(nr.replace(b"sizes:", b"sizex:"))
    (bad / "no_type.nrrd").write_bytes(nr.replace(b"type:", b"tipe:"))
    (bad / "data_cut.nrrd").write_bytes(nr[: len(nr) - 100])
    (bad / "header_cut.nrrd").write_bytes(nr[:30])
    (bad / "empty.nii").write_bytes(b"")
    (bad / "header_cut.nii").write_bytes(ni[:100])
    (bad / "data_cut.nii").write_bytes(ni[:400])
    (bad / "empty.nii.gz").write_bytes(b"")
    (bad / "cut.nii.gz").write_bytes(gz[: len(gz) // 2])
    (bad / "not_gzip.nii.gz").write_bytes(ni)
    (bad / "wrong_size_8x8x9_uint8.raw").write_bytes(v.tobytes())
    (bad / "sidecar.raw").write_bytes(v.tobytes())
    (bad / "sidecar.json").write_bytes(json.dumps({"dims": [8, 8, 8.5], "dtype": "uint8"}).encode())
    with h5py.File(bad / "group.h5", "w") as f:
        f.create_group("grp").create_dataset("d", data=v)
    (bad / "not_hdf5.h5").write_bytes(gzip.compress(b"not hdf5"))


if __name__ == "__main__":
    main()
