"""`pixelray serve`: one store or a directory of stores, the web client and a small JSON API."""

from .app import create_app, find_stores, serve

__all__ = ["create_app", "find_stores", "serve"]
