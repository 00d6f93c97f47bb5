"""The PRI store: a Zarr v3 directory readable by stock zarr-python and zarrita.js.

The contract is docs/store-format.md. `StoreWriter` builds one atomically view by view (an
interrupted build resumes); `open_store` reads one.
"""

from .format import FORMAT_VERSION
from .reader import Store, View, open_store
from .writer import StoreWriter

__all__ = ["FORMAT_VERSION", "Store", "StoreWriter", "View", "open_store"]
