"""What aiip, dacle, uav_sim and deploy share: messages, keys, frames, terrain, configuration.

========================  ==============================================================
``comets_core.messages``  the message types on the blackboard, with their validation
``comets_core.keys``      the key space: every slot's name
``comets_core.validation`` covariance and message checks, with named tolerances
``comets_core.frames``    the coordinate frames and the camera model
``comets_core.dem``       the terrain (DEM) and ray intersection
``comets_core.lockstep``  the step barrier of deterministic (lockstep) missions
``comets_core.config``    configuration files: TOML + pydantic schemas, located errors
``comets_core.camera_file`` camera files (what ``comets calibrate`` writes)
``comets_core.pairs``     images paired with their own masks
========================  ==============================================================

The names below are the package's public surface, loaded on first use (``lazy_loader``, as
scikit-image does).
"""

import lazy_loader as lazy

__getattr__, __dir__, __all__ = lazy.attach(
    __name__,
    submodules=["keys"],
    submod_attrs={
        "camera_file": ["load_camera", "save_camera"],
        "config": ["ConfigError", "load_document", "parse_document"],
        "dem": ["DEM", "load_dem"],
        "messages": ["CameraInfo", "Event", "Frame", "MessageError", "Pose", "Task"],
    },
)
