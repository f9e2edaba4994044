"""A write that fails without a filename (a full disk, a quota, a read-only file system) is named: the
one-line error says which file and what happened, and nothing is left half-written (docs/reliability.md,
third round, "messages name the thing")."""

import errno
import os
from pathlib import Path

import pytest

from quietpaw.cli import main
from quietpaw.config import TEMP_SUFFIX, atomic_write_bytes
from quietpaw.learn.runner import COLUMNS, MetricsLog

CODES = [errno.ENOSPC, errno.EDQUOT, errno.EROFS]


@pytest.fixture
def failing_fsync(monkeypatch, request):
    """os.fsync fails as the kernel's does: an errno and its text, no filename."""
    code = request.param

    def fsync(fd):
        raise OSError(code, os.strerror(code))
    monkeypatch.setattr(os, "fsync", fsync)
    return code


@pytest.mark.parametrize("failing_fsync", CODES, indirect=True)
def test_a_failed_atomic_write_names_the_file_and_keeps_the_old_one(tmp_path, failing_fsync):
    target = tmp_path / "summary.json"
    target.write_text("earlier\n")
    with pytest.raises(OSError) as failure:
        atomic_write_bytes(target, b"new\n")
    assert failure.value.errno == failing_fsync
    assert str(failure.value) == (f"[Errno {failing_fsync}] cannot write {target}: {os.strerror(failing_fsync)} "
                                  f"({errno.errorcode[failing_fsync]}); the file is left as it was")
    assert target.read_text() == "earlier\n" and not list(tmp_path.glob(f"*{TEMP_SUFFIX}"))


@pytest.mark.parametrize("failing_fsync", [errno.ENOSPC], indirect=True)
def test_a_command_on_a_full_disk_says_which_output(tmp_path, capsys, failing_fsync):
    run = tmp_path / "run"
    run.mkdir()
    rows = [",".join(COLUMNS)]
    rows += [",".join([str(i), str(64 * i), str(float(i))] + ["0.5"] * (len(COLUMNS) - 3)) for i in (1, 2)]
    (run / "metrics.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "curves.png"
    assert main(["curves", str(run), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"quietpaw curves: error: [Errno 28] cannot write {out}: No space left on device (ENOSPC); "
                   f"the file is left as it was")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


@pytest.mark.skipif(not Path("/dev/full").is_char_device(), reason="needs Linux's /dev/full (every write: ENOSPC)")
def test_a_metrics_row_on_a_full_disk_names_metrics_csv(tmp_path):
    """A real failing write: metrics.csv appended through a link to /dev/full."""
    path = tmp_path / "metrics.csv"
    log = MetricsLog(path, [])
    path.unlink()
    path.symlink_to("/dev/full")
    with pytest.raises(OSError, match=rf"^\[Errno 28\] cannot write {path}: No space left on device \(ENOSPC\); "
                                      r"its last row may be cut, which --resume rebuilds from the checkpoint$"):
        log.append({c: 1.0 for c in COLUMNS})



def test_an_output_on_a_device_or_pipe_is_refused_before_it_is_replaced(tmp_path):
    """An atomic write renames a new file over its target: as root, --out /dev/full would replace the device."""
    from quietpaw.config import ConfigError, check_output_file

    with pytest.raises(ConfigError, match="--out /dev/null is a device or other special file"):
        check_output_file("/dev/null", "--out")
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="is a device or other special file"):
        check_output_file(fifo, "--out")
    assert check_output_file(tmp_path / "new.csv", "--out") == tmp_path / "new.csv"  # a plain file name passes
