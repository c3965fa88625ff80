"""SLAM back-end values that no run-level test pins down: injection, the settings record."""

import json

import numpy as np

from multipred.slam import PoseCells, RatSLAM

SMALL = (15, 15, 36)


def test_injection_adds_energy_to_the_nearest_wrapped_cell_only():
    pc = PoseCells(SMALL, 0.1, backend="numpy")
    rng = np.random.default_rng(0)
    pc.activity = rng.random(SMALL)
    before = pc.activity.copy()
    pc.inject((15.4, -0.6, 36.2), 0.25)   # rounds to (15, -1, 36), wraps to (0, 14, 0)
    expected = before.copy()
    expected[0, 14, 0] += 0.25
    np.testing.assert_array_equal(pc.activity, expected)
    for energy in (0.0, -0.5):            # no energy, or a negative one: nothing changes
        pc.inject((3, 3, 3), energy)
    np.testing.assert_array_equal(pc.activity, expected)


def test_settings_record_every_keyword_and_rebuild_the_same_back_end():
    given = {"view_threshold": 0.07, "view_metric": "cosine", "shape": [9, 11, 12],
             "cell_size": 0.3, "excitation_width": 5, "excitation_variance": 1.5,
             "inhibition_width": 3, "inhibition_variance": 2.5, "global_inhibition": 0.0003,
             "decode_radius": 2, "inject_energy": 0.2, "active_decay": 1.4,
             "decay_restore": 0.07, "inject_skip_newest": 4, "experience_threshold": 1.5,
             "correction": 0.4, "relax_loops": 7}
    slam = RatSLAM(**given, backend="numpy")
    assert slam.settings() == given
    json.dumps(slam.settings(), allow_nan=False)
    assert RatSLAM(**slam.settings(), backend="numpy").settings() == given
