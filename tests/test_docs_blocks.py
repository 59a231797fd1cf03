"""Every fenced code block of README.md and docs/*.md runs, so that a snippet cannot drift from the code.

* Python blocks are executed as written, in a temporary folder holding the inputs they name
  (``my_video.mp4``, ``camera.yaml``); the README's are run by ``tests/test_readme.py`` and
  docs/simulation.md's first by ``tests/test_user_outputs.py`` (checked here to be the blocks they pick).
* Shell blocks: every command line (continuations joined, comments stripped) is parsed by the real
  parser (the CLI's click commands, a benchmark script's argparse parser, the Makefile's targets), so a
  renamed or removed option fails; every line that can run here runs, in its short case (the table
  ``SHORT``, applied visibly), one block as one shell session in a folder with its inputs (a video, a
  calibration file, an image folder, a ROS 1 bag, a rosbag2 recording), with exit code 0 and every output
  it names written.  The lines that cannot run here are in one table, ``NOT_RUN``, with the reason.
* Other blocks: the JSON document is checked to be the shape ``looming estimate --json-out`` writes
  (its keys, at every level), an output line to be the form of the CLI's summary line, and the source
  tree to list the package's folders.
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import importlib.util
import json
import os
import re
import shlex
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
DOC_FILES = ["README.md", *sorted(f"docs/{p.name}" for p in (ROOT / "docs").glob("*.md"))]
SHELL_LANGS = ("bash", "sh", "shell", "console")


# --- the blocks ----------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Block:
    doc: str  # the file, relative to the repository
    line: int  # the line of the opening fence
    lang: str
    text: str

    @property
    def id(self) -> str:
        return f"{self.doc}:{self.line}"


_FENCE = re.compile(r"^(?P<indent> {0,3})(?P<fence>`{3,}|~{3,})\s*(?P<info>[^`\s]*)[^`]*$")


def doc_blocks(text: str, doc: str) -> list[Block]:
    """The fenced code blocks of a Markdown text."""
    lines, out, i = text.splitlines(), [], 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        fence = m["fence"]
        close = re.compile(rf"^ {{0,3}}{re.escape(fence[0])}{{{len(fence)},}}\s*$")
        j = i + 1
        while j < len(lines) and not close.match(lines[j]):
            j += 1
        assert j < len(lines), f"{doc}:{i + 1}: a code fence that is never closed"
        out.append(Block(doc, i + 1, m["info"].lower(), "\n".join(lines[i + 1 : j]) + "\n"))
        i = j + 1
    return out


BLOCKS = [b for doc in DOC_FILES for b in doc_blocks((ROOT / doc).read_text(), doc)]


def _blocks(*langs: str) -> list[Block]:
    return [b for b in BLOCKS if b.lang in langs]


# --- shell lines: words, the command, its parser ----------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Command:
    block: Block
    line: int  # the line in the document
    text: str  # as a user types it: continuations joined, the comment stripped
    words: tuple[str, ...]  # shell words, unquoted (the part before a pipe)
    globs: tuple[bool, ...]  # per word: an unquoted glob the shell expands
    pipe: str  # what the line pipes into ("" for nothing)

    @property
    def id(self) -> str:
        return f"{self.block.doc}:{self.line}"

    @property
    def kind(self) -> str:
        exe = self.words[0]
        if exe in ("looming", ".venv/bin/looming"):
            return "looming"
        if exe in ("python", "python3", ".venv/bin/python") and len(self.words) > 1 and re.fullmatch(r"benchmarks/\w+\.py", self.words[1]):
            return "script"
        if exe == "make":
            return "make"
        return "unknown"

    @property
    def args(self) -> list[str]:
        """The arguments after the program (``looming``'s, or the benchmark script's)."""
        return list(self.words[2:] if self.kind == "script" else self.words[1:])


def _split_words(text: str) -> tuple[list[str], list[str], list[bool]]:
    """The shell words of a line (the comment dropped): as written, unquoted, and whether each is a glob the shell expands."""
    lex = shlex.shlex(text, posix=False)
    lex.whitespace_split, lex.commenters = True, "#"
    raws, words, globs = list(lex), [], []
    for raw in raws:
        quoted = any(q in raw for q in "'\"")
        words.append(shlex.split(raw)[0] if quoted else raw)
        globs.append(not quoted and any(c in raw for c in "*?["))
    return raws, words, globs


def shell_commands(block: Block) -> list[Command]:
    """The command lines of a shell block: backslash continuations joined, comments stripped."""
    out, pending, start = [], "", 0
    for n, raw in enumerate(block.text.splitlines(), start=block.line + 1):
        if not pending:
            start = n
        if raw.rstrip().endswith("\\"):
            pending += raw.rstrip()[:-1] + " "
            continue
        text, pending = pending + raw, ""
        raws, words, globs = _split_words(text)
        if not words:
            continue
        pipe = ""
        if "|" in words:
            k = words.index("|")
            pipe, words, globs = " ".join(words[k + 1 :]), words[:k], globs[:k]
        out.append(Command(block, start, " ".join(raws), tuple(words), tuple(globs), pipe))
    assert not pending, f"{block.id}: the block ends in a backslash continuation"
    return out


COMMANDS = [c for b in _blocks(*SHELL_LANGS) for c in shell_commands(b)]


def parse_looming(args: list[str]) -> tuple[list[str], dict[str, Any]]:
    """``looming ARGS`` through the CLI's own click parser, without running it: (the command's path, its parameters).

    A renamed or removed option, a bad value, a missing argument or an unknown command raises click's
    ``UsageError`` (of the click typer carries)."""
    import typer.main

    from looming.cli import _fill_optional_values, app

    cmd = typer.main.get_command(app)
    ctx = cmd.make_context("looming", _fill_optional_values(list(args)))
    path: list[str] = []
    while hasattr(cmd, "resolve_command"):  # a group: its subcommand parses the rest
        rest = [*(ctx._protected_args if hasattr(ctx, "_protected_args") else ctx.protected_args), *ctx.args]
        name, sub, rest = cmd.resolve_command(ctx, rest)
        assert sub is not None, f"looming {' '.join(args)}: no command"
        path.append(name)
        cmd, ctx = sub, sub.make_context(name, rest, parent=ctx)
    return path, ctx.params


class _Parsed(Exception):
    pass


_SCRIPTS: dict[str, Any] = {}


def _script_module(script: str) -> Any:
    """A benchmark script imported from its file (once; the environment it sets at import time restored)."""
    if script not in _SCRIPTS:
        path = ROOT / script
        assert path.is_file(), f"{script} does not exist"
        assert re.search(r"def main\(argv[^)]*\).*?\.parse_args\(argv\)", path.read_text(), re.S), \
            f"{script}: main(argv) does not build an argparse parser; this test cannot check its flags"
        spec = importlib.util.spec_from_file_location(f"_docs_blocks_{path.stem}", path)
        mod = importlib.util.module_from_spec(spec)
        saved = dict(os.environ)
        try:
            spec.loader.exec_module(mod)
        finally:
            os.environ.clear()
            os.environ.update(saved)
        _SCRIPTS[script] = mod
    return _SCRIPTS[script]


def parse_script(script: str, args: list[str], monkeypatch, capsys) -> argparse.Namespace:
    """``python SCRIPT ARGS`` through the script's own argparse parser (built by its ``main``), stopped right after parsing."""
    mod = _script_module(script)
    real = argparse.ArgumentParser.parse_args

    def parse_only(self, a=None, namespace=None):  # noqa: ANN001, ANN202
        raise _Parsed(real(self, a, namespace))

    with monkeypatch.context() as m:
        m.setattr(argparse.ArgumentParser, "parse_args", parse_only)
        try:
            mod.main(list(args))
        except _Parsed as done:
            return done.args[0]
        except SystemExit as exc:  # argparse's error: an unknown flag, a bad value
            raise AssertionError(f"python {script} {shlex.join(args)}: {capsys.readouterr().err.strip()} (exit {exc.code})") from None
    raise AssertionError(f"python {script}: main returned without parsing its arguments")


