"""`make demo`: build the sample CT's view samples (and its three orthogonal LS-PRIs), render a
few views and a few cameras between the samples to PNG, then serve the browser client."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from . import build, open_store, open_volume, render, render_view, write_png
from .errors import PixelrayError

ROOT = Path(__file__).resolve().parents[2]


def main(argv: list[str] | None = None) -> int:
    out = ROOT / "out" / "demo"
    sample = ROOT / "samples" / "headsq_ct.nrrd"
    try:
        vol = open_volume(sample)
        print(f"sample volume: {sample.relative_to(ROOT)}  {vol.shape[::-1]} voxels, spacing {vol.spacing} mm")
        t0 = time.perf_counter()
        args = dict(out=out / "headsq.pri", level=2, image_px=256, ortho3=True, progress=sys.stderr.isatty())
        try:
            store = build(vol, **args)
        except PixelrayError as e:
            if "was built" not in str(e):
                raise
            # The demo's own store, left by another pixelray version or settings: made again.
            print("the demo store was built by another pixelray version: building it again")
            store = build(vol, overwrite=True, **args)
        st = open_store(store)
        print(f"store: {store}  ({len(st.views)} view samples, built or resumed in {time.perf_counter() - t0:.1f} s)")
        pngs = []
        for vid in (0, 3, 17, 100):
            for mode, tf in (("mip", "grey_ramp"), ("mop", "ct_bone"), ("emission_absorption", "ct_bone")):
                p = write_png(out / f"view{vid:03d}_{mode}.png", render(st, vid, mode=mode, tf=tf))
                pngs.append(p)
        # A camera between the samples, by each method.
        between = (0.35, -0.9, 0.25)
        for method, mode, tf in (("lsi", "emission_absorption", "ct_bone"), ("mm_slabs", "mop", "ct_bone"), ("ortho3_view", "dsmip", "ct_bone")):
            pngs.append(write_png(out / f"between_{method}_{mode}.png", render_view(st, direction=between, method=method, mode=mode, tf=tf)))
        print("rendered images:")
        for p in pngs:
            print(f"  {p}")
        if "--no-serve" not in (argv if argv is not None else sys.argv[1:]):
            import os

            from .server import serve
            from .server.app import free_port

            print("open the URL below in a browser to explore the sample (Ctrl-C stops the server):")
            return serve(out, host="127.0.0.1", port=free_port("127.0.0.1", int(os.environ.get("PIXELRAY_PORT", "8000"))))
    except PixelrayError as e:
        print(f"pixelray: error: {e}", file=sys.stderr)
        return e.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(main())
