import json
import subprocess
import sys

import numpy as np
import pytest
import zarr

import pixelray
from pixelray import _core
from conftest import tree_digest
import importlib

build_mod = importlib.import_module("pixelray.precompute.build")


def small_build(src, out, **kw):
    args = dict(out=out, level=1, image_px=32, epsilon=0.01, tile_px=16, progress=False)
    args.update(kw)
    return pixelray.build(src, **args)


def test_store_is_stock_zarr_with_checksums(blob_npy, tmp_path):
    p = small_build(blob_npy, tmp_path / "s.pri")
    g = zarr.open_group(str(p), mode="r")
    meta = g.attrs["pixelray"]
    assert meta["format_version"] == 5 and meta["status"] == "complete"
    assert len(meta["views"]) == 42
    assert [v["id"] for v in meta["views"]] == list(range(42))
    assert [v["level"] for v in meta["views"]][:12] == [0] * 12
    mm = g["views/000000/mm"]
    assert mm.shape == (32, 32, 2) and mm.dtype == np.uint16  # float source: 16-bit scalars
    a = json.loads((p / "views" / "000000" / "mm" / "zarr.json").read_text())
    codecs = json.dumps(a["codecs"])
    assert "sharding_indexed" in codecs and "crc32c" in codecs and "zstd" in codecs
    assert "float16" not in (p / "views" / "000000" / "ls_t" / "zarr.json").read_text()


def test_a_store_holds_one_view_of_each_antipodal_pair(blob_npy, tmp_path):
    """Format 3: a view whose antipode comes earlier is listed with `antipode_of` and has no
    group; it reads as that view mirrored left to right, each ray's spline reversed."""
    p = small_build(blob_npy, tmp_path / "s.pri")
    st = pixelray.open_store(p)
    listed = {v["id"]: v for v in st.meta["views"]}
    derived = [v for v in listed.values() if "antipode_of" in v]
    assert len(derived) == 21 and len(st.views) == 42 and st.meta["summary"]["stored_views"] == 21
    for v in derived:
        j = v["antipode_of"]
        assert j < v["id"] and "antipode_of" not in listed[j] and listed[j]["level"] == v["level"]
        np.testing.assert_allclose(v["direction"], -np.asarray(listed[j]["direction"]), atol=1e-12)
        np.testing.assert_allclose(v["up"], listed[j]["up"], atol=1e-12)
    groups = {int(x.name) for x in (p / "views").iterdir() if x.is_dir()}
    assert groups == set(listed) - {v["id"] for v in derived}
    depth = np.float32(st.camera_params["depth"])
    for v in derived[:4]:
        a, b = st.view(v["id"]), st.view(v["antipode_of"])
        assert a.antipode_of == b.id and a.stored_bytes() == b.stored_bytes()
        np.testing.assert_array_equal(a.mm(), b.mm()[:, ::-1])
        assert np.array_equal(a.ls()[0], b.ls()[0][:, ::-1])
        for ix, iy in ((0, 0), (5, 17), (31, 9), (16, 16)):
            k, want = a.pixel_knots(ix, iy), b.pixel_knots(31 - ix, iy)[::-1]
            np.testing.assert_array_equal(k[:, 1], want[:, 1])
            np.testing.assert_allclose(k[:, 0], depth - want[:, 0], atol=1e-5)
            assert np.all(np.diff(k[:, 0]) >= 0)
    # The tetrahedron has no antipodal pairs, and a build may store every view.
    tet = pixelray.open_store(small_build(blob_npy, tmp_path / "t.pri", base="tetrahedron", level=0))
    assert all(v.antipode_of is None for v in tet.views) and len(tet.views) == 4
    full = pixelray.open_store(small_build(blob_npy, tmp_path / "f.pri", antipodes=False))
    assert all(v.antipode_of is None for v in full.views) and full.meta["summary"]["stored_views"] == 42
    assert full.meta["summary"]["stored_bytes"] > 1.8 * st.meta["summary"]["stored_bytes"]


