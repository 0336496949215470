"""A finite bank of candidate controllers, falsified and switched on measured data (Ch. 2).

Per sample (u_k, y_k) the bank computes every candidate's fictitious signals — r̃_i and
ẽ_i = r̃_i − y (Def. 2.6) through the exact inverse of its discrete realisation, ṽ_i = D_K u + N_K y
(eq. B.1) through its matrix fraction description — updates every candidate's cost V(K_i, z, t)
and lets the switching rule (Algorithm 2.1) pick the controller in the loop. All N candidates
advance as array operations; nothing loops over candidates.

The same per-sample code runs in the loop (:meth:`Bank.step`) and offline on a logged record
(:meth:`Bank.evaluate`), so the two agree exactly on the same data.

Controller states (:meth:`Bank.control`): every candidate runs in parallel on the measured (r, y),
so the candidate that enters the loop at a switch already has the state it would have had.
``transfer`` (:mod:`.transfer`: ``"none"``, ``"reset"``, ``"common_cd"``, ``"slow_fast"``) sets
the incoming candidate's state at a switch, before the ``on_switch(t, old, new)`` hook. Both
belong to the running loop: :meth:`Bank.step` applies them, :meth:`Bank.evaluate` (offline, pure)
never does; the offline switches are in ``BankEvaluation.switches``. A transfer changes only the
controllers' states, which the costs never read (they use the measured u, y), so step and
evaluate still agree on the same data.

A sample that :meth:`Bank.step` refuses (NaN, a wrong shape, a missing signal, a bad time step)
is checked in full before any state moves, so the bank is left exactly as it was and the
corrected sample can be given again.

Falsification (:class:`BankEvaluation`): without a ``level`` a candidate is falsified at τ when
V(K, z, τ) > min_K V(K, z, τ) + ε (Def. 2.5, ε the hysteresis step); with a ``level`` (a pass/fail
specification such as J > 0 for eq. 3.53) it is falsified from the first τ with V(K, z, τ) > level
(Def. 2.17: the specification failed at some time ≤ τ).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .._validate import finite_number
from ..controllers.lti import DT_RTOL, ControllerBank, SampleTimeMismatchError
from ..errors import InvalidInputError
from .switching import Hysteresis, SwitchEvent
from .transfer import make_transfer

SIGNAL_MODES = ("fictitious", "mfd")
#: Timestamp jitter accepted in a sample step, relative to dt (on top of a few ulps of |t|): logged
#: times with 12 significant digits (dt = 1/300 s, t up to hours) are uniform.
STEP_RTOL = 1e-6
_FICTITIOUS = frozenset({"r_tilde", "e_tilde"})
_MEASURED = frozenset({"u", "du", "y", "r"})


def _scalar(name: str, value) -> float:
    return finite_number(value, name)


@dataclass
class BankEvaluation:
    """A bank run over a record: every candidate's cost history and its falsification.

    ``costs`` (T, N) is V(K_i, z, t_k) after sample k; ``active`` (T,) the controller in the loop
    after sample k (acting from t_{k+1}); ``switches`` the switches of Algorithm 2.1.

    ``falsified`` (N,): without ``level``, falsified at the last sample by Def. 2.5
    (V > min V + ε), ``falsified_at_s`` the start of the final stretch of samples over which it
    stayed so, and ``margin`` = V − (min V + ε) at the last sample; with ``level``, falsified if
    V > level at any sample, ``falsified_at_s`` the first such time, and ``margin`` =
    max_t V − level. ``falsified_at_s`` is NaN for a candidate that is not falsified; a positive
    margin is by how much the data falsify it, a negative one how far it is from falsification.
    """

    t: np.ndarray
    costs: np.ndarray
    active: np.ndarray
    switches: list[SwitchEvent]
    falsified: np.ndarray
    falsified_at_s: np.ndarray
    margin: np.ndarray
    names: tuple[str, ...] = ()
    eps: float = 0.0
    level: float | None = None

    @property
    def final_active(self) -> int:
        return int(self.active[-1])

    @property
    def switch_times_s(self) -> list[float]:
        return [e.t for e in self.switches]


def falsification(t: np.ndarray, costs: np.ndarray, eps: float, level: float | None):
    """(falsified, falsified_at_s, margin) of a cost history, as documented in
    :class:`BankEvaluation`; one array pass, no loop over candidates or samples."""
    t = np.asarray(t, dtype=float)
    costs = np.asarray(costs, dtype=float)
    n_steps = costs.shape[0]
    if level is not None:
        over = costs > level
        ever = over.any(axis=0)
        first = np.argmax(over, axis=0)
        at = np.where(ever, t[first], np.nan)
        return ever, at, costs.max(axis=0) - level
    bound = costs.min(axis=1, keepdims=True) + eps
    over = costs > bound
    final = over[-1]
    # The last sample at which each candidate was not falsified; the stretch starts after it.
    not_over = ~over
    any_ok = not_over.any(axis=0)
    last_ok = n_steps - 1 - np.argmax(not_over[::-1], axis=0)
    start = np.where(any_ok, last_ok + 1, 0)
    at = np.where(final, t[np.minimum(start, n_steps - 1)], np.nan)
    return final, at, costs[-1] - bound[-1, 0]


class _Pipeline:
    """The per-sample state of one bank run: signal generators, cost, switching state. Built
    from copies of the bank's generators (inverted once, in ``Bank.__init__``) and of its cost,
    so that runs never share state."""

    def __init__(self, bank: Bank):
        n = bank.n_candidates
        needs = set(bank.cost.needs)
        self.needs = needs
        self.fictitious = None if bank._fictitious is None else copy.deepcopy(bank._fictitious)
        self.mfd = None if bank._mfd is None else copy.deepcopy(bank._mfd)
        for generator in (self.fictitious, self.mfd):
            if generator is not None:
                generator.reset()
        constants = {"theta": bank.theta} if bank.theta is not None else {}
        self.cost = copy.deepcopy(bank.cost).start(n, bank.dt, **constants)
        self.extras = tuple(sorted(needs - _MEASURED - _FICTITIOUS - {"v_tilde"}))
        # A library cost has a checked-once fast path; a duck-typed one gets full checks.
        self.trusted = all(hasattr(self.cost, k) for k in ("check_signals", "update_trusted"))
        self.u_prev = 0.0
        self.active = bank.initial
        self.last_switch_at = -math.inf

    def check(self, r: float | None, extras: dict) -> dict:
        """Refuse the sample's cost inputs before ``advance`` moves any state (u, y, r are
        already finite scalars; the extras get the cost's own checks) and return the extras
        as the cost reads them."""
        if r is None and "r" in self.needs:
            raise InvalidInputError(
                f"cost {self.cost.name} needs the actual reference r at every sample")
        if self.trusted:
            return self.cost.check_signals(extras) if extras else extras
        for name, value in extras.items():  # a duck-typed cost: finiteness at least
            if not np.all(np.isfinite(np.asarray(value, dtype=float))):
                raise InvalidInputError(f"signal {name!r} contains NaN or inf")
        return extras

    def advance(self, u: float, y: float, r: float | None, extras: dict) -> np.ndarray:
        """Every candidate's cost after the sample (u, y, r, extras)."""
        sample = {"u": u, "y": y}
        if "du" in self.needs:
            sample["du"] = u - self.u_prev  # u_{-1} = 0: the controllers start at rest
            self.u_prev = u
        if r is not None:
            sample["r"] = r
        if self.fictitious is not None:
            sample["r_tilde"], sample["e_tilde"] = self.fictitious.step_trusted(u, y)
        if self.mfd is not None:
            sample["v_tilde"] = self.mfd.step_trusted(u, y)
        sample.update(extras)
        # u, y, r are finite floats (Bank.step), the extras were checked by ``check`` and the
        # fictitious signals come from the bank's own generators: the cost's checks are skipped.
        return self.cost.update_trusted(sample) if self.trusted else self.cost.update(sample)


