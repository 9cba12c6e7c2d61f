"""Load a generated task folder and call its C functions from Python (ctypes and, for single
calls, the compiled call path of ``runtime.fastcall``).

    mod = load("generated/panda")
    out = mod["dynamics"](q=q, q_dot=q_dot)           # dict of numpy arrays, shaped as the manifest
    outs = mod["dynamics"].batch(q=Q, q_dot=QD)    # K stacked inputs, the loop runs in C

A call goes straight to the typed C entry point ``<task>_<fn>_eval`` (no CasADi evaluator in
between): inputs are validated and copied into one preallocated buffer laid out as the C
``_in`` struct, outputs are read from the ``_out`` buffer.

Status (runtime/core/contract.py, read back from the manifest): a negative code raises
(``InputError`` naming the input for NONFINITE_INPUT and INVALID_INPUT, ``StatusError``
otherwise); 0 and a positive, degraded code (NOT_CONVERGED: a fixed-iteration solve did not
reach its tolerance; NEAR_SINGULAR: the pivot ratio is below the near-singular threshold;
SATURATED: the torque command was clipped, the law's value in ``tau_unsaturated``) return the
outputs. A refusal of a torque-producing function still carries the safe torque: the raised
error's ``.kept`` is {"tau_safe": g(q) - D q_dot} (zeros where q or q_dot is invalid), ``{}``
for other functions. The code is never hidden: after every call

    out = mod["fn"](**inputs)
    mod["fn"].last_status          # int: what the C returned (0 OK, > 0 degraded)
    outs = mod["fn"].batch(**stacked)
    mod["fn"].last_status          # int: the batch's code (most negative, else the largest)
    mod["fn"].last_batch_status    # (K,) int array: each element's code

``last_status`` is set on the compiled path too (it is a slot of its C type); both are also
set before a negative status raises, so a failed batch shows every element's code. A batch
evaluates every element, then raises for the first refused one, naming the element and (for
NONFINITE_INPUT and INVALID_INPUT) the input, as a single call does; ``batch(...,
raise_on_error=False)`` never raises for a status and leaves the codes to
``last_batch_status`` (refused elements' outputs zero).
``fn.status_codes`` maps codes to labels.
"""

from __future__ import annotations

import ctypes
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from . import fastcall
from .build import build
from .integrity import verified_manifest

DOUBLE = np.dtype(np.float64)
# (check, shift of the identity, reason in the InputError) of the positive-definiteness checks
SPD_CHECKS = (("spd", 0.0, "must be symmetric positive definite"),
              ("identity_plus_spd", 1.0, "must be symmetric and I + K must be positive "
                                         "definite"))


class InputError(ValueError):
    """An input that does not match the manifest: the message names the input, the expected
    shape and what arrived. ``.kept``: the outputs a refusal keeps (``tau_safe``), where the C
    was called."""

    kept: dict[str, np.ndarray] = {}


class StatusError(RuntimeError):
    """A generated function returned a negative status (``.status``); ``.kept`` holds the
    outputs a refusal keeps (``{"tau_safe": ...}`` for a torque-producing function)."""

    def __init__(self, message: str, status: int):
        super().__init__(message)
        self.status = status
        self.kept: dict[str, np.ndarray] = {}


class BatchInputError(InputError, StatusError):
    """A batch element refused for an input (NONFINITE_INPUT, INVALID_INPUT): the message
    names the input, the reason and the element; ``.status`` is the element's code. Both an
    InputError (what a single call raises) and a StatusError (what a batch raises)."""

    def __init__(self, message: str, status: int):
        StatusError.__init__(self, message, status)


