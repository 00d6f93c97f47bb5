"""The `pixelray` command: build, info, render.

Bad input prints one sentence and exits with status 2; Ctrl-C exits with 130 (a build
resumes where it stopped when run again).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import os
import signal
import sys
import traceback
import warnings

import numpy as np

from .errors import PixelrayError, one_line
from .offsample import DEFAULT_BLEND, DEFAULT_SLABS, METHODS, STANDARD_VIEWS
from .registry import BUILD, DEFAULT_QUALITY_DB, INTEGRATORS, MODES, RENDER, SAMPLINGS, SIMPLIFIERS, TF_FORMS
from .tf import PRESETS as TF_PRESETS


def _numbers(kind, count: int, what: str):
    """An argparse type: `count` comma-separated values of `kind`."""
    def parse(s: str):
        try:
            v = tuple(kind(x) for x in s.split(","))
        except ValueError:
            v = ()
        if len(v) != count:
            raise argparse.ArgumentTypeError(f"'{s}' is not {what} comma-separated numbers")
        return v
    return parse


def _triple(kind):
    return _numbers(kind, 3, "three")


_pair = _numbers(float, 2, "two")


def _volume_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("volume input (raw files, or overrides)")
    g.add_argument("--dims", type=_triple(int), help="raw: grid size X,Y,Z")
    g.add_argument("--dtype", help="raw: uint8, int8, uint16, int16, uint32, int32, float32, float64")
    g.add_argument("--spacing", type=_triple(float), help="grid spacing X,Y,Z (overrides the file's)")
    g.add_argument("--endianness", choices=("little", "big"), help="raw: byte order (default little)")
    g.add_argument("--dataset", help="HDF5 dataset or Zarr array name inside the file")
    g.add_argument("--value-range", type=_pair, help="LOW,HIGH scalar range mapped to [0, 1] (default: measured)")
    g.add_argument("--source-level", type=int, help="OME-Zarr pyramid level to cast (default: the coarsest whose voxels are no larger than a pixel)")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="pixelray", description="Build and render Pixel Ray Image stores.")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    p.add_argument("--debug", action="store_true", help="on an internal error, print its Python traceback")
    sub = p.add_subparsers(dest="cmd", required=True)

    b = sub.add_parser("build", help="build the view samples of a volume into a store")
    b.add_argument("volume", help="raw, .npy, .nrrd, .nii(.gz), .tif(f) or a folder of them, .zarr, .h5")
    b.add_argument("--out", required=True, help="store folder to write (resumed if it exists)")
    b.add_argument("--level", type=int, default=2, help="geodesic level 0..6 (default 2: 162 views)")
    b.add_argument("--image-px", type=int, default=512, help="image size in pixels (default 512)")
    b.add_argument("--quality", metavar="DB", type=_quality, default=None,
                   help=f"emission-absorption PSNR target against the fine-step oracle, e.g. 45dB (default {DEFAULT_QUALITY_DB:g}dB): chooses epsilon")
    b.add_argument("--quality-tf", metavar="TF", action="append", default=None,
                   help="a TF (preset or TF.json) the quality target must hold for; repeatable (default: every preset)")
    b.add_argument("--epsilon", type=float, default=None,
                   help="LS-PRI error threshold in normalised scalar units, for experts: overrides --quality (its old default was 0.005)")
    b.add_argument("--base-epsilon", type=float, default=None,
                   help="the epsilon of each view's base layer, the coarse splines a client draws first (default max(4 x epsilon, 0.1))")
    b.add_argument("--sampling", choices=SAMPLINGS, default=BUILD["sampling"], help="knots at uniform steps or at cell faces")
    b.add_argument("--step", type=float, default=BUILD["step_vox"], help=f"uniform step in voxels (default {BUILD['step_vox']})")
    b.add_argument("--simplifier", default=BUILD["simplifier"],
                   help=f"{', '.join(SIMPLIFIERS)} (default {BUILD['simplifier']}: best error per stored byte in make bench; bottom_up is the seed's)")
    b.add_argument("--tile-px", type=int, default=BUILD["tile_px"], help=f"tile (chunk) size in pixels (default {BUILD['tile_px']})")
    b.add_argument("--base", default="icosahedron", help="icosahedron (default), octahedron or tetrahedron")
    b.add_argument("--scalar-bits", type=int, choices=(8, 16), help="scalar quantisation (default: 8 for 8-bit volumes, else 16)")
    b.add_argument("--overwrite", action="store_true", help="delete an existing store at --out first")
    b.add_argument("--scheduler", metavar="ADDR", help="a running Dask distributed scheduler, e.g. tcp://host:8786 (its workers read the volume by path)")
    b.add_argument("--workers", type=int, help="start a local Dask cluster of N worker processes (default: threads in this process)")
    b.add_argument("--threads-per-worker", type=int, help="threads per worker (default: every core, shared among the workers)")
    b.add_argument("--memory-limit", help="memory per worker, e.g. 2GiB (with --workers; without, what one pass of views may hold)")
    b.add_argument("--brick", type=int, default=None, help="brick edge in cells: the volume is read and cast brick by brick (default 128, or 256 for a volume of more than 4096 bricks of 128)")
    b.add_argument("--ortho3", action="store_true", help="also build the three orthogonal LS-PRIs (render any view with ortho3_axis / ortho3_view)")
    b.add_argument("--no-peaks", action="store_true", help="no knots at the true peaks between samples and no exactly kept extrema (faster, smaller; dsmip and lmip then miss peaks by up to a step)")
    b.add_argument("--exact-mm", action="store_true", help="MM-PRI from the exact extrema of the trilinear field along each ray, not its knots' min and max (MIP's largest error a few grey levels, not tens; a fifth to a third more cast time)")
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    _volume_args(b)

    i = sub.add_parser("info", help="describe a store")
    i.add_argument("store")

    vf = sub.add_parser("verify", help="check every view of a store (checksums, shapes, knot counts, the view table); --repair sets damaged views aside")
    vf.add_argument("store")
    vf.add_argument("--repair", action="store_true", help="move damaged views into STORE/.damaged/ so that running the build again recomputes them")
    vf.add_argument("--no-progress", action="store_true", help="no progress bar")

    sv = sub.add_parser("serve", help="serve a store or a directory of stores and the web client")
    sv.add_argument("root", metavar="DIR_OR_STORE")
    sv.add_argument("--host", default="127.0.0.1", help="address to bind (default loopback 127.0.0.1)")
    sv.add_argument("--port", type=_port, default=8000, help="port (default 8000)")
    sv.add_argument("--throttle", metavar="MBIT,LATENCY_MS", help="simulate a slow link for benchmarks, e.g. 50,40")
    sv.add_argument("--volume", action="append", nargs="?", const="", metavar="[NAME=]SOURCE",
                    help="compute view samples on demand from this source volume (for the store NAME, or the only one; "
                         "bare: every store, from the source it records); repeatable")
    sv.add_argument("--compute-workers", type=int, help="threads casting on-demand view samples (default every core)")
    sv.add_argument("--workers", type=int, default=1, help="server processes answering requests (default 1; more serve stores faster, without --volume)")
    sv.add_argument("--allow-host", action="append", metavar="NAME",
                    help="a Host name the server answers besides the loopback names and the address it binds to (repeatable; '*': any)")
    sv.add_argument("--token-file", metavar="TOKENS.json",
                    help='put datasets behind bearer tokens: a JSON object {"DATASET" or "*": ["TOKEN", ...]}; a page opened as /?token=TOKEN keeps it in a cookie')
    sv.add_argument("--cors-origin", action="append", metavar="ORIGIN",
                    help="an origin (e.g. https://viewer.example.org) whose pages may read this server from another site (repeatable)")

    r = sub.add_parser("render", help="render a view sample, or any view, of a store to PNG on the CPU")
    r.add_argument("store")
    which = r.add_mutually_exclusive_group(required=True)
    which.add_argument("--view", type=_view_arg, help="view id (a view sample), or a standard view of oriented data: "
                       "anterior, posterior, left, right, superior, inferior (rendered as --direction is)")
    which.add_argument("--direction", type=_triple(float), help="any view: direction X,Y,Z into the volume (needs --method)")
    r.add_argument("--up", type=_triple(float), help="with --direction: up vector X,Y,Z (default: +z, or +y near the z axis)")
    r.add_argument("--method", choices=METHODS, help="with --direction: lsi (emission_absorption), mm_slabs (mip, mop, minip), ortho3_axis or ortho3_view (any mode; store built with --ortho3)")
    r.add_argument("--slabs", type=int, default=DEFAULT_SLABS, help=f"lsi, mm_slabs: depth slabs per sample (default {DEFAULT_SLABS})")
    r.add_argument("--blend", type=int, default=DEFAULT_BLEND, help=f"lsi, mm_slabs: nearest samples blended, 1..3 (default {DEFAULT_BLEND})")
    r.add_argument("--slice-step", type=float, default=0.5, help="ortho3 methods: slice spacing in voxels (default 0.5)")
    r.add_argument("--image-px", type=int, help="with --direction: image size (default: the store's)")
    r.add_argument("--mode", required=True, help=", ".join(MODES))
    r.add_argument("--tf", default="grey_ramp", help=f"transfer-function JSON file or preset ({', '.join(TF_PRESETS)})")
    r.add_argument("--window", type=_pair, metavar="LO,HI",
                   help="grey modes (mip, minip, dsmip_simple, dsmip, lmip, average): intensity from a grey ramp over the data values LO..HI instead of the TF's opacity (the browser's window/level)")
    r.add_argument("--depth", default="ramp", help="depth function for dsmip modes: JSON file or preset (ramp, exponential)")
    r.add_argument("--lmip-threshold", type=float, default=RENDER["lmip_threshold"],
                   help=f"lmip: intensity threshold in [0, 1] (default {RENDER['lmip_threshold']})")
    r.add_argument("--lmip-prominence", type=float, default=RENDER["lmip_prominence"],
                   help=f"lmip: fall below the running peak that ends the search, in [0, 1] (default {RENDER['lmip_prominence']}; 0: the first step that does not rise)")
    r.add_argument("--integrator", choices=INTEGRATORS, default=RENDER["integrator"], help="emission_absorption: how a segment is integrated")
    r.add_argument("--dsmip-tf", choices=TF_FORMS, default=RENDER["dsmip_tf"], help="dsmip: search the TF knot list (exact) or its table")
    r.add_argument("--no-rls", action="store_true", help="read the LS-PRI even where the RLS-PRI gives the same image")
    r.add_argument("--exact-scalars", action="store_true", help="16-bit stores: render on the stored scalars, not on 256 levels (slower; each scalar otherwise moves by at most 1/510 of the value range)")
    r.add_argument("--out", required=True, help="PNG to write")
    return p


@contextlib.contextmanager
def _build_scheduler(a):
    """The build's Dask scheduler from --scheduler / --workers / --threads-per-worker /
    --memory-limit: (client or None, local threads, memory budget of a pass)."""
    budget = None
    if a.memory_limit is not None:
        from dask.utils import parse_bytes

        try:
            budget = int(parse_bytes(a.memory_limit))
        except (ValueError, TypeError):
            raise PixelrayError(f"--memory-limit {a.memory_limit!r} is not a size such as 1.5GiB or 800MB.")
        if budget < (64 << 20):
            raise PixelrayError(f"--memory-limit {a.memory_limit} is below 64 MiB.")
    for name in ("workers", "threads_per_worker"):
        v = getattr(a, name)
        if v is not None and not (1 <= v <= 1024):
            raise PixelrayError(f"--{name.replace('_', '-')} {v} must be 1..1024.")
    if a.scheduler and a.workers:
        raise PixelrayError("--scheduler and --workers are exclusive: use a running cluster or start a local one.")
    if not (a.scheduler or a.workers):
        yield None, a.threads_per_worker, budget
        return
    if not a.verbose:
        # Quiet by default, in this process and in the workers it starts.
        os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "error")
        os.environ.setdefault("DASK_DISTRIBUTED__LOGGING__DISTRIBUTED", "error")
    try:
        import distributed
    except ImportError:
        raise PixelrayError("--scheduler and --workers need the 'distributed' package (pip install distributed).")
    if not a.verbose:
        for name in ("distributed", "bokeh", "tornado"):
            logging.getLogger(name).setLevel(logging.ERROR)
    if a.scheduler:
        try:
            client = distributed.Client(a.scheduler, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise PixelrayError(f"--scheduler {a.scheduler}: no Dask scheduler answers there ({e}).")
        except MemoryError:
            raise PixelrayError(f"--scheduler {a.scheduler}: what answers there is not a Dask scheduler (it sent a message of absurd size).")
        except Exception as e:  # noqa: BLE001 - distributed's failures to reach or speak to a scheduler vary in type
            raise PixelrayError(f"--scheduler {a.scheduler}: cannot connect to a Dask scheduler there ({one_line(e)}).")
        with client:
            print(f"Dask dashboard: {client.dashboard_link}", file=sys.stderr)
            yield client, None, None
        return
    threads = a.threads_per_worker or max(1, (os.cpu_count() or 1) // a.workers)
    # The core's own thread pool in each worker gets the worker's threads, not every core.
    with distributed.LocalCluster(n_workers=a.workers, threads_per_worker=threads, processes=True, memory_limit=budget or "auto",
                                  dashboard_address=":0", silence_logs=logging.ERROR, env={"RAYON_NUM_THREADS": str(threads)}) as cluster, distributed.Client(cluster) as client:
        print(f"Dask dashboard: {client.dashboard_link}", file=sys.stderr)
        yield client, None, None


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a port number") from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port {port} must be 1..65535")
    return port


def _quality(text: str) -> float:
    from .precompute.quality import parse_quality

    try:
        return parse_quality(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"{e} (e.g. 45dB)") from None


def _cmd_build(a) -> int:
    from .precompute import build
    from .volume_io import open_volume

    src = open_volume(a.volume, dims=a.dims, dtype=a.dtype, spacing=a.spacing, endianness=a.endianness, dataset=a.dataset, value_range=a.value_range,
                      source_level=a.source_level)
    if a.epsilon is not None and (a.quality is not None or a.quality_tf):
        raise PixelrayError("--epsilon sets the error threshold itself: give it or --quality/--quality-tf, not both.")
    with _build_scheduler(a) as (sched, threads, budget):
        path = build(src, out=a.out, level=a.level, image_px=a.image_px, epsilon=a.epsilon, quality_db=a.quality, quality_tfs=a.quality_tf,
                     sampling=a.sampling, step_vox=a.step,
                     simplifier=a.simplifier, tile_px=a.tile_px, base=a.base, scalar_bits=a.scalar_bits, overwrite=a.overwrite,
                     scheduler=sched, progress=not a.no_progress and sys.stderr.isatty(), ortho3=a.ortho3, peaks=not a.no_peaks, exact_mm=a.exact_mm,
                     brick=a.brick, threads=threads, memory_budget_bytes=budget, base_epsilon=a.base_epsilon)
    print(f"store written: {path}")
    return 0


def _cmd_info(a) -> int:
    from .store import open_store
    from .store.writer import VIEW_ARRAYS
    from .precompute.quality import view_epsilons

    st = open_store(a.store)
    b, v, q = st.build_params, st.volume, st.quant
    print(f"store        {st.path}  ({st.meta['status']}, format {st.version})")
    print(f"volume       {v['source']}  dims {v['dims']}  spacing {v['spacing']}  {v['dtype']}  range {v['value_range']}")
    if v.get("orientation"):
        from .offsample import patient_letters

        print("orientation  " + "  ".join(f"{ax} → {patient_letters(d)}" for ax, d in zip("xyz", v["orientation"]["axes"]))
              + "  (views: --view anterior, posterior, left, right, superior, inferior)")
    ondemand = sum(1 for vw in st.views if vw.level < 0)
    print(f"views        {len(st.views) - ondemand} of {len(st.meta['views'])}  ({b['base']} level {b['level']}, {b['image_px']} px, tile {b['tile_px']} px)"
          + (f"  + {ondemand} on demand" if ondemand else ""))
    print(f"build        sampling {b['sampling']}  step {b['step_vox']} vox  simplifier {b['simplifier']}  epsilon {b['epsilon']}  peaks {'on' if b.get('peaks') else 'off'}"
          f"  mm {'exact' if b.get('exact_mm', True) else 'knots'}")
    cal = b.get("calibration")
    if isinstance(cal, dict):
        worst = min(cal["psnr_db"].items(), key=lambda kv: kv[1]) if cal.get("psnr_db") else None
        per_view = sorted(view_epsilons(cal).values())
        span = f" to {per_view[-1]:g}, per view" if per_view and per_view[-1] > per_view[0] else ""
        print(f"quality      target {cal['quality_db']:g} dB -> epsilon {cal['epsilon']:g}{span}"
              + (f"  (calibration: worst {worst[1]:.1f} dB under {worst[0]}, {cal['views']} views at {cal['image_px']} px"
                 f"{'' if cal['met'] else '; target not reached at the smallest epsilon'})" if worst else "  (nothing to calibrate)"))
    print(f"quantisation scalars {q.scalar_bits} bit  depth quantum {q.t_quantum:.5g}")
    if not st.views:
        return 0
    own = [vw for vw in st.views if vw.antipode_of is None]
    damaged = []
    for vw in own:
        try:
            vw._checked(VIEW_ARRAYS[st.version])
        except PixelrayError as e:
            damaged.append((vw.id, e))
    if damaged:
        print(f"DAMAGED      {len(damaged)} views fail the structural check (first: view {damaged[0][0]}: {damaged[0][1]})")
        print(f"             run `pixelray verify {st.path}` for the whole list")
        own = [vw for vw in own if vw.id not in {d[0] for d in damaged}]
        if not own:
            return 3
    sound = [vw for vw in st.views if vw.stored_id not in {d[0] for d in damaged}]
    sizes = [sum(vw.stored_bytes().values()) for vw in own]
    mm = [vw.stored_bytes().get("mm", 0) for vw in own]
    print(f"bytes/view   mean {np.mean(sizes):,.0f}  min {min(sizes):,}  max {max(sizes):,}  total {sum(sizes):,}"
          + (f"  ({len(st.views) - len(own)} views derived from their antipodes)" if len(own) < len(st.views) else ""))
    print(f"MM-PRI       {np.mean(mm) / b['image_px'] ** 2:.3f} bytes/pixel")
    if st.version >= 4:
        base = [vw.stored_bytes() for vw in own]
        share = np.mean([sum(v for k, v in d.items() if k.startswith("ls_") and not k.startswith("ls_refine")) + d.get("mm", 0) for d in base])
        print(f"base layer   epsilon {b.get('base_epsilon', 0):g}  {share:,.0f} bytes/view with the MM-PRI"
              f" ({share / max(1.0, float(np.mean(sizes))):.0%} of a view: what a client shows first)")
    layers = ("ls_counts", "ls_refine_counts") if st.version >= 4 else ("ls_counts",)
    counts = np.concatenate([sum(vw._group[a][...].astype(np.int64) for a in layers).ravel() for vw in sound[:12]])
    hit = counts[counts > 0]
    if hit.size:
        edges = [1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024, 1 << 30]
        hist, _ = np.histogram(hit, bins=edges)
        print(f"knots/pixel  mean {hit.mean():.1f} over rays that hit (first {min(len(sound), 12)} views)")
        for lo, hi, n in zip(edges[:-1], edges[1:], hist):
            if n:
                label = f"{lo}-{hi - 1}" if hi < (1 << 30) else f"{lo}+"
                print(f"  {label:>9}  {'#' * max(1, int(40 * n / hist.max()))} {n}")
    return 3 if damaged else 0


def _cmd_verify(a) -> int:
    from .store.verify import repair, verify_store
    from .store.writer import read_source

    progress = None
    with contextlib.ExitStack() as stack:
        if not a.no_progress and sys.stderr.isatty():
            from rich.progress import Progress

            bar = stack.enter_context(Progress(transient=True))
            task = bar.add_task("verifying views", total=None)

            def progress(done: int, total: int) -> None:
                bar.update(task, completed=done, total=total)
        rep = verify_store(a.store, progress)
    for line in rep.lines():
        print(line)
    damaged = sorted(k for k in rep.damage if isinstance(k, int))
    print(f"{rep.path}: {rep.checked} views checked, {len(damaged)} damaged"
          + (f", {len(rep.missing)} {'missing' if rep.complete else 'not built yet'}" if rep.missing else "")
          + (f", {rep.unlisted} without a manifest (built by an older pixelray: decoded, not listed)" if rep.unlisted else "")
          + (": no damage found." if rep.ok else "."))
    if rep.ok:
        return 0
    if not a.repair:
        print(f"Run `pixelray verify {rep.path} --repair`, then the store's build command again, to rebuild what is damaged or missing.")
        return 3
    views, others = repair(rep)
    src = (read_source(rep.path) or {}).get("path", "SOURCE")
    print(f"set aside in {rep.path}/.damaged/: {len(views)} views" + (f" and {', '.join(others)}" if others else "")
          + f". Run its build again to recompute them: pixelray build {src} --out {rep.path} (with the options it was built with).")
    return 0


def _cmd_serve(a) -> int:
    from .server import find_stores, serve

    find_stores(a.root)  # a bad path is a sentence, before uvicorn starts
    throttle = None
    if a.throttle:
        try:
            mbit, lat = (float(v) for v in a.throttle.split(","))
        except ValueError:
            raise PixelrayError(f"--throttle {a.throttle!r}: expected MBIT,LATENCY_MS such as 50,40.")
        if not (mbit > 0 and lat >= 0):
            raise PixelrayError("--throttle needs a bandwidth > 0 and a latency ≥ 0.")
        throttle = (mbit, lat)
    volumes = _serve_volumes(a.volume, find_stores(a.root))
    if a.compute_workers is not None:
        if not volumes:
            raise PixelrayError("--compute-workers goes with --volume (on-demand view samples).")
        if not (1 <= a.compute_workers <= 1024):
            raise PixelrayError(f"--compute-workers {a.compute_workers} must be 1..1024.")
    if not (1 <= a.workers <= 256):
        raise PixelrayError(f"--workers {a.workers} must be 1..256.")
    for origin in a.cors_origin or []:
        if origin != "*" and not (origin.startswith(("http://", "https://")) and "/" not in origin.split("://", 1)[1]):
            raise PixelrayError(f"--cors-origin {origin!r}: an origin is a scheme and a host, such as https://viewer.example.org (no path).")
    return serve(a.root, host=a.host, port=a.port, throttle=throttle, volumes=volumes, compute_workers=a.compute_workers, workers=a.workers,
                 allow_hosts=a.allow_host, cors_origins=a.cors_origin, token_file=a.token_file)


def _serve_volumes(given: list[str] | None, stores: dict) -> dict[str, str | None]:
    """`--volume` options as store name → source path (None: the one the store records)."""
    out: dict[str, str | None] = {}
    for g in given or []:
        if g == "":
            out.update({n: None for n in stores})
            continue
        name, eq, path = g.partition("=")
        if eq and name in stores:
            out[name] = path
        elif len(stores) == 1:
            out[next(iter(stores))] = g
        else:
            raise PixelrayError(f"--volume {g}: say which store it is for, as NAME=SOURCE (stores: {', '.join(stores)}).")
    return out


def _view_arg(s: str) -> int | str:
    """`--view`: a view id, or the name of a standard view (checked against the store later)."""
    try:
        return int(s)
    except ValueError:
        if s in STANDARD_VIEWS:
            return s
        raise argparse.ArgumentTypeError(f"'{s}' is neither a view id nor one of {', '.join(STANDARD_VIEWS)}") from None


def _window_tf(a):
    """`--window LO,HI` in data units as the grey ramp TF (grey modes only)."""
    from .store import open_store
    from .tf import GREY_MODES, window_tf

    if a.mode not in GREY_MODES:
        raise PixelrayError(f"--window is for the grey modes ({', '.join(GREY_MODES)}), not {a.mode}; {a.mode} takes its colours from --tf.")
    if not all(math.isfinite(v) for v in a.window):
        raise PixelrayError(f"--window {a.window[0]:g},{a.window[1]:g}: both ends must be finite numbers (data units).")
    vlo, vhi = open_store(a.store).volume["value_range"]
    span = (vhi - vlo) or 1.0
    lo, hi = ((v - vlo) / span for v in a.window)
    if not lo < hi:
        raise PixelrayError(f"--window {a.window[0]:g},{a.window[1]:g}: the low end must be below the high end.")
    return window_tf(min(max(lo, 0.0), 1.0 - 1.0 / 4096), min(max(hi, 1.0 / 4096), 1.0))


def _cmd_render(a) -> int:
    from .render import background, render, write_png

    if a.window is not None:
        a.tf = _window_tf(a)
    mirror = False
    if isinstance(a.view, str):
        from .offsample import default_method, standard_view
        from .store import open_store

        if a.up is not None:
            raise PixelrayError(f"--up does not go with --view {a.view}: a standard view has its own up vector.")
        st = open_store(a.store)
        a.direction, a.up, mirror = standard_view(st, a.view)
        if a.method is None:
            a.method = default_method(st, a.mode)
        if a.method is None:
            raise PixelrayError(f"--view {a.view} renders {a.mode} from the orthogonal LS-PRIs, which this store lacks (build --ortho3).")
    if a.direction is not None:
        if a.method is None:
            raise PixelrayError("--direction needs --method (lsi, mm_slabs, ortho3_axis or ortho3_view).")
        from .offsample import render_view

        img = render_view(a.store, direction=a.direction, up=a.up, method=a.method, mode=a.mode, tf=a.tf, image_px=a.image_px, slabs=a.slabs,
                          blend=a.blend, step_vox=a.slice_step, depth=a.depth, lmip_threshold=a.lmip_threshold,
                          lmip_prominence=a.lmip_prominence, integrator=a.integrator, exact_scalars=a.exact_scalars)
        if mirror:
            img = np.ascontiguousarray(img[:, ::-1])
    else:
        if a.method or a.up or a.image_px is not None:
            raise PixelrayError("--method, --up and --image-px go with --direction, not --view.")
        img = render(a.store, a.view, mode=a.mode, tf=a.tf, depth=a.depth, lmip_threshold=a.lmip_threshold, lmip_prominence=a.lmip_prominence,
                     integrator=a.integrator, dsmip_tf=a.dsmip_tf, use_rls=not a.no_rls,
                     exact_scalars=a.exact_scalars)
    out = write_png(a.out, img, bg=background(a.mode))
    print(f"image written: {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    if hasattr(signal, "SIGPIPE") and argv is None:
        # `pixelray info STORE | head` ends quietly, like any Unix tool.
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    a = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if a.verbose else logging.WARNING, format="%(message)s")
    warnings.simplefilter("default")
    warnings.formatwarning = lambda msg, cat, *args, **kw: f"pixelray: warning: {msg}\n"
    try:
        return {"build": _cmd_build, "info": _cmd_info, "render": _cmd_render, "serve": _cmd_serve, "verify": _cmd_verify}[a.cmd](a)
    except PixelrayError as e:
        print(f"pixelray: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("pixelray: interrupted; run the same command again to resume.", file=sys.stderr)
        return 130
    except MemoryError:
        print("pixelray: error: out of memory (try a smaller --image-px, fewer --workers or a --memory-limit).", file=sys.stderr)
        return 2
    except Exception as e:  # noqa: BLE001 - the one boundary for bugs: a sentence, the traceback only under --debug
        if a.debug:
            traceback.print_exc()
        print(f"pixelray: internal error: {type(e).__name__}: {e}\n"
              f"This is a bug in pixelray; please report it with the command{'' if a.debug else ' and the output of the same command with --debug'}.",
              file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