@pytest.mark.parametrize("shape,chunks,shards,dtype", [
    ((37, 45, 2), (16, 16, 2), (48, 48, 2), "u1"),   # edge chunks, padded shard
    ((300_001,), (65536,), (327_680,), "<u2"),       # knots: a partial last chunk
    ((70_000,), (65536,), (131_072,), ">u4"),        # big-endian input is stored little-endian
    ((65,), (65,), None, "<u8"),                      # unsharded, one chunk
    ((40, 40), (8, 8), (40, 40), "<u2"),              # empty inner chunks are not stored
])
def test_write_array_equals_zarr_python(tmp_path, shape, chunks, shards, dtype):
    """The view writer's synchronous encoder writes what zarr-python writes: the same metadata,
    the same chunk files (empty chunks left out), the same values read back by stock zarr."""
    from pixelray.store.shards import write_array
    from zarr.codecs import Crc32cCodec, ZstdCodec
    rng = np.random.default_rng(len(shape))
    a = (rng.integers(0, 7, shape) * (rng.random(shape) < 0.3)).astype(dtype)
    if len(shape) == 2:
        a[:24] = 0  # whole inner chunks of fill value
    write_array(tmp_path / "ours", a, chunks=chunks, shards=shards, zstd_level=1, dimension_names=[f"d{i}" for i in range(a.ndim)])
    ref = zarr.create_array(str(tmp_path / "ref"), data=a, chunks=chunks, shards=shards, fill_value=0,
                            compressors=[ZstdCodec(level=1), Crc32cCodec()], dimension_names=[f"d{i}" for i in range(a.ndim)])
    ours = zarr.open_array(str(tmp_path / "ours"), mode="r")
    assert ours.metadata.to_dict() == ref.metadata.to_dict()
    np.testing.assert_array_equal(ours[...], a)
    # The synchronous reader reads both back, zarr-python's too.
    from pixelray.store.shards import read_array
    for d in ("ours", "ref"):
        got = read_array(tmp_path / d)
        assert got.dtype == ours.dtype and got.shape == a.shape
        np.testing.assert_array_equal(got, a)
    files = lambda d: sorted(str(f.relative_to(d)) for f in d.rglob("*") if f.is_file())  # noqa: E731
    assert files(tmp_path / "ours") == files(tmp_path / "ref")
    if shards is not None:
        # The same inner chunks are stored: the indexes agree on which are empty.
        for f in files(tmp_path / "ours"):
            if f.startswith("c"):
                n = int(np.prod([s // c for s, c in zip(shards, chunks)]))
                idx = lambda d: np.frombuffer((d / f).read_bytes()[-(16 * n + 4):-4], "<u8").reshape(n, 2)  # noqa: E731
                assert np.array_equal(idx(tmp_path / "ours")[:, 1] == 2**64 - 1, idx(tmp_path / "ref")[:, 1] == 2**64 - 1)


@pytest.mark.parametrize("row_shape,chunks,shards", [((), (1000,), (4000,)), ((7,), (3, 7), None), ((), (1000,), None)])
def test_an_array_appended_row_by_row_reads_as_written_whole(tmp_path, row_shape, chunks, shards):
    """`AppendArray` stores each block as it fills and reads back as the array written whole."""
    from pixelray.store.shards import AppendArray
    from zarr.codecs import Crc32cCodec, ZstdCodec
    rng = np.random.default_rng(3)
    dims = [f"d{i}" for i in range(1 + len(row_shape))]
    a = AppendArray(tmp_path / "ours", "<u2", row_shape=row_shape, chunks=chunks, shards=shards, zstd_level=1, dimension_names=dims)
    got = []
    for n in (0, 5, 1, 2999, 4000, 1, 0, 9002, 17):
        rows = (rng.integers(0, 9, (n, *row_shape)) * (rng.random((n, *row_shape)) < 0.5)).astype("<u2")
        a.append(rows)
        got.append(rows)
    a.close()
    whole = np.concatenate(got)
    ours = zarr.open_array(str(tmp_path / "ours"), mode="r")
    np.testing.assert_array_equal(ours[...], whole)
    ref = zarr.create_array(str(tmp_path / "ref"), data=whole, chunks=chunks, shards=shards, fill_value=0,
                            compressors=[ZstdCodec(level=1), Crc32cCodec()], dimension_names=dims)
    assert ours.metadata.to_dict() == ref.metadata.to_dict()
    empty = AppendArray(tmp_path / "empty", "u1", row_shape=row_shape, chunks=chunks, shards=shards, zstd_level=1, dimension_names=dims)
    empty.close()
    assert zarr.open_array(str(tmp_path / "empty"), mode="r").shape == (0, *row_shape)


def test_knot_scalars_are_rounded_to_a_step_below_an_eighth_of_epsilon():
    """A knot's scalar code is a multiple of the largest power of two at most ε / 8 of the value
    range (store/format.py `knot_step_for`); the MM-PRI's codes are not rounded."""
    from pixelray.store.format import Quantiser, knot_step_for

    assert [knot_step_for(16, e) for e in (0.0025, 0.005, 0.01, 0.0237, 0.1)] == [16, 32, 64, 128, 512]
    assert [knot_step_for(8, e) for e in (0.0025, 0.01, 0.06, 0.1)] == [1, 1, 1, 2]
    for e in (0.0025, 0.005, 0.01, 0.0237, 0.1):
        assert knot_step_for(16, e) <= e * 65535 / 8 < 2 * knot_step_for(16, e)
    q = Quantiser(16, 0.1, "<u2", 64)
    s = np.random.default_rng(3).random(100_000).astype(np.float32)
    c = q.encode_knot_s(s)
    assert np.all((c % 64 == 0) | (c == 65535)) and np.abs(q.decode_s(c) - s).max() <= 32 / 65535 + 1e-7
    np.testing.assert_array_equal(q.encode_knot_s(q.decode_s(c)), c)  # a rounded code rounds to itself
    mm = np.stack([s[:500], s[500:1000]], axis=-1).reshape(-1, 2)
    np.testing.assert_array_equal(q.encode_mm(mm), Quantiser(16, 0.1, "<u2").encode_mm(mm))
    with pytest.raises(ValueError, match="power of two"):
        Quantiser(16, 0.1, "<u2", 48)


def test_decoded_views_match_the_core_within_quantisation(blob_npy, tmp_path):
    st = pixelray.open_store(small_build(blob_npy, tmp_path / "s.pri"))
    vol = pixelray.open_volume(blob_npy)
    from pixelray.volume_io import load_normalised

    core_vol = _core.Volume(load_normalised(vol), vol.spacing)
    v = st.view(8)  # a view with a group of its own (view 7 is derived from view 4)
    assert v.antipode_of is None
    ref = _core.cast_view(core_vol, list(v.direction), list(v.up), image_px=32, epsilon=0.01, tile_px=16)
    mm = v.mm()
    empty = ~(ref["mm"][..., 0] <= ref["mm"][..., 1])
    assert np.isnan(mm[empty]).all() and not np.isnan(mm[~empty]).any()
    q = 1 / 65535
    assert np.abs(mm[~empty] - ref["mm"][~empty]).max() <= q
    counts, knots = v.ls()
    np.testing.assert_array_equal(counts, ref["ls_counts"])
    # Scalars are quantised on [0, 1]; a free-endpoint knot a hair outside is clipped. A knot's
    # code is a multiple of the knot step (the largest power of two at most ε / 8 of the range:
    # 64 codes at ε 0.01), within half a step and the build's own half code of the cast's.
    k = st.quant.knot_step
    assert k == 64 and st.meta["quantisation"]["knot_scalar_step"] == 64
    codes = np.rint(knots[:, 1].astype(np.float64) * 65535).astype(np.int64)
    assert np.all((codes % k == 0) | (codes == 65535))
    assert np.abs(knots[:, 1] - np.clip(ref["ls_knots"][:, 1], 0, 1)).max() <= (k / 2 + 0.5) * q + 1e-7
    tq = st.quant.t_quantum
    assert np.abs(knots[:, 0] - ref["ls_knots"][:, 0]).max() <= 0.5 * tq + 1e-4
    # Format 2 holds no RLS-PRI: it is derived from the stored LS-PRI, the cast's one of the
    # decoded knots, and gives the images the LS-PRI gives where renders read it.
    assert not any(n.startswith("rls") for n in v.stored_bytes())
    c, k, rs = v.rls()
    assert rs.shape[0] == k.shape[0] == c.sum() and 100 < k.shape[0] < 2 * knots.shape[0]
    assert abs(int(c.sum()) - int(ref["rls_counts"].sum())) < 0.2 * ref["rls_counts"].sum()
    sample, tf = v.sample(), pixelray.TransferFunction.load("ct_bone")
    for mode in ("lmip", "dsmip"):
        np.testing.assert_array_equal(sample.render(mode, tf.core), sample.render(mode, tf.core, use_rls=False))
    # One pixel's knots from its tile alone (ls_tile_offsets) are those of the whole decode.
    order = _core.tile_order(32, 16)
    in_order = counts.ravel()[order].astype(np.int64)
    starts = np.zeros(counts.size, np.int64)
    starts[order] = np.cumsum(in_order) - in_order
    for iy, ix in [(16, 16), (0, 0), (31, 31), (5, 20), (20, 5)]:
        p = iy * 32 + ix
        np.testing.assert_array_equal(v.pixel_knots(ix, iy), knots[starts[p]:starts[p] + counts[iy, ix]])
    with pytest.raises(pixelray.PixelrayError, match="outside the 32² view"):
        v.pixel_knots(32, 0)


def test_one_pixel_is_read_from_its_tile_even_at_the_cut_edge(blob_npy, tmp_path):
    # 40 px in tiles of 16: the last tile column and row are 8 px wide.
    v = pixelray.open_store(small_build(blob_npy, tmp_path / "e.pri", image_px=40, level=0)).views[3]
    counts, knots = v.ls()
    order = _core.tile_order(40, 16)
    in_order = counts.ravel()[order].astype(np.int64)
    starts = np.zeros(counts.size, np.int64)
    starts[order] = np.cumsum(in_order) - in_order
    for iy in range(40):
        for ix in range(0, 40, 3):
            p = iy * 40 + ix
            np.testing.assert_array_equal(v.pixel_knots(ix, iy), knots[starts[p]:starts[p] + counts[iy, ix]])


def test_exact_mm_builds_hold_the_field_extrema_and_say_so(blob_npy, tmp_path):
    # The default MM-PRI is the knots' min and max; --exact-mm the trilinear field's extrema,
    # which enclose the knots' (every knot is a point of the field) and reach past them.
    knots = pixelray.open_store(small_build(blob_npy, tmp_path / "k.pri"))
    exact = pixelray.open_store(small_build(blob_npy, tmp_path / "e.pri", exact_mm=True))
    assert knots.build_params["exact_mm"] is False and exact.build_params["exact_mm"] is True
    wider = 0
    for vid in (0, 7, 30):
        k, e = knots.view(vid).mm(), exact.view(vid).mm()
        hit = ~np.isnan(k[..., 0])
        np.testing.assert_array_equal(hit, ~np.isnan(e[..., 0]))
        q = 1 / 65535
        assert (e[hit][:, 0] <= k[hit][:, 0] + q).all() and (e[hit][:, 1] >= k[hit][:, 1] - q).all()
        wider += int(((e[hit][:, 1] > k[hit][:, 1] + q) | (e[hit][:, 0] < k[hit][:, 0] - q)).sum())
    assert wider > 0, "the exact extrema never reach past the knots'"


def test_builds_are_deterministic(blob_npy, tmp_path):
    a = small_build(blob_npy, tmp_path / "a.pri")
    b = small_build(blob_npy, tmp_path / "b.pri")
    for r in (a, b):  # the timings are the only run-dependent fields
        meta = json.loads((r / "zarr.json").read_text())
        stages = meta["attributes"]["pixelray"]["summary"].pop("last_build_stage_seconds")
        assert {"read", "normalise", "cast", "pack", "merge", "encode", "write"} <= set(stages) and all(v >= 0 for v in stages.values())
        meta["attributes"]["pixelray"]["summary"].pop("last_build_seconds")
        (r / "zarr.json").write_text(json.dumps(meta))
    assert tree_digest(a) == tree_digest(b)


def test_interrupted_build_resumes(blob_npy, tmp_path, monkeypatch):
    out = tmp_path / "r.pri"
    real = build_mod._write_view
    calls = []

    def flaky(req, tiles, writer=None):
        if len(calls) >= 5:
            raise KeyboardInterrupt
        calls.append(req.view_id)
        return real(req, tiles, writer)

    monkeypatch.setattr(build_mod, "_write_view", flaky)
    with pytest.raises(KeyboardInterrupt):
        small_build(blob_npy, out)
    st = pixelray.open_store(out)
    assert not st.complete and 0 < len(st.views) < 42
    for v in st.views:  # every view that is there is whole
        assert v.mm().shape == (32, 32, 2) and v.ls()[1].shape[1] == 2
    done = {v.id for v in st.views}
    monkeypatch.setattr(build_mod, "_write_view", real)
    seen = []
    monkeypatch.setattr(build_mod, "_write_view", lambda req, tiles, writer=None: (seen.append(req.view_id), real(req, tiles, writer))[1])
    small_build(blob_npy, out)
    assert not (set(seen) & done), "finished views were built again"
    st = pixelray.open_store(out)
    assert st.complete and len(st.views) == 42
    assert not (out / ".partial").exists()
    ref = small_build(blob_npy, tmp_path / "ref.pri")
    assert tree_digest(out / "views") == tree_digest(ref / "views")


def test_incompatible_existing_store_is_refused(blob_npy, tmp_path):
    out = small_build(blob_npy, tmp_path / "s.pri")
    with pytest.raises(pixelray.PixelrayError, match="different build settings"):
        small_build(blob_npy, out, epsilon=0.02)
    small_build(blob_npy, out, epsilon=0.02, overwrite=True)
    assert pixelray.open_store(out).build_params["epsilon"] == 0.02
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "x.txt").write_text("keep me")
    with pytest.raises(pixelray.PixelrayError, match="not a pixelray store"):
        small_build(blob_npy, tmp_path / "junk")
    with pytest.raises(pixelray.PixelrayError, match="refusing to delete"):
        small_build(blob_npy, tmp_path / "junk", overwrite=True)
    assert (tmp_path / "junk" / "x.txt").exists()


@pytest.mark.parametrize("kw,match", [
    (dict(level=9), "level"), (dict(epsilon=-1), "epsilon"), (dict(sampling="cubic"), "sampling"),
    (dict(image_px=3), "image size"), (dict(simplifier="zip"), "simplifier"), (dict(step_vox=0), "step"),
])
def test_bad_build_parameters(blob_npy, tmp_path, kw, match):
    with pytest.raises(pixelray.PixelrayError, match=match):
        small_build(blob_npy, tmp_path / "x.pri", **kw)
    assert not (tmp_path / "x.pri").exists()


def test_corrupt_chunk_is_detected(blob_npy, tmp_path):
    out = small_build(blob_npy, tmp_path / "s.pri")
    shard = next((out / "views" / "000000" / "mm").rglob("c/*/*/*"))
    b = bytearray(shard.read_bytes())
    b[len(b) // 3] ^= 0xFF
    shard.write_bytes(bytes(b))
    # View 3 is view 0's antipode, read from the same group.
    for vid in (0, 3):
        with pytest.raises(pixelray.PixelrayError, match="checksum mismatch"):
            pixelray.open_store(out).view(vid).mm()


def test_the_reader_refuses_damaged_shards_and_reads_other_layouts_through_zarr(tmp_path):
    from pixelray.store.shards import ChunkError, read_array, write_array
    a = np.arange(300_000, dtype="<u2")
    write_array(tmp_path / "a", a, chunks=(65536,), shards=(327_680,), zstd_level=1, dimension_names=["knot"])
    shard = tmp_path / "a" / "c" / "0"
    body = shard.read_bytes()
    shard.write_bytes(body[:-30])  # the index cut short
    with pytest.raises(ChunkError, match="checksum"):
        read_array(tmp_path / "a")
    shard.write_bytes(body[:20])  # too short for its index
    with pytest.raises(ChunkError, match="cannot hold its index"):
        read_array(tmp_path / "a")
    shard.unlink()  # a missing shard is fill value, as Zarr defines it
    assert not read_array(tmp_path / "a").any()
    # A layout the writer does not make (gzip) is read by zarr-python.
    from zarr.codecs import GzipCodec
    zarr.create_array(str(tmp_path / "g"), data=a, chunks=(65536,), compressors=[GzipCodec()])
    np.testing.assert_array_equal(read_array(tmp_path / "g"), a)


def test_build_on_a_distributed_cluster(blob_npy, tmp_path):
    """Worker processes reopen the volume and the store by path; the store equals a local build."""
    import distributed
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        remote = small_build(blob_npy, tmp_path / "remote.pri", scheduler=client)
    local = small_build(blob_npy, tmp_path / "local.pri")
    assert pixelray.open_store(remote).complete
    assert tree_digest(remote / "views") == tree_digest(local / "views")


from hypothesis import given, settings, strategies as hs  # noqa: E402


@settings(max_examples=30, deadline=None, derandomize=True, database=None)
@given(shape=hs.lists(hs.integers(1, 40), min_size=1, max_size=3), chunk=hs.integers(1, 16), blocks=hs.integers(1, 3),
       dtype=hs.sampled_from(["u1", "<u2", "<u4", ">u2"]), density=hs.floats(0, 1), sharded=hs.booleans())
def test_write_array_reads_back_for_any_shape(tmp_path_factory, shape, chunk, blocks, dtype, density, sharded):
    """Property (Hypothesis, shrinking): whatever the shape, chunking and sparsity, stock zarr
    reads back what `write_array` wrote, with zarr-python's own metadata."""
    from pixelray.store.shards import write_array
    d = tmp_path_factory.mktemp("prop")
    rng = np.random.default_rng(len(shape) * 1000 + chunk)
    a = (rng.integers(0, 200, shape) * (rng.random(shape) < density)).astype(dtype)
    chunks = tuple(min(chunk, s) for s in shape)
    shards = tuple(c * blocks for c in chunks) if sharded else None
    write_array(d / "a", a, chunks=chunks, shards=shards, zstd_level=1, dimension_names=[f"d{i}" for i in range(a.ndim)])
    got = zarr.open_array(str(d / "a"), mode="r")
    np.testing.assert_array_equal(got[...], a)
    assert got.dtype == a.dtype.newbyteorder("<") if a.dtype.itemsize > 1 else got.dtype == a.dtype
    from pixelray.store.shards import read_array
    np.testing.assert_array_equal(read_array(d / "a"), a)


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(values=hs.lists(hs.floats(-0.5, 1.5, allow_nan=False), max_size=200), bits=hs.sampled_from([8, 16]))
def test_scalar_codes_round_trip_within_half_a_code(values, bits):
    """Property: a scalar's code decodes to within half a code of the clamped scalar, and
    re-encodes to the same code."""
    from pixelray.store.format import Quantiser
    q = Quantiser(bits, 0.1, "<u2")
    s = np.asarray(values, np.float32)
    c = q.encode_s(s)
    back = q.decode_s(c)
    assert np.all(np.abs(back - np.clip(s, 0, 1)) <= 0.5 / q.s_max + 1e-7)
    assert np.array_equal(q.encode_s(back), c)


def test_a_view_decoded_from_its_codes_renders_as_from_its_decoded_knots(blob_npy, tmp_path):
    """`View.sample()` decodes the knots from their codes in the core (`ViewSample.from_codes`):
    the same sample as one made of the knots `View.ls()` / `View.rls()` decode, in every mode."""
    from pixelray import _core
    from pixelray.registry import MODES
    from pixelray.tf import TransferFunction
    st = pixelray.open_store(small_build(blob_npy, tmp_path / "s.pri"))
    v = st.view(2)
    lc, lk = v.ls()
    rc, rk, rs = v.rls()
    plain = _core.ViewSample(v.mm(), ls_counts=lc, ls_knots=lk, rls_counts=rc, rls_knots=rk, rls_run_start=rs.astype(np.uint8),
                             tile_px=st.tile_px, diameter=float(st.camera_params["depth"]), levels=1 << st.quant.scalar_bits)
    tf = TransferFunction.load("hot")
    for mode in MODES:
        a, b = v.sample().render(mode, tf.core), plain.render(mode, tf.core)
        assert (a[..., 3] > 0).any() and np.array_equal(a, b), mode
    with pytest.raises(ValueError, match="counts must have shape"):
        _core.ViewSample.from_codes(v.mm(), ls=(lc[:-1], np.zeros(0, np.uint16), np.zeros(0, np.uint8)), tile_px=st.tile_px, diameter=1.0,
                                    quantum=st.quant.t_quantum, scalar_bits=16)
    with pytest.raises(ValueError, match="uint16 or uint32"):
        _core.ViewSample.from_codes(v.mm(), ls=(lc, np.zeros(len(lk), np.float32), np.zeros(len(lk), np.uint16)), tile_px=st.tile_px,
                                    diameter=1.0, quantum=st.quant.t_quantum, scalar_bits=16)


def test_a_forked_child_reads_and_renders_views_with_its_own_threads(blob_npy, tmp_path):
    # A worker forked after the parent read and rendered a view (the threads of its reader
    # and of the core's parallel loops do not survive the fork) reads and renders as well.
    import multiprocessing as mp
    st = pixelray.open_store(small_build(blob_npy, tmp_path / "s.pri"))
    want = _read_and_render(str(st.path), 1)
    ctx = mp.get_context("fork")
    with ctx.Pool(1) as pool:
        # Without its own threads the child would wait for ever: a minute is a failure.
        got = pool.apply_async(_read_and_render, (str(st.path), 1)).get(timeout=60)
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)


def _read_and_render(path, view):
    from pixelray.tf import TransferFunction
    v = pixelray.open_store(path).view(view)
    return v.mm(), v.sample().render("emission_absorption", TransferFunction.load("hot").core)


def test_chunks_decode_in_place_and_the_bad_ones_are_named():
    import numcodecs
    z = numcodecs.Zstd(level=3)
    a = np.arange(1000, dtype=np.uint16).view(np.uint8)
    b = np.arange(500, dtype=np.uint8)[::-1].copy()
    dest = np.zeros(2000 + 500 + 100 + 20, np.uint8)
    frames = [z.encode(a), z.encode(b), b"not a zstd frame", z.encode(b[:10])]
    places = [(0, 0, 2000), (0, 2000, 500), (0, 2500, 100), (0, 2600, 20)]
    # Not one frame of exactly its place's bytes: the garbage and the one too short.
    assert _core.zstd_decode_into(frames, [dest], places) == [2, 3]
    np.testing.assert_array_equal(dest[:2000], a)
    np.testing.assert_array_equal(dest[2000:2500], b)
    for bad in ([(0, 0, 2000), (0, 1999, 500)], [(0, 2600, 100)], [(1, 0, 10)]):
        with pytest.raises(ValueError):
            _core.zstd_decode_into(frames[:len(bad)], [dest], bad)


def test_a_format_1_store_is_still_read(blob_npy, tmp_path):
    """Format 1 stored an RLS-PRI beside the LS-PRI: such a store still opens, `View.rls()`
    reads its stored copy, and its views render as a format-2 store's do."""
    from pixelray.store.writer import StoreWriter
    from pixelray.volume_io import load_normalised

    p = small_build(blob_npy, tmp_path / "s.pri", level=0, antipodes=False)
    root = json.loads((p / "zarr.json").read_text())
    root["attributes"]["pixelray"]["format_version"] = 1
    # Format 1 knew no knot step: its knot scalars are codes as the MM-PRI's are.
    del root["attributes"]["pixelray"]["quantisation"]["knot_scalar_step"]
    (p / "zarr.json").write_text(json.dumps(root))
    # A view written as format 1 wrote it (on-demand views of an old store still are).
    import shutil
    shutil.rmtree(p / "views" / "000003")
    w = StoreWriter.reopen(p)
    assert w.version == 1
    vol = pixelray.open_volume(blob_npy)
    core_vol = _core.Volume(load_normalised(vol), vol.spacing)
    meta = root["attributes"]["pixelray"]["views"][3]
    ref = _core.cast_view(core_vol, meta["direction"], meta["up"], image_px=32, epsilon=0.01, tile_px=16)
    w.write_view(3, ref)
    st = pixelray.open_store(p)
    v = next(x for x in st.views if x.id == 3)
    assert st.version == 1 and {"rls_t", "rls_s", "rls_run_start"} <= set(v.stored_bytes())
    c, k, rs = v.rls()
    np.testing.assert_array_equal(c, ref["rls_counts"])
    np.testing.assert_array_equal(rs, ref["rls_run_start"].astype(bool))
    assert np.abs(k[:, 1] - np.clip(ref["rls_knots"][:, 1], 0, 1)).max() <= 1 / 65535
    sample, tf = v.sample(), pixelray.TransferFunction.load("ct_bone")
    for mode in ("emission_absorption", "lmip", "dsmip", "mip"):
        img = sample.render(mode, tf.core)
        assert img[..., 3].max() > 0.05, mode
        np.testing.assert_array_equal(img, sample.render(mode, tf.core, use_rls=False))
    with pytest.raises(pixelray.PixelrayError, match="format 1"):
        small_build(blob_npy, p, level=0)


def test_a_view_holds_its_splines_in_a_base_and_a_refinement_layer(blob_npy, tmp_path, monkeypatch):
    """Format 4: `ls_*` is each spline re-simplified at the build's `base_epsilon`, a subset of
    its knots that a client can draw alone; `ls_refine_*` the other knots. Merged, they are
    exactly the spline a format-3 store of the same build holds, and it renders the same."""
    import pixelray.store.writer as writer

    p4 = small_build(blob_npy, tmp_path / "s4.pri", level=0, image_px=48, antipodes=False)
    monkeypatch.setattr(writer, "FORMAT_VERSION", 3)
    p3 = small_build(blob_npy, tmp_path / "s3.pri", level=0, image_px=48, antipodes=False)
    s4, s3 = pixelray.open_store(p4), pixelray.open_store(p3)
    assert (s4.version, s3.version) == (5, 3)
    eps, be = s4.build_params["epsilon"], s4.build_params["base_epsilon"]
    assert be == max(4 * eps, 0.1)
    tf = pixelray.TransferFunction.load("ct_bone")
    for vid in (0, 5):
        v4, v3 = s4.view(vid), s3.view(vid)
        assert set(v4.stored_bytes()) == {"mm", "ls_counts", "ls_tile_offsets", "ls_t", "ls_t_wide", "ls_s",
                                          "ls_refine_counts", "ls_refine_tile_offsets", "ls_refine_t", "ls_refine_t_wide", "ls_refine_s"}
        c4, k4 = v4.ls()
        c3, k3 = v3.ls()
        np.testing.assert_array_equal(c4, c3)
        np.testing.assert_array_equal(k4, k3)
        bc, bk = v4.ls_base()
        assert 0 < bc.sum() < 0.8 * c4.sum() and np.all(bc <= c4) and np.all((bc > 0) == (c4 > 0))
        assert v4.stats["ls_knots"] == c4.sum() and v4.stats["ls_base_knots"] == bc.sum()
        for mode in ("emission_absorption", "dsmip", "mip"):
            np.testing.assert_array_equal(v4.sample().render(mode, tf.core), v3.sample().render(mode, tf.core))
        for ix, iy in ((24, 24), (10, 30), (40, 8), (0, 0)):
            full = v4.pixel_knots(ix, iy)
            np.testing.assert_array_equal(full, v3.pixel_knots(ix, iy))
            # The base of this pixel: its knots are the spline's, within base_epsilon of it.
            order = _core.tile_order(48, s4.tile_px)
            starts = np.concatenate(([0], np.cumsum(bc.ravel()[order]))).astype(np.int64)
            i = int(np.nonzero(order == iy * 48 + ix)[0][0])
            base = bk[starts[i]:starts[i + 1]]
            assert len(base) <= len(full)
            if len(full):
                assert {tuple(k) for k in base} <= {tuple(k) for k in full}
                assert (base[0] == full[0]).all() and (base[-1] == full[-1]).all()
                err = np.abs(np.interp(full[:, 0], base[:, 0], base[:, 1]) - full[:, 1]).max()
                assert err <= be + 1e-6, (ix, iy, err)
    # The base alone is a coarse LS-PRI: its image is near the spline's.
    bc, bk = s4.view(0).ls_base()
    coarse = _core.ViewSample(s4.view(0).mm(), ls_counts=bc, ls_knots=bk, tile_px=s4.tile_px, diameter=float(s4.camera_params["depth"]))
    a, b = coarse.render("emission_absorption", tf.core), s4.view(0).sample().render("emission_absorption", tf.core)
    assert 0 < np.abs(a - b).max() and 10 * np.log10(1 / np.mean((a - b) ** 2)) > 30
    # The base layer's ε can be given; a coarser base holds fewer knots.
    monkeypatch.setattr(writer, "FORMAT_VERSION", 5)
    coarser = pixelray.open_store(small_build(blob_npy, tmp_path / "c.pri", level=0, image_px=48, antipodes=False, base_epsilon=0.2))
    assert coarser.build_params["base_epsilon"] == 0.2 and coarser.view(0).stats["ls_base_knots"] < s4.view(0).stats["ls_base_knots"]
    with pytest.raises(pixelray.PixelrayError, match="base layer epsilon"):
        small_build(blob_npy, tmp_path / "bad.pri", level=0, base_epsilon=2.0)
    # A format-3 store still reads, and builds into it are refused as another format.
    with pytest.raises(pixelray.PixelrayError, match="format 3"):
        small_build(blob_npy, p3, level=0, image_px=48)


def test_format_5_stores_depth_codes_a_byte_each_and_reads_as_format_4(blob_npy, tmp_path, monkeypatch):
    """Format 5: each layer's depth codes are a byte each (`ls_t`, u1), a code of 255 or more
    is 255 there and stored whole in `ls_t_wide`, in knot order; each tile's first whole code
    is its offsets' second column. A store of the same build in format 4 holds the same
    splines, and every read (whole view, one pixel's tile, the core's sample) gives the same."""
    import pixelray.store.writer as writer
    from pixelray.store.verify import verify_store

    p5 = small_build(blob_npy, tmp_path / "s5.pri", level=0, image_px=48, antipodes=False)
    monkeypatch.setattr(writer, "FORMAT_VERSION", 4)
    p4 = small_build(blob_npy, tmp_path / "s4.pri", level=0, image_px=48, antipodes=False)
    s5, s4 = pixelray.open_store(p5), pixelray.open_store(p4)
    assert (s5.version, s4.version) == (5, 4)
    tf = pixelray.TransferFunction.load("ct_bone")
    escaped_in_all = 0
    for vid in (0, 5):
        g5, g4 = zarr.open_group(str(p5 / "views" / f"{vid:06d}"), mode="r"), zarr.open_group(str(p4 / "views" / f"{vid:06d}"), mode="r")
        for prefix in ("ls", "ls_refine"):
            narrow, wide, codes = g5[f"{prefix}_t"][...], g5[f"{prefix}_t_wide"][...], g4[f"{prefix}_t"][...]
            assert narrow.dtype == np.uint8 and wide.dtype == codes.dtype
            np.testing.assert_array_equal(narrow, np.minimum(codes, 255))
            np.testing.assert_array_equal(wide, codes[codes >= 255])
            escaped_in_all += wide.size
            off5, off4 = g5[f"{prefix}_tile_offsets"][...], g4[f"{prefix}_tile_offsets"][...]
            np.testing.assert_array_equal(off5[:, 0], off4)
            np.testing.assert_array_equal(off5[:, 1], [np.count_nonzero(codes[:k] >= 255) for k in off4])
        v5, v4 = s5.view(vid), s4.view(vid)
        for a, b in zip(v5.ls(), v4.ls()):
            np.testing.assert_array_equal(a, b)
        for a, b in zip(v5.ls_base(), v4.ls_base()):
            np.testing.assert_array_equal(a, b)
        for ix, iy in ((24, 24), (10, 30), (47, 47), (0, 0)):
            np.testing.assert_array_equal(v5.pixel_knots(ix, iy), v4.pixel_knots(ix, iy))
        for mode in ("emission_absorption", "dsmip"):
            np.testing.assert_array_equal(v5.sample().render(mode, tf.core), v4.sample().render(mode, tf.core))
    # The first knot of a ray is absolute: some codes do not fit a byte.
    assert escaped_in_all > 0
    assert verify_store(p5).ok
    # Arrays that disagree (a code lost) are an error, not other depths.
    from pixelray.store.format import join_depths, split_depths
    codes = np.array([3, 300, 255, 254, 70000, 0], np.uint32)
    narrow, wide = split_depths(codes, np.dtype("<u4"))
    assert narrow.tolist() == [3, 255, 255, 254, 255, 0] and wide.tolist() == [300, 255, 70000]
    np.testing.assert_array_equal(join_depths(narrow, wide, np.dtype("<u4")), codes)
    with pytest.raises(ValueError, match="3 depth codes are escaped but 2"):
        join_depths(narrow, wide[:2], np.dtype("<u4"))


def test_a_store_s_files_all_have_the_mode_a_plain_write_gives(blob_npy, tmp_path):
    """The atomically written files (root and views `zarr.json`, rendered PNGs) are readable by
    others as every other file of the store is, not mkstemp's 0600."""
    import stat
    import subprocess
    import sys

    p = small_build(blob_npy, tmp_path / "s.pri", level=0)
    modes = {f.relative_to(p).as_posix(): stat.S_IMODE(f.stat().st_mode) for f in p.rglob("*") if f.is_file() and not f.name.startswith(".")}
    chunk = modes["views/000000/mm/zarr.json"]
    assert {k: m for k, m in modes.items() if m != chunk} == {}, modes
    png = tmp_path / "v.png"
    r = subprocess.run([sys.executable, "-m", "pixelray.cli", "render", str(p), "--view", "0", "--mode", "mip", "--tf", "ct_bone", "--out", str(png)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert stat.S_IMODE(png.stat().st_mode) == chunk


def test_the_store_lock_has_a_windows_path_and_pixelray_imports_without_fcntl(tmp_path):
    """Without fcntl (Windows), `import pixelray` works and the lock uses msvcrt.locking: a
    stand-in msvcrt here, which refuses a second lock on the same file as Windows does."""
    code = f"""
import subprocess, sys, types  # the stdlib's own platform checks look for msvcrt: imported first
sys.modules["fcntl"] = None
held = set()
def locking(fd, mode, n):
    import os
    key = os.path.realpath(f"/proc/self/fd/{{fd}}")
    if key in held:
        raise OSError(13, "locked")
    held.add(key)
sys.modules["msvcrt"] = types.SimpleNamespace(LK_NBLCK=2, locking=locking)
import pixelray, pixelray.store.writer, pixelray.store.verify
from pathlib import Path
from pixelray import _lock
assert _lock.fcntl is None
a = _lock.lock(Path({str(tmp_path)!r}) / ".build.lock", wait=False)
b = _lock.lock(Path({str(tmp_path)!r}) / ".build.lock", wait=False)
print(a is not None, b is None)
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["True", "True"]
