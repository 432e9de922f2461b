"""Bench files: the bundled ones load, round-trip, and every mistake is reported with its field."""
import copy
import math
import subprocess
import sys
from pathlib import Path

import can
import numpy as np
import pytest
import yaml
from pydantic import ValidationError

from controller.bench import (
    BenchConfig, BenchError, CanBusConfig, PsmCanConfig, Sigma7TcpMaster, dump_bench, load_bench,
)
from controller.can_options import FORBIDDEN_INTERFACES, NETWORK_OPTIONS, network_peers
from controller.device_registry import BACKENDS, backend

BENCHES = Path(__file__).resolve().parent.parent / "harness" / "benches"


@pytest.fixture
def emulated() -> dict:
    return yaml.safe_load((BENCHES / "emulated.yaml").read_text())


def _error(data: dict, tmp_path: Path) -> str:
    path = tmp_path / "bench.yaml"
    path.write_text(yaml.safe_dump(data))
    return _load_error(path)


def _load_error(path: Path) -> str:
    """The BenchError message of loading `path`: one line that starts with the file's name."""
    with pytest.raises(BenchError) as caught:
        load_bench(path)
    message = str(caught.value)
    assert "\n" not in message and message.startswith(f"{path}: "), message
    return message


def test_bundled_benches_load_and_round_trip(tmp_path):
    for name in ("emulated", "lab-example"):
        bench = load_bench(BENCHES / f"{name}.yaml")
        path = tmp_path / f"{name}.yaml"
        path.write_text(dump_bench(bench, "a header\nof two lines"))
        assert path.read_text().startswith("# a header\n# of two lines\n")
        assert load_bench(path) == bench
    lab = load_bench(BENCHES / "lab-example.yaml")
    assert lab.psms["psm1"].bus.kwargs() == {"interface": "socketcan", "channel": "can0", "fd": True}
    np.testing.assert_allclose(lab.psms["psm1"].rotation, lab.psms["psm2"].rotation, atol=1e-12)
    assert [arm for arm, _, _ in lab.arms()] == [1, 2]


@pytest.mark.parametrize("edit, field, words", [
    (lambda d: d["masters"]["right"].pop("port"), "masters.right.port", "Field required"),
    (lambda d: d["masters"]["right"].update(port=70000), "masters.right.port", "less than or equal to 65535"),
    (lambda d: d["masters"]["left"].update(backend="sigma8"), "masters.left.backend", "'sigma7-tcp'"),
    (lambda d: d["masters"]["left"].update(watchdog=0.0), "masters.left.watchdog", "greater than 0"),
    (lambda d: d["masters"]["left"].update(wachdog=0.05), "masters.left.wachdog", "Extra inputs"),
    (lambda d: d["masters"]["right"].update(host="10.0.0.5"), "masters.right", "not loopback"),
    (lambda d: d["masters"]["right"].update(key_file="a", key_env="B"), "masters.right", "not both"),
    (lambda d: d["psms"]["psm1"]["bus"].update(interface="udp_multicast"), "psms.psm1.bus.interface",
     "network"),
    (lambda d: d["psms"]["psm1"]["bus"].update(interface="canbus9000"), "psms.psm1.bus.interface",
     "unknown python-can interface"),
    (lambda d: d["psms"]["psm2"]["bus"].pop("port"), "psms.psm2.bus", "socketcand needs port"),
    (lambda d: d["psms"]["psm2"]["bus"].update(host="192.168.1.9"), "psms.psm2.bus.host: 192.168.1.9",
     "is not loopback"),
    (lambda d: d["psms"]["psm2"].update(bus={"interface": "socketcan", "channel": "can1"}), "psms.psm2.bus",
     "socketcan needs fd: true"),
    (lambda d: d["psms"]["psm1"].update(R_camera_psm=[[1, 0, 0], [0, 1, 0], [0, 0, 0.5]]),
     "psms.psm1.R_camera_psm", "must be a rotation"),
    (lambda d: d["psms"]["psm1"].update(R_camera_psm=[[1, 0, 0], [0, 1, 0], [0, 0, -1]]),
     "psms.psm1.R_camera_psm", "det = -1"),
    (lambda d: d["psms"]["psm1"].update(R_camera_psm=[[1, 0, 0], [0, 1, 0], [0, 0, float("nan")]]),
     "psms.psm1.R_camera_psm", "finite number"),
    (lambda d: d["psms"]["psm1"].update(T_camera_psm=np.eye(4).tolist()), "psms.psm1", "exactly one"),
    (lambda d: d["psms"]["psm1"].update(R_camera_psm=None, T_camera_psm=[*np.eye(4)[:3].tolist(), [0, 0, 1, 1]]),
     "psms.psm1.T_camera_psm", "[0, 0, 0, 1]"),
    (lambda d: d["psms"].pop("psm2"), "masters.left drives psms.psm2", "give both or neither"),
    (lambda d: d["psms"].update(psm3=d["psms"]["psm1"]), "psms.psm3", "'psm1' or 'psm2'"),
    (lambda d: d["teleop"].update(scale=0.5), "teleop.scale", "less than or equal to 0.4"),
    (lambda d: d["teleop"].update(heartbeat_timeout=-1), "teleop.heartbeat_timeout", "greater than 0"),
])
def test_validation_errors_name_the_file_and_the_field(emulated, tmp_path, edit, field, words):
    data = copy.deepcopy(emulated)
    edit(data)
    message = _error(data, tmp_path)
    assert str(tmp_path / "bench.yaml") in message
    assert field in message and words in message, message


