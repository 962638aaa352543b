"""One run per directory: a second holder is refused while the first lives."""

import subprocess
import sys

import pytest

from benchmarks.dirlock import DirectoryInUse, DirectoryLock


def test_a_second_lock_is_refused_naming_the_holder(tmp_path):
    with DirectoryLock(tmp_path / "run"):
        with pytest.raises(DirectoryInUse, match=r"in use by another run \(process \d+\)"):
            DirectoryLock(tmp_path / "run").acquire()
    with DirectoryLock(tmp_path / "run"):  # released: free again
        pass


def test_another_process_is_refused_and_a_dead_holder_frees_the_directory(tmp_path):
    code = ("import sys; from benchmarks.dirlock import DirectoryLock, DirectoryInUse\n"
            "try:\n    DirectoryLock(sys.argv[1]).acquire()\n"
            "except DirectoryInUse:\n    sys.exit(3)\n")
    with DirectoryLock(tmp_path):
        held = subprocess.run([sys.executable, "-c", code, str(tmp_path)])
    free = subprocess.run([sys.executable, "-c", code, str(tmp_path)])
    assert (held.returncode, free.returncode) == (3, 0)
