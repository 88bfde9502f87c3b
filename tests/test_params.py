"""Every override path (aif.* params on the vType or vehicle, --set) goes through resolve_params."""
import math

import pytest

from aif_controller.cosim.scenario import load_scenario
from aif_controller.errors import UserError
from aif_controller.model.params import Params, describe_parameters, parameter_names, resolve_params
from aif_controller.options import parse_assignments

CFG = """<configuration><input><net-file value="{net}"/><route-files value="r.rou.xml"/></input>
<time><step-length value="0.1"/><end value="5"/></time></configuration>"""


def write_routes(tmp_path, net, vtype_params="", vehicle_params=""):
    (tmp_path / "s.sumocfg").write_text(CFG.format(net=net))
    (tmp_path / "r.rou.xml").write_text(f"""<routes>
  <vType id="car" length="4.2" width="1.72">{vtype_params}</vType>
  <vehicle id="ego" type="car" route="r" depart="0">
    <param key="aif.controller" value="active_inference"/>{vehicle_params}
  </vehicle>
  <route id="r" edges="east"/>
</routes>""")
    return tmp_path / "s.sumocfg"


@pytest.fixture
def net():
    from conftest import NETS
    return NETS / "two_lane_road" / "two_lane_road.net.xml"


def test_defaults_and_listing():
    p = resolve_params()
    assert p == Params()
    assert p.driver.dt == 0.2 and p.driver.horizon == 30 and p.driver.particles == 75
    names = parameter_names()
    for canonical in ("dt", "horizon", "particles", "cem_samples", "cem_elites", "cem_iterations",
                      "norm_candidates", "surprise_rate", "surprise_threshold", "v_des",
                      "perception_range", "emotion_window", "valence_scale"):
        assert canonical in names
    assert [n for n, _, _ in describe_parameters()] == names


def test_unknown_name_names_its_source():
    with pytest.raises(UserError, match=r"^--set: unknown parameter 'horizn'; did you mean 'horizon'"):
        resolve_params(parse_assignments(["horizn=3"]))


def test_wrong_type_names_parameter_and_source():
    with pytest.raises(UserError, match=r"--set: parameter 'horizon' expects an integer, got 'ten'"):
        resolve_params(parse_assignments(["horizon=ten"]))
    with pytest.raises(UserError, match="horizon"):
        resolve_params(parse_assignments(["horizon=0"]))  # out of range
    with pytest.raises(UserError, match="expected name=value"):
        parse_assignments(["horizon"])


def test_sumo_param_path_equals_set_path(tmp_path, net):
    cfg = write_routes(tmp_path, net, vehicle_params='<param key="aif.horizon" value="12"/>'
                                                     '<param key="aif.v_des" value="17.88"/>')
    sc = load_scenario(cfg)
    from_sumo = resolve_params(sc.ego_overrides)
    from_cli = resolve_params(parse_assignments(["horizon=12", "v_des=17.88"]))
    assert from_sumo == from_cli
    assert from_sumo.driver.horizon == 12 and from_sumo.driver.v_des == 17.88


def test_vehicle_param_wins_over_vtype_and_set_wins_over_both(tmp_path, net):
    cfg = write_routes(tmp_path, net, vtype_params='<param key="aif.horizon" value="8"/>'
                                                   '<param key="aif.particles" value="20"/>',
                       vehicle_params='<param key="aif.horizon" value="12"/>')
    sc = load_scenario(cfg)
    p = resolve_params(sc.ego_overrides)
    assert p.driver.horizon == 12 and p.driver.particles == 20
    p = resolve_params(list(sc.ego_overrides) + parse_assignments(["horizon=9"]))
    assert p.driver.horizon == 9
    assert math.isnan(Params().driver.v_des)


def test_unknown_sumo_param_names_route_file_and_vehicle(tmp_path, net):
    cfg = write_routes(tmp_path, net, vehicle_params='<param key="aif.horizn" value="12"/>')
    sc = load_scenario(cfg)
    with pytest.raises(UserError) as err:
        resolve_params(sc.ego_overrides)
    msg = str(err.value)
    assert "r.rou.xml" in msg and "vehicle 'ego'" in msg and "aif.horizn" in msg
    assert "did you mean 'horizon'" in msg


def test_wrong_typed_sumo_param(tmp_path, net):
    cfg = write_routes(tmp_path, net, vtype_params='<param key="aif.particles" value="many"/>')
    with pytest.raises(UserError, match=r"r\.rou\.xml: vType 'car' param 'aif\.particles'.*expects an integer"):
        resolve_params(load_scenario(cfg).ego_overrides)


def test_controller_and_maneuver_keys_are_not_model_params(tmp_path, net):
    cfg = write_routes(tmp_path, net)
    assert load_scenario(cfg).ego_overrides == ()


def test_every_parameter_declares_its_range_unit_and_meaning():
    """Each field carries its valid range (numbers), unit and one-line meaning beside its
    default (``ranges.param``); the default lies in the range, and ``aif-sumo params`` reads
    them from there."""
    import dataclasses

    from aif_controller.model.emotion import EmotionParams
    from aif_controller.model.params import DriverParams, parameter_info
    from aif_controller.model.ranges import field_info

    for cls in (DriverParams, EmotionParams):
        for f in dataclasses.fields(cls):
            valid, unit, meaning = field_info(f)
            assert meaning and "\n" not in meaning, f.name
            numeric = isinstance(f.default, (int, float)) and not isinstance(f.default, bool)
            assert (valid is not None) == numeric, f.name
            if numeric:
                assert f.default in valid, f.name
            assert parameter_info(f.name) == (str(valid) if numeric else "", unit, meaning)