def test_a_bench_with_one_pair_is_one_arm(emulated):
    data = copy.deepcopy(emulated)
    del data["masters"]["left"], data["psms"]["psm2"]
    bench = BenchConfig.model_validate(data)
    assert [(arm, master.port) for arm, master, _ in bench.arms()] == [(1, 47301)]
    del data["masters"]["right"], data["psms"]["psm1"]
    with pytest.raises(ValueError, match="at least one master"):
        BenchConfig.model_validate(data)


def test_python_can_options_pass_through_to_the_bus(emulated):
    data = copy.deepcopy(emulated)
    data["psms"]["psm1"]["bus"] = {"interface": "virtual", "channel": "x", "fd": True, "rx_queue_size": 64}
    bench = BenchConfig.model_validate(data)
    assert bench.psms["psm1"].bus.kwargs() == {"interface": "virtual", "channel": "x", "fd": True, "rx_queue_size": 64}
    assert bench.psms["psm1"].describe() == "psm-can virtual channel x"


# --- every python-can bus stays on loopback -------------------------------------------
def test_every_python_can_interface_is_classified():
    """A python-can release (or plugin) with a new interface fails here until someone says
    which of its options, if any, names a network peer (controller.can_options.NETWORK_OPTIONS)."""
    known = set(can.interfaces.VALID_INTERFACES)
    assert known == set(can.interfaces.BACKENDS)
    assert not set(NETWORK_OPTIONS) & set(FORBIDDEN_INTERFACES)
    assert set(NETWORK_OPTIONS) | set(FORBIDDEN_INTERFACES) == known, known ^ (set(NETWORK_OPTIONS) | set(FORBIDDEN_INTERFACES))
    assert {kind for options in NETWORK_OPTIONS.values() for kind in options.values()} == {"host", "url"}


@pytest.mark.parametrize("bus, field, value", [
    ({"interface": "slcan", "channel": "socket://10.9.8.7:3333"}, "channel", "socket://10.9.8.7:3333"),
    ({"interface": "slcan", "channel": "rfc2217://lab-bridge:2217"}, "channel", "rfc2217://lab-bridge:2217"),
    ({"interface": "serial", "channel": "spy://socket://10.0.0.1:4000"}, "channel", "spy://socket://10.0.0.1:4000"),
    ({"interface": "robotell", "channel": "socket://[2001:db8::1]:3333"}, "channel", "socket://[2001:db8::1]:3333"),
    ({"interface": "socketcand", "channel": "can0", "host": "lab-pc", "port": 29536}, "host", "lab-pc"),
    ({"interface": "socketcand", "channel": "can0", "host": "128.0.0.1", "port": 29536}, "host", "128.0.0.1"),
])
def test_a_bus_that_reaches_off_loopback_is_refused_naming_the_file_and_field(emulated, tmp_path, bus, field, value):
    data = copy.deepcopy(emulated)
    data["psms"]["psm1"]["bus"] = bus
    message = _error(data, tmp_path)
    assert f"{tmp_path / 'bench.yaml'}: psms.psm1.bus.{field}: {value} is not loopback" in message, message