def make_targets() -> set[str]:
    return set(re.findall(r"^([A-Za-z][\w.-]*)\s*:(?!=)", (ROOT / "Makefile").read_text(), re.M))


def parse_command(cmd: Command, monkeypatch, capsys) -> Any:
    """Parse a line with its real parser; AssertionError naming the line when it does not parse."""
    assert cmd.kind != "unknown", f"{cmd.id}: `{cmd.text}`: not a looming, benchmarks/*.py or make command; teach tests/test_docs_blocks.py"
    if cmd.kind == "make":
        missing = [t for t in cmd.args if "=" not in t and not t.startswith("-") and t not in make_targets()]
        assert not missing, f"{cmd.id}: `{cmd.text}`: no Makefile target {missing}"
        return cmd.args
    if cmd.kind == "script":
        try:
            return parse_script(cmd.words[1], cmd.args, monkeypatch, capsys)
        except AssertionError as exc:
            raise AssertionError(f"{cmd.id}: {exc}") from None
    try:
        return parse_looming(cmd.args)
    except Exception as exc:
        if not callable(getattr(exc, "format_message", None)):  # not click's usage error
            raise
        raise AssertionError(f"{cmd.id}: `{cmd.text}` does not parse: {exc.format_message()}") from None


# --- which lines run, and their short case -----------------------------------------------------------------------

