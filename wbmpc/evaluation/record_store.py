"""Files of a run on disk: the record store (``trials.jsonl``) and atomic writes of outputs.

:class:`RecordStore` appends each record to ``trials.jsonl`` as it arrives (flushed and
fsynced), and on ``resume`` reads back the records already there, tolerating a truncated last
line, so a killed run loses at most the trials that were running. Tables and reports are written
through a temporary file and a rename, so a reader never sees half of one.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import OutputBusyError

__all__ = ["RecordStore", "OutputFolderLock", "write_text_atomic", "write_csv_atomic",
           "encode_motion", "decode_motion"]


def encode_motion(rate_hz: float, times: np.ndarray, states: np.ndarray) -> dict:
    """A trial's motion log as JSON: times [s] to 1 us, states (K, nq) as little-endian float32
    in base64 (1e-7 relative: 0.1 um at 1 m), about 5 bytes per value instead of ~20 as text."""
    states = np.ascontiguousarray(states, dtype="<f4")
    return {"rate_hz": float(rate_hz), "time_s": np.round(np.asarray(times, float), 6).tolist(),
            "nq": int(states.shape[1]) if states.ndim == 2 else 0,
            "states_f32_b64": base64.b64encode(states.tobytes()).decode("ascii")}


def decode_motion(data: dict) -> tuple[np.ndarray, np.ndarray]:
    """``(times (K,) [s], states (K, nq))`` of :func:`encode_motion`'s output."""
    times = np.asarray(data["time_s"], float)
    raw = np.frombuffer(base64.b64decode(data["states_f32_b64"]), dtype="<f4")
    return times, raw.astype(float).reshape(len(times), int(data["nq"]))


class OutputFolderLock:
    """Exclusive use of an output folder while a run writes to it.

    An advisory lock (``flock``) on ``FOLDER/.wbmpc.lock``, which holds the owner's pid; the
    operating system releases it when the process ends, however it ends.

    Raises:
        OutputBusyError: on entry, when another process holds the lock.
    """

    def __init__(self, folder: Path):
        self.path = Path(folder) / ".wbmpc.lock"
        self._fd: int | None = None

    def __enter__(self) -> "OutputFolderLock":
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise OutputBusyError(
                f"{self.path.parent}: another wbmpc run (pid {owner}) is writing to this folder; "
                "wait for it to finish or choose another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


class RecordStore:
    """``trials.jsonl``: one JSON record per line, appended and flushed as trials finish."""

    def __init__(self, path: Path):
        self.path = Path(path)

    def read(self) -> list[dict]:
        """Records on file; a truncated or corrupt line (a run killed mid-write) is skipped."""
        if not self.path.exists():
            return []
        records = []
        with open(self.path, encoding="utf-8") as f:
            for line in f:
                line = line.strip()
                if not line:
                    continue
                try:
                    records.append(json.loads(line))
                except json.JSONDecodeError:
                    continue
        return records

    def reset(self, keep: list[dict]) -> None:
        """Rewrite the file with only ``keep`` (atomically), dropping any truncated tail."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".jsonl.tmp")
        with open(tmp, "w", encoding="utf-8") as f:
            for record in keep:
                f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)

    def append(self, record: dict) -> None:
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())


def write_csv_atomic(table: pd.DataFrame, path: Path) -> None:
    """Write a CSV through a temporary file and a rename, so a reader never sees half of it."""
    write_text_atomic(table.to_csv(index=False, float_format="%.10g"), path)


def write_text_atomic(text: str, path: Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name, suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it private; a report is not
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
