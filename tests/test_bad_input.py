"""The bad-input cases that once failed: each a clean one-line error with its documented exit code,
nothing written to the store, and no traceback (exit 70 only for our own bugs).

Exit codes (README): 1 empty input, 2 wrong use of the command line (an option out of range),
3 bad input, 4 a damaged store. The store-safety cases are in ``test_store_safety.py``.
"""

from __future__ import annotations

import errno
import io
import json
import os
import subprocess
import sys

import pytest
from helpers import assert_clean_error
from test_dream import SMALL

from gmctl.errors import EXIT_INPUT, InputError

GOOD_EXPERIENCE = {"joints": [0.5, 0.0, 0.3, 0.0, 0.3, 0.0, 0.3], "object": "box"}
DEEP = "[" * 100_000 + "]" * 100_000


def nothing_written(root) -> bool:
    return not (root / "experiences").exists() or not any((root / "experiences").iterdir())


@pytest.mark.parametrize("line, words", [
    ('{"joints": [0.5, 0, 0.3, 0, 0.3, 0, 0.3], "object": "box", "r": Infinity}', "Infinity"),
    ('{"joints": [0.5, 0, 0.3, 0, 0.3, 0, 0.3], "object": "box", "quality": Infinity}', "Infinity"),
    ('{"joints": [0.5, 0, 0.3, 0, 0.3, 0, 0.3], "object": "box", "quality": NaN}', "NaN"),
    ('{"joints": [0.5, 0, 0.3, 0, 0.3, 0, 0.3], "object": "box", '
     '"positions": [[0, 0, -Infinity], [0, 0, 0], [0, 0, 0]]}', "-Infinity"),
    ('{"joints": [0.5, 0, 0.3, 0, 0.3, 0, 0.3], "object": "box", "generation": 1e30}', "generation"),
    ('{"joints": [0.5, 0, 0.3, 0, 0.3, 0, 0.3], "object": "box", "seed": ' + str(2**70) + '}', "seed"),
    ('{"joints": [0.5, 0, 0.3, 0, 0.3, 0, 0.3], "object": "' + "x" * 5000 + '.stl"}', "line 1"),
    (DEEP, "nested too deeply"),
])
def test_experience_add_refuses(cli, tmp_path, line, words):
    store = tmp_path / "s"
    result = cli(["experience", "add", "--store", store, "-"], input=line + "\n")
    assert_clean_error(result, 3, words)
    assert nothing_written(store)


@pytest.mark.parametrize("command", [["quality", "-"], ["ik", "-"], ["execute", "--no-record", "-"],
                                     ["experience", "add", "-"]])
def test_deeply_nested_json_is_bad_input(cli, tmp_path, command):
    result = cli([*command[:-1], "--store", tmp_path / "s", command[-1]] if command[0] != "quality" else command,
                 input=DEEP)
    assert_clean_error(result, 3, "nested too deeply")


def test_execute_checks_a_record_against_the_schema_it_names(cli, tmp_path, box_grasp):
    record = {**box_grasp, "positions": "abc"}
    result = cli(["execute", "--store", tmp_path / "s", "-"], input=json.dumps(record) + "\n")
    assert_clean_error(result, 3, "line 1", "positions", "gmctl.grasp/1")
    assert nothing_written(tmp_path / "s")


@pytest.mark.parametrize("args, words", [
    (["dream", "--wait", "nan"], "--wait"),
    (["dream", "--beta", "-1"], "--beta"),
    (["dream", "--beta", "nan"], "--beta"),
    (["dream", "--beta", "inf"], "--beta"),
    (["dream", "--rho", "0.01", "--beta", "0.02"], "rho"),
    (["dream", "--sigma", "0"], "--sigma"),
    (["dream", "--sigma", "-1"], "--sigma"),
    (["dream", "--sigma", "nan"], "--sigma"),
    (["dream", "--seed", "-1"], "--seed"),
    (["evolve", "--generations", "1", "--beta", "nan"], "--beta"),
    (["evolve", "--generations", "1", "--sigma", "0"], "--sigma"),
    (["evolve", "--generations", "1", "--rho", "0.01", "--beta", "0.02"], "rho"),
    (["evolve", "--generations", "1", "--m-max", "0"], "--m-max"),
    (["evolve", "--generations", "1", "--stable-fraction", "nan"], "--stable-fraction"),
    (["evolve", "--generations", "1", "--stable-fraction", "1"], "--stable-fraction"),
    (["dream", "--seed", str(2**70)], "--seed"),
    (["plan", "--object", "box", "--seed", str(2**70)], "--seed"),
    (["execute", "--min-quality", "nan"], "--min-quality"),
    (["hand", "sample", "-n", "1000000000000000", "-o", "x.h5"], "-n"),
    (["hand", "sample", "-n", "10", "--seed", "-1", "-o", "x.h5"], "--seed"),
    (["objects", "show", "box", "--scale", "nan"], "--scale"),
])
def test_options_out_of_range_are_usage_errors(cli, tmp_path, args, words):
    store_args = ["--store", tmp_path / "s"] if args[0] in ("dream", "evolve", "plan", "execute") else []
    result = cli([*args, *store_args], input="")
    assert_clean_error(result, 2, words)
    assert not (tmp_path / "s").exists()