#: The lines that are parsed but not run here, with the reason: (a pattern of the line as written, the reason).
NOT_RUN: list[tuple[str, str]] = [
    (r"^make (demo|test)$", "recursive: `make test` runs this test, `make demo` the experiments (its targets checked in the Makefile)"),
    (r"estimate 0 ", "a live camera (index 0)"),
    (r"\| my_robot$", "a pipe into the user's own program"),
    (r"--ray ray://", "a Ray cluster's address"),
    (r"--conditions dynamic_texture", "redraws every disc of the 1024 px sheet each frame (2 s a frame): 10 s for 6 frames"),
    (r"--conditions handheld_real", "640 x 480 rolling-shutter clips of 60 frames, which --textures, --slants and --end-mm leave alone: 13 s"),
    (r"benchmarks/sim_benchmark\.py", "12 rows (worlds x motions x perceptions) of whole episodes: minutes even at one episode a row"),
    (r"benchmarks/handheld_real\.py", "renders and evaluates hand-held clips and the 7-Scenes clips: minutes"),
    (r"benchmarks/paper_fair\.py", "the paper's whole matrix (both cameras, every variant): 17 minutes"),
    (r"benchmarks/docs_figures\.py", "writes docs/img/ and docs/figures.json in the repository: hours"),
    (r"benchmarks/video_free_camera\.py --methods", "12 sequences x 3 methods (a minute), and --plot writes into docs/img/"),
]


@dataclasses.dataclass(frozen=True)
class First:
    """The first item of the doc's comma list (``default`` when the doc gives none)."""

    default: str


@dataclasses.dataclass(frozen=True)
class Absent:
    """``value`` when the doc gives none (the doc's own value kept)."""

    value: str


#: The short case of every line that runs: per command, options given these values (the doc's value replaced,
#: or the option added), ``True`` a flag added, ``First``/``Absent`` as above; a benchmark script's option of
#: several values keeps one.  An unquoted glob (the shell's) keeps the first folder it matches and its files.
#: Paths: ``PATHS``.  A failure shows the line as run.
SHORT: dict[tuple[str, ...], dict[str, Any]] = {
    ("simulate",): {"--episodes": "1", "--time-limit": "0.5", "--workers": "1"},  # workers = serial: tests/test_parallel.py
    ("bench",): {"--quick": True, "--textures": First("blobs"), "--slants": First("0"), "--conditions": First("standard"),
                 "--end-mm": "900", "--methods": Absent("robust"), "--workers": "1"},
    ("experiment", "approach"): {"--end-mm": "900"},
    ("experiment", "suite"): {"--textures": First("blobs"), "--end-mm": "900", "--no-figures": True},
    ("demo",): {"--textures": "blobs", "--end-mm": "900", "--no-sim": True},
    ("estimate",): {"--max-frames": "5"},
    ("evaluate",): {"--max-frames": "3", "--points": "0"},
    ("benchmarks/bench_speed.py",): {"--frames": "3", "--repeats": "1", "--window-px": "64"},
    ("benchmarks/video_free_camera.py",): {},
}
#: paths in the docs (relative to the repository) as run from the test's folder
PATHS = {"../shared/": f"{SHARED}/"}

#: the options that name an output (a file, or a folder that must hold files)
OUTPUTS = {"looming": ("--out", "--csv", "--json-out", "--overlay", "--plot", "--video", "--out-mcap"),
           "script": ("--out", "--plot", "--json", "--write-video", "--figures")}


def not_run_reason(cmd: Command) -> str | None:
    for pattern, reason in NOT_RUN:
        if re.search(pattern, cmd.text):
            return reason
    return None


def _option_value(args: list[str], opt: str) -> str | None:
    for i, a in enumerate(args):
        if a == opt and i + 1 < len(args):
            return args[i + 1]
        if a.startswith(opt + "="):
            return a.split("=", 1)[1]
    return None


def short_case(cmd: Command, command_path: list[str]) -> list[str]:
    """The line's arguments as run: the docs' paths as seen from here (``PATHS``), unquoted globs expanded as
    the shell does (in name order; a glob matching nothing left as it is), then the short case (``SHORT``)."""
    key = tuple(command_path) if cmd.kind == "looming" else (cmd.words[1],)
    assert key in SHORT, f"{cmd.id}: `{cmd.text}`: no short case for {' '.join(key)}: add it to SHORT or NOT_RUN"
    skip = len(cmd.words) - len(cmd.args)
    args: list[str] = []
    for word, is_glob in zip(cmd.args, cmd.globs[skip:]):
        for a, b in PATHS.items():
            word = b + word[len(a):] if word.startswith(a) else word
        if is_glob and glob.glob(word):
            found = sorted(glob.glob(word))
            args += [p for p in found if Path(p).is_dir()][:1] + [p for p in found if not Path(p).is_dir()]
        else:
            args.append(word)
    for opt, value in SHORT[key].items():
        given = _option_value(args, opt)
        if value is True:
            if opt not in args:
                args.append(opt)
            continue
        if isinstance(value, Absent):
            value = given if given is not None else value.value
        if isinstance(value, First):
            value = given.split(",")[0] if given is not None else value.default
        if given is None:
            args += [opt, value]
            continue
        i = next(i for i, a in enumerate(args) if a == opt or a.startswith(opt + "="))
        if args[i] != opt:
            args[i] = f"{opt}={value}"
            continue
        args[i + 1] = value
        if cmd.kind == "script":  # an argparse option of several values (nargs="+"): the others dropped
            while i + 2 < len(args) and not args[i + 2].startswith("-"):
                del args[i + 2]
    return args


