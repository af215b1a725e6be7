"""The CLI shell: every command registers, its plug-in flags come from the registries,
renamed flags keep their old spelling for a release, and ``--help`` imports no stage."""

import subprocess
import sys

import pytest

from readtheroom.cli.main import build_parser, main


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


def _subparser(*names: str):  # type: ignore[no-untyped-def]
    parser = build_parser()
    for name in names:
        sub = next(a for a in parser._actions if a.dest in ("command", "eval_kind", "ros2_command"))
        parser = sub.choices[name]
    return parser


def test_keypoints_help_names_the_registered_backends_and_their_options():
    from readtheroom.options import option_specs
    from readtheroom.perception import DEFAULT_BACKEND, POSE_BACKENDS

    text = _subparser("keypoints").format_help()
    for plugin in POSE_BACKENDS:
        assert plugin.name in text
        for spec in option_specs(plugin.options):
            assert spec.name in text, (plugin.name, spec.name)
    assert f"(default: {DEFAULT_BACKEND})" in " ".join(text.split())  # wherever it wraps


@pytest.mark.parametrize("command", [("reason",), ("run",), ("ros2", "run")])
def test_vlm_flags_come_from_the_registry(command):
    from readtheroom.options import option_specs
    from readtheroom.stage2 import STRATEGIES, VLM_BACKENDS

    parser = _subparser(*command)
    flags = set(parser._option_string_actions)
    for plugin in VLM_BACKENDS:
        for spec in option_specs(plugin.options):
            if spec.cli and spec.kind:
                flag = "--vlm-model" if spec.name == "model" else "--" + spec.name.replace("_", "-")
                assert flag in flags, (command, plugin.name, spec.name)
    text = parser.format_help()
    assert all(name in text for name in VLM_BACKENDS.names() + STRATEGIES.names())
    assert "default 120.0 s" in text  # the timeout's default and unit, from its option


def test_backend_options_reach_only_the_chosen_backend():
    from readtheroom.cli.flags import chosen_options
    from readtheroom.cli.reason import VLM_OPTIONS
    from readtheroom.stage2 import VLM_BACKENDS

    def backend_options(args):  # type: ignore[no-untyped-def]
        return chosen_options(args, VLM_BACKENDS, args.vlm, VLM_OPTIONS)

    parser = _subparser("reason")
    given = [
        "--thinking-budget",
        "0",
        "--video-mode",
        "frames",
        "--vlm-model",
        "m",
        "--retries",
        "2",
    ]
    args = parser.parse_args(
        ["ev.jsonl", "--recording", "r.mp4", "--out", "o", "--vlm", "gemini", *given]
    )
    assert backend_options(args) == {"thinking_budget": 0, "model": "m", "retries": 2}
    args.vlm = "openai"
    assert backend_options(args) == {"video_mode": "frames", "model": "m", "retries": 2}


def test_a_bad_option_value_is_one_line_naming_it(tmp_path, capsys):
    events = tmp_path / "ev.jsonl"
    events.write_text("")
    argv = ["reason", str(events), "--recording", "r.mp4", "--out", str(tmp_path / "o")]
    assert main([*argv, "--vlm", "gemini", "--retries", "-1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [
        "readtheroom reason: error: VLM backend 'gemini': option retries=-1: must be >= 0"
    ]
    assert main([*argv, "--vlm", "claude"]) == 2
    assert (
        "unknown VLM backend 'claude'; choose one of: gemini, heuristic" in capsys.readouterr().err
    )


@pytest.mark.parametrize(
    ("argv", "old", "new", "dest", "value"),
    [
        (["run", "rec", "--out", "o"], "--model", "--detector", "detector", "m.skops"),
        (["detect", "rec", "--out", "o"], "--model", "--detector", "detector", "m.skops"),
        (["eval", "stage1", "ds", "--out", "o"], "--model", "--detector", "detector", "m.skops"),
        (["eval", "policies", "ds", "--out", "o"], "--model", "--detector", "detector", "m.skops"),
        (
            ["reason", "ev", "--recording", "r", "--out", "o"],
            "--model",
            "--vlm-model",
            "vlm_model",
            "q",
        ),
        (["keypoints", "rec", "--out", "o"], "--backend", "--pose", "pose", "zed"),
    ],
)
def test_renamed_flags_keep_their_old_spelling_with_one_warning(
    argv, old, new, dest, value, capsys
):
    parser = build_parser()
    new_args = parser.parse_args([*argv, new, value])
    assert capsys.readouterr().err == ""
    old_args = parser.parse_args([*argv, old, value])
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{old} is deprecated, use {new}" in err
    assert str(getattr(old_args, dest)) == str(getattr(new_args, dest)) == value
    help_text = _subparser(
        *[
            a
            for a in argv
            if a in ("run", "detect", "eval", "stage1", "policies", "reason", "keypoints")
        ]
    ).format_help()
    assert new in help_text and f"{old} " not in help_text


def test_top_level_help_imports_no_stage():
    code = (
        "import sys\n"
        "from readtheroom.cli.main import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "heavy = [m for m in ('readtheroom.stage2', 'readtheroom.perception', "
        "'readtheroom.decisions', 'readtheroom.recordings', 'numpy', 'asyncio') if m in sys.modules]\n"
        "print(heavy)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"
    assert "reason" in out.stdout and "keypoints" in out.stdout  # every command is listed


@pytest.mark.parametrize(
    ("flag", "value", "family"),
    [
        ("--pose", "openpose", "pose backend"),
        ("--strategy", "vote", "prompting strategy"),
        ("--policy", "greedy", "policy"),
        ("--gate", "always", "gate"),
        ("--vlm", "claude", "VLM backend"),
    ],
)
def test_run_refuses_an_unknown_plugin_name_before_any_work(flag, value, family, tmp_path, capsys):
    argv = ["run", str(tmp_path / "absent.mp4"), "--detector", str(tmp_path / "absent.skops")]
    assert main([*argv, "--out", str(tmp_path / "o"), flag, value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"unknown {family} {value!r}; choose one of" in err[0]
    assert not (tmp_path / "o").exists()
