"""Each view group's list of its files, and the checks made against it (docs/store-format.md,
"Manifest").

A view group's `zarr.json` records, under the attribute `files`, every file of its arrays
(`ARRAY/zarr.json` and `ARRAY/c/...` chunk files, paths relative to the group) with its size
in bytes and its crc32c. The chunks' own crc32c codec catches damaged bytes; the manifest
catches what a codec cannot: a chunk file deleted or emptied (zarr would read it as fill
value), an array's `zarr.json` edited, a file added, and a group moved under another view's
name (its `view_id` attribute then disagrees with its folder).

`check_files` is the readers' cheap structural check (sizes, metadata bytes, no stray or
missing file: a few `stat` calls per array); `verify_files` adds every file's crc32c
(`pixelray verify`, and a build that resumes a store).
"""

from __future__ import annotations

import json
from pathlib import Path

import google_crc32c

from ..errors import PixelrayError


class DamagedStoreError(PixelrayError):
    """A store or view that fails a structural check: `pixelray verify STORE` says what."""


def _crc(data: bytes) -> str:
    return f"{int(google_crc32c.value(data)):08x}"


def _array_files(group: Path) -> list[Path]:
    return sorted(f for a in group.iterdir() if a.is_dir() and not a.name.startswith(".") for f in a.rglob("*") if f.is_file())


def file_manifest(group: Path) -> dict[str, list]:
    """`{relative path: [bytes, crc32c hex]}` for every file of the arrays in `group`."""
    out: dict[str, list] = {}
    for f in _array_files(group):
        data = f.read_bytes()
        out[f.relative_to(group).as_posix()] = [len(data), _crc(data)]
    return out


def read_group(group: Path) -> dict:
    """The attributes of the group at `group` (its `zarr.json`)."""
    f = group / "zarr.json"
    try:
        doc = json.loads(f.read_bytes())
    except FileNotFoundError as e:
        raise DamagedStoreError(f"{f}: missing.") from e
    except (ValueError, RecursionError) as e:
        raise DamagedStoreError(f"{f}: not valid JSON ({e}).") from e
    if not isinstance(doc, dict) or doc.get("node_type") != "group" or not isinstance(doc.get("attributes"), dict):
        raise DamagedStoreError(f"{f}: not a Zarr group's metadata.")
    return doc["attributes"]


def problems(group: Path, manifest: dict, arrays: list[str] | None = None, *, checksums: bool) -> list[str]:
    """What is wrong with the files of `arrays` (all when `None`) of `group` against its
    `manifest`: missing, resized, added or (with `checksums`, or for metadata) changed files."""
    out = []
    want = {k: v for k, v in manifest.items() if arrays is None or k.split("/", 1)[0] in arrays}
    dirs = arrays if arrays is not None else sorted({k.split("/", 1)[0] for k in manifest})
    have: set[str] = set()
    for a in dirs:
        d = group / a
        if not d.is_dir():
            if any(k.startswith(a + "/") for k in want):
                out.append(f"array {a} is missing")
            continue
        have.update(f.relative_to(group).as_posix() for f in d.rglob("*") if f.is_file())
    if arrays is None:
        have.update(f.relative_to(group).as_posix() for f in _array_files(group))
    for rel, (size, crc) in sorted(want.items()):
        f = group / rel
        if rel not in have:
            if (group / rel.split("/", 1)[0]).is_dir():
                out.append(f"{rel} is missing")
            continue
        n = f.stat().st_size
        if n != size:
            out.append(f"{rel} holds {n} bytes, not the {size} written")
        elif (checksums or rel.endswith("zarr.json")) and _crc(f.read_bytes()) != crc:
            out.append(f"{rel} was changed (its crc32c differs from the one written)")
    for rel in sorted(have - set(want)):
        out.append(f"{rel} was not written by the build")
    return out


def check_files(group: Path, manifest: dict | None, arrays: list[str], what: str, store: Path) -> None:
    """Raise `DamagedStoreError` when `arrays` of `group` fail the cheap check (a store built
    before manifests were written has none: nothing to check)."""
    if manifest is None:
        return
    bad = problems(group, manifest, arrays, checksums=False)
    if bad:
        raise DamagedStoreError(f"{what} is damaged: {bad[0]}{f' (and {len(bad) - 1} more)' if len(bad) > 1 else ''}; "
                                f"run `pixelray verify {store}`.")
