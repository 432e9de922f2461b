"""`study suture --quick` and its defaults (bad flags of every command: tests/test_bad_input.py)."""
def test_quick_is_three_novices_one_throw():
    from harness.cli import build_parser
    from harness.study.sizes import study_size

    args = build_parser().parse_args(["study", "suture", "--quick", "--experts", "1"])
    assert study_size(args) == {"novices": 3, "intermediates": 0, "experts": 1, "throws": 1, "time_limit": 200.0}
    full = build_parser().parse_args(["study", "suture"])
    assert study_size(full) == {"novices": 7, "intermediates": 1, "experts": 1, "throws": None, "time_limit": None}