# --- the inputs the blocks name --------------------------------------------------------------------------------

#: every input: a 240 x 180 camera (f = 220 px), as docs/video.md's JSON example
def _camera():
    from looming.core.geometry import Camera

    return Camera(240, 180, 220.0)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Callable[[str], Path]:
    """``inputs(name)``: the input file or folder of that name (made once): a rendered video, an image
    folder of two planes (tests/test_looming_map.py's), its calibration, a ROS 1 bag and a rosbag2 recording."""
    from looming.synthetic import TwoPlaneScene
    from looming.synthetic.render import to_uint8
    from looming.synthetic.scenes import FreeCameraScene

    base = tmp_path_factory.mktemp("doc_inputs")
    cam = _camera()
    made: dict[str, Path] = {}

    def planes() -> list[np.ndarray]:
        if "planes" not in made:
            made["planes"] = [to_uint8(f.image) for f in TwoPlaneScene(near_contrast=0.6, camera=cam, supersample=1, n_frames=12).frames()]
        return made["planes"]  # type: ignore[return-value]

    def make(name: str) -> Path:
        path = base / name
        if name in made:
            return made[name]
        if name == "my_video.mp4":  # a free camera yawing towards brick
            scene = FreeCameraScene(texture="brick", camera=cam, yaw_deg=6.0, end_mm=860.0, supersample=2)
            vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (cam.width, cam.height))
            for f in scene.frames():
                vw.write(cv2.cvtColor(to_uint8(f.image), cv2.COLOR_GRAY2BGR))
            vw.release()
        elif name == "camera.yaml":  # OpenCV's FileStorage YAML of the camera
            fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
            fs.write("image_width", cam.width)
            fs.write("image_height", cam.height)
            fs.write("camera_matrix", cam.K)
            fs.write("distortion_coefficients", np.zeros((1, 5)))
            fs.release()
        elif name == "frames":
            path.mkdir()
            for i, img in enumerate(planes()):
                cv2.imwrite(str(path / f"{i:04d}.png"), img)
        elif name == "drive.bag":
            _write_bag(path, planes(), ros1=True, image_topic="/cam/image_raw", info_topic="/cam/camera_info")
        elif name == "rosbag2_2024_05_01":
            _write_bag(path, planes(), ros1=False, image_topic="/front/image/compressed", info_topic="/front/camera_info")
        else:
            raise AssertionError(f"no fixture makes the input {name}")
        made[name] = path
        return path

    return make


#: the inputs a block may name, made when its text names them
INPUT_NAMES = ("my_video.mp4", "camera.yaml", "frames", "drive.bag", "rosbag2_2024_05_01")


def _write_bag(path: Path, frames: list[np.ndarray], ros1: bool, image_topic: str, info_topic: str) -> None:
    """A ROS 1 bag (raw mono8 images) or a rosbag2 recording (PNG CompressedImage), with a camera_info per frame, 10 Hz."""
    pytest.importorskip("rosbags", reason="the robotics extra is not installed: pip install 'looming[robotics]'")
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    cam = _camera()
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = store.types

    def header(ns: int):
        stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        return T["std_msgs/msg/Header"](**({"seq": 0} if ros1 else {}), stamp=stamp, frame_id="cam_optical")

    def info(ns: int):
        roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        mats = dict(zip(("D", "K", "R", "P") if ros1 else ("d", "k", "r", "p"),
                        (np.zeros(5), cam.K.ravel().astype(float), np.eye(3).ravel(), np.c_[cam.K, np.zeros(3)].ravel())))
        return T["sensor_msgs/msg/CameraInfo"](header=header(ns), height=cam.height, width=cam.width, distortion_model="plumb_bob",
                                               binning_x=0, binning_y=0, roi=roi, **mats)

    def image(ns: int, img: np.ndarray):
        if ros1:
            return "sensor_msgs/msg/Image", T["sensor_msgs/msg/Image"](
                header=header(ns), height=img.shape[0], width=img.shape[1], encoding="mono8", is_bigendian=0, step=img.shape[1],
                data=np.ascontiguousarray(img).reshape(-1))
        buf = cv2.imencode(".png", img)[1]
        return "sensor_msgs/msg/CompressedImage", T["sensor_msgs/msg/CompressedImage"](header=header(ns), format="png", data=buf.reshape(-1))

    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    with (Writer1(path) if ros1 else Writer2(path, version=9)) as w:
        conns: dict[str, Any] = {}
        for i, img in enumerate(frames):
            ns = 1_700_000_000_000_000_000 + i * 100_000_000
            typ, msg = image(ns, img)
            for topic, t, m in ((info_topic, "sensor_msgs/msg/CameraInfo", info(ns)), (image_topic, typ, msg)):
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, t, typestore=store)
                w.write(conns[topic], ns + 1_000_000, serialize(m, t))


