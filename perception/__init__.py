"""Perception layer: RGB-D / pointmap recordings with instance masks to ltmem.session/v1 files.

Modules (each imports its heavy libraries -- open3d, gtsam, cv2, onnxruntime -- only where used, so
importing this package stays cheap):

- `recording`: the recording format (`Recording`, `RecordingWriter`), errors name file and field;
- `embedding`: the `Embedder` interface, `ClassicalEmbedder`, `OnnxEmbedder`, `embed_image_file`;
- `lift`: masks to 3-D objects in a session's local frame (`lift_recording`);
- `align`: Sim(3) anchors per session in a gtsam factor graph (`align_sessions`, `register_pair`);
- `observations`: world-frame observation geometry, coverage boxes, the session document;
- `pipeline`: `perceive(recordings, out_dir)`, behind `ltmem perceive`;
- `geometry`: Sim(3) helpers in numpy.

Synthetic recordings of a simulator scene are simulation, not perception: `ltmem.evals.render` (behind
`ltmem simulate --render`) and `ltmem.evals.synthetic` (small test scenes). Imports are one-way: the evaluation
side may import perception, never the reverse.
"""
