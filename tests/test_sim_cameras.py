import numpy as np
import pytest

pytest.importorskip("pybullet")

from simulation import CameraConfig, WhiskEyeSim
from simulation.arenas import BLACK, COLOURS, WHITE, Arena, box


def red_columns(img):
    r, g, b = (img[..., i].astype(int) for i in range(3))
    mask = (r > 120) & (g < 70) & (b < 70)
    return np.flatnonzero(mask.any(axis=0))


@pytest.mark.parametrize("lateral", [0.3, -0.2, 0.0])
def test_coloured_object_lands_in_the_expected_columns(lateral):
    sim0 = WhiskEyeSim(Arena("t", "empty", ("rect", -3, 3, -3, 3), []), seed=0)
    head, rot = sim0.robot.head_transform()
    sim0.close()
    eye = head + rot @ np.array(CameraConfig().position)
    dist, half = 1.5, 0.05
    obj = box(eye[0] + dist + half, eye[1] + lateral, 2 * half, 2 * half, COLOURS["red"],
              height=1.2)
    sim = WhiskEyeSim(Arena("t", "red", ("rect", -3, 3, -3, 3), [obj]), seed=0)
    left, right = sim.eyes.render(*sim.robot.head_transform())
    sim.close()
    w = left.shape[1]
    for img, dy in ((left, 0.0), (right, 2 * CameraConfig().position[1])):
        cols = red_columns(img)
        assert len(cols) > 0
        # pinhole with a 90 degree field: u = W/2 * (1 - y / x) at the near face (x = dist)
        y = lateral + dy
        expect_lo = w / 2 * (1 - (y + half) / dist)
        expect_hi = w / 2 * (1 - (y - half) / dist)
        assert cols.min() >= np.floor(expect_lo) - 1 and cols.max() <= np.ceil(expect_hi) + 1
        assert abs(cols.mean() + 0.5 - w / 2 * (1 - y / dist)) <= 1.5


def test_black_white_grey_and_colour_are_distinct():
    pieces = [box(2.5, 0.8, 0.6, 0.6, BLACK, height=1.5), box(2.5, 0.0, 0.6, 0.6, WHITE, height=1.5),
              box(2.5, -0.8, 0.6, 0.6, COLOURS["green"], height=1.5)]
    sim = WhiskEyeSim(Arena("t", "bw", ("rect", -3, 3, -3, 3), pieces), seed=0)
    img, _ = sim.eyes.render(*sim.robot.head_transform())
    again, _ = sim.eyes.render(*sim.robot.head_transform())
    sim.close()
    assert img.shape == (45, 80, 3) and img.dtype == np.uint8
    assert np.array_equal(img, again)
    row = img[22].astype(int)
    bright = row.sum(1)
    assert bright.min() < 80 and bright.max() > 600  # black and white surfaces
    green = (row[:, 1] > row[:, 0] + 60) & (row[:, 1] > row[:, 2] + 60)
    assert green.any()
    floor = img[-1].astype(int)  # the bottom row sees the grey floor
    assert np.all(np.abs(floor - floor.mean()) < 40) and 60 < floor.mean() < 200


def test_custom_resolution():
    sim = WhiskEyeSim(Arena("t", "empty", ("rect", -3, 3, -3, 3), []), seed=0,
                      cameras=CameraConfig(width=32, height=18))
    left, right = sim.eyes.render(*sim.robot.head_transform())
    sim.close()
    assert left.shape == right.shape == (18, 32, 3)
    with pytest.raises(ValueError, match="fov_horizontal"):
        CameraConfig(fov_horizontal=200)
