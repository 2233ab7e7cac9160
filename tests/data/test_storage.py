"""The choicelfd-trials file: versions 1 to 3, checksums, and a clear error for every corruption.

Each corruption is tried in every version where it applies: a version 1 file edited as text, and
version 2 and 3 files edited and signed again by the documented rules (so the check under the
checksum is the one tested).
"""

from __future__ import annotations

import hashlib
import json
import re
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from library_helpers import flip_bits

import choicelfd.data._storage as storage
from choicelfd.data import Trial, TrialLibrary
from choicelfd.envs import Action

V1_FILE = Path(__file__).with_name("v1_library.jsonl")

Obj = dict[str, Any]


def _dump(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def _sha(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def v1_objects() -> tuple[Obj, list[Obj]]:
    """The committed version 1 file (choicelfd 0.1) as its header and trial objects."""
    header, *trials = (json.loads(line) for line in V1_FILE.read_text().splitlines())
    return header, trials


def v1_text(header: Obj, trials: list[Any]) -> str:
    return "".join((t if isinstance(t, str) else _dump(t)) + "\n" for t in [header, *trials])


def _invalid_steps(trial: Obj) -> list[int]:
    steps = trial["steps"]
    return [
        j
        for j, (a, v) in enumerate(zip(steps["action"], steps["valid"], strict=False))
        if a not in v
    ]


def v3_text(header: Obj, trials: list[Any], **claims: Any) -> str:
    """Sign ``trials`` as version 3: version 2 with each trial's steps not valid declared.

    A trial object without ``invalid_steps`` gets the true ones (none without steps); raw JSON
    text gets an empty list.
    """
    declared: list[Any] = []
    for t in trials:
        if isinstance(t, str):
            declared.append('{"invalid_steps":[],' + t[1:] if t.startswith("{") else t)
        elif "invalid_steps" in t:
            declared.append(t)
        elif not isinstance(t.get("steps"), dict):
            declared.append({**t, "invalid_steps": []})
        else:
            declared.append({**t, "invalid_steps": _invalid_steps(t)})
    return v2_text(header, declared, **{"version": 3, **claims})


def v2_text(header: Obj, trials: list[Any], **claims: Any) -> str:
    """Sign ``trials`` (objects, or raw JSON text) as version 2 by the module docstring."""
    payloads = [t if isinstance(t, str) else _dump(t) for t in trials]
    digests = [_sha(p) for p in payloads]
    objs = [t for t in trials if isinstance(t, dict) and isinstance(t.get("steps"), dict)]
    steps = [t["steps"]["action"] for t in objs]
    invalid = sum(
        a not in v
        for t in objs
        for a, v in zip(t["steps"]["action"], t["steps"]["valid"], strict=False)
    )
    head = {
        **{k: v for k, v in header.items() if k != "version"},
        "version": 2,
        "n_steps": sum(map(len, steps)),
        "n_invalid_actions": invalid,
        "trials_sha256": hashlib.sha256("".join(digests).encode()).hexdigest(),
        **claims,
    }
    head = {**head, "sha256": _sha(_dump(head))} if "sha256" not in claims else head
    lines = [_dump(head)] + [
        f'{{"sha256":"{d}","trial":{p}}}' for d, p in zip(digests, payloads, strict=True)
    ]
    return "\n".join(lines) + "\n"


WRITERS: dict[str, Callable[..., str]] = {"v1": v1_text, "v2": v2_text, "v3": v3_text}


@pytest.fixture(params=["v1", "v2", "v3"])
def write(request: pytest.FixtureRequest, tmp_path: Path) -> Callable[..., Path]:
    def _write(header: Obj, trials: list[Any], **claims: Any) -> Path:
        path = tmp_path / "bad.jsonl"
        path.write_text(WRITERS[request.param](header, trials, **claims))
        return path

    return _write


@pytest.fixture(scope="module")
def original() -> TrialLibrary:
    return TrialLibrary.load(V1_FILE)


def _raises(path: Path, match: str) -> None:
    with pytest.raises(ValueError, match=match) as info:
        TrialLibrary.load(path)
    assert str(info.value).startswith(f"{path}: ")


# -- versions ----------------------------------------------------------------------------------


def test_versions_1_to_3_still_load_and_save_as_version_4(original: TrialLibrary, tmp_path: Path):
    header, trials = v1_objects()
    assert header["version"] == 1 and len(original) == len(trials) == 6
    assert original[0].steps[0].state == tuple(trials[0]["steps"]["state"][0])
    for version, text in ((2, v2_text), (3, v3_text)):
        path = tmp_path / f"v{version}.jsonl"
        path.write_text(text(header, trials))
        assert TrialLibrary.load(path) == original
    path = original.save(tmp_path / "v4.jsonl")
    assert json.loads(path.read_text().splitlines()[0])["version"] == 4
    assert TrialLibrary.load(path) == original
    assert original.action_values == tuple(Action) and original[0].steps[0].action in Action


def test_a_library_that_choicelfd_record_wrote_still_loads() -> None:
    # `choicelfd record --trials 3 --seed 5` at commit 052e0c4: version 3, by that code's writer
    path = Path(__file__).with_name("v3_record.jsonl")
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    assert lines[0]["version"] == 3
    lib = TrialLibrary.load(path)
    assert len(lib) == 3 and lib.n_steps == lines[0]["n_steps"] == 62
    assert lib.config == lines[0]["config"] and lib.action_names == ("F", "L", "R")
    for trial, line in zip(lib, lines[1:], strict=True):
        t = line["trial"]
        assert [list(s.state) for s in trial.steps] == t["steps"]["state"]
        assert [list(s.true_state) for s in trial.steps] == t["steps"]["true_state"]
        assert "".join(s.action.name for s in trial.steps) == t["steps"]["action"]
        valid = ["".join(a.name for a in sorted(s.valid_actions)) for s in trial.steps]
        assert valid == t["steps"]["valid"]
        assert (trial.index, trial.seed, trial.passed, trial.collided) == (
            t["index"],
            t["seed"],
            t["passed"],
            t["collided"],
        )
        assert trial.side is (None if t["side"] is None else Action[t["side"]])
        assert list(trial.final_true_state) == t["final_true_state"]


def test_a_version_from_the_future_is_refused(tmp_path: Path) -> None:
    header, trials = v1_objects()
    path = tmp_path / "bad.jsonl"
    path.write_text(v1_text({**header, "version": 5}, trials))
    _raises(
        path,
        r"line 1: format version 5 is not supported; this choicelfd reads versions 1, 2, 3, 4",
    )
    path.write_text(v1_text({**header, "format": "other"}, trials))
    _raises(path, r"line 1: format is 'other'")


# -- structure -----------------------------------------------------------------------------------


def test_empty_and_missing_files(tmp_path: Path) -> None:
    path = tmp_path / "bad.jsonl"
    path.write_text("")
    with pytest.raises(ValueError, match="empty"):
        TrialLibrary.load(path)
    with pytest.raises(FileNotFoundError):
        TrialLibrary.load(tmp_path / "nope.jsonl")


def test_a_directory_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"is a directory, expected a choicelfd-trials file"):
        TrialLibrary.load(tmp_path)
    with pytest.raises(IsADirectoryError, match="is a directory"):
        TrialLibrary(()).save(tmp_path)


def test_truncated_file(write: Callable[..., Path]) -> None:
    header, trials = v1_objects()
    path = write(header, trials)
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    _raises(path, r"line \d+: does not end with a newline: the file is truncated")
    path.write_text("".join(text.splitlines(keepends=True)[:3]))
    _raises(path, r"announces 6 trials but the file has 2")
    path.write_text(text + text.splitlines(keepends=True)[1])
    _raises(path, r"announces 6 trials but the file has 7")


def test_corrupted_line(write: Callable[..., Path]) -> None:
    header, trials = v1_objects()
    trials[1] = "#" + _dump(trials[1])[1:]
    _raises(write(header, trials), r"line 3: not valid JSON")


def test_missing_and_unknown_fields(write: Callable[..., Path]) -> None:
    header, trials = v1_objects()
    del trials[3]["collided"]
    _raises(write(header, trials), r"line 5: missing field 'collided'")
    header, trials = v1_objects()
    trials[0]["steps"]["extra"] = []
    _raises(write(header, trials), r"line 2: unknown field 'extra' in steps")


def test_bad_action_letter(write: Callable[..., Path]) -> None:
    header, trials = v1_objects()
    trials[0]["steps"]["action"] = "X" + trials[0]["steps"]["action"][1:]
    _raises(write(header, trials), r"line 2: unknown action 'X' at step 0")


# -- hostile values -------------------------------------------------------------------------------


def test_deeply_nested_brackets(write: Callable[..., Path]) -> None:
    header, trials = v1_objects()
    deep = "[" * 200_000 + "]" * 200_000
    trials[2] = '{"steps":' + deep + "}"
    _raises(write(header, trials), r"line 4: .*nested too deeply")
    path = write(header, trials)
    path.write_text(deep + "\n")
    _raises(path, r"line 1: .*nested too deeply")


def test_a_5000_digit_number(write: Callable[..., Path]) -> None:
    header, trials = v1_objects()
    trials[1] = _dump(trials[1]).replace('"index":1', '"index":' + "7" * 5000)
    _raises(write(header, trials), r"line 3: a 5000-digit integer is too long")
    header, trials = v1_objects()
    text = _dump(trials[0])
    first = json.dumps(trials[0]["steps"]["state"][0][0])
    trials[0] = text.replace(first, "9" * 5000 + ".0", 1)
    _raises(write(header, trials), r"line 2: state of step 0 is .*expected \[x, y\], two finite")
    header, trials = v1_objects()
    path = write({**header, "config": {"x": 1}}, trials)
    path.write_text(path.read_text().replace('"x":1', '"x":' + "9" * 5000 + ".5", 1))
    _raises(path, r"line 1: the number 9+\.\.\.\(5002 characters\) is out of the range of a float")


@pytest.mark.parametrize("constant", ["NaN", "Infinity", "-Infinity"])
def test_nan_or_infinity_in_the_header(write: Callable[..., Path], constant: str) -> None:
    header, trials = v1_objects()
    path = write({**header, "config": {"x": 1}}, trials)
    path.write_text(path.read_text().replace('"x":1', f'"x":{constant}', 1))
    _raises(path, rf"line 1: {re.escape(constant)} is not a number JSON allows")


@pytest.mark.parametrize(
    "state",
    [["1.5", 2.0], [True, False], [1.0, True], "12", [1.0], [1.0, 2.0, 3.0], {"x": 1}, None],
)
def test_strings_or_booleans_as_states(write: Callable[..., Path], state: Any) -> None:
    header, trials = v1_objects()
    trials[0]["steps"]["state"][3] = state
    _raises(write(header, trials), r"line 2: state of step 3 is .*expected \[x, y\]")
    header, trials = v1_objects()
    trials[0]["steps"]["true_state"] = state
    _raises(write(header, trials), r"line 2: .*true_state")


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("passed", 1, "field 'passed' is 1, expected true or false"),
        ("index", True, "field 'index' is True, expected an int"),
        ("index", -1, "field 'index' is -1, expected an int in 0"),
        ("seed", 1.5, "field 'seed' is 1.5, expected an int"),
        ("side", "F", "field 'side' is 'F'"),
        ("side", ["L"], "field 'side' is \\['L'\\]"),
        ("avoid_distance", "far", "field 'avoid_distance' is 'far', expected a finite number"),
        ("final_state", [1.0, "x"], "field 'final_state' is .*expected \\[x, y\\]"),
        ("steps", [], "field 'steps' is \\[\\], expected an object"),
    ],
)
def test_wrong_field_types(write: Callable[..., Path], field: str, value: Any, match: str) -> None:
    header, trials = v1_objects()
    trials[4][field] = value
    _raises(write(header, trials), "line 6: " + match)


