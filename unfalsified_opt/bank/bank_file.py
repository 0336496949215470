"""Files of offline screening: logged data (CSV or NPZ) and the bank TOML.

Logged data: a CSV with a header row, or an NPZ, holding the columns ``t``, ``u``, ``y`` and
optionally ``r`` (the actual reference, for costs that monitor it) plus any extra signal a cost
needs (e.g. ``e_model``). The bank file's ``[data]`` table renames them: ``u = "torque"``
reads the plant input from the column ``torque``. A CSV is UTF-8 text (a byte-order mark, as
Excel's "CSV UTF-8" writes, is accepted) with distinct column names. An NPZ is a NumPy ``.npz``
archive (``numpy.savez``) of 1-D real arrays (integer or float): object arrays are refused
(they are pickles, which are never loaded), complex arrays are refused (dropping the imaginary
part would be a silently wrong record), and so are 2-D arrays (every column is one scalar
signal over time). Only the columns the screening reads are loaded.

The bank TOML::

    dt = 0.05                      # the sample time of the data and of the controllers
    initial = 0                    # optional: the index of the controller in the loop at t0
    level = 0.0                    # optional: falsified = cost > level (else Def. 2.5)

    [data]                         # optional column names
    t = "time"

    [cost]                         # the cost: its class name or its equation, then parameters
    name = "3.3"
    alpha = 0.01

    [switching]                    # Algorithm 2.1
    eps = 0.01
    dwell = 0.0
    hold = 0.0                     # no switching before this time (§3.1's 5 s)

    [[controller]]                 # one table per controller ...
    name = "C1"
    pid = { kp = 1.0, ki = 0.5, kd = 0.1, eps = 0.01, form = "3.52" }

    [[controller]]
    tf = { num = [1.0, 2.0], den = [1.0, 3.0] }   # u = C(r − y), C = num/den (continuous)

    [[controller]]                 # a continuous state space: x' = A x + B w, u = C x + D w
    ss = { A = [[-1.0]], B = [[1.0, -1.0]], C = [[2.0]], D = [[0.5, -0.5]] }

    [grid]                         # ... and/or the Cartesian product of PID gains
    kp = [0.5, 1.0, 2.0]
    ki = [0.1, 0.2]
    kd = [0.0]
    eps = 0.01
    form = "3.52"

``tf`` is the 1-DOF law: ``num`` and ``den`` are flat lists of numbers (highest power
first). ``ss`` has n states and m = 1 input w = e = r − y (1-DOF) or m = 2 inputs w = (r, y)
(2-DOF, so B's and D's second column carry −C_y): ``A`` is n×n (a list of n rows; a number
for n = 1; ``[]`` for a static controller), ``B`` n×m (a list of n rows, or a flat list of n
numbers when m = 1), ``C`` 1×n (a flat list or one row), ``D`` 1×m (a number, a flat list or
one row); m is read from ``D``. Controller names must be distinct (the outputs identify
candidates by name); a controller without ``name`` is called ``<kind><index>`` and a grid PID
by its gains. Cost parameters are type-checked against the cost's signature: a ``float``
parameter takes a number (not a boolean, not a string), a ``str`` parameter a string.

Every unknown key raises :class:`UnknownOptionError` with the closest known key; every other
malformed entry :class:`BankFileError` (an :class:`InvalidInputError`) naming the entry, and
every unreadable data file :class:`DataFileError` naming the file.
"""

from __future__ import annotations

import csv
import difflib
import inspect
import itertools
import tomllib
import typing
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._validate import finite_number
from ..errors import InvalidInputError, UnknownOptionError
from .switching import Hysteresis

DATA_COLUMNS = ("t", "u", "y", "r")
REQUIRED_COLUMNS = ("t", "u", "y")
_DERIVED = ("du", "r_tilde", "e_tilde", "v_tilde", "theta")
"""Signals the bank computes itself; a cost's other needs are read from the data."""

