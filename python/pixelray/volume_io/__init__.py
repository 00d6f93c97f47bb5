"""Volume input: one `VolumeSource` protocol and a reader per format.

Every reader gives the shape `(z, y, x)`, the spacing `(x, y, z)`, the dtype, the value range
and `read(box)`, so a large volume is never loaded whole. `open_volume(path)` picks the
reader from the file name (raw, .npy, .nrrd/.nhdr, .nii/.nii.gz, .tif/.tiff or a folder of
them, .zarr / OME-Zarr, .h5/.hdf5).
"""

from __future__ import annotations

from .base import SUPPORTED_DTYPES, Box, VolumeSource, load_normalised
from .open import open_volume

__all__ = ["Box", "SUPPORTED_DTYPES", "VolumeSource", "load_normalised", "open_volume"]
