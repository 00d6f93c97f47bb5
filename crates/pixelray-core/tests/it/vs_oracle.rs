use pixelray_core as _;
