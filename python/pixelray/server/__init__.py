"""`pixelray serve`: one store or a directory of stores, the web client and a small JSON API."""

from .app import Served, create_app, find_stores, serve
from .ondemand import OnDemand

__all__ = ["OnDemand", "Served", "create_app", "find_stores", "serve"]