_TOP_KEYS = ("dt", "initial", "level", "data", "cost", "switching", "controller", "grid")
_SWITCHING_KEYS = ("eps", "dwell", "hold")
_CONTROLLER_KEYS = ("name", "pid", "tf", "ss")
_PID_KEYS = ("kp", "ki", "kd", "eps", "form")
_TF_KEYS = ("num", "den")
_SS_KEYS = ("A", "B", "C", "D")
_GRID_KEYS = ("kp", "ki", "kd", "eps", "form")


class DataFileError(InvalidInputError):
    """A logged-data file that cannot be read as numeric columns; the message names the file."""


class MissingColumnError(DataFileError):
    """A data file without a column the screening needs; the message names the columns."""


class BankFileError(InvalidInputError):
    """A bank TOML that cannot be read or that misses a required entry."""


def _unknown(where: str, key: str, known) -> UnknownOptionError:
    close = difflib.get_close_matches(key, list(known), n=3)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else (
        f"; known: {', '.join(known)}")
    return UnknownOptionError(f"{where}: unknown key {key!r}{hint}")


def _check_keys(where: str, table: dict, known) -> None:
    if not isinstance(table, dict):
        raise BankFileError(f"{where} must be a table, got {type(table).__name__}")
    for key in table:
        if key not in known:
            raise _unknown(where, key, known)


@dataclass(frozen=True)
class LoggedData:
    """Columns of a logged experiment, each a float array of the same length."""

    path: Path
    columns: dict[str, np.ndarray]

    @property
    def n_samples(self) -> int:
        return len(self.columns["t"])


_REAL_KINDS = "iuf"
"""NumPy dtype kinds a data column may have: signed and unsigned integers and floats."""


def _as_float_column(name: str, values, where: str) -> np.ndarray:
    array = np.asarray(values)
    if array.dtype.kind not in _REAL_KINDS:
        kind = {"c": "complex (the imaginary part would be dropped)", "b": "boolean",
                "O": "an object array", "U": "text", "S": "bytes"}.get(
                    array.dtype.kind, f"of dtype {array.dtype}")
        raise DataFileError(f"{where}: column {name!r} is {kind}; a column holds real numbers")
    if array.ndim != 1:
        raise DataFileError(f"{where}: column {name!r} must be 1-D (one value per sample), got "
                            f"shape {array.shape}")
    return array.astype(float, copy=False)


def _read_csv(path: Path) -> tuple[list[str], dict[str, np.ndarray]]:
    # utf-8-sig: Excel's "CSV UTF-8" starts with a byte-order mark, which would otherwise become
    # part of the first column's name.
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError as exc:
        raise DataFileError(
            f"{path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start} "
            "cannot be decoded); save the CSV as UTF-8") from None
    except csv.Error as exc:
        raise DataFileError(f"{path}: not a readable CSV: {exc}") from None
    if not rows:
        raise DataFileError(f"{path}: empty file (a header row with column names is needed)")
    header = [h.strip() for h in rows[0]]
    seen = set()
    for j, name in enumerate(header):
        if name in seen:
            raise DataFileError(
                f"{path}: column {name!r} appears more than once in the header (again as "
                f"column {j + 1}); column names must be distinct")
        seen.add(name)
    body = [row for row in rows[1:] if row]
    values = np.full((len(body), len(header)), np.nan)
    for i, row in enumerate(body):
        if len(row) != len(header):
            raise DataFileError(
                f"{path}: data row {i + 1} (line {i + 2}) has {len(row)} fields, the header "
                f"{len(header)}")
        for j, cell in enumerate(row):
            text = cell.strip()
            if not text:
                continue  # an empty cell stays NaN and is reported by the finiteness check
            try:
                values[i, j] = float(text)
            except ValueError:
                raise DataFileError(
                    f"{path}: column {header[j]!r}, data row {i + 1} (line {i + 2}): "
                    f"{text!r} is not a number") from None
    return header, {name: values[:, j] for j, name in enumerate(header)}


