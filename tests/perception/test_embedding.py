"""Visual embedders: classical descriptor and ONNX image encoder behind one interface."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from ltmem.errors import InputError
from ltmem.perception.embedding import ClassicalEmbedder, Embedder, OnnxEmbedder, cosine, embed_image_file

DEMO = Path(__file__).resolve().parents[3] / "shared" / "data" / "ltmem-demo" / "observations"


def _scene(color_bgr: tuple[int, int, int], shape: str = "box", seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    img = rng.integers(90, 140, size=(120, 160, 3), dtype=np.uint8)  # grey-ish noisy background
    mask = np.zeros((120, 160), dtype=np.uint8)
    if shape == "box":
        mask[30:90, 40:120] = 1
    else:
        yy, xx = np.mgrid[:120, :160]
        mask[(yy - 60) ** 2 + (xx - 80) ** 2 < 35**2] = 1
    noise = rng.integers(-12, 13, size=img.shape)
    obj = np.clip(np.array(color_bgr)[None, None, :] + noise, 0, 255).astype(np.uint8)
    img[mask != 0] = obj[mask != 0]
    return img, mask


def _tiny_onnx(path: Path, *, static: bool = True, out_channels: int = 6) -> Path:
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(1)
    weight = numpy_helper.from_array(rng.normal(size=(out_channels, 3, 3, 3)).astype(np.float32), "w")
    dims: list[int | str] = [1, 3, 32, 32] if static else ["n", 3, "h", "w"]
    x = helper.make_tensor_value_info("pixels", TensorProto.FLOAT, dims)
    y = helper.make_tensor_value_info("embedding", TensorProto.FLOAT, [1 if static else "n", out_channels])
    nodes = [
        helper.make_node("Conv", ["pixels", "w"], ["c"], pads=[1, 1, 1, 1]),
        helper.make_node("Relu", ["c"], ["r"]),
        helper.make_node("GlobalAveragePool", ["r"], ["g"]),
        helper.make_node("Flatten", ["g"], ["embedding"], axis=1),
    ]
    graph = helper.make_graph(nodes, "tiny-encoder", [x], [y], initializer=[weight])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def test_classical_embedding_is_unit_norm_float32_of_declared_dim() -> None:
    emb = ClassicalEmbedder()
    img, mask = _scene((0, 0, 200))
    vec = emb.embed(img, mask)
    assert isinstance(emb, Embedder)
    assert vec.dtype == np.float32 and vec.shape == (emb.dim,)
    assert abs(float(np.linalg.norm(vec)) - 1.0) < 1e-5


def test_classical_embedding_is_deterministic() -> None:
    img, mask = _scene((30, 160, 40))
    assert np.array_equal(ClassicalEmbedder().embed(img, mask), ClassicalEmbedder().embed(img, mask))


def test_same_colour_objects_are_more_similar_than_different_colours() -> None:
    emb = ClassicalEmbedder()
    red_a = emb.embed(*_scene((20, 20, 200), seed=1))
    red_b = emb.embed(*_scene((25, 15, 190), seed=2))
    green = emb.embed(*_scene((20, 180, 30), seed=3))
    blue = emb.embed(*_scene((200, 40, 20), seed=4))
    assert cosine(red_a, red_b) > 0.9
    assert cosine(red_a, green) < 0.5
    assert cosine(red_a, blue) < 0.5


def test_mask_restricts_the_descriptor_to_the_object() -> None:
    emb = ClassicalEmbedder()
    img, mask = _scene((20, 20, 200))
    img2 = img.copy()
    img2[mask == 0] = (0, 200, 0)  # change only the background
    assert cosine(emb.embed(img, mask), emb.embed(img2, mask)) > 0.999
    assert cosine(emb.embed(img), emb.embed(img2)) < 0.9


def test_empty_mask_still_gives_a_unit_vector() -> None:
    img, mask = _scene((0, 0, 200))
    vec = ClassicalEmbedder().embed(img, np.zeros_like(mask))
    assert abs(float(np.linalg.norm(vec)) - 1.0) < 1e-6


def test_mask_of_wrong_shape_is_an_input_error() -> None:
    img, _ = _scene((0, 0, 200))
    with pytest.raises(InputError, match="mask"):
        ClassicalEmbedder().embed(img, np.ones((10, 10), dtype=np.uint8))


def test_onnx_embedder_runs_a_test_built_model(tmp_path: Path) -> None:
    model = _tiny_onnx(tmp_path / "tiny.onnx")
    emb = OnnxEmbedder(model)
    assert isinstance(emb, Embedder)
    assert emb.dim == 6
    img, mask = _scene((20, 20, 200))
    vec = emb.embed(img, mask)
    assert vec.dtype == np.float32 and vec.shape == (6,)
    assert abs(float(np.linalg.norm(vec)) - 1.0) < 1e-5
    assert np.allclose(vec, emb.embed(img, mask))
    assert emb.name == "onnx:tiny.onnx"


def test_onnx_embedder_accepts_dynamic_input_sizes(tmp_path: Path) -> None:
    emb = OnnxEmbedder(_tiny_onnx(tmp_path / "dyn.onnx", static=False, out_channels=5), input_size=48)
    img, mask = _scene((20, 180, 30))
    assert emb.embed(img, mask).shape == (5,) and emb.dim == 5


def test_onnx_embedder_rejects_missing_and_broken_models(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such ONNX model"):
        OnnxEmbedder(tmp_path / "absent.onnx")
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(InputError, match="bad.onnx"):
        OnnxEmbedder(bad)


def test_embed_image_file_reads_png_and_names_bad_files(tmp_path: Path) -> None:
    import cv2

    img, _ = _scene((20, 20, 200))
    path = tmp_path / "frame.png"
    cv2.imwrite(str(path), img)
    vec = embed_image_file(path)
    assert np.allclose(vec, ClassicalEmbedder().embed(img))
    (tmp_path / "junk.png").write_bytes(b"\x00\x01")
    with pytest.raises(InputError, match="junk.png"):
        embed_image_file(tmp_path / "junk.png")
    with pytest.raises(InputError, match="absent.webp"):
        embed_image_file(tmp_path / "absent.webp")


@pytest.mark.skipif(not DEMO.is_dir(), reason=f"real demo frames not available at {DEMO}")
def test_real_frames_same_object_across_sessions_is_more_similar_than_different_objects() -> None:
    emb = ClassicalEmbedder()
    for env in sorted(p for p in DEMO.iterdir() if p.is_dir()):
        vecs = {
            obj.name: np.array([embed_image_file(f, emb) for f in sorted(obj.glob("*.webp"))[:5]])
            for obj in sorted(env.iterdir())
            if obj.is_dir()
        }
        same = [float(s) for v in vecs.values() for s in (v @ v.T)[np.triu_indices(len(v), 1)]]
        diff = [float(s) for a, b in itertools.combinations(vecs.values(), 2) for s in (a @ b.T).ravel()]
        assert np.mean(same) > np.mean(diff) + 0.1, env.name
