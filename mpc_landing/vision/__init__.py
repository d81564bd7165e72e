"""Bottom-camera model, synthetic images of the heliport, and pad detectors (OpenCV)."""
