"""Object classes: geometry (points approximating the volume), symmetry, dynamics and filter noise.

An :class:`ObjectClass` describes a kind of object in its own frame. The points are what the
measurement model projects: the angled box of an object is the minimum-area rectangle around its
projected points.

Object frames: ``vertices`` may be given in any object frame (a CAD model's, origin at a corner):
the *user frame*, in which init.csv and gt.csv are read and poses.csv, TUM files and bags are
written. The filter works about the bounding-box centre: :attr:`ObjectClass.points` are centred
and :attr:`ObjectClass.centre` is the centre ``c`` in the user frame, so that with the object's
rotation ``R``, ``p_user = p_centre - R c`` and ``p_centre = p_user + R c``
(:meth:`ObjectClass.to_centre`, :meth:`ObjectClass.from_centre`). Directions (``symmetry``,
``up``) are the same in both frames. Classes from ``size`` are centred (``c = 0``).

objects.yaml
------------
::

    classes:
      drone:
        base: quadrotor                 # optional: start from a built-in class and override
        size: [0.30, 0.30, 0.10]        # extents along object x, y, z (m); or
        # vertices: [[x, y, z], ...]    # explicit points in the object (user) frame, any origin
        symmetry: z                     # none | x | y | z: continuous rotational symmetry axis
        up: z                           # optional: x | y | z | -x | -y | -z
        camera_attitude: level          # optional: no_roll | level | free, see below
        dynamics: constant_velocity     # optional: constant_velocity (default) | static | ...
        noise:                          # optional; merged field by field over the base's noise
          meas_std: [2, 2, 3, 3, 0.05]  # std-devs of box [cx, cy, w, h, angle]: px, px, px, px, rad
          accel_std: 2.0                # m/s^2/sqrt(Hz)
          ang_accel_std: 2.0            # rad/s^2/sqrt(Hz)
          init_pos_std: 0.3             # m
          init_vel_std: 0.1             # m/s
          init_rot_std: 0.3             # rad
          init_angvel_std: 0.1          # rad/s
        aspect_ratio: [1.0, 5.0]        # optional: accepted w/h of a detection's axis-aligned box
        mesh: meshes/drone.obj          # optional: mesh for rendering, relative to objects.yaml

Points from ``size``: with ``symmetry: none`` the 8 box corners; with a symmetry axis a cylinder
about it (two rings of 16 points at the ends), its length the extent along the axis and its diameter
the larger extent across it, so that turning about the axis leaves the outline unchanged.

``camera_attitude`` is what raptor assumes about the camera's attitude relative to gravity when
the camera's poses are unknown (no ``--ego``), for a class with an ``up`` axis
(:class:`CameraAttitude`): ``no_roll`` (the camera's x axis is horizontal, so the world's up
lies in the camera's y-z plane: a hand-held or robot camera looking down at a table), ``level``
(also no pitch: the world's up is camera ``-y``; an aerial target seen by another drone) or
``free`` (nothing assumed). The back-end applies it as the upright prior. Without the key
(:meth:`ObjectClass.assumed_camera_attitude`): ``level`` for a class with ``quadrotor`` dynamics
(the model needs the world's up, and an aerial target is seen by a camera looking roughly
horizontally), ``no_roll`` for every other class.

The built-in class library (``raptor/data/classes.yaml``, :func:`builtin_classes`) uses the same
format without ``base``.
"""


from .classes import (
    CYLINDER_RING_POINTS,
    CameraAttitude,
    FilterNoise,
    ObjectClass,
    centred_vertices,
    points_from_size,
)
from .yaml_io import builtin_classes, load_objects, save_objects

__all__ = [
    "CYLINDER_RING_POINTS",
    "CameraAttitude",
    "FilterNoise",
    "ObjectClass",
    "builtin_classes",
    "centred_vertices",
    "load_objects",
    "points_from_size",
    "save_objects",
]
