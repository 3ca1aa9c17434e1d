"""AIIP: application-independent image processing (paper §3), one instance per camera."""
