"""DACLE: detection, alarm confirmation, localization and evaluation (paper §4)."""
