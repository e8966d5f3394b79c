"""The CLI frame: help, usage errors, version."""

from usdanim.cli import COMMANDS, main


def test_help_lists_every_command(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in COMMANDS:
        assert name in out


def test_every_command_help_has_an_example(capsys):
    for name in COMMANDS:
        assert main([name, "--help"]) == 0
        out = capsys.readouterr().out
        assert "example:" in out and f"usdanim {name}" in out


def test_usage_error_exits_2(capsys):
    assert main(["no-such-command"]) == 2
    assert main([]) == 2


def test_version(capsys):
    assert main(["--version"]) == 0
    assert "usdanim" in capsys.readouterr().out


def test_main_leaves_the_host_programs_logging_as_it_was(tmp_path):
    import logging

    logger = logging.getLogger("usdanim")
    before = (logger.handlers[:], logger.level, logger.propagate)
    main(["bvh2usd", str(tmp_path / "missing.bvh"), "-o", str(tmp_path / "x.usda")])
    assert (logger.handlers[:], logger.level, logger.propagate) == before


def test_bad_option_values_are_usage_errors(capsys):
    for argv in (
        ["bvh2usd", "a.bvh", "-o", "a.usda", "--jobs", "0"],
        ["bvh2usd", "a.bvh", "-o", "a.usda", "--fps", "-3"],
        ["bvh2usd", "a.bvh", "-o", "a.usda", "--start", "x"],
        ["template", "-o", "t.usda", "--vertices", "10"],
        ["cutout", "p.png", "-o", "c.usda", "--max-side", "12"],
    ):
        assert main(argv) == 2, argv
    err = capsys.readouterr().err
    for text in (
        "must be at least 1: '0'",
        "a frame rate must be between 1 and 10000 frames per second: '-3'",
        "not a frame number: 'x'",
        "must be between 500 and 200000: '10'",
        "must be 0 (no limit) or at least 64: '12'",
    ):
        assert text in err
