"""Part A of Lecture 6 (§2): rigid registration of 3D depth scans, after Pottmann, Huang, Yang, Hu,
"Geometry and convergence analysis of algorithms for registration of 3D shapes", IJCV 67(3), 2006.

Modules, in lecture order: :mod:`surfaces` and :mod:`squared_distance` (§2.1), :mod:`motion`,
:mod:`gradient` (§2.2), :mod:`icp` (§2.3), :mod:`newton` (§2.4); :mod:`targets` (correspondences
from surfaces and point clouds), :mod:`estimation`, :mod:`scans`, :mod:`convergence` and
:mod:`problems`. :func:`register` is the one entry point, a loop over the step objects of
:mod:`steps` (:class:`ICP`, :class:`Gradient`, :class:`GaussNewton`, :class:`SDM`, :class:`Newton`).
"""

from .api import RegistrationHistory, RegistrationResult, register
from .newton import UnobservableMotionWarning
from .steps import ICP, METHODS, SDM, GaussNewton, Gradient, Newton, Step
from .surfaces import Cylinder, Ellipsoid, FootPoint, HeightField, Plane, Sphere, Surface
from .targets import Correspondences, PointCloudTarget, SurfaceTarget, Target, find_correspondences

__all__ = [
    "register", "RegistrationResult", "RegistrationHistory", "METHODS",
    "Step", "ICP", "Gradient", "GaussNewton", "SDM", "Newton",
    "Target", "PointCloudTarget", "SurfaceTarget", "Correspondences", "find_correspondences",
    "UnobservableMotionWarning",
    "Surface", "FootPoint", "Plane", "Sphere", "Cylinder", "Ellipsoid", "HeightField",
]
