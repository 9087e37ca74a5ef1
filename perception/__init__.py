"""Perception layer: RGB-D / pointmap recordings with instance masks to ltmem.session/v1 files.

Heavy imports (open3d, gtsam, cv2, onnxruntime) stay inside this package, imported where used.
"""