@dataclass(frozen=True)
class PortLayout:
    """Where one input or output lives in the flat in/out buffer."""

    name: str
    shape: tuple[int, ...]
    offset: int
    size: int
    checks: tuple[str, ...] = ()  # the manifest's contract checks of the port
    bounds: tuple[float, float] | None = None  # a range input's closed range

    @property
    def symmetric(self) -> bool:
        return "symmetric" in self.checks

    @property
    def positive(self) -> bool:
        return "positive" in self.checks

    @property
    def nonnegative(self) -> bool:
        return "nonnegative" in self.checks

    @property
    def spd(self) -> bool:
        return "spd" in self.checks

    @property
    def identity_plus_spd(self) -> bool:
        return "identity_plus_spd" in self.checks

    @property
    def converged(self) -> bool:
        return "converged" in self.checks

    @property
    def safe(self) -> bool:
        """The output a refusal keeps (``tau_safe``)."""
        return "safe" in self.checks

    @property
    def saturate(self) -> bool:
        """A torque command the wrapper clips to its limits (status SATURATED)."""
        return "saturate" in self.checks

    def to_flat(self, value: np.ndarray) -> np.ndarray:
        """(…, *shape) -> (…, size), column-major within a sample."""
        if len(self.shape) == 2:
            value = np.swapaxes(value, -1, -2)
        return value.reshape(value.shape[: value.ndim - len(self.shape)] + (self.size,))

    def from_flat(self, flat: np.ndarray) -> np.ndarray:
        """(…, size) -> (…, *shape), the inverse of ``to_flat``."""
        if flat.ndim == 1:  # one sample: a column-major reshape is a view
            return flat.reshape(self.shape, order="F")
        lead = flat.shape[:-1]
        if len(self.shape) == 2:
            rows, cols = self.shape
            return np.swapaxes(flat.reshape(lead + (cols, rows)), -1, -2)
        return flat.reshape(lead + self.shape)


def _layouts(entries: list[dict[str, object]]) -> list[PortLayout]:
    layouts, offset = [], 0
    for entry in entries:
        shape = tuple(int(s) for s in entry["shape"])  # type: ignore[attr-defined]
        size = int(np.prod(shape))
        checks = tuple(str(c) for c in entry.get("checks", ()))  # type: ignore[attr-defined]
        given = entry.get("bounds")  # type: ignore[attr-defined]
        bounds = None if given is None else (float(given[0]), float(given[1]))  # type: ignore[index]
        layouts.append(PortLayout(str(entry["name"]), shape, offset, size, checks, bounds))
        offset += size
    return layouts


def _ptr(array: np.ndarray) -> int:
    return array.ctypes.data


@cache
def _fast_base() -> type | None:
    """The compiled call path's C type (built on first use), or None where it is
    unavailable."""
    ext = fastcall.extension()
    return ext.FastCall if ext is not None else None


@cache
def _function_class() -> type[GeneratedFunction]:
    """GeneratedFunction with the compiled call path's C type first in its bases (its tp_call
    takes the keyword arguments directly and falls back to ``_call``), or GeneratedFunction
    itself where the extension does not build. Decided on the first ``load``, not at import."""
    base = _fast_base()
    if base is None:
        return GeneratedFunction
    return type("GeneratedFunction", (base, GeneratedFunction), {})


