"""DICArt: discrete-diffusion articulated pose estimation (not built yet; see the project issues)."""