@pytest.mark.parametrize("bus", [
    {"interface": "slcan", "channel": "socket://127.0.0.1:3333"},
    {"interface": "slcan", "channel": "socket://localhost:3333"},
    {"interface": "serial", "channel": "rfc2217://[::1]:2217"},
    {"interface": "slcan", "channel": "/dev/ttyACM0"},
    {"interface": "serial", "channel": "loop://"},
    {"interface": "robotell", "channel": "hwgrep://0403:6001"},
    {"interface": "socketcand", "channel": "can0", "host": "127.5.5.5", "port": 29536},
    {"interface": "socketcand", "channel": "can0", "host": "::1", "port": 29536},
    {"interface": "pcan", "channel": "PCAN_USBBUS1", "bitrate": 1000000},
])
def test_loopback_and_local_buses_pass(bus):
    assert CanBusConfig(**bus).kwargs() == bus


def test_an_unclassified_interface_with_a_host_like_option_is_refused_unless_loopback(monkeypatch):
    assert network_peers("a-plugin", {"host": "10.0.0.1", "gateway": "10.0.0.3:29536", "bridge": "tcp://10.0.0.2:5",
                                      "device": "/dev/ttyUSB0", "mode": "fast", "bitrate": 500000}) == \
        [("host", "10.0.0.1"), ("gateway", "10.0.0.3"), ("bridge", "10.0.0.2")]
    assert network_peers("a-plugin", {"server": "lab-pc", "url": "socket://localhost:1"}) == \
        [("server", "lab-pc"), ("url", "localhost")]
    monkeypatch.delitem(NETWORK_OPTIONS, "virtual")  # as if python-can had just added it
    for option, value in (("hostname", "lab-pc"), ("remote", "192.168.0.7"), ("peer", "10.1.1.1:80")):
        with pytest.raises(ValidationError, match=f"{value} is not loopback") as caught:
            CanBusConfig(interface="virtual", channel="x", **{option: value})
        assert [error["loc"] for error in caught.value.errors()] == [(option,)]
    assert CanBusConfig(interface="virtual", channel="x", host="127.0.0.1").kwargs()["host"] == "127.0.0.1"


# --- every number at load: finite and in range ----------------------------------------
def _set(*keys):
    """An edit that puts a value at the path `keys` of the bench data."""
    def edit(data, value):
        for key in keys[:-1]:
            data = data[key]
        data[keys[-1]] = value
    return edit


def _pose(data, value):
    T = np.eye(4).tolist()
    T[0][3] = value
    data["psms"]["psm1"].update(R_camera_psm=None, T_camera_psm=T)


#: (field as reported, edit, out-of-range values and words each gives besides NaN and inf)
NUMERIC_FIELDS = [
    ("masters.right.port", _set("masters", "right", "port"), [(-1, "greater than or equal to 1"),
                                                             (70000, "less than or equal to 65535")]),
    ("masters.left.watchdog", _set("masters", "left", "watchdog"), [(-0.01, "greater than 0"),
                                                                   (2.0, "less than or equal to 1")]),
    ("masters.left.connect_timeout", _set("masters", "left", "connect_timeout"), [(-1.0, "greater than 0"),
                                                                                 (61.0, "less than or equal to 60")]),
    ("psms.psm2.R_camera_psm.1.2", lambda d, v: d["psms"]["psm2"]["R_camera_psm"][1].__setitem__(2, v),
     [(-1.5, "greater than or equal to -1"), (1.5, "less than or equal to 1")]),
    ("psms.psm1.T_camera_psm.0.3", _pose, [(-6.0, "greater than or equal to -5"), (6.0, "less than or equal to 5")]),
    ("psms.psm1.bus.port", _set("psms", "psm1", "bus", "port"), [(-1, "negative"), (70000, "not a TCP/UDP port"),
                                                                 (1.5, "not a TCP/UDP port")]),
    ("psms.psm2.bus.rx_queue_size", _set("psms", "psm2", "bus", "rx_queue_size"), [(-64, "negative")]),
    ("psms.psm2.bus.can_filters.0.can_mask", lambda d, v: d["psms"]["psm2"]["bus"].update(
        can_filters=[{"can_id": 0x120, "can_mask": v}]), [(-1, "negative")]),
    ("teleop.scale", _set("teleop", "scale"), [(-0.3, "greater than or equal to 0.2"), (0.5, "less than or equal to 0.4")]),
    ("teleop.heartbeat_timeout", _set("teleop", "heartbeat_timeout"), [(-1, "greater than 0"),
                                                                       (11, "less than or equal to 10")]),
]


