"""The twin's tests reuse DICArt's synthetic data and its tiny trained checkpoint."""

from tests.dicart.conftest import synthetic_laptop, tiny_laptop_model

__all__ = ["synthetic_laptop", "tiny_laptop_model"]
