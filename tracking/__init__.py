"""Find the disc in video, recover 3D positions from calibrated cameras, and smooth them."""

from .camera import Camera
from .rig import Rig, load_rig, save_rig

__all__ = ["Camera", "Rig", "load_rig", "save_rig"]
