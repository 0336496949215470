"""A sweep's folder: the manifest, one record per finished task, and the table rebuilt from them.

    DIR/sweep.json            what the sweep is (its identity digest, scenario, axes, draws...)
    DIR/records/<task>.json   one per finished task, written atomically when its result arrives
    DIR/table.parquet, .csv   one row per task, rebuilt from the records at the end of each run
    DIR/summary.json          per-metric statistics over the finished tasks
    DIR/figures/*.png
    DIR/runs/<task>/          each run's own outputs, when the sweep keeps them

A record is written to a temporary file in the same folder, flushed to disk and renamed over its
final name (``os.replace``), so a record is either absent or complete, whatever kills the
process. The records are the data; everything else is rebuilt from them.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
from pathlib import Path

from ..errors import InvalidInputError
from ..outputs import jsonable

MISSING = object()
MANIFEST = "sweep.json"
RECORDS = "records"
FORMAT = "unfalsified_opt sweep 1"
LOCK = "sweep.lock"
OUTPUTS = {MANIFEST, RECORDS, LOCK, "table.parquet", "table.csv", "summary.json", "figures",
           "runs"}
_TEMPORARY = re.compile(r"^\.(.+)\.(\d+)\.tmp$")
"""``write_json_atomic``'s temporary files: ``.<name>.<pid>.tmp``."""
"""What a sweep folder may hold; another file means the folder is not (only) a sweep's."""


def code_digest() -> str:
    """A digest of the package's sources and packaged scenario files: records computed by other
    code are not mixed into a sweep without being asked for (``allow_code_change``)."""
    import hashlib

    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for path in sorted([*root.rglob("*.py"), *root.parent.joinpath("scenarios").glob("*.toml")]):
        if "__pycache__" in path.parts:
            continue
        digest.update(path.relative_to(root.parent).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def write_json_atomic(path: Path, document) -> None:
    """``document`` as JSON at ``path``, complete or not at all."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(jsonable(document), fh, indent=1, allow_nan=False)
        fh.write("\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    try:  # the rename itself survives a power cut only once the folder is synced
        fd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


class RecordStore:
    """The records of one sweep under ``folder``; refuses a folder that holds another sweep's."""

    def __init__(self, folder: Path, manifest: dict, *, allow_code_change: bool = False):
        self.folder = Path(folder)
        self.records = self.folder / RECORDS
        self._open(manifest, allow_code_change)

    def _open(self, manifest: dict, allow_code_change: bool) -> None:
        folder = self.folder
        if folder.exists() and not folder.is_dir():
            raise InvalidInputError(f"--out {folder}: exists and is not a folder")
        path = folder / MANIFEST
        if path.exists():
            try:
                found = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise InvalidInputError(f"--out {folder}: {MANIFEST} is unreadable ({exc}); "
                                        "it is not a sweep folder this version wrote") from exc
            if not isinstance(found, dict) or found.get("format") != FORMAT:
                raise InvalidInputError(f"--out {folder}: {MANIFEST} is not a sweep manifest "
                                        f"of format {FORMAT!r}")
            if found.get("identity") != manifest["identity"]:
                raise InvalidInputError(
                    f"--out {folder} holds the records of another sweep ({describe(found)}; "
                    f"it differs from this one in {differences(found, manifest)}). Choose "
                    "another --out, or remove the folder to start over")
            if found.get("code") != manifest["code"] and not allow_code_change:
                raise InvalidInputError(
                    f"--out {folder}: its records were computed by other code (sources digest "
                    f"{str(found.get('code'))[:12]}, now {manifest['code'][:12]}); choose "
                    "another --out, or pass --allow-code-change to mix them in")
        else:
            if folder.is_dir():
                _remove_stale_temporaries(folder)
                foreign = sorted(p.name for p in folder.iterdir() if p.name not in OUTPUTS
                                 and not _TEMPORARY.match(p.name))
                if foreign or (folder / RECORDS).exists():
                    raise InvalidInputError(
                        f"--out {folder}: not a sweep folder (it holds "
                        f"{', '.join(foreign[:3]) or RECORDS + '/ without ' + MANIFEST}); "
                        "choose an empty or new folder")
            try:
                folder.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise InvalidInputError(f"--out {folder}: cannot create it ({exc})") from exc
            write_json_atomic(path, manifest)
        self.identity = manifest["identity"]
        self.records.mkdir(exist_ok=True)
        _remove_stale_temporaries(self.records)

    def lock(self):
        """Hold the folder for one run: a second process running a sweep on the same folder at
        the same time is refused (it would compute the same tasks and race on the files)."""
        import contextlib

        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            return contextlib.nullcontext()
        handle = open(self.folder / LOCK, "a+", encoding="utf-8")  # noqa: SIM115
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            handle.close()
            raise InvalidInputError(f"--out {self.folder}: a sweep is running on it ({holder}); "
                                    "wait for it or use another --out") from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()}\n")
        handle.flush()

        @contextlib.contextmanager
        def held():
            try:
                yield
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)
                handle.close()

        return held()

    def finished(self) -> tuple[dict[str, dict], list[str]]:
        """The records on disk by task id, and the names of files that are not valid records of
        this sweep (left out: their tasks count as not done and are recomputed)."""
        found, bad = {}, []
        for path in sorted(self.records.glob("*.json")):
            try:
                record = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                bad.append(path.name)
                continue
            if not isinstance(record, dict) or record.get("task") != path.stem or record.get(
                    "identity") != self.identity:
                bad.append(path.name)
                continue
            found[path.stem] = record
        return found, bad

    def write(self, record: dict) -> None:
        write_json_atomic(self.records / f"{record['task']}.json", record)


