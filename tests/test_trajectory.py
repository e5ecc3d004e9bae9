"""`trex replay --trajectory` and `--model-file`: what a user audits and edits."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import trex
from controller.errors import TrexError
from tests.conftest import built
from trex.cli import main

TAIL = "results/paper/tail/best.npz"


def test_trajectory_holds_every_tick_and_loads_without_pickle(tmp_path):
    path = tmp_path / "t.npz"
    r = trex.replay(TAIL, steps=120, trajectory=path)
    assert r.to_dict()["trajectory"] == str(path)
    with np.load(path, allow_pickle=False) as z:
        t, qpos, qvel, ctrl = z["time"], z["qpos"], z["qvel"], z["ctrl"]
        names, xml = list(z["joint_names"]), str(z["model_xml"])
        bodies = list(z["body_names"])
    m = built("tail").model
    assert t.shape == (121,) and qpos.shape == (121, m.nq) and qvel.shape == (121, m.nv)
    assert ctrl.shape == (121, m.nu) and np.isnan(ctrl[-1]).all()
    np.testing.assert_allclose(np.diff(t), 1 / 60, rtol=1e-9)
    assert names == list(built("tail").joint_names) and "torso" in bodies
    # The MJCF it holds is the model the replay ran (MuJoCo's writer keeps 6 significant
    # digits): its stand pose is row 0.
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("stand").id)
    np.testing.assert_allclose(data.qpos, qpos[0], rtol=1e-5, atol=1e-6)
    # Re-simulating the first tick from row 0 with its ctrl gives row 1.
    data.qvel[:] = qvel[0]
    data.ctrl[:] = ctrl[0]
    mujoco.mj_step(model, data, nstep=round((1 / 60) / model.opt.timestep))
    np.testing.assert_allclose(data.qpos, qpos[1], rtol=1e-4, atol=1e-4)


def test_replay_on_an_exported_model_file_matches_the_builtin(tmp_path):
    xml = tmp_path / "tail.xml"
    assert main(["model", "--model", "tail", "--export", str(xml)]) == 0
    a = trex.replay(TAIL, steps=300).to_dict()
    b = trex.replay(TAIL, steps=300, model_file=xml).to_dict()
    assert b["model_file"] == str(xml)
    # The export rounds to 6 significant digits, so the two runs part slowly (0.01 % of E
    # after 5 s here), not bit for bit.
    assert b["fitness"] == pytest.approx(a["fitness"], rel=2e-3)
    # An edit the user made shows: the destination moved 5 m further.
    text = xml.read_text()
    moved = tmp_path / "far.xml"
    spec = mujoco.MjSpec.from_string(text)
    spec.site("destination").pos[0] += 5.0
    moved.write_text(spec.to_xml())
    c = trex.replay(TAIL, steps=300, model_file=moved).to_dict()
    assert c["min_eye_distance_m"] > a["min_eye_distance_m"] + 4


def test_a_model_file_that_lacks_what_the_controller_needs_is_named(tmp_path, capsys):
    xml = tmp_path / "tail.xml"
    main(["model", "--model", "tail", "--export", str(xml)])
    spec = mujoco.MjSpec.from_file(str(xml))
    spec.delete(spec.site("destination"))
    broken = tmp_path / "broken.xml"
    broken.write_text(spec.to_xml())
    with pytest.raises(TrexError, match="lacks what the controller needs: site destination"):
        trex.replay(TAIL, steps=10, model_file=broken)
    (tmp_path / "junk.xml").write_text("<mujoco><nonsense/>")
    for bad in (broken, tmp_path / "junk.xml", tmp_path / "missing.xml"):
        assert main(["replay", TAIL, "--steps", "10", "--model-file", str(bad)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err, err
    for out in (tmp_path / "t.txt", tmp_path / "nowhere" / "t.npz"):
        assert main(["replay", TAIL, "--steps", "10", "--trajectory", str(out)]) == 2
        assert not out.exists()