def _provide(text: str, where: Path, inputs) -> None:
    """Link every input the text names into ``where``."""
    for name in INPUT_NAMES:
        if re.search(rf"(?<![\w/.-]){re.escape(name)}", text):
            (where / name).symlink_to(inputs(name))


def _check_output(path: Path, what: str) -> None:
    assert path.exists(), f"{what}: {path} was not written"
    if path.is_dir():
        files = [p for p in path.rglob("*") if p.is_file()]
        assert files and all(p.stat().st_size > 0 for p in files), f"{what}: the folder {path} holds no file, or an empty one"
    else:
        assert path.stat().st_size > 0, f"{what}: {path} is empty"
        if path.suffix == ".json":
            json.loads(path.read_text())


# --- 1. every command line parses ------------------------------------------------------------------------------


def test_the_docs_have_blocks_of_every_kind():
    langs = {b.lang for b in BLOCKS}
    assert {"python", "bash", "json", ""} <= langs, langs
    unknown = [b.id for b in BLOCKS if b.lang not in ("python", "json", "", "text", *SHELL_LANGS)]
    assert not unknown, f"code blocks of a language this test does not run: {unknown}"
    assert len(COMMANDS) >= 30


@pytest.mark.parametrize("cmd", COMMANDS, ids=lambda c: c.id)
def test_every_command_line_parses(cmd, monkeypatch, capsys):
    parse_command(cmd, monkeypatch, capsys)


def test_the_not_run_table_has_no_stale_row():
    stale = [p for p, _ in NOT_RUN if not any(re.search(p, c.text) for c in COMMANDS)]
    assert not stale, f"NOT_RUN rows that match no line of the docs: {stale}"


def test_the_checks_fail_on_a_renamed_flag_a_missing_target_and_an_unknown_program(monkeypatch, capsys):
    """The parse check is not vacuous: a renamed or removed option, value or target fails it."""
    block = Block("x.md", 1, "bash", "looming estimate v.mp4 --hfov-deg 66 --overlay-out o.mp4\nlooming simulate --episodes many\n"
                  "looming experiment suit --out r\npython benchmarks/bench_speed.py --window-size 64\nmake demos\nmy_tool --x\n")
    cmds = shell_commands(block)
    assert len(cmds) == 6
    for c in cmds:
        with pytest.raises(AssertionError, match=re.escape(c.words[0]) if c.kind != "script" else "bench_speed"):
            parse_command(c, monkeypatch, capsys)
    capsys.readouterr()


# --- 2. every line that can run, runs (a block = one shell session) -------------------------------------------


def run_command(cmd: Command, cwd: Path, monkeypatch, capsys) -> tuple[list[str], str] | str:
    """Run a line in its short case in ``cwd`` (in-process: ``looming.cli.main``, a script's ``main``), check its exit
    code, the outputs it names and its stdout; (the arguments as run, stdout), or why it cannot run here."""
    from looming.cli import main
    from looming.synthetic.textures import brodatz_dir

    path = parse_command(cmd, monkeypatch, capsys)[0] if cmd.kind == "looming" else []
    args = short_case(cmd, path)
    absent = [a for a in args if a.startswith(f"{SHARED}/") and not Path(a).exists()]
    if absent:
        return f"{cmd.id}: {absent[0]} is absent"
    if any(re.fullmatch(r"D\d+", t) for a in args for t in a.split(",")) and brodatz_dir() is None:
        return f"{cmd.id}: the Brodatz plates are absent (../shared/data/brodatz/)"
    shown = f"{cmd.id}: `{shlex.join([*cmd.words[: len(cmd.words) - len(cmd.args)], *args])}` (the short case of `{cmd.text}`)"
    capsys.readouterr()
    threads = cv2.getNumThreads()
    try:
        code = main(args) if cmd.kind == "looming" else _script_module(cmd.words[1]).main(args)
    finally:
        cv2.setNumThreads(threads)  # a benchmark script sets OpenCV's threads for the process: not for the tests after it
    out, err = capsys.readouterr()
    assert code in (0, None), f"{shown} exited with {code}:\n{err[-2000:]}"
    outputs = [v for v in (_option_value(args, o) for o in OUTPUTS[cmd.kind]) if v is not None]
    for value in outputs:
        _check_output(cwd / value, shown)
    if cmd.kind == "looming" and "--json" in args:
        json.loads(out)
    if cmd.kind == "looming" and "--jsonl" in args:
        assert all(json.loads(line) for line in out.splitlines()), shown
    if not outputs:
        assert out.strip(), f"{shown} printed nothing"
    return args, out


RUN_BLOCKS = [b for b in _blocks(*SHELL_LANGS) if any(not_run_reason(c) is None for c in shell_commands(b))]


