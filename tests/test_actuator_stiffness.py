"""`actuator_stiffness_scale`: a run's physics field that softens (or stiffens) the animal's
position actuators, and only their stiffness (docs/model.md, "Actuator stiffness")."""

from __future__ import annotations

import numpy as np
import pytest

from controller.errors import ConfigError
from sim.physics import check_physics
from sim.variants import build_variant


def test_it_scales_every_position_actuators_kp_and_nothing_else():
    plain = build_variant("biped").model
    soft = build_variant("biped", physics={"actuator_stiffness_scale": 0.7,
                                            "hip_yaw": True}).model
    yawed = build_variant("biped", physics={"hip_yaw": True}).model
    assert soft.nu == yawed.nu == plain.nu + 2
    # position actuators: gainprm[0] = kp, biasprm[1] = -kp, biasprm[2] = -kv
    np.testing.assert_allclose(soft.actuator_gainprm[:, 0], 0.7 * yawed.actuator_gainprm[:, 0])
    np.testing.assert_allclose(soft.actuator_biasprm[:, 1], 0.7 * yawed.actuator_biasprm[:, 1])
    np.testing.assert_array_equal(soft.actuator_biasprm[:, 2], yawed.actuator_biasprm[:, 2])
    np.testing.assert_array_equal(soft.actuator_forcerange, yawed.actuator_forcerange)
    assert not np.allclose(soft.actuator_gainprm[:6, 0], plain.actuator_gainprm[:, 0])


def test_its_range_is_checked_and_the_rig_refuses_it():
    from trex.run_config import config_from_dict

    assert check_physics({"actuator_stiffness_scale": 0.7}) == {"actuator_stiffness_scale": 0.7}
    with pytest.raises(ConfigError, match=r"actuator_stiffness_scale must be a number in "
                                          r"\[0.2, 2\]"):
        check_physics({"actuator_stiffness_scale": 0.1})
    with pytest.raises(ConfigError, match="servo-params"):
        config_from_dict({"model": "rig", "physics": {"actuator_stiffness_scale": 0.7}})
