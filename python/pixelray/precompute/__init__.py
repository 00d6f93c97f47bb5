"""Building view samples into a store, as a Dask graph (local threads by default)."""

from .build import BuildRequest, ViewRequest, build

__all__ = ["BuildRequest", "ViewRequest", "build"]
