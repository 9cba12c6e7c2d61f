"""A generated function's signature, declared once: its symbols with their port documentation.

A derivation declares each input where it creates the symbol and each output where it has the
expression::

    sig = Signature("decoupled_control")
    q = sig.input("q", robot.nq, PORT_Q)
    ...
    sig.output("tau", tau, PORT_TAU)
    return sig.function()          # Derived(fn, ports), ready for codegen

so that names, shapes and documentation cannot drift apart. ``Derivation`` is one entry of the
registry (derive/schemes/__init__.py): the builder, the module it is derived in and the
precondition it checks on a task (raising ``TaskError`` naming the task key).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import casadi as cs

from hybridgen.runtime.core.contract import PORT_CHECKS

if TYPE_CHECKING:
    from .task import Task


@dataclass(frozen=True)
class Port:
    """What one input or output of a generated function means.

    ``unit``: SI unit (``a|b`` where it depends on the joint type: revolute | prismatic; ``a, b``
    for the linear and angular parts of a 6D quantity; where it differs per entry otherwise, per
    block: ``"per column of T: ..."``; docs/conventions.md); ``symbol``: the paper's symbol;
    ``equation``: the paper equation it satisfies (``"(17), 000"``) or, where none applies, its
    defining identity; ``description``: one line for the header, in ASCII (it becomes a C comment;
    symbol and equation may use Unicode, they stay in JSON); ``frame``: the coordinates it is
    expressed in (ASCII, empty for joint-space and scalar quantities); ``checks``: the contract
    checks (``hybridgen.runtime.core.contract.PORT_CHECKS``) the generated wrapper applies:
    inputs ``symmetric`` (a square input that must be symmetric: an inertia, a metric),
    ``positive`` (every entry > 0: gains whose sign the stability conditions fix),
    ``nonnegative`` (every entry >= 0: a unilateral contact force, a gain that may be zero),
    ``range`` (every entry within ``bounds``, closed: a sample time within
    contract.DT_RANGE), ``psd`` (symmetric positive semi-definite up to rounding: an
    environment's inverse inertia), ``spd`` (a square input that must be symmetric positive
    definite: gain matrices K_P, K_V) and ``identity_plus_spd`` (a square K, symmetric with
    I + K positive definite: force gains K_F, for which (I + K_F) e = 0 must force e = 0;
    K_F = 0 passes); outputs
    ``condition`` (a scalar the kernel computes from the inputs, > 0 when a precondition holds,
    e.g. N^T T = 0 within tolerance or a gain inside its derived region: else the call returns
    STATUS_INVALID_INPUT, outputs zero but tau_safe), ``pivot`` (the smallest relative pivot:
    below the threshold the call returns STATUS_SINGULAR, below the near-singular one the
    positive STATUS_NEAR_SINGULAR),
    ``converged`` (a scalar, 1 when a fixed-iteration solve reached its tolerance: otherwise
    the call returns the positive STATUS_NOT_CONVERGED and keeps the outputs), ``saturate`` (a
    joint torque command: the wrapper clips entry k to +-``limits[k]`` (inf: none) and, where
    ``rate_limit`` is set, to tau_prev +- rate_limit dt, returning the positive
    STATUS_SATURATED when it clipped; the function also outputs ``<name>_unsaturated``; with a
    ``limit_offset`` o, the limits bound the total ``<name> + o``: entry k is clipped to
    -limits[k] - o[k] .. limits[k] - o[k]) and
    ``residual`` (a scalar residual of the measured state against the task's model, with its
    ``tolerance``: above it the positive STATUS_OFF_MODEL, outputs kept), ``margin`` (a scalar,
    >= 0 when a requested margin was met: else the positive STATUS_MARGIN_NOT_REACHED) and
    ``safe`` (``tau_safe``, the output a refusal keeps; docs/safety.md).
    """

    unit: str
    symbol: str
    equation: str
    description: str
    frame: str = ""
    checks: tuple[str, ...] = ()
    limits: tuple[float, ...] = ()  # a saturate output: per entry, +-limits[k] (inf: none)
    rate_limit: float | None = None  # a saturate output: |tau - tau_prev| <= rate_limit dt
    limit_offset: str = ""  # a saturate output: the output o of the same shape with
    #                         |tau + o| <= limits (gravity the robot adds: o = g); "": none
    bounds: tuple[float, float] | None = None  # a range input: lower <= x <= upper
    tolerance: float | None = None  # a residual output: passes while <= tolerance
    matrix: bool = False  # shaped [rows, cols] in the manifest even with one column (N: 6 x r)
    exponent: float = 0.5  # a pivot output: p of the law's |tau| ~ pivot_ratio^-p (contract.
    #                        near_singular_threshold(p): amplification 1e3 there)

    def __post_init__(self) -> None:
        for name in ("unit", "description", "frame"):
            if not getattr(self, name).isascii():
                raise ValueError(f"Port {name} must be ASCII (it goes into C): "
                                 f"{getattr(self, name)!r}")
        known = PORT_CHECKS["input"] + PORT_CHECKS["output"]
        for check in self.checks:
            if check not in known:
                raise ValueError(f"Port check {check!r} is not in the contract ({known})")
        if self.range != (self.bounds is not None) or (
                self.bounds is not None and not self.bounds[0] <= self.bounds[1]):
            raise ValueError(f"a range Port needs bounds = (lower, upper), lower <= upper, and "
                             f"only a range Port has bounds: {self.checks}, {self.bounds}")
        if not self.exponent > 0 or (self.exponent != 0.5 and not self.pivot):
            raise ValueError(f"an exponent > 0 belongs to a pivot Port only: {self.checks}, "
                             f"{self.exponent}")
        if self.residual != (self.tolerance is not None) or (
                self.tolerance is not None and not self.tolerance > 0):
            raise ValueError(f"a residual Port needs a tolerance > 0, and only a residual Port "
                             f"has one: {self.checks}, {self.tolerance}")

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
    def range(self) -> bool:
        return "range" in self.checks

    @property
    def psd(self) -> bool:
        return "psd" in self.checks

    @property
    def spd(self) -> bool:
        return "spd" in self.checks

    @property
    def identity_plus_spd(self) -> bool:
        return "identity_plus_spd" in self.checks

    @property
    def pivot(self) -> bool:
        return "pivot" in self.checks

    @property
    def condition(self) -> bool:
        return "condition" in self.checks

    @property
    def converged(self) -> bool:
        return "converged" in self.checks

    @property
    def residual(self) -> bool:
        return "residual" in self.checks

    @property
    def margin(self) -> bool:
        return "margin" in self.checks

    @property
    def saturate(self) -> bool:
        return "saturate" in self.checks

    @property
    def safe(self) -> bool:
        return "safe" in self.checks


@dataclass(frozen=True)
class Derived:
    """A derived function with the documentation of each of its ports (by name)."""

    fn: cs.Function
    ports: Mapping[str, Port]


class Signature:
    """Collects the inputs (symbols) and outputs (expressions) of one function, each with its
    Port, in call order; ``function()`` builds the casadi.Function (dense outputs, CSE)."""

    def __init__(self, name: str):
        self.name = name
        self._inputs: dict[str, cs.SX] = {}
        self._outputs: dict[str, cs.SX] = {}
        self._ports: dict[str, Port] = {}

    def _document(self, name: str, port: Port, kind: str) -> None:
        if name in self._ports:
            raise ValueError(f"{self.name}: port '{name}' declared twice")
        wrong = [c for c in port.checks if c not in PORT_CHECKS[kind]]
        if wrong:
            raise ValueError(f"{self.name}: {kind} '{name}' cannot have the check(s) {wrong}")
        self._ports[name] = port

    def input(self, name: str, rows: int, cols: int | Port = 1, port: Port | None = None
              ) -> cs.SX:
        """A new input symbol ``name`` of shape rows x cols: ``input(name, n, port)`` for a
        vector, ``input(name, rows, cols, port)`` for a matrix."""
        columns = 1
        if isinstance(cols, Port):
            port = cols
        else:
            columns = cols
        if port is None:
            raise TypeError(f"{self.name}: input '{name}' needs its Port")
        for check in ("symmetric", "psd", "spd", "identity_plus_spd"):
            if check in port.checks and rows != columns:
                raise ValueError(f"{self.name}: {check} input '{name}' must be square, "
                                 f"got {rows} x {columns}")
        self._document(name, port, "input")
        self._inputs[name] = cs.SX.sym(name, rows, columns)
        return self._inputs[name]

    def output(self, name: str, expr: cs.SX | float, port: Port) -> None:
        """Output ``name`` = ``expr`` (densified: fixed layouts for the typed C interface)."""
        expr = cs.SX(expr)
        for check in ("condition", "pivot", "converged", "residual", "margin"):
            if check in port.checks and expr.numel() != 1:
                raise ValueError(f"{self.name}: {check} output '{name}' must be a scalar, "
                                 f"got {expr.size1()} x {expr.size2()}")
        if port.saturate:
            if len(port.limits) != expr.numel() or any(not x > 0 for x in port.limits):
                raise ValueError(f"{self.name}: saturate output '{name}' needs one positive "
                                 f"limit per entry ({expr.numel()}), got {port.limits}")
            if port.rate_limit is not None and not all(
                    self.has_input(n) for n in ("tau_prev", "dt")):
                raise ValueError(f"{self.name}: a rate-limited output '{name}' needs the "
                                 "inputs 'tau_prev' and 'dt'")
        if port.safe:
            others = [x for n, x in self._inputs.items() if n not in ("q", "q_dot")]
            if (not (self.has_input("q") and self.has_input("q_dot"))
                    or any(cs.depends_on(expr, x) for x in others)):
                raise ValueError(f"{self.name}: the safe output '{name}' must depend on the "
                                 "inputs q and q_dot only")
        self._document(name, port, "output")
        self._outputs[name] = cs.densify(expr)

    def has_input(self, name: str) -> bool:
        return name in self._inputs

    def symbol(self, name: str) -> cs.SX:
        """The symbol of the declared input ``name``."""
        return self._inputs[name]

    def function(self) -> Derived:
        for name, port in self._ports.items():
            offset = self._outputs.get(port.limit_offset) if port.limit_offset else None
            if port.limit_offset and (offset is None or offset.shape != self._outputs[name].shape
                                      or not port.saturate):
                raise ValueError(f"{self.name}: the limit_offset '{port.limit_offset}' of "
                                 f"'{name}' must be an output of its shape, on a saturate output")
        fn = cs.Function(self.name, list(self._inputs.values()), list(self._outputs.values()),
                         list(self._inputs), list(self._outputs), {"cse": True})
        return Derived(fn, dict(self._ports))


def no_precondition(task: Task) -> None:
    """The precondition of a derivation that needs only the robot."""
    del task


@dataclass(frozen=True)
class Derivation:
    """One function a task can generate: ``build(task) -> Derived`` (pure, no I/O), the module
    it is derived in, and ``requires(task)``, which raises ``TaskError`` naming the task key
    when the task cannot have this function."""

    name: str
    build: Callable[[Task], Derived]
    module: str
    requires: Callable[[Task], None] = field(default=no_precondition)