def test_bad_valid_actions(write: Callable[..., Path]) -> None:
    header, trials = v1_objects()
    trials[0]["steps"]["valid"][2] = "LF"  # letters must be in the order F, L, R
    _raises(write(header, trials), r"line 2: valid actions of step 2 are 'LF'")
    trials[0]["steps"]["valid"][2] = ""
    _raises(write(header, trials), r"line 2: valid actions of step 2 are ''")
    trials[0]["steps"]["valid"] = trials[0]["steps"]["valid"][:-1]
    _raises(write(header, trials), r"line 2: the step columns have different lengths")


# -- contradictions -------------------------------------------------------------------------------


def test_passed_and_collided(write: Callable[..., Path]) -> None:
    header, trials = v1_objects()
    trials[2]["collided"] = True
    _raises(write(header, trials), r"line 4: passed and collided are both true")


def test_duplicate_trial_indices(write: Callable[..., Path]) -> None:
    header, trials = v1_objects()
    trials[4]["index"] = 1
    _raises(write(header, trials), r"line 6: trial index 1 is repeated \(first on line 3\)")


def _with_an_invalid_step(trial: int = 2) -> tuple[Obj, list[Obj], int]:
    """The version 1 objects with one step of ``trial`` taking L where only F is valid."""
    header, trials = v1_objects()
    steps = trials[trial]["steps"]
    j = steps["valid"].index("F")
    steps["action"] = steps["action"][:j] + "L" + steps["action"][j + 1 :]
    return header, trials, j