def test_a_file_name_over_the_system_limit_is_bad_input(cli):
    result = cli(["objects", "show", "x" * 5000 + ".stl"])
    assert_clean_error(result, 3)
    assert "internal error" not in result.stderr


def test_an_absurd_scale_gives_one_line_and_no_numpy_warning(cli, tmp_path):
    path = tmp_path / "box.stl"
    assert cli(["objects", "export", "box", "-o", path]).exit_code == 0
    result = cli(["objects", "show", path, "--scale", "1e300"])
    assert_clean_error(result, 3, "box.stl")
    assert len(result.stderr.strip().splitlines()) == 1 and "Warning" not in result.stderr


#: Every command that reads records, and the arguments it needs besides its input.
READERS = [["quality"], ["ik"], ["execute", "--no-record"], ["experience", "add"], ["export"], ["render"]]
WITH_A_STORE = {"ik", "execute", "experience"}


@pytest.mark.parametrize("command", READERS, ids=lambda c: " ".join(c[:2]))
@pytest.mark.parametrize("via", ["file", "stdin"])
def test_empty_input_fails_so_that_a_script_notices(cli, tmp_path, command, via):
    """No record at all (a broken upstream stage): exit 1 from every reader, nothing written."""
    path = tmp_path / "grasps.ndjson"
    path.write_text("\n")
    store_args = ["--store", tmp_path / "s"] if command[0] in WITH_A_STORE else []
    if command[0] == "render":
        store_args = ["-o", tmp_path / "out.png"]
    result = cli([*command, *store_args, "-" if via == "stdin" else path], input="" if via == "stdin" else None)
    assert_clean_error(result, 1, "stdin" if via == "stdin" else "grasps.ndjson")
    assert result.stdout == "" and not (tmp_path / "s").exists() and not (tmp_path / "out.png").exists()


@pytest.mark.parametrize("command", READERS, ids=lambda c: " ".join(c[:2]))
@pytest.mark.parametrize("via", ["file", "stdin"])
def test_input_that_is_not_utf8_says_so(cli, tmp_path, box_grasp, command, via):
    """A record saved as UTF-16 (PowerShell's ``>``): one line saying it is not UTF-8, not a JSON
    error at column 1; nothing written."""
    data = (json.dumps(box_grasp) + "\n").encode("utf-16")
    path = tmp_path / "grasps.ndjson"
    path.write_bytes(data)
    store_args = ["--store", tmp_path / "s"] if command[0] in WITH_A_STORE else []
    if command[0] == "render":
        store_args = ["-o", tmp_path / "out.png"]
    result = cli([*command, *store_args, "-" if via == "stdin" else path], input=data if via == "stdin" else None)
    assert_clean_error(result, 3, "stdin" if via == "stdin" else "grasps.ndjson", "not UTF-8", "save it as UTF-8")
    assert result.stdout == "" and nothing_written(tmp_path / "s") and not (tmp_path / "out.png").exists()


def test_stdin_of_a_process_that_is_not_utf8_says_so(tmp_path, box_grasp):
    """A real process's stdin decodes undecodable bytes to lone surrogates rather than failing
    (Python's surrogateescape); those are refused as not UTF-8 as well."""
    import subprocess
    import sys

    data = (json.dumps(box_grasp) + "\n").encode("utf-16")
    for command in (["quality", "-"], ["execute", "--no-record", "--store", str(tmp_path / "s"), "-"]):
        result = subprocess.run([sys.executable, "-m", "gmctl", *command], input=data, capture_output=True,
                                env={**os.environ, "LC_ALL": "C"})
        assert result.returncode == 3, result.stderr
        assert result.stderr.decode().splitlines() == ["gmctl: error: stdin is not UTF-8 text; save it as UTF-8"]


@pytest.mark.parametrize("command", [
    ["execute", "-"],
    ["plan", "--object", "box", "-n", "1", *[]],
    ["dream", *SMALL],
])
def test_a_store_under_a_file_is_bad_input(cli, tmp_path, box_grasp, command):
    (tmp_path / "file").write_text("x")
    result = cli([command[0], "--store", tmp_path / "file" / "s", *command[1:]],
                 input=json.dumps(box_grasp) + "\n")
    assert result.exit_code in (3, 4), result.stderr
    assert_clean_error(result, result.exit_code, "file")
    assert (tmp_path / "file").read_text() == "x"