@pytest.mark.parametrize("block", RUN_BLOCKS, ids=lambda b: b.id)
def test_every_shell_block_runs_in_its_short_case(block, inputs, tmp_path, monkeypatch, capsys):
    (tmp_path / "results").mkdir()  # as in the repository after `make demo`, where the docs' commands run
    _provide(block.text, tmp_path, inputs)
    monkeypatch.chdir(tmp_path)
    skipped = [r for c in shell_commands(block) if not_run_reason(c) is None
               for r in [run_command(c, tmp_path, monkeypatch, capsys)] if isinstance(r, str)]
    if skipped:
        pytest.skip("; ".join(skipped))


def test_the_short_case_is_what_the_table_says():
    """The substitutions, on lines of the docs' kinds."""
    block = Block("x.md", 1, "bash", "looming simulate --episodes 20 --workers 2 --json\n"
                  "looming bench --methods horn,robust --conditions roll,noise_blur --slants=30,45\n"
                  "python benchmarks/bench_speed.py --methods horn --window-px 64 96 --texture gravel\n"
                  f"looming evaluate {ROOT}/* --mode both\n")
    sim, bench, speed, ev = shell_commands(block)
    assert short_case(sim, ["simulate"]) == ["simulate", "--episodes", "1", "--workers", "1", "--json", "--time-limit", "0.5"]
    assert short_case(bench, ["bench"]) == ["bench", "--methods", "horn,robust", "--conditions", "roll", "--slants=30", "--quick",
                                            "--textures", "blobs", "--end-mm", "900", "--workers", "1"]
    assert short_case(speed, []) == ["--methods", "horn", "--window-px", "64", "--texture", "gravel", "--frames", "3", "--repeats", "1"]
    run = short_case(ev, ["evaluate"])
    assert run[1] == next(p for p in sorted(glob.glob(f"{ROOT}/*")) if Path(p).is_dir()) and f"{ROOT}/README.md" in run and "--points" in run


# --- 3. Python blocks run as written ----------------------------------------------------------------------------

#: Python blocks another test runs as written: (a pattern of the block, the test, a pattern of that test's file that picks it)
RUN_ELSEWHERE = [
    (r"^", "tests/test_readme.py::test_readme_example_runs", r're\.findall\(r"```python\\n\(\.\*\?\)```", README\.read_text\(\)'),
    (r"plot_path=", "tests/test_user_outputs.py::test_the_docs_simulation_snippet_runs", r'if "plot_path" in b\)'),
]


def _run_elsewhere(block: Block) -> str | None:
    if block.doc == "README.md":
        return RUN_ELSEWHERE[0][1]
    return next((test for pat, test, _ in RUN_ELSEWHERE[1:] if re.search(pat, block.text, re.M)), None)


PY_BLOCKS = _blocks("python")


def test_the_python_blocks_run_elsewhere_are_the_ones_those_tests_pick():
    for pattern, test, picker in RUN_ELSEWHERE:
        file, name = test.split("::")
        source = (ROOT / file).read_text()
        assert f"def {name}(" in source and re.search(picker, source), f"{test} no longer picks its blocks as this test expects"
    readme = [b.text for b in PY_BLOCKS if b.doc == "README.md"]
    assert readme == re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S) and len(readme) >= 4
    sim = [b for b in PY_BLOCKS if b.doc == "docs/simulation.md" and "plot_path" in b.text]
    assert len(sim) == 1 and _run_elsewhere(sim[0]) == RUN_ELSEWHERE[1][1]


@pytest.mark.parametrize("block", [b for b in PY_BLOCKS if _run_elsewhere(b) is None], ids=lambda b: b.id)
def test_every_python_block_runs_as_written(block, inputs, tmp_path, monkeypatch, capsys):
    _provide(block.text, tmp_path, inputs)
    monkeypatch.chdir(tmp_path)
    ns: dict[str, Any] = {"__name__": "__docs__"}
    try:
        exec(compile(block.text, block.id, "exec"), ns)
    finally:
        env = ns.get("env")
        if env is not None and hasattr(env, "close"):
            env.close()
    out = capsys.readouterr().out
    assert out.strip() or "gymnasium" in block.text, f"{block.id} printed nothing"
    if "gymnasium" in block.text:  # the loop ends (the episode's step limit)
        assert ns["terminated"] or ns["truncated"]
    if "relative_scale(" in block.text:
        assert ns["s"].valid and ns["e"].valid, out
    if "open_source(" in block.text:  # a line per frame of the video
        n = int(cv2.VideoCapture(str(tmp_path / "my_video.mp4")).get(cv2.CAP_PROP_FRAME_COUNT))
        assert len(out.strip().splitlines()) == n


# --- 4. the other blocks: a JSON document, an output line, the source tree -----------------------------------------


def _doc_json(text: str) -> Any:
    """The docs' JSON with its ellipses: ``[..., x, ...]`` is some of the list, ``{"id": 2, ...}`` some of the keys."""
    text = re.sub(r"\[\s*\.\.\.\s*,", "[", text)
    text = re.sub(r",\s*\.\.\.\s*\]", "]", text)
    text = re.sub(r",\s*\.\.\.\s*\}", ', "...": true}', text)
    return json.loads(text)


