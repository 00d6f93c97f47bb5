"""The web client's URL state (web/src/state/url.ts), read from Python by the browser tests."""

from __future__ import annotations

from urllib.parse import parse_qs


def parse_hash(h: str) -> dict:
    q = {k: v[0] for k, v in parse_qs(h.lstrip("#")).items()}
    out: dict = {"mode": q.get("mode", "mip"), "tf": q.get("tf", "ct_bone"), "tie": q.get("tie", "smaller")}
    if "dir" in q:
        out["dir"] = [float(v) for v in q["dir"].split(",")]
    if "points" in q:
        out["points"] = [[float(v) for v in p.split(",")] for p in q["points"].split(";")]
    if "density" in q:
        out["density"] = float(q["density"])
    if "thr" in q:
        out["thr"] = float(q["thr"])
    out["int"] = q.get("int", "window")
    if "win" in q:
        out["win"] = [float(v) for v in q["win"].split(",")]
    return out