class Bank:
    """A finite controller bank with a cost and a switching rule (Ch. 2, Algorithm 2.1).

    Parameters
    ----------
    controllers:
        The candidates: ``LTIController`` objects (``controllers.pid``, ``from_lti``, ...) at the
        sample time ``dt``, or a ``ControllerBank`` of them.
    dt:
        The sample time of the data (s); every candidate must have it
        (``SampleTimeMismatchError``).
    cost:
        A cost object of :mod:`unfalsified_opt.costs` (``needs``, ``start``, ``update``).
    switching:
        The switching rule, e.g. ``Hysteresis(eps=0.01)``.
    initial:
        The index of the controller in the loop before the first sample.
    signals:
        ``"fictitious"``: r̃/ẽ from each candidate's exact inverse (the candidates must be SCLI)
        and ṽ from its MFD, as the cost needs them; ``"mfd"``: only the MFD signal ṽ, which
        exists for any proper candidate (a cost needing r̃ or ẽ is then refused).
    level:
        None: falsified means Def. 2.5 (cost > min + ε); a number: cost > level.
    on_switch:
        ``on_switch(t, old, new)``, called at every switch of :meth:`step` (the running loop),
        after the new index is set and the transfer applied; never by :meth:`evaluate`.
    transfer:
        What the incoming controller's state becomes at a switch of :meth:`step`: ``"none"``
        (its own stored state), ``"reset"`` (zeroed), ``"common_cd"`` (ref. [5]'s common C, D and
        state vector), ``"slow_fast"`` (Algorithm 3.1), or a ``transfer.Transfer``; see
        :mod:`unfalsified_opt.bank.transfer`. Checked against the candidates here
        (``UnknownTransferError``, ``CommonRealisationError``, ``SlowPartTooSmallError``,
        ``IllConditionedSplitError``; a ``Transfer`` object built for other candidates:
        ``TransferMismatchError``).
    transfer_options:
        Keyword arguments of the method (``slow_fast``: ``slow_below``, the slow/fast boundary
        in rad/s).
    theta:
        (N, p) parameter vectors for γ‖K‖² terms; default: the candidates' ``params`` when the
        cost has γ > 0.
    fictitious_options:
        Keyword arguments of ``FictitiousReference``: ``reference_model`` (ẽ = M r̃ − y, eq. 3.2)
        and ``allow_unstable`` (r̃ of non-SCLI candidates, for the monograph's foils).
    mfd_options:
        Keyword arguments of ``MFDSignal`` (``poles``, ``s_poles``, ...): the stable poles of the
        factors D_K, N_K (eq. B.1).
    """

    def __init__(self, controllers, dt: float, cost, switching: Hysteresis, *, initial: int = 0,
                 signals: str = "fictitious", level: float | None = None,
                 on_switch: Callable[[float, int, int], None] | None = None,
                 theta=None, fictitious_options: dict | None = None,
                 mfd_options: dict | None = None, transfer="none",
                 transfer_options: dict | None = None):
        bank = controllers if isinstance(controllers, ControllerBank) else ControllerBank(
            list(controllers))
        self.dt = _scalar("dt", dt)
        if self.dt <= 0:
            raise InvalidInputError(f"dt must be positive, got {self.dt}")
        if not math.isclose(bank.dt, self.dt, rel_tol=DT_RTOL, abs_tol=0.0):
            raise SampleTimeMismatchError(
                f"the candidates run at dt = {bank.dt} s but the bank was given dt = {self.dt} s; "
                "build the candidates at the data's sample time")
        for attr in ("needs", "start", "update"):
            if not hasattr(cost, attr):
                raise InvalidInputError(
                    f"cost {cost!r} has no {attr!r}: give a cost of unfalsified_opt.costs")
        if not isinstance(switching, Hysteresis) and not hasattr(switching, "select"):
            raise InvalidInputError("switching must be a Hysteresis rule (or have select())")
        if signals not in SIGNAL_MODES:
            raise InvalidInputError(
                f"signals must be one of {', '.join(SIGNAL_MODES)}, got {signals!r}")
        if signals == "mfd" and set(cost.needs) & _FICTITIOUS:
            raise InvalidInputError(
                f"cost {cost.name} needs {sorted(set(cost.needs) & _FICTITIOUS)}, which come from "
                "the candidates' inverses; signals='mfd' gives only v_tilde")
        n = len(bank)
        if isinstance(initial, bool) or not isinstance(initial, int | np.integer) or not (
                0 <= initial < n):
            raise InvalidInputError(f"initial must be an index 0..{n - 1}, got {initial!r}")
        if level is not None:
            level = _scalar("level", level)
        self.controller_bank = bank
        self.controllers = bank.controllers
        self.names = bank.names
        self.n_candidates = n
        self.cost = cost
        self.switching = switching
        self.initial = int(initial)
        self.signals = signals
        self.level = level
        self.on_switch = on_switch
        self.transfer = make_transfer(transfer, bank.controllers, **dict(transfer_options or {}))
        self.fictitious_options = dict(fictitious_options or {})
        self.mfd_options = dict(mfd_options or {})
        if theta is None and getattr(cost, "gamma", 0.0) > 0.0:
            theta = bank.params
        self.theta = None if theta is None else np.asarray(theta, dtype=float)
        needs = set(cost.needs)
        self._fictitious = self._mfd = None
        if needs & _FICTITIOUS:
            from ..signals.fictitious import FictitiousReference

            self._fictitious = FictitiousReference(self.controllers, **self.fictitious_options)
        if "v_tilde" in needs:
            from ..signals.fictitious import MFDSignal

            self._mfd = MFDSignal(self.controllers, **self.mfd_options)
        self.reset()

    # ---- in the loop --------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the state before the first sample: costs, signals, controllers, switching."""
        self._pipeline = _Pipeline(self)
        self.controller_bank.reset_states()
        self.switches: list[SwitchEvent] = []
        self.costs = np.full(self.n_candidates, np.nan)
        self._t_prev: float | None = None
        self._n_samples = 0
        # The controllers' last input z = (r, y) (from control) and the applied u (from step):
        # z(t_s⁻) and u(t_s⁻) of a transfer at a switch.
        self._z_control: np.ndarray | None = None
        self._z_prev = np.zeros(2)
        self._u_prev = 0.0

    @property
    def extra_signals(self) -> tuple[str, ...]:
        """The signals the cost needs that the bank does not compute (given per sample)."""
        return self._pipeline.extras

    @property
    def active(self) -> int:
        """The controller in the loop (acting on the next sample)."""
        return self._pipeline.active

    def control(self, r, y) -> float:
        """The active candidate's control u from (r, y); every candidate's state advances on the
        same measured r, y (they all run in parallel)."""
        r, y = _scalar("r", r), _scalar("y", y)
        outputs = self.controller_bank.step_trusted(r, y)
        self._z_control = np.array([r, y])
        return float(outputs[self._pipeline.active])

    def step(self, t, u, y, r=None, **extras) -> int:
        """Ingest sample (t, u, y[, r, extras]): update every candidate's fictitious signals and
        cost, then switch by the rule. Returns the controller in the loop from the next sample.

        The whole sample (t, u, y, r and the extras' finiteness and shapes) is checked before
        any state moves: a refused sample leaves the bank as it was. The step from the previous
        t must equal dt to within ``STEP_RTOL``·dt (1e-6) plus a few ulps of |t|
        (``SampleTimeMismatchError`` otherwise)."""
        t, u, y = _scalar("t", t), _scalar("u", u), _scalar("y", y)
        r = None if r is None else _scalar("r", r)
        if self._t_prev is not None:
            self._check_step(t, self._t_prev)
        extras = self._sample_extras(extras)
        pipeline = self._pipeline
        extras = pipeline.check(r, extras)
        costs = pipeline.advance(u, y, r, extras)
        self._t_prev = t
        self._n_samples += 1
        self.costs = costs
        self._u_prev = u
        # z of this sample: what control() fed the controllers, else the step's own (r, y).
        self._z_prev = self._z_control if self._z_control is not None else np.array(
            [0.0 if r is None else r, y])
        self._z_control = None
        self._switch(pipeline, t, costs, self.switches, in_loop=True)
        return pipeline.active

    def _switch(self, pipeline: _Pipeline, t: float, costs: np.ndarray,
                events: list[SwitchEvent], *, in_loop: bool) -> None:
        old = pipeline.active
        new = self.switching.select(t, costs, old, pipeline.last_switch_at)
        if new != old:
            events.append(SwitchEvent(t, old, new, float(costs[old]), float(costs[new]),
                                      float(np.min(costs))))
            pipeline.active, pipeline.last_switch_at = new, t
            if in_loop:
                self.transfer.apply(self.controller_bank, old, new, self._u_prev, self._z_prev)
                if self.on_switch is not None:
                    self.on_switch(t, old, new)

    def _slack(self, t_max: float) -> float:
        """How far a sample step may be from dt: timestamp jitter of ``STEP_RTOL``·dt (1e-6),
        plus the rounding of the times themselves (a few ulps of the largest |t|)."""
        return STEP_RTOL * self.dt + 8 * np.finfo(float).eps * abs(t_max)

    def _check_step(self, t: float, t_prev: float) -> None:
        if not t > t_prev:
            raise InvalidInputError(f"time must increase: t = {t} after t = {t_prev}")
        if abs((t - t_prev) - self.dt) > self._slack(t):
            raise SampleTimeMismatchError(
                f"sample step {t - t_prev!r} s (t = {t} after {t_prev}) differs from the bank's "
                f"dt = {self.dt} s")

    def _sample_extras(self, extras: dict) -> dict:
        wanted = self._pipeline.extras
        unknown = sorted(set(extras) - set(wanted))
        if unknown:
            raise InvalidInputError(
                f"signals {unknown} are not used by cost {self.cost.name} (it needs "
                f"{list(self.cost.needs)})")
        missing = [k for k in wanted if k not in extras]
        if missing:
            raise InvalidInputError(
                f"cost {self.cost.name} needs the signals {missing} at every sample")
        return extras

    # ---- offline ------------------------------------------------------------------------------
    def evaluate(self, u, y, t, r=None, **extras) -> BankEvaluation:
        """Run the bank over a logged record (u, y at times t; r and cost extras optional) with
        the per-sample code of :meth:`step`, from a fresh state (the in-loop state of this bank
        is left untouched). Offline evaluation is pure: the ``on_switch`` hook is not called
        (it acts on the running loop); the switches are in ``BankEvaluation.switches``.

        Raises ``InvalidInputError`` for mismatched lengths, non-increasing or non-uniform t and
        NaN/inf (naming the column and the first bad row), and ``SampleTimeMismatchError`` when
        t's (uniform) step differs from dt by more than the accepted jitter, ``STEP_RTOL``·dt
        (1e-6 relative) plus a few ulps of max |t|.
        """
        columns = {"t": t, "u": u, "y": y}
        if r is not None:
            columns["r"] = r
        columns.update(extras)
        arrays = self._check_record(columns)
        t_arr, u_arr, y_arr = arrays["t"], arrays["u"], arrays["y"]
        r_arr = arrays.get("r")
        extra_names = self._pipeline.extras
        missing = [k for k in extra_names if k not in arrays]
        unknown = sorted(set(extras) - set(extra_names))
        if missing or unknown:
            raise InvalidInputError(
                f"cost {self.cost.name} needs the extra signals {list(extra_names)}; "
                f"missing {missing}, not used {unknown}")
        pipeline = _Pipeline(self)
        n_steps = t_arr.size
        if extra_names:  # the record is finite (checked above); the shapes, once for all rows
            pipeline.check(None if r_arr is None else float(r_arr[0]),
                           {name: arrays[name][0] for name in extra_names})
        costs = np.empty((n_steps, self.n_candidates))
        active = np.empty(n_steps, dtype=np.int64)
        events: list[SwitchEvent] = []
        t_list, u_list, y_list = t_arr.tolist(), u_arr.tolist(), y_arr.tolist()
        r_list = None if r_arr is None else r_arr.tolist()
        for k in range(n_steps):
            sample_extras = {name: arrays[name][k] for name in extra_names}
            row = pipeline.advance(u_list[k], y_list[k], None if r_list is None else r_list[k],
                                   sample_extras)
            costs[k] = row
            self._switch(pipeline, t_list[k], row, events, in_loop=False)
            active[k] = pipeline.active
        eps = float(getattr(self.switching, "eps", 0.0))
        falsified, at, margin = falsification(t_arr, costs, eps, self.level)
        return BankEvaluation(t_arr, costs, active, events, falsified, at, margin,
                              tuple(self.names), eps, self.level)

    def _check_record(self, columns: dict) -> dict[str, np.ndarray]:
        arrays = {}
        for name, values in columns.items():
            try:
                array = np.asarray(values, dtype=float)
            except (TypeError, ValueError):
                raise InvalidInputError(f"column {name!r} is not numeric") from None
            if array.ndim == 0 or array.shape[0] == 0:
                raise InvalidInputError(f"column {name!r} must be a non-empty series")
            arrays[name] = array
        lengths = {name: a.shape[0] for name, a in arrays.items()}
        if len(set(lengths.values())) != 1:
            raise InvalidInputError(f"columns of different lengths: {lengths}")
        for name, array in arrays.items():
            if name in _MEASURED and array.ndim != 1:
                raise InvalidInputError(
                    f"column {name!r} must be 1-D (one value per sample), got {array.shape}")
            bad = ~np.isfinite(array)
            if bad.any():
                row = int(np.argwhere(bad)[0][0])
                raise InvalidInputError(
                    f"column {name!r} has a non-finite value ({array[row]}) at row {row}: the "
                    "bank needs finite data; drop or repair the sample")
        t = arrays["t"]
        if t.size > 1:
            steps = np.diff(t)
            if not np.all(steps > 0):
                row = int(np.argmax(~(steps > 0))) + 1
                raise InvalidInputError(
                    f"t must increase: row {row} has t = {t[row]} after {t[row - 1]}")
            slack = self._slack(float(np.abs(t).max()))
            off = np.abs(steps - self.dt) > slack
            if off.any():
                row = int(np.argmax(off)) + 1
                if float(steps.max() - steps.min()) > 2 * slack:
                    raise InvalidInputError(
                        f"t is not uniformly sampled: the step before row {row} is "
                        f"{float(steps[row - 1])!r} s, the bank's dt is {self.dt} s; resample the "
                        "data to one step")
                raise SampleTimeMismatchError(
                    f"the data are sampled every {float(steps[0])!r} s but the bank's dt is "
                    f"{self.dt} s; build the candidates at the data's sample time")
        return arrays


def screen(controllers: Sequence, dt: float, cost, switching: Hysteresis, u, y, t, *,
           r=None, initial: int = 0, level: float | None = None, **extras) -> BankEvaluation:
    """Offline screening in one call: ``Bank(...).evaluate(u, y, t, r, **extras)``."""
    return Bank(controllers, dt, cost, switching, initial=initial,
                level=level).evaluate(u, y, t, r=r, **extras)