def _read_npz(path: Path, sources) -> tuple[list[str], dict[str, np.ndarray]]:
    """The archive's names and the arrays among ``sources`` (the others are never loaded)."""
    # np.load would take a non-zip file for a pickle and fail with a message about pickles.
    if not zipfile.is_zipfile(path):
        raise DataFileError(f"{path}: not an NPZ archive (numpy.savez writes one)")
    try:
        with np.load(path, allow_pickle=False) as archive:
            names = list(archive.files)
            raw = {}
            for key in names:
                if key not in sources:
                    continue
                try:
                    raw[key] = archive[key]
                except ValueError:
                    raise DataFileError(
                        f"{path}: column {key!r} is an object array (a pickle, which is never "
                        "loaded); a column holds real numbers") from None
    except (OSError, zipfile.BadZipFile) as exc:
        raise DataFileError(f"{path}: not a readable NPZ archive: {exc}") from None
    return names, raw


def read_data(path, columns: dict[str, str] | None = None,
              needs: tuple[str, ...] = ()) -> LoggedData:
    """The logged columns ``t``, ``u``, ``y`` (``r`` and every name in ``needs`` when present)
    from a CSV or NPZ file, renamed through ``columns`` (logical name → column in the file).

    Raises :class:`MissingColumnError` naming the missing columns (and those the file has), and
    :class:`DataFileError` (an :class:`InvalidInputError`) for a file that is not UTF-8 (CSV) or
    not an archive (NPZ), a repeated CSV column name, a non-numeric cell, a column that is not a
    1-D real array (object, complex, boolean, text, 2-D) or NaN/inf (naming column and first bad
    row).
    """
    path = Path(path)
    if not path.is_file():
        raise DataFileError(f"no such data file: {path}")
    columns = dict(columns or {})
    wanted = [*DATA_COLUMNS, *(n for n in needs if n not in DATA_COLUMNS)]
    suffix = path.suffix.lower()
    if suffix == ".csv":
        names, raw = _read_csv(path)
    elif suffix == ".npz":
        names, raw = _read_npz(path, {columns.get(name, name) for name in wanted})
    else:
        raise DataFileError(f"{path}: data must be a .csv or .npz file, got {suffix!r}")
    missing = [f"{name!r}" + (f" (column {columns[name]!r})" if name in columns else "")
               for name in REQUIRED_COLUMNS if columns.get(name, name) not in names]
    if missing:
        raise MissingColumnError(
            f"{path}: missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)}; the "
            f"file has {', '.join(repr(k) for k in names) or 'none'} (rename columns in the bank "
            "file's [data] table)")
    out = {}
    for name in wanted:
        source = columns.get(name, name)
        if source in raw:
            out[name] = _as_float_column(source, raw[source], str(path))
        elif name in columns:
            raise MissingColumnError(
                f"{path}: missing column {source!r} (given for {name!r} in [data]); the file has "
                f"{', '.join(repr(k) for k in names)}")
    lengths = {name: len(v) for name, v in out.items()}
    if len(set(lengths.values())) > 1:
        raise DataFileError(f"{path}: columns of different lengths {lengths}")
    for name, values in out.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            row = int(bad[0])
            line = f" (line {row + 2})" if suffix == ".csv" else ""
            raise DataFileError(
                f"{path}: column {columns.get(name, name)!r} has a non-finite value "
                f"({values[row]}) at data row {row + 1}{line}")
    return LoggedData(path, out)


@dataclass(frozen=True)
class BankSpec:
    """A parsed bank TOML: everything :class:`~unfalsified_opt.bank.Bank` is built from."""

    path: Path
    dt: float
    controllers: list
    cost: object
    switching: Hysteresis
    initial: int = 0
    level: float | None = None
    columns: dict[str, str] = field(default_factory=dict)


