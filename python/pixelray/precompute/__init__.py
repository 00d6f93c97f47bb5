"""Building view samples into a store, brick by brick, as a Dask graph (local threads by default)."""

from .build import BrickRequest, BuildRequest, ViewWrite, build

__all__ = ["BrickRequest", "BuildRequest", "ViewWrite", "build"]