def test_an_action_outside_its_valid_set_must_be_declared(tmp_path: Path) -> None:
    header, trials, j = _with_an_invalid_step()
    path = tmp_path / "bad.jsonl"
    # version 3 declares each such step in its trial: an undeclared one is refused
    path.write_text(v3_text(header, [{**t, "invalid_steps": []} for t in trials]))
    _raises(
        path,
        rf"line 4: step {j}'s action 'L' is not among its valid actions 'F', and the "
        r"trial does not declare it \(invalid_steps\)",
    )
    # ... and so is a declared step whose action is valid
    wrong = [
        {**t, "invalid_steps": [0] if i == 1 else _invalid_steps(t)} for i, t in enumerate(trials)
    ]
    path.write_text(v3_text(header, wrong))
    _raises(path, r"line 3: step 0 is declared in invalid_steps, but its action 'F' is among")
    for bad in ([j, j], [-1], [10**6], ["0"], None):
        path.write_text(v3_text(header, [{**t, "invalid_steps": bad} for t in trials]))
        _raises(path, r"line 2: field 'invalid_steps' is .*, expected the increasing indices")
    # a teaching session records the teacher's mistakes: declared, they load
    path.write_text(v3_text(header, trials))
    lib = TrialLibrary.load(path)
    assert lib.n_invalid_actions == 1 and not lib[2].steps[j].action_is_valid
    assert TrialLibrary.loads(lib.dumps()) == lib  # save declares them
    assert json.loads(lib.dumps().splitlines()[3])["trial"]["invalid_steps"] == [j]
    # the header counts them too
    path.write_text(v3_text(header, trials, n_invalid_actions=0))
    _raises(path, rf"line 4: step {j}'s action 'L' is not among .* the header counts only 0")


