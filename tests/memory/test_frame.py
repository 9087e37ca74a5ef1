"""Which axis of an environment's frame is vertical, learned from where its objects are."""

import numpy as np
import pytest

from ltmem.memory.frame import in_frame, vertical_axis


def room(n: int = 12, seed: int = 0) -> np.ndarray:
    """Places in an 8 x 6 m room, at heights 0.1 to 1.8 m, z up."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0, 8, n), rng.uniform(0, 6, n), rng.uniform(0.1, 1.8, n)])


@pytest.mark.parametrize("up", [0, 1, 2])
def test_the_axis_the_places_spread_least_along_is_vertical(up: int) -> None:
    places = room()
    # The same room in a frame whose vertical is `up` (a cyclic permutation keeps it right-handed).
    assert vertical_axis(in_frame(places, up)) == up


def test_the_authors_y_up_labs_read_as_y_up() -> None:
    # Spreads like Lab-S's (x 2.1 m, y 0.6 m, z 1.2 m): the heights are y.
    rng = np.random.default_rng(1)
    places = np.column_stack([rng.normal(0, 2.1, 10), rng.normal(1.1, 0.6, 10), rng.normal(0, 1.2, 10)])
    assert vertical_axis(places) == 1


def test_z_stands_where_no_axis_is_clearly_the_thinnest() -> None:
    rng = np.random.default_rng(2)
    # A corridor 1.6 m wide, its objects along both walls and up to 2 m high: width and heights spread alike.
    walls = rng.choice([0.1, 1.5], 12) + rng.normal(0, 0.1, 12)
    corridor = np.column_stack([rng.uniform(0, 20, 12), walls, rng.uniform(0, 2.0, 12)])
    assert vertical_axis(corridor) == 2
    # Too few places to say anything, however thin one axis looks.
    assert vertical_axis(room(n=4)[:, [0, 2, 1]]) == 2
    assert vertical_axis(np.zeros((0, 3))) == 2