@pytest.mark.parametrize("field, edit, bad", NUMERIC_FIELDS, ids=[f[0] for f in NUMERIC_FIELDS])
def test_every_number_is_finite_and_in_range_at_load(emulated, tmp_path, field, edit, bad):
    for value, words in [(math.nan, "finite"), (math.inf, ""), (-math.inf, ""), *bad]:
        data = copy.deepcopy(emulated)
        edit(data, value)
        message = _error(data, tmp_path)
        assert f": {field}: " in message and words in message, (value, message)
        if not math.isfinite(value):  # refused as non-finite, whatever bound it would also break
            assert "finite" in message, message


@pytest.mark.parametrize("content, words", [
    (b"name: x\ncolour: red\n", "colour: Extra inputs are not permitted"),
    (b"name: [unclosed\nmasters: {}\n", "not valid YAML at line 2, column 8: expected ',' or ']'"),
    (b"just a scalar\n", "a bench file is a YAML mapping (name, masters, psms, teleop), got a string"),
    (b"42\n", "got a number"),
    (b"", "got an empty file"),
    (b"- a\n- list\n", "got a list"),
    (bytes(range(256)), "not a YAML text file: byte 128: invalid start byte"),
    (b"name: a\x00b\n", "not a YAML text file: byte 7: special characters are not allowed"),
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "not a YAML text file: byte 0: invalid start byte"),
])
def test_a_file_that_is_no_bench_is_one_line_naming_it(tmp_path, content, words):
    path = tmp_path / "bench.yaml"
    path.write_bytes(content)
    assert words in _load_error(path)


def test_a_directory_or_a_missing_file_is_one_line_naming_it(tmp_path):
    assert "is a directory" in _load_error(tmp_path)
    assert "No such file or directory" in _load_error(tmp_path / "absent.yaml")


def test_a_computed_rotation_with_its_rounding_loads(emulated):
    """Rotations computed in floating point carry entries such as -1.0000000000000002 (the
    rig's turned scenes do): the entry bound allows the rotation tolerance."""
    data = copy.deepcopy(emulated)
    data["psms"]["psm1"]["R_camera_psm"] = [[1.0, 0.0, 0.0], [0.0, -1.0000000000000002, 0.0], [0.0, 0.0, -1.0]]
    assert BenchConfig.model_validate(data).psms["psm1"].rotation[1, 1] == -1.0000000000000002


# --- the device registry ------------------------------------------------------------
def test_every_backend_the_schema_allows_has_an_opener_class_in_the_registry():
    allowed = {model.model_fields["backend"].annotation.__args__[0] for model in (Sigma7TcpMaster, PsmCanConfig)}
    assert set(BACKENDS) == allowed == {"sigma7-tcp", "psm-can"}
    for name, target in BACKENDS.items():
        opener = backend(name)
        assert f"{opener.__module__}:{opener.__qualname__}" == target and callable(opener.open)


def test_reading_a_bench_file_imports_neither_the_controller_nor_any_device_code():
    """The schema stands alone: the registry imports a backend's module only when it opens one."""
    code = ("import sys; from controller.bench import load_bench; "
            f"load_bench({str(BENCHES / 'lab-example.yaml')!r}); "
            "print(sorted(m for m in ('controller.controller', 'controller.device_backends', 'firmware_io.psm_bus', "
            "'firmware_io.sigma7', 'can.interfaces.socketcand') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
