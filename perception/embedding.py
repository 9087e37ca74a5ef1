"""Visual embeddings of object observations: one `Embedder` interface, two implementations.

- `ClassicalEmbedder` (the default): opencv colour histograms in HSV and CIE Lab over the masked
  pixels, a gradient-orientation histogram for texture, and a few shape cues of the mask. Deterministic,
  no model file, 96 dimensions. Without a mask (a whole frame in which the object is roughly centred)
  every pixel's histogram vote is weighted by a centred Gaussian (sigma 0.15 of the frame's width and
  height), so the object outweighs a background that changes when the object moves; a mask, when given,
  takes precedence (its pixels vote equally, nothing else votes).
- `OnnxEmbedder(model_path)`: any image encoder exported to ONNX (for example a DINOv2 or CLIP vision
  tower), run on the CPU with onnxruntime; the crop is resized and normalised with ImageNet statistics.

Every embedding is a unit-norm float32 vector whose dimension is `embedder.dim`; cosine similarity is
a plain dot product. Histogram blocks are Hellinger-mapped (square root of the normalised histogram)
and have their uniform component projected out, so two unrelated images score near 0 rather than
near 1 (all-positive histograms would otherwise always look alike).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from ..errors import InputError

if TYPE_CHECKING:
    import onnxruntime

__all__ = [
    "ClassicalEmbedder",
    "Embedder",
    "OnnxEmbedder",
    "centre_weights",
    "cosine",
    "describe",
    "embed_image_file",
    "read_image",
]

IMAGENET_MEAN_RGB = np.array([0.485, 0.456, 0.406], dtype=np.float32)
IMAGENET_STD_RGB = np.array([0.229, 0.224, 0.225], dtype=np.float32)


@runtime_checkable
class Embedder(Protocol):
    """Maps an image (and optionally a mask of the object's pixels) to a unit-norm float32 vector."""

    @property
    def name(self) -> str:
        """Identifies the embedder and its settings; recorded in session metadata."""
        ...

    @property
    def dim(self) -> int:
        """Length of every vector `embed` returns."""
        ...

    def embed(self, image_bgr: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        """`image_bgr`: H x W x 3 uint8 (opencv order); `mask`: H x W bool/uint8, nonzero = object."""
        ...


def cosine(a: np.ndarray, b: np.ndarray) -> float:
    """Cosine similarity of two vectors (unit-norm embeddings: their dot product)."""
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na == 0.0 or nb == 0.0:
        return 0.0
    return float(np.dot(a, b) / (na * nb))


def _check_image(image_bgr: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    image = np.asarray(image_bgr)
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] not in (3, 4):
        raise InputError(f"image must be H x W x 3, got shape {tuple(image.shape)}", field="image")
    if image.shape[2] == 4:
        image = image[:, :, :3]
    if image.dtype != np.uint8:
        if np.issubdtype(image.dtype, np.floating) and float(np.nanmax(image, initial=0.0)) <= 1.0:
            image = np.clip(image * 255.0, 0, 255)
        image = np.clip(image, 0, 255).astype(np.uint8)
    if mask is not None:
        m = np.asarray(mask)
        if m.shape[:2] != image.shape[:2] or m.ndim != 2:
            raise InputError(
                f"mask shape {tuple(m.shape)} does not match image shape {tuple(image.shape[:2])}", field="mask"
            )
    return np.ascontiguousarray(image)


def _mask_bool(image: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    if mask is None:
        return np.ones(image.shape[:2], dtype=bool)
    return np.asarray(mask) != 0


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float32).ravel()
    n = float(np.linalg.norm(v))
    if not math.isfinite(n) or n < 1e-12:
        # A degenerate input (e.g. empty mask) still yields a valid, reproducible unit vector.
        out = np.zeros_like(v)
        out[0] = 1.0
        return out
    return (v / n).astype(np.float32)


def _hellinger_block(hist: np.ndarray) -> np.ndarray:
    """sqrt of the normalised histogram with the uniform direction projected out, then unit norm."""
    h = np.asarray(hist, dtype=np.float64).ravel()
    total = h.sum()
    if total <= 0:
        return np.zeros(h.size, dtype=np.float64)
    s = np.sqrt(h / total)
    u = np.full(h.size, 1.0 / math.sqrt(h.size))
    s = s - float(s @ u) * u
    n = np.linalg.norm(s)
    return s / n if n > 1e-12 else s


def centre_weights(height: int, width: int, sigma: float) -> np.ndarray:
    """A separable Gaussian over an image, 1 at its centre; `sigma` is a fraction of each side."""
    ys = (np.arange(height, dtype=np.float64) - (height - 1) / 2.0) / max(sigma * height, 1e-9)
    xs = (np.arange(width, dtype=np.float64) - (width - 1) / 2.0) / max(sigma * width, 1e-9)
    return np.exp(-0.5 * ys**2)[:, None] * np.exp(-0.5 * xs**2)[None, :]


class ClassicalEmbedder:
    """Colour (HSV hue-saturation, grey levels, Lab a*b*), texture and shape cues of the masked pixels.

    Blocks (dimensions): hue x saturation 12x4 (48) for chromatic pixels, value 8 for achromatic pixels,
    chromatic/achromatic share 1, Lab a*b* 4x4 (16), lightness 8, gradient orientation 8 (texture),
    shape cues 7 (mask aspect ratio, fill of its box, solidity, log Hu moments 1-4). Total 96. Each block
    is weighted; the whole vector is unit-norm.

    Object over background: with no mask, each pixel votes into the histograms with the weight of a
    centred Gaussian whose sigma is `centre_sigma` times the frame's width (x) and height (y); with 0.15
    about half of the weight falls in the central third of the width and of the height. Object-centred
    frames (a robot's keyframe of the object it observes) then describe the object, not the room behind
    it, which changes when the object moves. `centre_sigma=None` weights every pixel equally (the
    descriptor before centre weighting; `python -m ltmem.evals.bench_embedding` compares both on the
    authors' real frames). With a mask the weighting is off: the mask already says which pixels are the
    object.
    """

    HUE_BINS = 12
    SAT_BINS = 4
    VALUE_BINS = 8
    AB_BINS = 4
    L_BINS = 8
    ORIENT_BINS = 8
    SHAPE_DIMS = 7
    MAX_PIXELS = 120_000
    """Larger crops are downsampled before the histograms (speed; histograms barely change)."""

    CENTRE_SIGMA = 0.15
    """Default `centre_sigma`: best ROC AUC on the demo frames of both labs; 0.1 to 0.2 score within 0.01."""

    def __init__(
        self,
        *,
        weights: dict[str, float] | None = None,
        min_saturation: int = 40,
        min_value: int = 40,
        centre_sigma: float | None = CENTRE_SIGMA,
    ):
        self._weights = {"hs": 1.0, "gray": 0.5, "chroma": 0.3, "ab": 0.7, "light": 0.5, "orient": 0.4, "shape": 0.3}
        if weights:
            unknown = set(weights) - set(self._weights)
            if unknown:
                raise ValueError(f"unknown weight blocks: {sorted(unknown)}")
            self._weights.update(weights)
        self.min_saturation = int(min_saturation)
        self.min_value = int(min_value)
        if centre_sigma is not None and not (math.isfinite(centre_sigma) and centre_sigma > 0):
            raise ValueError(f"centre_sigma must be a positive number or None, got {centre_sigma!r}")
        self.centre_sigma = None if centre_sigma is None else float(centre_sigma)

    @property
    def name(self) -> str:
        # v2: unmasked frames are centre-weighted (v1 weighted every pixel alike); masked output is unchanged.
        return "classical-hsv-lab-v1" if self.centre_sigma is None else "classical-hsv-lab-v2"

    @property
    def dim(self) -> int:
        return (
            self.HUE_BINS * self.SAT_BINS
            + self.VALUE_BINS
            + 1
            + self.AB_BINS * self.AB_BINS
            + self.L_BINS
            + self.ORIENT_BINS
            + self.SHAPE_DIMS
        )

    def embed(self, image_bgr: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        import cv2

        image = _check_image(image_bgr, mask)
        m = _mask_bool(image, mask)
        if not m.any():
            return _unit(np.zeros(self.dim, dtype=np.float32))
        ys, xs = np.nonzero(m)
        y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
        crop = image[y0:y1, x0:x1]
        cm = m[y0:y1, x0:x1]
        shape_vec = self._shape_cues(cm)
        area = crop.shape[0] * crop.shape[1]
        if area > self.MAX_PIXELS:
            f = math.sqrt(self.MAX_PIXELS / area)
            size = (max(1, round(crop.shape[1] * f)), max(1, round(crop.shape[0] * f)))
            crop = cv2.resize(crop, size, interpolation=cv2.INTER_AREA)
            cm = cv2.resize(cm.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST).astype(bool)
            if not cm.any():
                return _unit(np.zeros(self.dim, dtype=np.float32))

        # Per-pixel vote weights: a centred Gaussian on a whole frame, uniform over a mask's pixels.
        if mask is None and self.centre_sigma is not None:
            pix_w = centre_weights(crop.shape[0], crop.shape[1], self.centre_sigma)
        else:
            pix_w = np.ones(crop.shape[:2], dtype=np.float64)
        wv = pix_w[cm]

        hsv = cv2.cvtColor(crop, cv2.COLOR_BGR2HSV)
        lab = cv2.cvtColor(crop, cv2.COLOR_BGR2Lab)
        h = hsv[:, :, 0][cm].astype(np.int64)  # 0..179
        s = hsv[:, :, 1][cm].astype(np.int64)
        v = hsv[:, :, 2][cm].astype(np.int64)
        chromatic = (s >= self.min_saturation) & (v >= self.min_value)
        chroma_frac = float(wv[chromatic].sum() / wv.sum())

        hb = np.minimum(h * self.HUE_BINS // 180, self.HUE_BINS - 1)
        sat_span = 256 - self.min_saturation
        sb = np.minimum((s - self.min_saturation).clip(0) * self.SAT_BINS // sat_span, self.SAT_BINS - 1)
        hs_hist = np.bincount(
            (hb * self.SAT_BINS + sb)[chromatic], weights=wv[chromatic], minlength=self.HUE_BINS * self.SAT_BINS
        )
        vb = np.minimum(v * self.VALUE_BINS // 256, self.VALUE_BINS - 1)
        gray_hist = np.bincount(vb[~chromatic], weights=wv[~chromatic], minlength=self.VALUE_BINS)
        chroma_share = np.array([2.0 * chroma_frac - 1.0])

        a = lab[:, :, 1][cm].astype(np.int64)
        b = lab[:, :, 2][cm].astype(np.int64)
        # a*, b* are offset by 128 in 8-bit Lab; most real colours fall within +-64 of neutral.
        ab_edges = np.clip((np.stack([a, b]) - 64) * self.AB_BINS // 128, 0, self.AB_BINS - 1)
        ab_hist = np.bincount(ab_edges[0] * self.AB_BINS + ab_edges[1], weights=wv, minlength=self.AB_BINS**2)
        lb = np.minimum(lab[:, :, 0][cm].astype(np.int64) * self.L_BINS // 256, self.L_BINS - 1)
        l_hist = np.bincount(lb, weights=wv, minlength=self.L_BINS)

        gray = cv2.cvtColor(crop, cv2.COLOR_BGR2GRAY).astype(np.float32)
        gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(gray, cv2.CV_32F, 0, 1, ksize=3)
        inner = cv2.erode(cm.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        mag = np.hypot(gx, gy)[inner] * pix_w[inner]
        ang = np.mod(np.arctan2(gy, gx)[inner], math.pi)  # orientation, sign-free
        ob = np.minimum((ang * self.ORIENT_BINS / math.pi).astype(np.int64), self.ORIENT_BINS - 1)
        orient_hist = np.bincount(ob, weights=mag, minlength=self.ORIENT_BINS)

        w = self._weights
        parts = [
            w["hs"] * _hellinger_block(hs_hist) * math.sqrt(max(chroma_frac, 0.05)),
            w["gray"] * _hellinger_block(gray_hist) * math.sqrt(max(1.0 - chroma_frac, 0.05)),
            w["chroma"] * chroma_share,
            w["ab"] * _hellinger_block(ab_hist),
            w["light"] * _hellinger_block(l_hist),
            w["orient"] * _hellinger_block(orient_hist),
            w["shape"] * shape_vec,
        ]
        return _unit(np.concatenate(parts))

    def _shape_cues(self, cm: np.ndarray) -> np.ndarray:
        """Signed, roughly zero-centred shape descriptors of the mask within its bounding box."""
        import cv2

        hgt, wid = cm.shape
        out = np.zeros(self.SHAPE_DIMS, dtype=np.float64)
        out[0] = math.tanh(math.log(wid / hgt))
        out[1] = 2.0 * float(cm.mean()) - 1.0
        m8 = cm.astype(np.uint8)
        contours, _ = cv2.findContours(m8, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if contours:
            pts = np.concatenate(contours)
            hull_area = float(cv2.contourArea(cv2.convexHull(pts)))
            out[2] = 2.0 * min(1.0, float(cm.sum()) / hull_area) - 1.0 if hull_area > 0 else 0.0
        hu = cv2.HuMoments(cv2.moments(m8, binaryImage=True)).ravel()[:4]
        with np.errstate(divide="ignore"):
            log_hu = -np.sign(hu) * np.log10(np.abs(hu) + 1e-30)
        # Typical log-Hu magnitudes: ~0.5-1 (first) to ~3-10 (fourth); scale to about +-1.
        out[3:7] = np.tanh((log_hu - np.array([0.7, 2.5, 4.0, 5.0])) / np.array([0.3, 1.5, 2.0, 2.5]))
        return out


class OnnxEmbedder:
    """A user-supplied ONNX image encoder (e.g. an exported DINOv2 / CLIP vision tower) on the CPU.

    Input: the first model input, NCHW float32 RGB normalised with ImageNet statistics (override with
    `mean_rgb`, `std_rgb`). Spatial size comes from the model when static, else `input_size`.
    Output: the first 2-D output (batch x dim); otherwise a 3-D token output uses token 0 (CLS) and a
    4-D feature map is average-pooled over its mask-free spatial grid.
    With a mask, the crop is the mask's bounding box (plus `margin`) and pixels outside the mask are set
    to the mean colour, so the encoder sees the object rather than its surroundings.
    """

    def __init__(
        self,
        model_path: str | Path,
        *,
        input_size: int = 224,
        margin: float = 0.1,
        mean_rgb: tuple[float, float, float] | None = None,
        std_rgb: tuple[float, float, float] | None = None,
        threads: int = 2,
    ) -> None:
        import onnxruntime as ort

        path = Path(model_path)
        if not path.is_file():
            raise InputError("no such ONNX model file", file=str(path))
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = max(1, int(threads))
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        try:
            self._session: onnxruntime.InferenceSession = ort.InferenceSession(
                str(path), sess_options=opts, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own exception types for bad models
            raise InputError(f"cannot load ONNX model: {exc}", file=str(path)) from None
        self._path = path
        inp = self._session.get_inputs()[0]
        self._input_name = inp.name
        shape = list(inp.shape)
        if len(shape) != 4:
            raise InputError(f"model input must be N x C x H x W, got {shape}", file=str(path), field=inp.name)
        channels = shape[1] if isinstance(shape[1], int) else 3
        if channels != 3:
            raise InputError(f"model input must have 3 channels, got {channels}", file=str(path), field=inp.name)
        self._h = shape[2] if isinstance(shape[2], int) and shape[2] > 0 else int(input_size)
        self._w = shape[3] if isinstance(shape[3], int) and shape[3] > 0 else int(input_size)
        self._margin = float(margin)
        self._mean = np.asarray(mean_rgb if mean_rgb is not None else IMAGENET_MEAN_RGB, dtype=np.float32)
        self._std = np.asarray(std_rgb if std_rgb is not None else IMAGENET_STD_RGB, dtype=np.float32)
        self._output_index = self._pick_output()
        self._dim: int | None = None

    def _pick_output(self) -> int:
        outs = self._session.get_outputs()
        for i, o in enumerate(outs):
            if len(o.shape) == 2:
                return i
        return 0

    @property
    def name(self) -> str:
        return f"onnx:{self._path.name}"

    @property
    def dim(self) -> int:
        if self._dim is None:
            probe = np.zeros((self._h, self._w, 3), dtype=np.uint8)
            self._dim = int(self._raw(probe).size)
        return self._dim

    def _preprocess(self, image: np.ndarray, m: np.ndarray | None) -> np.ndarray:
        import cv2

        if m is not None and m.any() and not m.all():
            ys, xs = np.nonzero(m)
            y0, y1, x0, x1 = int(ys.min()), int(ys.max()) + 1, int(xs.min()), int(xs.max()) + 1
            py, px = int((y1 - y0) * self._margin), int((x1 - x0) * self._margin)
            y0, y1 = max(0, y0 - py), min(image.shape[0], y1 + py)
            x0, x1 = max(0, x0 - px), min(image.shape[1], x1 + px)
            crop = image[y0:y1, x0:x1].copy()
            cm = m[y0:y1, x0:x1]
            fill = np.clip(self._mean[::-1] * 255.0, 0, 255).astype(np.uint8)  # BGR order
            crop[~cm] = fill
        else:
            crop = image
        resized = cv2.resize(crop, (self._w, self._h), interpolation=cv2.INTER_AREA)
        rgb = resized[:, :, ::-1].astype(np.float32) / 255.0
        rgb = (rgb - self._mean) / self._std
        return np.ascontiguousarray(rgb.transpose(2, 0, 1)[None])

    def _raw(self, image: np.ndarray, m: np.ndarray | None = None) -> np.ndarray:
        x = self._preprocess(image, m)
        out = self._session.run(None, {self._input_name: x})[self._output_index]
        arr = np.asarray(out, dtype=np.float32)
        if arr.ndim == 4:
            arr = arr.mean(axis=(2, 3))
        elif arr.ndim == 3:
            arr = arr[:, 0, :]
        return arr.reshape(-1)

    def embed(self, image_bgr: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
        image = _check_image(image_bgr, mask)
        m = None if mask is None else np.asarray(mask) != 0
        vec = self._raw(image, m)
        if self._dim is None:
            self._dim = int(vec.size)
        return _unit(vec)


def read_image(path: str | Path) -> np.ndarray:
    """Read a webp/png/jpg file as H x W x 3 uint8 BGR; InputError naming the file when it cannot."""
    import cv2

    p = Path(path)
    if not p.is_file():
        raise InputError("no such image file", file=str(p))
    data = np.fromfile(str(p), dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if image is None:
        raise InputError("not a readable image (webp, png or jpg expected)", file=str(p))
    return image


def embed_image_file(path: str | Path, embedder: Embedder | None = None, mask: np.ndarray | None = None) -> np.ndarray:
    """Embed an image file: the whole frame unless a mask is given; the classical embedder by default
    (which, without a mask, weights the frame's centre over its borders: see `ClassicalEmbedder`)."""
    image = read_image(path)
    if embedder is None:
        embedder = ClassicalEmbedder()
    return embedder.embed(image, mask)


def describe(embedder: Embedder) -> dict[str, Any]:
    """What a session file's metadata records about the embedder."""
    return {"embedder": embedder.name, "embedding_dim": embedder.dim}
