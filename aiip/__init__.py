"""AIIP: application-independent image processing (paper §3), one instance per camera."""

from aiip.unscented import unscented_transform as unscented_transform  # paper §3.2
