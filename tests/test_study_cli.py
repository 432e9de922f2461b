"""`study` and `dataset` refuse bad arguments with a clear message before simulating anything."""
import pytest

from harness.cli import main


@pytest.mark.parametrize("argv, message", [
    (["study", "suture", "--model", "/nonexistent/model.srm"], "model.srm"),
    (["study", "suture", "--novices", "0", "--intermediates", "0", "--experts", "0"], "not all 0"),
    (["study", "suture", "--quick", "--throws", "0"], "--throws must be at least 1"),
    (["study", "reaching", "--participants", "0"], "--participants must be at least 1"),
    (["dataset", "--operator", "expert", "--recordings", "0", "--out", "unused"], "--recordings must be at least 1"),
])
def test_bad_arguments_exit_2_with_a_reason(argv, message, capsys):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_quick_is_three_novices_one_throw():
    from harness.cli import build_parser
    from harness.commands.study import _counts

    args = build_parser().parse_args(["study", "suture", "--quick", "--experts", "1"])
    assert _counts(args) == {"novices": 3, "intermediates": 0, "experts": 1, "throws": 1, "time_limit": 200.0}
    full = build_parser().parse_args(["study", "suture"])
    assert _counts(full) == {"novices": 7, "intermediates": 1, "experts": 1, "throws": None, "time_limit": None}
