"""raptor: monocular 6DoF object pose tracking from angled boxes (MSL-RAPTOR design).

Conventions used throughout the package:

* Camera frame: OpenCV (x right, y down, z forward); metres, seconds.
* Poses are ``T_cam_obj``: object origin in the camera frame (``p_cam_obj``, shape (3,)) and
  orientation quaternion ``q_cam_obj`` in **xyzw** order (scalar last).
* Pixels: u = column, v = row, raw (distorted) image; integer coordinates are pixel centres.
* Angled box ``[cx, cy, w, h, angle]``: centre and side lengths in pixels, angle in radians measured
  from +u towards +v (OpenCV RotatedRect angle, in radians).
"""

from raptor.errors import InputError, RaptorError

__version__ = "0.1.0"

__all__ = ["InputError", "RaptorError", "__version__"]
