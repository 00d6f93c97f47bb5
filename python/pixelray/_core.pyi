"""Type stub of the compiled module pixelray._core (crates/pixelray-py)."""

from typing import Any, TypedDict, Unpack, final

import numpy as np
import numpy.typing as npt

__all__ = ["__version__", "registry", "simd", "view_sphere", "nearest_views", "Volume", "tile_order", "cast_view", "cast_ray", "simplify", "camera", "cast_brick", "merge_tile", "tiles_reached", "encode_depths",
           "TransferFunction", "ViewSample", "oracle_render", "Ortho3", "ortho3_axis", "nearest_samples", "blend_weights", "warp_render", "lsi_images", "mm_slab_values",
           "Slabs", "warp_slabs", "decode_knots"]

__version__: str

class _CastOptions(TypedDict, total=False):
    """Cast options by name (`pixelray_core::registry::CAST_OPTIONS`; defaults: `registry()["defaults"]["build"]`)."""
    sampling: str
    step_vox: float
    simplifier: str
    epsilon: float
    tile_px: int
    skip_empty: bool
    exact_mm: bool
    rls: bool
    peaks: bool
    pin_extrema: bool

class _RenderOptions(TypedDict, total=False):
    """Render options by name (`pixelray_core::registry::RENDER_OPTIONS`; defaults: `registry()["defaults"]["render"]`).
    A `None` stands for the default; `tie` and `table_px` come from the transfer function."""
    depth_kind: str | None
    depth_params: list[float] | None
    lmip_threshold: float | None
    lmip_prominence: float | None
    integrator: str | None
    dsmip_tf: str | None
    preint_px: int | None
    preint_length: float | None
    riemann_step: float | None
    use_rls: bool | None
    exact_scalars: bool | None
    levels: int | None

def registry() -> dict[str, Any]: ...
def simd() -> str: ...

def view_sphere(base: str, level: int) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.uint8], list[tuple[float, float, float]]]: ...
def nearest_views(base: str, level: int, direction: list[float] | tuple[float, float, float], k: int) -> list[tuple[int, float]]: ...

@final
class Volume:
    def __new__(cls, data: npt.NDArray[np.float32], spacing: tuple[float, float, float] | list[float]) -> "Volume": ...
    @property
    def dims(self) -> tuple[int, int, int]: ...
    @property
    def spacing(self) -> tuple[float, float, float]: ...
    def camera(self, direction: list[float], up: list[float] | None, image_px: int) -> dict[str, Any]: ...

def tile_order(image_px: int, tile_px: int) -> npt.NDArray[np.uint32]: ...
def cast_view(volume: Volume, direction: list[float], up: list[float] | None, *, image_px: int, **opts: Unpack[_CastOptions]) -> dict[str, Any]: ...
def cast_ray(volume: Volume, direction: list[float], up: list[float] | None, *, image_px: int, ix: int, iy: int, peak_tol: float | None = None,
             **opts: Unpack[_CastOptions]) -> npt.NDArray[np.float32]: ...
def simplify(knots: npt.NDArray[np.float32], *, method: str, epsilon: float) -> npt.NDArray[np.float32]: ...
def camera(dims: list[int], spacing: list[float], direction: list[float], up: list[float] | None, image_px: int) -> dict[str, Any]: ...
def cast_brick(volume: Volume, origin: list[int], dims: list[int], direction: list[float], up: list[float] | None, *, image_px: int,
               presimplify: bool = True, **opts: Unpack[_CastOptions]) -> dict[str, Any]: ...
def merge_tile(parts: list[tuple[npt.NDArray[np.uint32], npt.NDArray[np.uint32], npt.NDArray[np.float32], npt.NDArray[np.float32]]], *,
               image_px: int, tile: int, presimplified: bool = True, **opts: Unpack[_CastOptions]) -> dict[str, Any]: ...
def encode_depths(t: npt.NDArray[np.float32], counts: npt.NDArray[np.uint32], *, quantum: float, wide: bool) -> npt.NDArray[np.uint16] | npt.NDArray[np.uint32]: ...
def decode_knots(d: npt.NDArray[np.uint16] | npt.NDArray[np.uint32], s: npt.NDArray[np.uint8] | npt.NDArray[np.uint16], counts: npt.NDArray[np.uint32],
                 *, quantum: float, scalar_bits: int) -> npt.NDArray[np.float32]: ...
def tiles_reached(dims: list[int], spacing: list[float], directions: list[list[float]], ups: list[list[float]],
                  boxes: list[tuple[list[int], list[int]]], *, image_px: int, tile_px: int) -> npt.NDArray[np.uint32]: ...

