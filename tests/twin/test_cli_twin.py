"""The ``hexopt`` command line: sub-commands exist, expected faults give one line and no
traceback.

The fast tests of the same code are in tests/unit/cli/test_cli.py."""

from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import ROOT, one_error_line


def hexopt(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "hexopt", *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=timeout)


def test_stale_solver_is_refused_before_anything_moves(tmp_path, model_text):
    """An edited model file no longer matches the compiled solver: `hexopt level` says what to
    run instead of levelling with the wrong solver."""
    edited = tmp_path / "paper_hexapod.toml"
    edited.write_text(model_text + "\n# edited\n")
    r = hexopt("level", "--sim", "--model", str(edited))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "error:" in r.stderr and "codegen" in r.stderr


@pytest.mark.parametrize("args,match", [
    (["level", "--sim", "--max-iterations", "0"], "--max-iterations"),
    (["level", "--sim", "--tolerance", "-1"], "--tolerance"),
    (["level", "--sim", "--log", "/nonexistent-dir/run.csv"], "cannot write the log"),
], ids=["iterations", "tolerance", "unwritable-log"])
def test_level_rejects_bad_options(args, match):
    r = hexopt(*args)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert match in r.stderr


def _broken_build(build_dir, tmp_path, edit):
    import json
    import shutil

    out = tmp_path / "build" / build_dir.name
    shutil.copytree(build_dir, out, ignore=shutil.ignore_patterns("obj", "armhf"))
    manifest = json.loads((out / "manifest.json").read_text())
    edit(manifest)
    (out / "manifest.json").write_text(json.dumps(manifest))
    return out