def _remove_stale_temporaries(folder: Path) -> None:
    """Delete the temporary files of writers that are no longer running (a kill mid-write)."""
    for path in folder.iterdir():
        match = _TEMPORARY.match(path.name)
        if match is None or _alive(int(match.group(2))):
            continue
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def describe(manifest: dict) -> str:
    axes = ", ".join(([f"{len(manifest['variants'])} variants"] if manifest.get("variants")
                      else []) + [f"{k} over {len(v)} values"
                                  for k, v in manifest.get("vary", {}).items()])
    parts = [f"scenario {manifest.get('scenario')!r}", axes or "no axes",
             f"seed {manifest.get('seed')}"]
    if manifest.get("distributions"):
        parts.append("draws of " + ", ".join(manifest["distributions"]))
    return ", ".join(parts)


def differences(found: dict, manifest: dict) -> str:
    """What makes two manifests different sweeps, named (configuration keys by name)."""
    out = []
    for field in ("scenario", "seed", "solver", "variants", "vary", "distributions"):
        if json.dumps(jsonable(found.get(field)), sort_keys=True) != json.dumps(
                jsonable(manifest.get(field)), sort_keys=True):
            out.append(field)
    a, b = _flat(found.get("config", {})), _flat(jsonable(manifest.get("config", {})))
    keys = sorted(k for k in set(a) | set(b) if a.get(k, MISSING) != b.get(k, MISSING))
    if keys:
        out.append("the configuration (" + ", ".join(keys[:4]) + (", ..." if len(keys) > 4
                                                                 else "") + ")")
    return ", ".join(out) or "the version of its records"


def _flat(config, prefix: str = "") -> dict:
    out = {}
    for k, v in (config.items() if isinstance(config, dict) else ()):
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = json.dumps(v, sort_keys=True)
    return out


# ---------------------------------------------------------------------- metric paths


def resolve(summary, path: str):
    """The value at ``path`` (``a.b.0.c``: dict keys, list indices) in ``summary``, or MISSING.
    A key that itself holds dots (``unfalsified_count_at.0.75``) is found too: at each level the
    shortest run of path components that names a key is taken."""
    return _resolve(summary, path.split("."))


def _resolve(node, parts: list[str]):
    if not parts:
        return node
    if isinstance(node, dict):
        for n in range(1, len(parts) + 1):
            key = ".".join(parts[:n])
            if key in node:
                found = _resolve(node[key], parts[n:])
                if found is not MISSING:
                    return found
        return MISSING
    if isinstance(node, list):
        try:
            i = int(parts[0])
        except ValueError:
            return MISSING
        return _resolve(node[i], parts[1:]) if 0 <= i < len(node) else MISSING
    return MISSING


def leaf_paths(summary, prefix: str = "") -> list[str]:
    """Every path to a value in ``summary`` (for error messages)."""
    out = []
    if isinstance(summary, dict):
        for k, v in summary.items():
            out.extend(leaf_paths(v, f"{prefix}{k}.") if isinstance(v, dict) else
                       [f"{prefix}{k}"])
    return out


def cell(value):
    """A metric value as a table cell: numbers, booleans, text and None as they are; lists and
    mappings as JSON text; ±inf as floats."""
    if value == "inf" or value == "-inf":
        return math.inf if value == "inf" else -math.inf
    if isinstance(value, list | dict):
        return json.dumps(value, sort_keys=True)
    return value