def test_plan_goes_on_without_the_cache_when_it_cannot_be_written(cli, tmp_path):
    store = tmp_path / "s"
    assert cli(["dream", "--store", store, *SMALL]).exit_code == 0
    (store / "cache").write_text("not a folder")  # the cache cannot be written
    result = cli(["plan", "--object", "box", "-n", "1", "--store", store])
    assert result.exit_code in (0, 1), result.stderr
    assert len(result.ndjson()) == 1
    assert "gmctl: warning: not caching" in result.stderr and "Traceback" not in result.stderr


@pytest.fixture(scope="module")
def box_grasp():
    from test_render import box_grasp_record

    from gmctl.objects import load_object

    return box_grasp_record(load_object("box"))


# ------------------------------------------------------------------ an output that cannot be written
class _FullDevice(io.StringIO):
    """A stdout on a full disk: every write fails with ENOSPC."""

    def write(self, text):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_a_full_stdout_is_named_as_the_output_not_the_input(monkeypatch):
    from gmctl.cli.common import emit, print_table, table_console

    discarded = []
    monkeypatch.setattr("gmctl.cli.common._discard_stdout", lambda: discarded.append(True))
    monkeypatch.setattr(sys, "stdout", _FullDevice())
    for write in (lambda: emit({"schema": "gmctl.x/1"}),
                  lambda: print_table("t", ["a"], [["1"]]),
                  lambda: print_table("t", ["a"], [["1"]], as_csv=True),
                  lambda: table_console().print("a table's note")):
        with pytest.raises(InputError, match="cannot write the output to stdout: No space left on device"):
            write()
    assert len(discarded) == 4  # the flush at exit must not fail again


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs Linux's /dev/full")
def test_a_command_printing_to_a_full_disk_says_so_in_one_line(tmp_path):
    with open("/dev/full", "w") as full:
        done = subprocess.run([sys.executable, "-m", "gmctl", "hand", "--json"], stdout=full, stderr=subprocess.PIPE,
                              text=True, env={k: v for k, v in os.environ.items() if k != "GMCTL_DEBUG"})
    assert done.returncode == EXIT_INPUT
    assert done.stderr.strip().splitlines() == [
        "gmctl: error: cannot write the output to stdout: No space left on device; free space there, or "
        "redirect stdout to another file"]


# ------------------------------------------------------------------ streams the shell closed
def _with_closed(redirection: str, *args: str) -> subprocess.CompletedProcess:
    """``gmctl ARGS`` started by a shell with ``redirection`` (``<&-``, ``>&-``, ``2>&-``)."""
    command = " ".join([sys.executable, "-m", "gmctl", *args, redirection])
    return subprocess.run(["sh", "-c", command], capture_output=True, text=True,
                          env={k: v for k, v in os.environ.items() if k != "GMCTL_DEBUG"})


def test_a_closed_stdout_is_one_error_line_not_a_bug():
    done = _with_closed(">&-", "hand", "--json")
    assert done.returncode == EXIT_INPUT
    assert done.stderr.strip().splitlines() == [
        "gmctl: error: cannot write the output to stdout: it is closed; redirect it to a file, or to "
        "/dev/null to drop the output"]


def test_a_closed_stdin_reads_as_empty(tmp_path):
    done = _with_closed("<&-", "quality")
    assert done.returncode == 1 and "internal error" not in done.stderr
    assert done.stderr.strip().splitlines() == [
        "gmctl: error: stdin is empty; give one JSON contact record, or one a line (NDJSON)"]


def test_a_closed_stderr_drops_the_notes_and_keeps_the_result():
    done = _with_closed("2>&-", "hand", "--json")
    assert done.returncode == 0 and json.loads(done.stdout)["schema"] == "gmctl.hand/1"


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="reads Linux's /proc/self/fd")
def test_the_closed_descriptors_are_opened_on_the_null_device():
    """No file gmctl opens can take descriptor 0, 1 or 2 (where compiled libraries print)."""
    probe = ("import os, sys; from gmctl.cli.streams import open_closed_streams; open_closed_streams(); "
             "sys.stderr.write(' '.join(os.path.realpath(f'/proc/self/fd/{fd}') for fd in (0, 1)))")
    done = subprocess.run(["sh", "-c", f"{sys.executable} -c \"{probe}\" <&- >&-"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stderr.split() == [os.devnull, os.devnull]