@final
class TransferFunction:
    def __new__(cls, points: list[tuple[float, float, float, float, float]], *, density_scale: float = 1.0, table_size: int = 4096,
                tie: str = "smaller") -> "TransferFunction": ...
    def eval(self, s: list[float]) -> list[tuple[float, float, float, float]]: ...
    def range_max(self, s1: float, s2: float) -> tuple[float, float, float, float]: ...

@final
class ViewSample:
    def __new__(cls, mm: npt.NDArray[np.float32], *, ls_counts: npt.NDArray[np.uint32] | None = None,
                ls_knots: npt.NDArray[np.float32] | None = None, rls_counts: npt.NDArray[np.uint32] | None = None,
                rls_knots: npt.NDArray[np.float32] | None = None, rls_run_start: npt.NDArray[np.uint8] | None = None, tile_px: int = 64,
                diameter: float = 1.0, levels: int | None = None) -> "ViewSample": ...
    @staticmethod
    def from_codes(mm: npt.NDArray[np.float32], *, ls: tuple[npt.NDArray[np.uint32], npt.NDArray[Any], npt.NDArray[Any]] | None = None,
                   rls: tuple[npt.NDArray[np.uint32], npt.NDArray[Any], npt.NDArray[Any]] | None = None,
                   rls_run_start: npt.NDArray[np.uint8] | None = None, tile_px: int, diameter: float, quantum: float,
                   scalar_bits: int) -> "ViewSample": ...
    def render(self, mode: str, tf: TransferFunction, *, out: npt.NDArray[np.float32] | npt.NDArray[np.uint8] | None = None,
               **opts: Unpack[_RenderOptions]) -> npt.NDArray[np.float32] | npt.NDArray[np.uint8]: ...

def oracle_render(data: npt.NDArray[np.float32], spacing: tuple[float, float, float] | list[float], direction: list[float], up: list[float], *,
                  image_px: int, mode: str, tf_points: list[tuple[float, float, float, float, float]], density_scale: float,
                  step_vox: float = 0.05, tie: str = "smaller",
                  **opts: Unpack[_RenderOptions]) -> npt.NDArray[np.float64]: ...

# Views between the samples (offsample.rs).
@final
class Slabs:
    def __new__(cls, sample: ViewSample, *, dims: list[int], spacing: list[float], direction: list[float], up: list[float], method: str,
                mode: str, tf: TransferFunction, slabs: int, **opts: Unpack[_RenderOptions]) -> "Slabs": ...
    @property
    def nbytes(self) -> int: ...

def warp_slabs(sources: list[tuple[Slabs, float]], *, dims: list[int], spacing: list[float], direction: list[float], up: list[float] | None,
               image_px: int, mode: str, tf: TransferFunction, **opts: Unpack[_RenderOptions]) -> npt.NDArray[np.float32]: ...
def warp_render(sources: list[tuple[ViewSample, list[float], list[float], float]], *, dims: list[int], spacing: list[float],
                direction: list[float], up: list[float] | None, image_px: int, method: str, mode: str, tf: TransferFunction, slabs: int,
                **opts: Unpack[_RenderOptions]) -> npt.NDArray[np.float32]: ...
def lsi_images(sample: ViewSample, *, dims: list[int], spacing: list[float], direction: list[float], up: list[float], tf: TransferFunction,
               slabs: int, **opts: Unpack[_RenderOptions]) -> tuple[npt.NDArray[np.float32], list[float]]: ...
def mm_slab_values(sample: ViewSample, *, dims: list[int], spacing: list[float], direction: list[float], up: list[float],
                   slabs: int) -> tuple[npt.NDArray[np.float32], list[float]]: ...

def nearest_samples(dirs: list[list[float]], direction: list[float], k: int) -> list[tuple[int, float]]: ...
def blend_weights(angles_deg: list[float]) -> list[float]: ...
def ortho3_axis(volume: Volume, axis: int, **opts: Unpack[_CastOptions]) -> tuple[npt.NDArray[np.uint32], npt.NDArray[np.float32]]: ...

@final
class Ortho3:
    def __new__(cls, dims: list[int], spacing: list[float], axes: list[tuple[npt.NDArray[np.uint32], npt.NDArray[np.float32]]]) -> "Ortho3": ...
    @staticmethod
    def build(volume: Volume, **opts: Unpack[_CastOptions]) -> "Ortho3": ...
    def axes(self) -> list[tuple[npt.NDArray[np.uint32], npt.NDArray[np.float32]]]: ...
    @property
    def knot_count(self) -> int: ...
    def render(self, *, direction: list[float], up: list[float] | None, image_px: int, slicing: str, mode: str, tf: TransferFunction,
               step_vox: float = 0.5, **opts: Unpack[_RenderOptions]) -> npt.NDArray[np.float32]: ...
