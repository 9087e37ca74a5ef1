"""Visual embedders: classical descriptor and ONNX image encoder behind one interface."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ltmem.errors import InputError
from ltmem.perception.embedding import (
    ClassicalEmbedder,
    Embedder,
    OnnxEmbedder,
    centre_weights,
    cosine,
    embed_image_file,
)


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
    uniform = ClassicalEmbedder(centre_sigma=None)
    assert cosine(uniform.embed(img), uniform.embed(img2)) < 0.9


def _framed(obj_bgr: tuple[int, int, int], bg_bgr: tuple[int, int, int], *, seed: int = 0) -> np.ndarray:
    """A 180x240 frame: a textured background and a centred object covering a fifth of the frame."""
    rng = np.random.default_rng(seed)
    img = np.clip(np.array(bg_bgr)[None, None, :] + rng.integers(-20, 21, size=(180, 240, 3)), 0, 255)
    yy, xx = np.mgrid[:180, :240]
    disc = (yy - 90) ** 2 + (xx - 120) ** 2 < 48**2
    img[disc] = np.clip(np.array(obj_bgr)[None, :] + rng.integers(-12, 13, size=(int(disc.sum()), 3)), 0, 255)
    return img.astype(np.uint8)


def test_without_a_mask_the_centred_object_outweighs_the_background() -> None:
    base = _framed((30, 30, 200), (150, 140, 130), seed=1)  # red object on grey-blue
    new_background = _framed((30, 30, 200), (40, 170, 60), seed=2)  # same object, green room
    new_object = _framed((200, 60, 30), (150, 140, 130), seed=3)  # blue object, same room
    centred = ClassicalEmbedder()
    assert cosine(centred.embed(base), centred.embed(new_background)) > 0.7
    assert (
        cosine(centred.embed(base), centred.embed(new_background))
        > cosine(centred.embed(base), centred.embed(new_object)) + 0.3
    )
    # Weighting every pixel equally (the descriptor before) lets the background dominate instead.
    uniform = ClassicalEmbedder(centre_sigma=None)
    assert cosine(uniform.embed(base), uniform.embed(new_background)) < cosine(
        uniform.embed(base), uniform.embed(new_object)
    )


def test_a_mask_takes_precedence_over_the_centre_weighting() -> None:
    img, mask = _scene((20, 20, 200))
    weighted = ClassicalEmbedder(centre_sigma=0.1).embed(img, mask)
    assert np.array_equal(weighted, ClassicalEmbedder(centre_sigma=None).embed(img, mask))
    # The masked object in a corner of a larger frame: every mask pixel votes equally wherever it sits.
    big = np.full((240, 320, 3), 120, dtype=np.uint8)
    big_mask = np.zeros((240, 320), dtype=np.uint8)
    big[:120, :160] = img
    big_mask[:120, :160] = mask
    emb = ClassicalEmbedder()
    assert cosine(emb.embed(big, big_mask), emb.embed(img, mask)) > 0.999
    assert cosine(emb.embed(big), emb.embed(img)) < 0.9  # unmasked, the centre of `big` is background


def test_centre_weights_peak_at_the_centre_and_scale_with_each_side() -> None:
    w = centre_weights(101, 201, 0.15)
    assert w.shape == (101, 201) and w[50, 100] == pytest.approx(1.0) and np.allclose(w, w[::-1, ::-1])
    one_sigma = float(np.exp(-0.5))  # at 0.15 of each side from the centre: 30 px across, 15 px down
    assert w[50, 130] == pytest.approx(one_sigma, rel=0.02) and w[65, 100] == pytest.approx(one_sigma, rel=0.02)
    assert w[0, 0] < 1e-4
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="centre_sigma"):
            ClassicalEmbedder(centre_sigma=bad)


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


def test_roc_auc_counts_ties_half() -> None:
    from ltmem.evals.bench_embedding import roc_auc

    assert roc_auc([0.9, 0.8], [0.1, 0.2, 0.3]) == 1.0
    assert roc_auc([0.1], [0.9]) == 0.0
    assert roc_auc([0.5, 0.5], [0.5]) == 0.5
    assert roc_auc([0.9, 0.4], [0.5, 0.1]) == 0.75


def test_real_frames_same_object_separates_from_different_objects_even_when_it_moved(demo_data: Path) -> None:
    """The uniform (pre-centre-weighting) descriptor scored AUC 0.81 / 0.82 and 0.64 / 0.65 on moved pairs."""
    from ltmem.evals.bench_embedding import evaluate, variants

    default = next(iter(variants()))  # the first variant is the default descriptor
    results = evaluate(demo_data, names=[default, "uniform (before)"])
    for env in ("lab-s", "lab-l"):
        new = results[default]["environments"][env]
        old = results["uniform (before)"]["environments"][env]
        assert new["auc"] >= 0.85 > old["auc"], env
        assert new["auc_moved"] >= 0.78 > old["auc_moved"], env
        assert new["auc_stayed"] >= old["auc_stayed"], env
        assert new["auc_vs_same_session"] >= 0.85, env