def _number(where: str, value) -> float:
    return finite_number(value, where, BankFileError)


def _text(where: str, value) -> str:
    if not isinstance(value, str) or not value:
        raise BankFileError(f"{where} must be a non-empty string, got {value!r}")
    return value


def _pid(where: str, spec: dict, dt: float, name: str | None):
    from ..controllers.lti import pid

    _check_keys(where, spec, _PID_KEYS)
    missing = [k for k in ("kp", "ki", "kd") if k not in spec]
    if missing:
        raise BankFileError(f"{where}: missing {', '.join(missing)}")
    gains = [_number(f"{where}.{k}", spec[k]) for k in ("kp", "ki", "kd")]
    eps = _number(f"{where}.eps", spec.get("eps", 0.01))
    return pid(*gains, eps=eps, dt=dt, form=_text(f"{where}.form", spec.get("form", "3.52")),
               name=name)


def _vector(where: str, value) -> np.ndarray:
    """A flat list of finite numbers (a number is a list of one)."""
    if not isinstance(value, list):
        value = [value]
    return np.array([_number(f"{where}[{i}]", v) for i, v in enumerate(value)], dtype=float)


def _matrix(where: str, value, rows: int | None, cols: int | None, flat: str) -> np.ndarray:
    """A rows×cols matrix of finite numbers from a list of rows; ``flat`` says what a flat list
    of numbers is: ``"column"``, ``"row"`` or ``""`` (refused). ``None`` leaves a size free."""
    if isinstance(value, list) and value and all(isinstance(v, list) for v in value):
        mat = [_vector(f"{where}[{i}]", v) for i, v in enumerate(value)]
        widths = {len(v) for v in mat}
        if len(widths) != 1:
            raise BankFileError(f"{where} is ragged: its rows have {sorted(widths)} entries")
        mat = np.vstack(mat)
    elif isinstance(value, list) and any(isinstance(v, list) for v in value):
        raise BankFileError(f"{where} mixes numbers and rows; give a list of rows")
    elif isinstance(value, list) and not value:
        mat = np.zeros((0 if rows is None else rows, 0 if cols is None else cols))
    else:
        vec = _vector(where, value)
        if not isinstance(value, list):
            mat = vec.reshape(1, 1)
        elif flat == "column":
            mat = vec.reshape(-1, 1)
        elif flat == "row":
            mat = vec.reshape(1, -1)
        else:
            raise BankFileError(f"{where} must be a list of rows (a matrix), got a flat list")
    want = (mat.shape[0] if rows is None else rows, mat.shape[1] if cols is None else cols)
    if mat.shape != want:
        raise BankFileError(f"{where} must be {want[0]}×{want[1]}, got {mat.shape[0]}×"
                            f"{mat.shape[1]}")
    return mat


