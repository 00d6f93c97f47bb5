"""The peer: VTK's CPU ray caster (vtkFixedPointVolumeRayCastMapper) on the same view.

Run with the bench environment's Python (VTK is installed only there):
    VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow .venv-bench/bin/python bench/vtk_peer.py REQUEST.json
REQUEST holds the raw volume, the camera (direction, up) of a pixelray view sample, the image
size, the sample step and the transfer function; the reply (stdout, JSON) holds the warm
render times. Opacity is mapped so both renderers integrate the same extinction:
VTK's opacity per unit distance 1 is 1 - exp(-a * density_scale).
"""

import json
import math
import os
import sys
import time

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

import numpy as np  # noqa: E402
import vtk  # noqa: E402
from vtk.util import numpy_support  # noqa: E402


def main() -> int:
    req = json.load(open(sys.argv[1]))
    nx, ny, nz = req["dims"]
    a = np.fromfile(req["volume"], dtype=req["dtype"]).reshape(nz, ny, nx)
    img = vtk.vtkImageData()
    img.SetDimensions(nx, ny, nz)
    img.SetSpacing(*req["spacing"])
    img.SetOrigin(0, 0, 0)
    arr = numpy_support.numpy_to_vtk(a.ravel(), deep=True)
    img.GetPointData().SetScalars(arr)

    lo, hi = req["value_range"]
    otf = vtk.vtkPiecewiseFunction()
    ctf = vtk.vtkColorTransferFunction()
    for s, r, g, b, al in req["tf_points"]:
        v = lo + s * (hi - lo)
        otf.AddPoint(v, 1.0 - math.exp(-al * req["density_scale"]))
        ctf.AddRGBPoint(v, r, g, b)
    prop = vtk.vtkVolumeProperty()
    prop.SetScalarOpacity(otf)
    prop.SetColor(ctf)
    prop.SetScalarOpacityUnitDistance(1.0)
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOff()

    mapper = vtk.vtkFixedPointVolumeRayCastMapper()
    mapper.SetInputData(img)
    mapper.SetAutoAdjustSampleDistances(0)
    mapper.SetSampleDistance(req["step_world"])
    mapper.SetImageSampleDistance(1.0)
    if req.get("mode") == "mip":
        mapper.SetBlendModeToMaximumIntensity()
    else:
        mapper.SetBlendModeToComposite()
    vol = vtk.vtkVolume()
    vol.SetMapper(mapper)
    vol.SetProperty(prop)

    ren = vtk.vtkRenderer()
    ren.AddVolume(vol)
    ren.SetBackground(0, 0, 0)
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetSize(req["image_px"], req["image_px"])
    win.AddRenderer(ren)
    cam = ren.GetActiveCamera()
    cam.ParallelProjectionOn()
    c = np.array(req["center"])
    d = np.array(req["direction"])
    cam.SetFocalPoint(*c)
    cam.SetPosition(*(c - d * req["radius"] * 2))
    cam.SetViewUp(*req["up"])
    cam.SetParallelScale(req["radius"])
    cam.SetClippingRange(0.01 * req["radius"], 4 * req["radius"])

    t0 = time.perf_counter()
    win.Render()
    first = time.perf_counter() - t0
    times = []
    for _ in range(req.get("repeats", 3)):
        vol.Modified()
        mapper.Modified()
        t0 = time.perf_counter()
        win.Render()
        times.append(time.perf_counter() - t0)
    # TF edits: set each new TF and time the re-render it causes.
    edit_times = []
    for pts in req.get("edit_tfs", []):
        otf.RemoveAllPoints()
        ctf.RemoveAllPoints()
        for s, r, g, b, al in pts:
            v = lo + s * (hi - lo)
            otf.AddPoint(v, 1.0 - math.exp(-al * req["density_scale"]))
            ctf.AddRGBPoint(v, r, g, b)
        t0 = time.perf_counter()
        win.Render()
        edit_times.append(time.perf_counter() - t0)
    print(json.dumps({"first_render_s": first, "render_s": times, "edit_render_s": edit_times, "vtk_version": vtk.vtkVersion.GetVTKVersion(),
                      "threads": mapper.GetNumberOfThreads()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