def test_version_2_declares_them_by_the_header_count(tmp_path: Path) -> None:
    header, trials, j = _with_an_invalid_step()
    path = tmp_path / "bad.jsonl"
    path.write_text(v2_text(header, trials, n_invalid_actions=0))
    _raises(path, rf"line 4: step {j}'s action 'L' is not among its valid actions 'F'")
    path.write_text(v2_text(header, trials, n_invalid_actions=2))
    _raises(path, r"line 1: the header counts 2 steps whose action is not valid, the trials hold 1")
    path.write_text(v2_text(header, trials))  # counted: an existing version 2 export loads
    assert TrialLibrary.load(path).n_invalid_actions == 1


def test_version_1_cannot_declare_them_and_loads_them_with_a_warning(tmp_path: Path) -> None:
    path = tmp_path / "old.jsonl"
    header, trials, j = _with_an_invalid_step()
    path.write_text(v1_text(header, trials))
    match = rf"^{re.escape(str(path))}: 1 steps execute an action .* line 4: step {j}'s action 'L'"
    with pytest.warns(UserWarning, match=match):
        lib = TrialLibrary.load(path)
    assert lib.n_invalid_actions == 1
    with pytest.warns(UserWarning, match="does not declare them"):
        TrialLibrary.loads(path.read_text())
    header, trials = v1_objects()  # without such steps: no warning
    path.write_text(v1_text(header, trials))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        TrialLibrary.load(path)