def _state_space(where: str, table: dict) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of an ``ss`` table, checked number by number and shape by shape."""
    A = _matrix(f"{where}.A", table["A"], None, None, "")
    n = A.shape[0]
    if A.shape[1] != n:
        raise BankFileError(f"{where}.A must be square, got {A.shape[0]}×{A.shape[1]}")
    D = _matrix(f"{where}.D", table["D"], 1, None, "row")
    m = D.shape[1]
    if m not in (1, 2):
        raise BankFileError(f"{where}.D must be 1×1 (input e = r − y) or 1×2 (inputs r, y), got "
                            f"1×{m}")
    B = _matrix(f"{where}.B", table["B"], n, m, "column" if m == 1 else "")
    C = _matrix(f"{where}.C", table["C"], 1, n, "row")
    return A, B, C, D


def _controller(index: int, spec: dict, dt: float):
    from ..controllers.lti import from_lti

    where = f"controller[{index}]"
    _check_keys(where, spec, _CONTROLLER_KEYS)
    kinds = [k for k in ("pid", "tf", "ss") if k in spec]
    if len(kinds) != 1:
        raise BankFileError(f"{where} needs exactly one of pid, tf, ss; got {kinds or 'none'}")
    kind = kinds[0]
    name = _text(f"{where}.name", spec.get("name", f"{kind}{index}"))
    where = f"controller[{index}] ({name!r})"
    if kind == "pid":
        return _pid(f"{where}.pid", spec["pid"], dt, name)
    table = spec[kind]
    keys = _TF_KEYS if kind == "tf" else _SS_KEYS
    _check_keys(f"{where}.{kind}", table, keys)
    absent = [k for k in keys if k not in table]
    if absent:
        raise BankFileError(f"{where}.{kind}: missing {', '.join(absent)}")
    if kind == "tf":
        system = []
        for key in keys:
            if isinstance(table[key], list) and any(isinstance(v, list) for v in table[key]):
                raise BankFileError(
                    f"{where}.tf.{key} must be a flat list of coefficients (tf is the 1-DOF "
                    "u = C(r − y); give a 2-DOF controller as ss)")
            coefficients = _vector(f"{where}.tf.{key}", table[key])
            if not coefficients.size:
                raise BankFileError(f"{where}.tf.{key} is empty")
            system.append(coefficients)
        if not np.any(system[1]):
            raise BankFileError(f"{where}.tf.den is zero")
    else:
        system = _state_space(f"{where}.ss", table)
    return from_lti(tuple(system), dt, name=name)


def _grid(spec: dict, dt: float) -> list:
    _check_keys("grid", spec, _GRID_KEYS)
    missing = [k for k in ("kp", "ki", "kd") if k not in spec]
    if missing:
        raise BankFileError(f"grid: missing {', '.join(missing)}")
    axes = []
    for key in ("kp", "ki", "kd"):
        values = spec[key] if isinstance(spec[key], list) else [spec[key]]
        if not values:
            raise BankFileError(f"grid.{key} is empty")
        axes.append([_number(f"grid.{key}", v) for v in values])
    extra = {k: spec[k] for k in ("eps", "form") if k in spec}
    return [_pid("grid", {"kp": kp, "ki": ki, "kd": kd, **extra}, dt, None)
            for kp, ki, kd in itertools.product(*axes)]


def cost_factories() -> dict[str, object]:
    """The costs a bank file may name: every cost class of :mod:`unfalsified_opt.costs` by
    class name (``L2Gain``) and every equation constructor by equation (``3.3`` for
    ``eq_3_3``) and by its own name."""
    from .. import costs

    found = {}
    for attr in getattr(costs, "__all__", dir(costs)):
        obj = getattr(costs, attr)
        if inspect.isclass(obj) and hasattr(obj, "update") and hasattr(obj, "needs") and (
                obj.__name__ != "Cost"):
            found[obj.__name__] = obj
        elif callable(obj) and attr.startswith("eq_"):
            found[attr] = obj
            found[attr[3:].replace("_", ".")] = obj
    return found


def make_cost(spec: dict, where: str = "cost"):
    """A cost object from a ``[cost]`` table: ``name`` (an equation such as ``"3.3"``, a
    constructor such as ``"eq_3_3"`` or a class such as ``"L2Gain"``) and its parameters."""
    if not isinstance(spec, dict) or "name" not in spec:
        raise BankFileError(f"{where} needs a 'name' (a cost's equation, e.g. '3.3', or class)")
    factories = cost_factories()
    # A number is refused rather than formatted: name = 3.10 would be read as the cost 3.1.
    if not isinstance(spec["name"], str):
        raise BankFileError(f"{where}.name must be a string such as \"3.3\", got "
                            f"{spec['name']!r}")
    name = spec["name"]
    if name not in factories:
        raise _unknown(f"{where}.name", name, sorted(factories))
    factory = factories[name]
    params = {k: v for k, v in spec.items() if k != "name"}
    parameters = {p.name: p for p in inspect.signature(factory).parameters.values()
                  if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)}
    try:
        hints = typing.get_type_hints(factory)
    except (NameError, TypeError):
        hints = {}
    for key, value in params.items():
        if key not in parameters:
            raise _unknown(f"{where} ({name})", key, list(parameters))
        params[key] = _typed(f"{where}.{key}", value, hints.get(key))
    try:
        return factory(**params)
    except InvalidInputError:
        raise
    except (TypeError, ValueError) as exc:
        raise BankFileError(f"{where} ({name}): {exc}") from exc


_NUMERIC_HINTS = (float, int, float | None, int | None)


def _typed(where: str, value, hint):
    """``value`` checked against a cost parameter's annotation: a number for ``float``/``int``
    (a TOML boolean or string is refused, as for ``dt`` and the gains), a string for ``str``;
    parameters without such an annotation (filters, weights) are checked by the cost itself."""
    if hint in _NUMERIC_HINTS:
        return _number(where, value)
    if hint in (str, str | None) and not isinstance(value, str):
        raise BankFileError(f"{where} must be a string, got {value!r}")
    if hint is bool and not isinstance(value, bool):
        raise BankFileError(f"{where} must be true or false, got {value!r}")
    return value


def load_bank(path) -> BankSpec:
    """Parse a bank TOML (see the module docstring) into a :class:`BankSpec`."""
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"no such bank file: {path}")
    try:
        config = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except UnicodeDecodeError as exc:
        raise BankFileError(f"{path}: not UTF-8 text (offset {exc.start}); TOML is UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise BankFileError(f"{path}: invalid TOML: {exc}") from exc
    _check_keys(str(path), config, _TOP_KEYS)
    if "dt" not in config:
        raise BankFileError(f"{path}: missing the top-level 'dt' (the data's sample time)")
    dt = _number("dt", config["dt"])
    if dt <= 0:
        raise BankFileError(f"{path}: dt must be positive, got {dt}")
    controllers = []
    entries = config.get("controller", [])
    if not isinstance(entries, list):
        raise BankFileError(f"{path}: 'controller' must be an array of tables ([[controller]])")
    controllers += [_controller(i, spec, dt) for i, spec in enumerate(entries)]
    if "grid" in config:
        controllers += _grid(config["grid"], dt)
    if not controllers:
        raise BankFileError(f"{path}: no controllers ([[controller]] tables or a [grid])")
    first = {}
    for index, controller in enumerate(controllers):
        if controller.name in first:
            raise BankFileError(
                f"{path}: controllers {first[controller.name]} and {index} are both named "
                f"{controller.name!r}; names identify the candidates in every output")
        first[controller.name] = index
    if "cost" not in config:
        raise BankFileError(f"{path}: missing the [cost] table")
    cost = make_cost(config["cost"])
    columns = config.get("data", {})
    _check_keys("data", columns,
                (*DATA_COLUMNS, *(n for n in getattr(cost, "needs", ()) if n not in _DERIVED)))
    columns = {k: _text(f"data.{k}", v) for k, v in columns.items()}
    switching_spec = config.get("switching", {})
    _check_keys("switching", switching_spec, _SWITCHING_KEYS)
    if "eps" not in switching_spec:
        raise BankFileError(f"{path}: missing switching.eps (the hysteresis step ε)")
    switching = Hysteresis(_number("switching.eps", switching_spec["eps"]),
                           dwell=_number("switching.dwell", switching_spec.get("dwell", 0.0)),
                           hold_until=_number("switching.hold", switching_spec.get("hold", 0.0)))
    initial = config.get("initial", 0)
    if isinstance(initial, bool) or not isinstance(initial, int) or not (
            0 <= initial < len(controllers)):
        raise BankFileError(f"{path}: initial must be an index 0..{len(controllers) - 1}, "
                            f"got {initial!r}")
    level = config.get("level")
    level = None if level is None else _number("level", level)
    return BankSpec(path, dt, controllers, cost, switching, initial, level, columns)
