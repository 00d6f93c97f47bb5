from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"

REAL = {
    "ct": ("lidc_chest_ct_256x256x133_uint8.raw", (1.40625, 1.40625, 2.5)),
    "mri": ("mni_icbm152_t1_197x233x189_uint8.raw", (1.0, 1.0, 1.0)),
    "sim": ("viscous_fingers_density_t60_64x64x64_float32.raw", (1.0, 1.0, 1.0)),
    "ct_head": ("headsq_ct_64x64x93_int16.raw", (3.2, 3.2, 1.5)),
}


def real_volume(kind: str):
    import pixelray

    name, spacing = REAL[kind]
    p = DATA / name
    if not p.exists():
        pytest.skip(f"shared data {p} is not present")
    return pixelray.open_volume(p, spacing=spacing)


def real_stores(tmp_path_factory, kinds, **build):
    """`{kind: (source, store)}`: each real volume built into a store with `build`'s options."""
    import pixelray

    out = {}
    for kind in kinds:
        src = real_volume(kind)
        d = tmp_path_factory.mktemp(kind)
        out[kind] = (src, pixelray.open_store(pixelray.build(src, out=d / "s.pri", epsilon=0.005, progress=False, **build)))
    return out


def blobs(shape=(20, 24, 28), seed=0) -> np.ndarray:
    """A synthetic (z, y, x) float32 volume of Gaussian blobs with exact zeros around them."""
    rng = np.random.default_rng(seed)
    z, y, x = np.meshgrid(*[np.linspace(0, 1, n) for n in shape], indexing="ij")
    v = np.zeros(shape)
    for _ in range(4):
        c = rng.uniform(0.25, 0.75, 3)
        r = rng.uniform(0.08, 0.18)
        v += np.exp(-((z - c[0]) ** 2 + (y - c[1]) ** 2 + (x - c[2]) ** 2) / r**2)
    v[v < 0.02] = 0
    return (np.clip(v, 0, 1) * 200).astype(np.float32)


@pytest.fixture
def blob_npy(tmp_path):
    p = tmp_path / "blobs.npy"
    np.save(p, blobs())
    return p


def tree_digest(root):
    """One hash of every file's relative path and bytes under `root` (byte-identical stores)."""
    import hashlib

    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()
