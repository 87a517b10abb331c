"""The one SHA-256 of files: a file's bytes; a folder's relative paths and bytes, sorted."""

from __future__ import annotations

import hashlib

from ped_pipeline.hashing import file_sha256


def test_a_file_hashes_its_bytes(tmp_path):
    data = bytes(range(256)) * 5000  # more than one read block
    (tmp_path / "f.bin").write_bytes(data)
    assert file_sha256(tmp_path / "f.bin") == hashlib.sha256(data).hexdigest()
    assert file_sha256(str(tmp_path / "f.bin")) == hashlib.sha256(data).hexdigest()


def test_a_folder_hashes_its_files_paths_and_bytes_in_path_order(tmp_path):
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "x.txt").write_bytes(b"x")
    (tmp_path / "a.txt").write_bytes(b"a")
    expected = hashlib.sha256(b"a.txt\0a" + b"b/x.txt\0x").hexdigest()
    assert file_sha256(tmp_path) == expected
    (tmp_path / "b" / "x.txt").rename(tmp_path / "b" / "y.txt")
    assert file_sha256(tmp_path) != expected  # a renamed file changes the folder's hash