@pytest.mark.parametrize("edit,key", [
    (lambda m: m.update(functions=None), "functions must be an object, got null"),
    (lambda m: m["targets"].update(native="liblevelling.so"), "targets.native must be an object, got a string"),
    (lambda m: m.update(model="paper_hexapod"), "model must be an object, got a string"),
    (lambda m: next(iter(m["functions"].values())).update(inputs={}), "inputs must be a list, got an object"),
], ids=["functions-null", "target-string", "model-string", "inputs-object"])
def test_a_malformed_manifest_is_one_line_naming_file_and_key_with_a_record(build_dir, tmp_path, edit, key):
    import csv
    import json
    import os

    broken = _broken_build(build_dir, tmp_path, edit)
    env = {**os.environ, "HEXOPT_BUILD_DIR": str(broken)}
    summary, log = tmp_path / "run.json", tmp_path / "run.csv"
    r = subprocess.run([sys.executable, "-m", "hexopt", "level", "--sim", "--summary", str(summary),
                        "--log", str(log)], capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    one_error_line(r, str(broken / "manifest.json"), key)
    doc = json.loads(summary.read_text())
    assert doc["outcome"] == "fault" and key in doc["message"]
    with open(log, newline="") as f:
        assert [row["event"] for row in csv.DictReader(f)] == ["start", "fault", "end"]


@pytest.mark.parametrize("edit,fragment", [
    (lambda t: t.replace("knee_servo = { channel = 1,", "knee_servo = { channel = 0,", 1), "channel 0"),
    (lambda t: t.replace("AB_mm = 24.5", "AB_mm = 1e308", 1), "AB_mm"),
    (lambda t: t.replace("AB_mm = 24.5", "AB_mm = nan", 1), "AB_mm"),
], ids=["two-joints-one-channel", "AB-1e308", "AB-nan"])
def test_a_bad_model_is_one_line_naming_the_key(model_text, tmp_path, edit, fragment):
    text = edit(model_text)
    assert text != model_text
    path = tmp_path / "models" / "bad.toml"
    path.parent.mkdir()
    path.write_text(text)
    for args in (["level", "--sim", "--model", str(path)], ["envelope", str(path)], ["plot-leg", str(path)]):
        one_error_line(hexopt(*args), str(path), fragment)


def test_log_on_a_full_disk_still_writes_the_summary(tmp_path):
    import json

    summary = tmp_path / "run.json"
    r = hexopt("level", "--sim", "--ideal", "--log", "/dev/full", "--summary", str(summary))
    one_error_line(r, "cannot write the log /dev/full", "No space left on device")
    doc = json.loads(summary.read_text())
    assert doc["outcome"] == "fault" and "/dev/full" in doc["message"] and doc["success"] is False


def test_a_disk_that_fills_mid_run_is_a_fault_with_a_summary(tmp_path):
    """The file-size limit (RLIMIT_FSIZE, SIGXFSZ ignored: writes then fail with EFBIG) stands
    in for a disk that fills: the log stops mid-run, the run faults, the summary is written."""
    import json

    code = ("import resource, signal, sys\n"
            "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
            "resource.setrlimit(resource.RLIMIT_FSIZE, (15000, 15000))\n"
            "from hexopt.cli import main\n"
            "sys.exit(main(sys.argv[1:]))\n")
    summary, log = tmp_path / "run.json", tmp_path / "run.csv"
    r = subprocess.run([sys.executable, "-c", code, "level", "--sim", "--ideal", "--log", str(log),
                        "--summary", str(summary)], capture_output=True, text=True, cwd=ROOT, timeout=120)
    one_error_line(r, f"cannot write the log {log}", "File too large")
    doc = json.loads(summary.read_text())
    assert doc["outcome"] == "fault" and "after" in doc["message"] and "rows" in doc["message"]
    assert 14000 < log.stat().st_size <= 15000  # it stopped where the disk was full


def _wait_for(path, text, timeout=60.0):
    import time

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if path.exists() and text in path.read_text():
            return
        time.sleep(0.01)
    raise AssertionError(f"{text!r} never appeared in {path}")


@pytest.mark.parametrize("signals", [("SIGTERM",), ("SIGINT",)], ids=["sigterm", "ctrl-c"])
def test_stop_signals_leave_the_summary_and_a_complete_log(tmp_path, signals):
    """SIGTERM is handled like Ctrl-C: the runner stops, nothing more is commanded, the log
    ends interrupted/end and the summary is written (exit 1: not levelled)."""
    import csv
    import json
    import signal
    import time

    summary, log = tmp_path / "run.json", tmp_path / "run.csv"
    p = subprocess.Popen([sys.executable, "-m", "hexopt", "level", "--sim", "--ideal", "--log", str(log),
                          "--summary", str(summary)], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(log, ",gyro_bias,")  # the run is under way
        for name in signals:
            p.send_signal(getattr(signal, name))
            time.sleep(0.02)
        out, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 1, out + err  # not levelled: interrupted
    assert "Traceback" not in err
    doc = json.loads(summary.read_text())
    assert doc["outcome"] == "interrupted" and doc["success"] is False
    with open(log, newline="") as f:
        rows = list(csv.DictReader(f))
    events = [row["event"] for row in rows if row["event"] != "sample"]
    assert events[-2:] == ["interrupted", "end"], events
    t_stop = float(next(row for row in rows if row["event"] == "interrupted")["t_s"])
    assert not any(row["event"] == "command" and float(row["t_s"]) > t_stop for row in rows)


def test_a_second_ctrl_c_while_the_summary_is_written_cannot_skip_it(tmp_path, monkeypatch, capsys):
    """In process: the first Ctrl-C stops the run; a second one and a SIGTERM arrive exactly
    while the summary is being written, and are ignored until it is on disk."""
    import json
    import os
    import signal

    import hexopt.record as record
    from hexopt.cli import main

    pytest.importorskip("mujoco")
    write_summary = record.write_summary
    sent = []

    def interrupted_writer(summary, path):
        for sig in (signal.SIGINT, signal.SIGTERM):  # delivered before the next bytecode
            os.kill(os.getpid(), sig)
            sent.append(sig)
        write_summary(summary, path)

    monkeypatch.setattr(record, "write_summary", interrupted_writer)
    import hexopt.loop.session as session

    def ctrl_c(*args):
        os.kill(os.getpid(), signal.SIGINT)  # the first Ctrl-C, during the first solve
        raise AssertionError("the first Ctrl-C must stop the run here")

    monkeypatch.setattr(session.Session, "solve", lambda self, *a: ctrl_c())
    summary = tmp_path / "run.json"
    # Python's own Ctrl-C handler before the run, whatever this process started with (a
    # process started in the background of a non-interactive shell starts with SIGINT ignored)
    started_with = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        code = main(["level", "--sim", "--ideal", "--summary", str(summary)])
        restored = signal.getsignal(signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, started_with)
    assert sent and code == 1
    doc = json.loads(summary.read_text())
    assert doc["outcome"] == "interrupted"
    assert "already stopping" in capsys.readouterr().err
    assert restored is signal.default_int_handler  # handlers restored