class GeneratedFunction:
    """One generated function of a task (see the module docstring).

    ``fn(**inputs)`` evaluates once and returns {output name: array shaped as in the
    manifest}. Compiled path (``runtime.core.fastcall``, used when it builds): float64 numpy
    inputs of the manifest's shapes are copied straight into the C input struct, the typed entry
    point is called and fresh column-major arrays come back. Anything else, and any negative
    status, goes through ``_call``: the same steps in Python, with ``_coerce`` for other types
    and shapes and, on an error status, the InputError that names the input. A positive
    (degraded) status returns the outputs on both paths; ``last_status`` and
    ``last_batch_status`` hold the codes (module docstring).

    ``contract`` is the manifest's ``"contract"`` entry (status codes, tolerances), written by
    the generator from ``runtime.core.contract``.
    """

    last_status: int  # the code of the latest call or batch (a slot on the compiled path)
    last_batch_status: np.ndarray  # (K,) codes of the latest batch

    def __init__(self, lib: ctypes.CDLL, task: str, name: str, spec: Mapping[str, object],
                 contract: Mapping[str, Any], pairs: tuple[int, ...] = ()):
        self.name = name
        self._lib = lib  # the raw CasADi kernel, read for a refusal's failing conditions
        self._pairs = pairs  # the index in q of each continuous joint's (cos, sin) pair
        self.task = task
        self.spec = spec
        self.status_codes = {int(k): str(v) for k, v in contract["status_codes"].items()}
        self._symmetry_tolerance = float(contract["tolerances"]["symmetry_tolerance"])
        self._pivot_threshold = float(contract["tolerances"]["pivot_threshold"])
        self._tolerances = {k: v for k, v in contract["tolerances"].items()}
        self.last_status = 0
        self.last_batch_status = np.zeros(0, dtype=np.intc)
        self._batch_kept: tuple[np.ndarray, np.ndarray] | None = None  # _batch_buffers
        self._batch_sole = 0
        self.inputs = _layouts(spec["inputs"])  # type: ignore[arg-type]
        self.outputs = _layouts(spec["outputs"])  # type: ignore[arg-type]
        self._n_in = sum(p.size for p in self.inputs)
        self._n_out = sum(p.size for p in self.outputs)
        symbol = str(spec["c_function"])
        self._eval = getattr(lib, symbol)
        self._eval.argtypes = [ctypes.c_void_p] * 3
        self._eval.restype = ctypes.c_int
        self._batch = getattr(lib, symbol + "_batch")
        self._batch.argtypes = [ctypes.c_long] + [ctypes.c_void_p] * 4
        self._batch.restype = ctypes.c_int
        sizeof = getattr(lib, str(spec["casadi_function"]) + "_sizeof")
        sizeof.argtypes = [ctypes.c_int]
        sizeof.restype = ctypes.c_size_t
        if (sizeof(0), sizeof(1)) != (8 * self._n_in, 8 * self._n_out):
            raise RuntimeError(f"{symbol}: struct sizes in the library do not match the manifest")
        self._work = np.zeros((sizeof(2) + 7) // 8, dtype=DOUBLE)  # 8-byte aligned
        self._in = np.zeros(self._n_in, dtype=DOUBLE)
        self._out = np.zeros(self._n_out, dtype=DOUBLE)
        self._args = (_ptr(self._in), _ptr(self._out), _ptr(self._work))
        # Views into the input struct, column-major for matrices (the Python path, _call).
        self._in_views = [(p, self._in[p.offset : p.offset + p.size].reshape(p.shape, order="F"))
                          for p in self.inputs]
        # The output struct as a numpy record type: a call copies the struct once and returns
        # views of the copy, one field per output (matrices declared with reversed shape and
        # transposed, i.e. column-major views).
        self._out_dtype = np.dtype({
            "names": [p.name for p in self.outputs],
            "formats": [(DOUBLE, p.shape[::-1]) for p in self.outputs],
            "offsets": [8 * p.offset for p in self.outputs],
            "itemsize": 8 * self._n_out,
        })
        self._matrix_outputs = [(p.name, len(p.shape) == 2) for p in self.outputs]
        base = _fast_base()
        if base is not None and isinstance(self, base):
            self._bind_fast(  # type: ignore[attr-defined]
                ctypes.cast(self._eval, ctypes.c_void_p).value, *self._args,
                            tuple((p.name, p.shape, p.offset) for p in self.inputs),
                            tuple((p.name, p.shape, p.offset) for p in self.outputs))
        codes = {label: code for code, label in self.status_codes.items()}
        self._nonfinite_input = codes["NONFINITE_INPUT"]
        self._invalid_input = codes["INVALID_INPUT"]

    def __repr__(self) -> str:
        ins = ", ".join(f"{p.name}{list(p.shape)}" for p in self.inputs)
        outs = ", ".join(f"{p.name}{list(p.shape)}" for p in self.outputs)
        return f"<{self.task}.{self.name}({ins}) -> ({outs})>"

    def _coerce(self, port: PortLayout, value: object, batch: bool,
                count: int | None = None, finite: bool = True) -> np.ndarray:
        """``value`` as a float64 array of the port's shape (with a leading K if ``batch``), or
        an InputError naming the port, the expected shape and what arrived (also a non-finite
        entry, unless ``finite`` is False)."""
        where = f"{self.task}.{self.name}: input '{port.name}'"
        array = np.asarray(value)
        expected = ("K",) + port.shape if batch else port.shape
        if array.dtype.kind not in "fiu":
            raise InputError(f"{where} must hold real numbers of shape {expected}, "
                             f"got dtype {array.dtype}")
        lead = array.shape[:1] if batch else ()
        if len(port.shape) == 1 and array.shape == lead + port.shape + (1,):
            array = array.reshape(lead + port.shape)  # an n x 1 matrix for an n-vector port
        if array.shape != lead + port.shape or (batch and array.ndim == 0):
            raise InputError(f"{where} must have shape {expected}, got {array.shape}")
        if batch and count is not None and array.shape[0] != count:
            raise InputError(f"{where} has {array.shape[0]} rows, earlier inputs {count}")
        array = array.astype(DOUBLE, copy=False)
        if finite and not (ok := np.isfinite(array)).all():
            raise InputError(f"{where} is not finite at index {np.argwhere(~ok)[0].tolist()}")
        return array

    def _check(self, given: Mapping[str, object], batch: bool,
               finite: bool = True) -> dict[str, np.ndarray]:
        """Every input validated (``_coerce``); missing or unexpected names are an error."""
        names = [p.name for p in self.inputs]
        missing = [n for n in names if n not in given]
        extra = [n for n in given if n not in names]
        if missing or extra:
            raise InputError(f"{self.task}.{self.name}: inputs are {names}; "
                             f"missing {missing}, unexpected {extra}")
        arrays: dict[str, np.ndarray] = {}
        count = None
        for port in self.inputs:
            arrays[port.name] = self._coerce(port, given[port.name], batch, count, finite)
            count = arrays[port.name].shape[0] if batch else None
        return arrays

    def _raise_status(self, status: int, where: str = "") -> None:
        label = self.status_codes.get(status, "UNKNOWN")
        raise StatusError(f"{self.task}.{self.name}{where}: status {status} ({label})", status)

    def _call(self, **inputs: object) -> dict[str, np.ndarray]:
        """The Python call path (see the class docstring): finiteness is checked by the C
        (status NONFINITE_INPUT), and only then does Python work out which input was at
        fault."""
        if len(inputs) != len(self._in_views):
            self._check(inputs, batch=False)
        for port, view in self._in_views:
            value = inputs.get(port.name)
            if (type(value) is not np.ndarray or value.dtype is not DOUBLE
                    or value.shape != port.shape):
                if value is None:
                    self._check(inputs, batch=False)
                value = self._coerce(port, value, batch=False)
            view[...] = value
        status = self._eval(*self._args)
        self.last_status = status
        if status < 0:
            try:
                self._raise_for(status, inputs)
            except (InputError, StatusError) as err:
                err.kept = self._kept()
                raise
        record = np.ndarray((), self._out_dtype, self._out.copy())
        return {name: record[name].T if matrix else record[name]
                for name, matrix in self._matrix_outputs}

    def __call__(self, **inputs: object) -> dict[str, np.ndarray]:
        return self._call(**inputs)

    def _kept(self) -> dict[str, np.ndarray]:
        """The outputs a refusal keeps (``tau_safe``), copied from the output struct."""
        return {p.name: self._out[p.offset : p.offset + p.size].copy()
                for p in self.outputs if p.safe}

    def _raise_for(self, status: int, inputs: dict[str, object]) -> None:
        """InputError naming the input behind a NONFINITE_INPUT or INVALID_INPUT status, else
        StatusError."""
        if status == self._nonfinite_input:
            self._check(inputs, batch=False)
        if status == self._invalid_input:
            self._check_declared(inputs)
        self._raise_status(status)

    def _check_declared(self, inputs: dict[str, object]) -> None:
        """InputError naming the first input that fails its declared checks (unit (cos, sin)
        pairs in q, positive, nonnegative, range, symmetric, psd, spd, identity_plus_spd), in
        the C's order, with the reason; else, if the function has ``condition`` outputs, an
        InputError naming the failing ones with their values (a precondition the kernel
        evaluates did not hold; ``_failed_conditions``). Entries below the contract's
        tiny_input are read as 0, as the C reads them."""
        tiny = float(self._tolerances["tiny_input"])
        values = {}
        for port in self.inputs:
            x = np.asarray(inputs[port.name], dtype=float)
            values[port.name] = np.where(np.abs(x) < tiny, 0.0, x)
        unit = float(self._tolerances["unit_norm_tolerance"])
        if self._pairs and "q" in values:
            q = values["q"].reshape(-1)
            for i in self._pairs:
                if not abs(q[i] ** 2 + q[i + 1] ** 2 - 1) <= unit:
                    raise InputError(f"{self.task}.{self.name}: input 'q' holds the (cos, sin) "
                                     f"pair q[{i}:{i + 2}] = {q[i:i + 2].tolist()} of a "
                                     f"continuous joint, not of unit norm within {unit!r}")
        for port in self.inputs:
            where = f"{self.task}.{self.name}: input '{port.name}'"
            x = values[port.name]
            if port.positive and not np.all(x > 0):
                raise InputError(f"{where} must be positive, got {x.tolist()}")
            if port.nonnegative and not np.all(x >= 0):
                raise InputError(f"{where} must be nonnegative, got {x.tolist()}")
            if port.bounds is not None and not np.all((x >= port.bounds[0])
                                                      & (x <= port.bounds[1])):
                raise InputError(f"{where} must be within [{port.bounds[0]!r}, "
                                 f"{port.bounds[1]!r}], got {x.tolist()}")
            if not (port.symmetric or port.spd or port.identity_plus_spd
                    or "psd" in port.checks):
                continue
            A = x.reshape(port.shape)
            if A.ndim < 2:  # a 1 x 1 matrix: the manifest writes its shape as (1,)
                A = A.reshape(1, 1)
            gap = np.abs(A - A.T)
            asymmetric = bool(np.any(gap > self._symmetry_tolerance * np.abs(A).max()))
            if port.symmetric and asymmetric:
                raise InputError(f"{where} must be symmetric (largest |A - A^T| = "
                                 f"{gap.max():.3g})")
            psd_shift = float(self._tolerances["psd_tolerance"]) * float(
                np.abs(np.diag(A)).max()) or 1.0
            for check, shift, rule in SPD_CHECKS + (
                    ("psd", psd_shift, "must be symmetric positive semi-definite"),):
                if check not in port.checks:
                    continue
                if asymmetric:
                    raise InputError(f"{where} {rule} (not symmetric: largest |A - A^T| = "
                                     f"{gap.max():.3g})")
                failed = self._failed_pivot(A, shift)
                if failed is not None:
                    j, d, diag = failed
                    raise InputError(f"{where} {rule} (LDL^T pivot {j} is {d:.3g}, its "
                                     f"diagonal entry {diag:.3g}: needs > 0 and >= "
                                     f"{self._pivot_threshold!r} of it)")
        conditions = [p.name for p in self.outputs if "condition" in p.checks]
        if conditions:
            failing = self._failed_conditions(values)
            named = (f"output {failing[0]} is" if len(failing) == 1
                     else f"outputs {', '.join(failing)} are") if failing else (
                f"output {' or '.join(conditions)} is")
            raise InputError(f"{self.task}.{self.name}: a precondition on the inputs does not "
                             f"hold (the condition {named} not > 0; see its doc in the "
                             f"header)")

    def _failed_conditions(self, values: Mapping[str, np.ndarray]) -> list[str]:
        """``"name = value"`` of each condition output that is not > 0 (NaN included) at the
        inputs ``values`` (finite, tiny entries already 0), from the raw CasADi kernel the C
        wrapper calls before it refuses (``<task>_<fn>``: its outputs are zeroed by then);
        empty where the kernel's ports are not the function's own or it fails."""
        base = str(self.spec["casadi_function"])
        lib = self._lib
        name_in, name_out = getattr(lib, base + "_name_in"), getattr(lib, base + "_name_out")
        for fn in (name_in, name_out):
            fn.argtypes, fn.restype = [ctypes.c_longlong], ctypes.c_char_p
        if ([name_in(i).decode() for i in range(len(self.inputs))] != [p.name for p in self.inputs]
                or [name_out(i).decode() for i in range(len(self.outputs))]
                != [p.name for p in self.outputs]):
            return []
        sizes = [ctypes.c_longlong() for _ in range(4)]  # arg, res, iw, w
        getattr(lib, base + "_work")(*[ctypes.byref(v) for v in sizes])
        n_arg, n_res, n_iw, n_w = (max(int(v.value), 1) for v in sizes)
        flat_in, flat_out = np.zeros(self._n_in, dtype=DOUBLE), np.zeros(self._n_out, DOUBLE)
        for port in self.inputs:
            value = np.asarray(values[port.name], dtype=DOUBLE)
            flat_in[port.offset : port.offset + port.size] = port.to_flat(
                value.reshape(port.shape) if len(port.shape) == 2 else value.reshape(-1))
        arg = (ctypes.c_void_p * max(n_arg, len(self.inputs)))(
            *[flat_in.ctypes.data + 8 * p.offset for p in self.inputs])
        res = (ctypes.c_void_p * max(n_res, len(self.outputs)))(
            *[flat_out.ctypes.data + 8 * p.offset for p in self.outputs])
        iw, w = np.zeros(n_iw, dtype=np.int64), np.zeros(n_w, dtype=DOUBLE)
        kernel = getattr(lib, base)
        kernel.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        kernel.restype = ctypes.c_int
        if kernel(arg, res, iw.ctypes.data, w.ctypes.data, 0):
            return []
        return [f"{p.name} = {flat_out[p.offset]:.3g}" for p in self.outputs
                if "condition" in p.checks and not flat_out[p.offset] > 0]

    def _failed_pivot(self, A: np.ndarray, shift: float) -> tuple[int, float, float] | None:
        """(j, d_j, diagonal entry) of the first LDL^T pivot of shift I + A (lower triangle)
        that fails the C's test (d_j > 0 and d_j >= pivot_threshold (a_jj + shift)), by the
        same operations in the same order as the generated helper; None if every one passes."""
        n = A.shape[0]
        L = np.array(A, dtype=float)
        d = np.zeros(n)
        for j in range(n):
            diag = float(A[j, j]) + shift
            dj = diag
            for k in range(j):
                dj -= L[j, k] * L[j, k] * d[k]
            if not (dj > 0 and dj >= self._pivot_threshold * diag):
                return j, float(dj), diag
            d[j] = dj
            for i in range(j + 1, n):
                s = L[i, j]
                for k in range(j):
                    s -= L[i, k] * L[j, k] * d[k]
                L[i, j] = s / dj
        return None

    def batch(self, *, raise_on_error: bool = True,
              **inputs: object) -> dict[str, np.ndarray]:
        """Evaluate K stacked inputs (leading axis K) in one C loop; returns arrays of shape
        (K, *shape). Every element is evaluated and its code kept in ``last_batch_status``
        (``last_status``: the most negative, else the largest), also when one is refused.

        ``raise_on_error=True`` (the default): the first refused (negative) element raises,
        after the whole batch ran. The error names the element and, for NONFINITE_INPUT and
        INVALID_INPUT, the input and the reason as a single call does: a ``BatchInputError``,
        which is both an ``InputError`` and a ``StatusError`` (``.status``); any other code
        raises ``StatusError``. ``raise_on_error=False``: nothing raises for a status; refused
        elements' outputs are zero, degraded (positive) ones keep theirs, and the caller reads
        ``last_batch_status``. Wrong names, shapes or dtypes raise ``InputError`` either way.
        Non-finite entries are left to the C (NONFINITE_INPUT per element).

        The (K, n_in) and (K, n_out) buffers of the latest batch are kept and used again by
        the next batch of the same K once none of the returned arrays is alive (the output
        buffer's reference count is back to the function's own): a fresh 100 000-row output
        buffer is 100 MB of first-touch page faults, about 200 ns a row (docs/performance.md).
        Every row's outputs are written again by the C (the function's or, refused, zeros).
        Like a single call (one shared workspace), a function object is not for concurrent
        batches from several threads."""
        arrays = self._check(inputs, batch=True, finite=False)
        count = next(iter(arrays.values())).shape[0]
        flat_in, flat_out = self._batch_buffers(count)
        for port in self.inputs:
            flat_in[:, port.offset : port.offset + port.size] = port.to_flat(arrays[port.name])
        status = np.zeros(count, dtype=np.intc)
        worst = self._batch(count, _ptr(flat_in), _ptr(flat_out), _ptr(self._work), _ptr(status))
        self.last_batch_status = status
        self.last_status = int(worst)
        if worst < 0 and raise_on_error:
            self._raise_for_element(int(np.flatnonzero(status < 0)[0]), arrays)
        return {p.name: p.from_flat(flat_out[:, p.offset : p.offset + p.size])
                for p in self.outputs}

    def _batch_buffers(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """(flat_in, flat_out) for a batch of ``count``: the kept pair when it has ``count``
        rows and no array returned from it is alive, else a new pair (then kept). The output
        buffer's reference count is read by the same expression on the kept tuple when it is
        made and when it is tested, so the test does not depend on how the interpreter counts
        its own temporaries."""
        kept = self._batch_kept
        if (kept is not None and kept[1].shape[0] == count
                and sys.getrefcount(kept[1]) == self._batch_sole):
            return kept
        kept = (np.empty((count, self._n_in), dtype=DOUBLE),
                np.empty((count, self._n_out), dtype=DOUBLE))
        self._batch_kept = kept
        self._batch_sole = sys.getrefcount(kept[1])
        return kept

    def _raise_for_element(self, k: int, arrays: Mapping[str, np.ndarray]) -> None:
        """The error of batch element ``k`` (refused): the single call's naming logic
        (``_raise_for``) on that element's inputs, with the element and its code added."""
        status = int(self.last_batch_status[k])
        named: InputError | None = None
        try:
            self._raise_for(status, {name: array[k] for name, array in arrays.items()})
        except InputError as err:
            named = err
        except StatusError:
            pass  # no input at fault: the status alone
        if named is None:
            self._raise_status(status, f" (batch element {k})")
        label = self.status_codes.get(status, "UNKNOWN")
        where = f"{self.task}.{self.name}"
        reason = str(named).removeprefix(f"{where}: ")  # "input 'q' is not finite at ..."
        raise BatchInputError(f"{where} (batch element {k}): status {status} ({label}): "
                              f"{reason}", status)


class GeneratedModule:
    """A compiled task folder: ``module[name]`` is a ``GeneratedFunction``."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        self.manifest = verified_manifest(self.folder)  # load(): digests checked
        self.name = str(self.manifest["task"]["name"])
        self.library_path = build(self.folder, self.name, digests={
            f["name"]: f["sha256"] for f in self.manifest["files"].values()})
        self._lib = ctypes.CDLL(str(self.library_path))
        contract = self.manifest["contract"]
        cls = _function_class()
        pairs = tuple(int(j["idx_q"]) for j in self.manifest["robot"]["joints"]
                      if j["kind"] == "continuous")
        self.functions = {
            fn: cls(self._lib, self.name, fn, spec, contract, pairs)
            for fn, spec in self.manifest["functions"].items()
        }

    def __getitem__(self, name: str) -> GeneratedFunction:
        try:
            return self.functions[name]
        except KeyError:
            raise KeyError(f"task '{self.name}' has no function '{name}' "
                           f"(it has: {', '.join(self.functions)})") from None

    def __contains__(self, name: object) -> bool:
        return name in self.functions

    def __repr__(self) -> str:
        return f"<GeneratedModule {self.name}: {', '.join(self.functions)}>"


def load(folder: str | Path) -> GeneratedModule:
    """Compile (or take from the cache) and load a generated task folder.

    The folder is checked first (``runtime.core.integrity.verified_manifest``): ``manifest.json``
    against ``manifest.sha256``, and ``<task>.c``, ``<task>.h`` and ``<task>_casadi.h`` against
    the sha256 the manifest records for them; a mismatch raises ``IntegrityError`` naming the
    file, before anything is compiled. The library is compiled from the very bytes checked, and
    a cached one is used only after its own sha256 is checked (``runtime.core.build``)."""
    return GeneratedModule(folder)
