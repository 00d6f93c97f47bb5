"""`pixelray serve`: one store or a directory of stores, the web client and a small JSON API."""

from .app import Served, create_app, find_stores, serve

__all__ = ["Served", "create_app", "find_stores", "serve"]
