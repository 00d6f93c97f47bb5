"""The names and defaults every language shares, read from the core (`pixelray_core::registry`).

Nothing here is written by hand: modes and what each reads, simplifiers, samplings,
integrators, TF forms, tie rules, and the defaults of a render and of a build. `make goldens`
writes the same registry to `web/src/registry.json` for the browser client.
"""

from __future__ import annotations

from typing import Any

from . import _core

REGISTRY: dict[str, Any] = _core.registry()

MODES: tuple[str, ...] = tuple(m["name"] for m in REGISTRY["modes"])
#: Modes that read the MM-PRI, and those that read the LS-PRI.
MM_MODES: tuple[str, ...] = tuple(m["name"] for m in REGISTRY["modes"] if m["reads"] == "mm")
LS_MODES: tuple[str, ...] = tuple(m["name"] for m in REGISTRY["modes"] if m["reads"] == "ls")
SIMPLIFIERS: tuple[str, ...] = tuple(REGISTRY["simplifiers"])
SAMPLINGS: tuple[str, ...] = tuple(REGISTRY["samplings"])
INTEGRATORS: tuple[str, ...] = tuple(REGISTRY["integrators"])
TF_FORMS: tuple[str, ...] = tuple(REGISTRY["tf_forms"])
TIE_RULES: tuple[str, ...] = tuple(REGISTRY["tie_rules"])
#: A render's defaults by option name (`lmip_threshold`, `depth_kind`, ...).
RENDER: dict[str, Any] = dict(REGISTRY["defaults"]["render"])
#: A build's defaults by parameter name (`epsilon`, `step_vox`, `simplifier`, ...).
BUILD: dict[str, Any] = dict(REGISTRY["defaults"]["build"])
#: A build's default quality target (dB of emission–absorption PSNR; precompute/quality.py):
#: it chooses ε unless one is given (`BUILD["epsilon"]` is then only the cast's own default).
DEFAULT_QUALITY_DB = 45.0