def same_shape(doc: Any, real: Any, where: str = "$") -> None:
    """``doc`` (the docs' JSON) has the shape of ``real`` (the CLI's): the same keys at every level (a ``...`` dict:
    some of them), lists of elements of the same shape, and the same kind of every value both give."""
    if isinstance(doc, dict):
        assert isinstance(real, dict), f"{where}: the docs show an object, the CLI writes {real!r:.80}"
        keys = set(doc) - {"..."}
        if "..." in doc:
            assert keys <= set(real), f"{where}: keys the CLI does not write: {sorted(keys - set(real))}"
        else:
            assert keys == set(real), (f"{where}: keys the docs show and the CLI does not write: {sorted(keys - set(real))}; "
                                       f"written and not shown: {sorted(set(real) - keys)}")
        for k in keys:
            same_shape(doc[k], real[k], f"{where}.{k}")
    elif isinstance(doc, list):
        assert isinstance(real, list), f"{where}: the docs show a list, the CLI writes {real!r:.80}"
        for i, d in enumerate(doc):
            assert real, f"{where}: the docs show items, the CLI wrote none"
            r = real[min(i, len(real) - 1)]
            if isinstance(d, dict) and "index" in d:  # a frame: the CLI's of the same index
                r = next((x for x in real if x.get("index") == d["index"]), r)
            same_shape(d, r, f"{where}[{i}]")
    elif doc is not None and real is not None:
        kind = lambda v: "bool" if isinstance(v, bool) else "number" if isinstance(v, (int, float)) else type(v).__name__  # noqa: E731
        assert kind(doc) == kind(real), f"{where}: the docs show {doc!r}, the CLI writes {real!r}"


def _prose_command(block: Block) -> Command:
    """The command the paragraph before a block names in backquotes (`looming ...`)."""
    before = "\n".join((ROOT / block.doc).read_text().splitlines()[: block.line - 1]).rstrip()
    para = re.split(r"\n\s*\n", before)[-1].replace("\n", " ")
    found = re.findall(r"`(looming [^`]+)`", para)
    assert found, f"{block.id}: the paragraph before the JSON names no `looming ...` command that writes it"
    return shell_commands(Block(block.doc, block.line - 2, "bash", found[-1] + "\n"))[0]


JSON_BLOCKS = _blocks("json")


@pytest.mark.parametrize("block", JSON_BLOCKS, ids=lambda b: b.id)
def test_every_json_block_is_the_shape_the_cli_writes(block, inputs, tmp_path, monkeypatch, capsys):
    doc = _doc_json(block.text)
    cmd = _prose_command(block)
    assert "--json-out" not in cmd.words
    cmd = dataclasses.replace(cmd, words=(*cmd.words, "--json-out", "doc.json"), globs=(*cmd.globs, False, False))
    _provide(cmd.text, tmp_path, inputs)
    monkeypatch.chdir(tmp_path)
    result = run_command(cmd, tmp_path, monkeypatch, capsys)
    assert not isinstance(result, str), result
    same_shape(doc, json.loads((tmp_path / "doc.json").read_text()))


def test_the_json_check_fails_on_a_key_renamed_or_left_out():
    real = {"frames": [{"index": 0, "t_s": 0.0, "valid": True}, {"index": 1, "t_s": 0.1, "valid": False}], "summary": {"frames": 2}}
    same_shape(_doc_json('{"frames": [..., {"index": 1, "t_s": 0.1, "valid": true}, ...], "summary": {"frames": 2, ...}}'), real)
    for bad in ('{"frames": [{"index": 1, "t": 0.1, "valid": true}], "summary": {"frames": 2}}',
                '{"frames": [{"index": 1, "t_s": 0.1}], "summary": {"frames": 2}}',
                '{"frames": [{"index": 1, "t_s": 0.1, "valid": 1}], "summary": {"frames": 2}}',
                '{"frames": [], "summary": {"frames": 2, "warnings": [], ...}}'):
        with pytest.raises(AssertionError):
            same_shape(_doc_json(bad), real)


_SUMMARY = re.compile(
    r"(?P<frames>\d+) frames, (?P<valid>\d+)% valid"
    r"(?:; approaching for (?P<dur>[\d.]+) s \((?P<n>\d+) frames?\): median looming (?P<med>[\d.]+) /s \(time to contact (?P<ttc>[\d.]+) s\)"
    r"(?:, least time to contact (?P<min>[\d.]+) s at (?P<mint>[\d.]+) s)?|(?P<not>; not approaching))"
    r"(?:; (?P<seg>\d+) fixation segments)?(?:; (?P<nw>\d+) warnings?, the first at (?P<wt>[\d.]+) s \(point (?P<wp>\d+)\))?"
    r"(?:; truth: (?P<tn>\d+) frames? compared(?:, median relative error (?P<trel>[\d.]+) % \(over the (?P<ta>\d+) approaching\))?"
    r", median error (?P<tabs>[\d.]+) /s)? \[(?P<method>[^\]]+)\]")


