"""AIIP: application-independent image processing (paper §3), one instance per camera."""

from aiip.anfis import ANFIS as ANFIS  # paper §3.1.2
from aiip.binary import Correction as Correction  # paper §3.1
from aiip.binary import binary_correction as binary_correction  # paper §3.1
from aiip.blobs import Blob as Blob  # paper §3.1, §3.2
from aiip.blobs import extract_blobs as extract_blobs  # paper §3.1, §3.2
from aiip.characterize import characterize as characterize  # paper §3.1.3
from aiip.detector import FireDetector as FireDetector  # paper §3.1
from aiip.ir_threshold import IRThresholdModel as IRThresholdModel  # paper §3.1.2
from aiip.unscented import unscented_transform as unscented_transform  # paper §3.2
from aiip.visual_lut import VisualLUT as VisualLUT  # paper §3.1.1
