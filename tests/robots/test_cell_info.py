import json

import numpy as np

from cell.cli import main


def test_info_json_parses_and_describes_the_cell(capsys, cell):
    assert main(["info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert [a["name"] for a in info["arms"]] == ["left", "right"]
    left = info["arms"][0]
    np.testing.assert_allclose(left["base_xyz"], cell.config.arm("left").T_world_base[:3, 3])
    np.testing.assert_allclose(left["home_tcp_xyz"], cell.frame_pose("left_tcp", cell.q_home)[:3, 3], atol=1e-6)
    assert info["gripper"]["stroke"] == [0.0, 0.14]
    assert info["gripper"]["force_range"] == [10.0, 125.0]
    assert len(info["cameras"]) == 2 and info["cameras"][0]["width"] == 640
    assert 70 < info["cameras"][0]["fov_deg"][0] < 80
    assert info["table"]["size"] == [1.4, 1.6]


def test_info_text_and_config_errors(capsys, tmp_path):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "arm left" in out and "kinect_right" in out
    bad = tmp_path / "cell.toml"
    bad.write_text("[table]\nsize = [1.0, 1.0]\n")
    assert main(["info", "--config", str(bad)]) == 2
    assert "missing key" in capsys.readouterr().err