def check_summary_line(line: str, command: Command) -> None:
    """An output line of `looming estimate` (in seconds) is what the CLI's summary line writes for the numbers it states."""
    from looming.cli.estimate import _summary_line

    m = _SUMMARY.fullmatch(line)
    assert m, f"not the form of looming estimate's summary line: {line}"
    g = {k: (float(v) if v is not None and re.fullmatch(r"[\d.]+", v) else v) for k, v in m.groupdict().items()}
    s = {"frames": int(g["frames"]), "valid_fraction": g["valid"] / 100, "approaching_frames": int(g["n"] or 0), "approaching_duration": g["dur"],
         "median_approach_looming_per_s": g["med"], "min_ttc_s": g["min"], "min_ttc_t_s": g["mint"], "segments": int(g["seg"] or 1),
         "warnings": [{"t_s": g["wt"], "point": int(g["wp"])}] * int(g["nw"] or 0)}
    truth = None
    if g["tn"] is not None:
        truth = {"frames_compared": int(g["tn"]), "median_rel_error_approaching": g["trel"] / 100 if g["trel"] is not None else None,
                 "approaching_frames_compared": int(g["ta"] or 0), "median_abs_error_per_s": g["tabs"]}
    built = _summary_line(s, g["method"], "s", None, truth)
    if g["med"] is not None:
        # the CLI writes 1 / median looming from the unrounded median: from the printed 4 decimals it may round the
        # other way (0.1198 -> 8.35), so the stated time to contact need only be 1 / median within that rounding
        med, ttc = g["med"], g["ttc"]
        assert abs(ttc - 1 / med) <= 0.05 + 0.00005 / med**2 + 1e-9, f"time to contact {ttc} s is not 1 / {med}"
        built = re.sub(r"\(time to contact [\d.]+ s\)", f"(time to contact {m['ttc']} s)", built, count=1)
    assert built == line, "the line is not what the CLI writes for its own numbers"
    assert (truth is not None) == ("--truth" in command.words), f"{command.id}: with --truth the line ends with the comparison, else not"


def check_source_tree(text: str) -> None:
    """The README's tree lists every subpackage of src/looming/ and no other, and the top-level folders it names exist."""
    lines = text.splitlines()
    assert lines[0] == "src/looming/"
    listed = re.findall(r"^  (\w+)/ ", text, re.M)
    real = sorted(p.name for p in (ROOT / "src" / "looming").iterdir() if (p / "__init__.py").is_file())
    assert sorted(listed) == real, f"the tree lists {sorted(listed)}, src/looming/ holds {real}"
    for folder in re.findall(r"(\w+)/", lines[-1]):
        assert (ROOT / folder).is_dir(), folder


def _text_check(block: Block) -> Callable[[], None]:
    """The check of a block without a language: the output line of the shell block before it, or the source tree."""
    if block.text.startswith("src/looming/"):
        return lambda: check_source_tree(block.text)
    before = [b for b in BLOCKS if b.doc == block.doc and b.line < block.line]
    if re.match(r"\d+ frames, ", block.text) and before and before[-1].lang in SHELL_LANGS:
        cmd = shell_commands(before[-1])[-1]
        return lambda: check_summary_line(block.text.strip(), cmd)
    raise AssertionError(f"{block.id}: a block this test has no check for: give it a language (python, bash, json) or a check here")


@pytest.mark.parametrize("block", _blocks("", "text"), ids=lambda b: b.id)
def test_every_other_block_is_what_the_code_writes(block):
    _text_check(block)()


def test_the_output_line_and_tree_checks_fail_on_a_drift():
    cmd = shell_commands(Block("x.md", 1, "bash", "looming estimate frames --fps 10 --truth t.json\n"))[0]
    good = ("77 frames, 99% valid; approaching for 5.3 s (53 frames): median looming 0.1215 /s (time to contact 8.2 s), least time to "
            "contact 5.9 s at 4.10 s; 2 warnings, the first at 0.30 s (point 4); truth: 32 frames compared, median relative error 6.4 % "
            "(over the 32 approaching), median error 0.0071 /s [robust]")
    check_summary_line(good, cmd)
    for bad in (good.replace("(time to contact 8.2 s)", "(time to contact 9.2 s)"), good.replace("; truth: 32", "; truth: 32 of 77"),
                good.replace("99% valid", "99 % valid")):
        with pytest.raises(AssertionError):
            check_summary_line(bad, cmd)
    with pytest.raises(AssertionError):
        check_summary_line(good, dataclasses.replace(cmd, words=cmd.words[:-2]))  # the comparison without --truth
    tree = next(b for b in BLOCKS if b.text.startswith("src/looming/")).text
    check_source_tree(tree)
    with pytest.raises(AssertionError):
        check_source_tree(tree.replace("  baselines/", "  baseline/"))