# -- checksums ------------------------------------------------------------------------------------


def test_a_changed_trial_is_caught(original: TrialLibrary, tmp_path: Path) -> None:
    lines = original.dumps().splitlines(keepends=True)
    path = tmp_path / "bad.jsonl"
    path.write_text("".join([*lines[:2], lines[2].replace(".", "1", 1), *lines[3:]]))
    _raises(path, r"line 3: the trial's sha256 does not match it")
    spaced = lines[2].replace('","trial":', '", "trial":')
    path.write_text("".join([*lines[:2], spaced, *lines[3:]]))
    _raises(path, r'line 3: not a trial line, expected \{"sha256":"<64 hex>","trial":\{...\}\}')


def test_a_changed_header_is_caught(original: TrialLibrary, tmp_path: Path) -> None:
    lines = original.dumps().splitlines(keepends=True)
    path = tmp_path / "bad.jsonl"
    path.write_text(lines[0].replace('"seed":11', '"seed":12') + "".join(lines[1:]))
    _raises(path, r"line 1: the header's sha256 does not match it")


def test_moved_or_replaced_lines_are_caught(original: TrialLibrary, tmp_path: Path) -> None:
    lines = original.dumps().splitlines(keepends=True)
    path = tmp_path / "bad.jsonl"
    path.write_text("".join([lines[0], lines[2], lines[1], *lines[3:]]))
    _raises(path, r"line 1: trials_sha256 does not match the trial lines")
    header, trials = v1_objects()
    path.write_text(v2_text(header, trials, n_steps=original.n_steps + 1))
    _raises(path, rf"line 1: the header announces {original.n_steps + 1} steps")
    path.write_text(v2_text(header, trials, n_steps=10**12))
    _raises(path, r"line 1: field 'n_steps' is 1000000000000, expected an int in 0\.\.")


@pytest.mark.parametrize("sign", [v2_text, v3_text], ids=["v2", "v3"])
def test_single_bit_flips_never_load_different_data(tmp_path: Path, sign) -> None:
    # a small version 2 or 3 file (two short trials); every flip loads the same library or raises
    header, trials = v1_objects()
    for t in trials[:2]:
        for key in ("state", "true_state", "valid"):
            t["steps"][key] = t["steps"][key][:4]
        t["steps"]["action"] = t["steps"]["action"][:4]
    small = {**header, "config": {"seed": 11, "x": [1.5, None]}, "n_trials": 2}
    data = sign(small, trials[:2]).encode()
    outcomes = flip_bits(tmp_path / "flip.jsonl", data)
    assert outcomes == {"same": 0, "refused": 400}  # every single-bit flip of this file is caught


# -- saving ---------------------------------------------------------------------------------------


def test_a_failed_save_keeps_the_old_file(
    original: TrialLibrary, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = original.save(tmp_path / "lib.jsonl")
    before = path.read_bytes()

    def broken(cols: Any, meta: Any, f: Any) -> None:
        f.write(b"half a file")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(storage, "write", broken)
    with pytest.raises(OSError, match="No space left"):
        original[:2].save(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["lib.jsonl"]


def test_loads_reads_text(original: TrialLibrary) -> None:
    assert TrialLibrary.loads(V1_FILE.read_text()) == original
    with pytest.raises(ValueError, match=r"^mine: line 1: not valid JSON"):
        TrialLibrary.loads("nope\n", source="mine")


def test_loaded_arrays_are_compact(original: TrialLibrary) -> None:
    cols = original._cols
    assert cols["actions"].dtype == np.int8 and cols["valid"].dtype == np.uint8
    assert isinstance(original[0], Trial) and original[0].steps[0].action is Action(
        cols["actions"][0]
    )
