"""The CLI shell: every command registers, and names kept at module level for a fast
start-up agree with the registries they stand in for."""

from readtheroom.cli.main import build_parser


def test_every_command_registers():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name in (
        "inspect",
        "simulate",
        "keypoints",
        "train",
        "detect",
        "eval",
        "reason",
        "run",
        "review",
        "ros2",
        "demo",
    ):
        assert name in sub.choices, name


def test_keypoints_help_names_the_registered_backends():
    from readtheroom.cli import keypoints
    from readtheroom.perception import DEFAULT_BACKEND, POSE_BACKENDS

    assert set(keypoints.BACKENDS.split(", ")) == set(POSE_BACKENDS.names())
    assert keypoints.DEFAULT_BACKEND == DEFAULT_BACKEND
