"""Physics traced into CasADi Functions, emitted as C and compiled: the one numeric path of every build.

The physics is written once with numpy. Tracing calls it with numpy object arrays of CasADi SX
scalars (spatial.py's `less`/`where`/`arctan2` keep its few value-dependent operations valid for
symbols; every branch on a model's structure is decided while tracing) and turns the result into a
CasADi Function. A Function is then evaluated in one of two ways, with the same arithmetic:

- `Kernel`: through `Function.buffer()` on numpy arrays bound once (~0.3 us a call plus ~1.5 ns an
  operation in CasADi's virtual machine) — what the Python engine used before whole steps existed,
  still used for the model-level helpers (joint coordinates, forces);
- `loaded(...)`: emitted by CasADi's code generator as plain C with no runtime dependency,
  compiled once per content (cached) with the machine's C compiler and loaded with
  `casadi.external` — 10-20x faster than the virtual machine, and the very code the native FMUs
  carry. Compiled with `-ffp-contract=off` (no fused multiply-add), so the CasADi VM, the loaded
  library and the native FMU give the same bits.

Two caches, in the cache folder (`default_cache_dir`): `compiled/<C key>.so`, keyed by the generated C
(what the compiler reads), and `traced/<recipe key>.json`, keyed by what the trace reads (a `Recipe`:
the traced function's name, the content of its arguments and `trace_digest`), naming the libraries of
its Functions — so a later process loads a step without tracing it (tracing raybot_full's dynamics
takes 10-20 s; loading its library a few ms).

A component's whole step is a pair of Functions (`StepFunctions`):
  configure(p) -> (x0, y0, c, h_max, status)     once, when the parameters p are known
  step(x, u, c, h) -> (x+, y, status)            once per internal step h <= h_max
with p the parameter ports, u the input ports, y the output ports (port order), x the state, c the
constants derived from p. status = (code, value): code 0 ok; in configure, k > 0 names parameter k-1
as unusable; in step, 1 means the solver stopped at its iteration limit with the residual `value`.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Callable, NamedTuple

import casadi
import numpy as np

from .errors import RaybotError

# C flags of every compiled Function: portable (no -march), no contraction into FMA (bitwise equal
# to CasADi's virtual machine and across builds), position independent, a shared library. CasADi's C
# defines its helpers (casadi_sq, casadi_copy, casadi_fabs, ...) as global functions: in position-independent
# code the compiler may not inline a global function (another library could interpose it) unless told
# -fno-semantic-interposition — with it chain9's step takes ~20 % fewer instructions, bitwise the same results.
# Tracing applies numpy to object arrays of SX scalars: casadi's legacy numpy behaviour, kept silently (no
# per-call notice on the user's terminal).
casadi.GlobalOptions.setNumpyMode(-1)

C_FLAGS = ("-O3", "-ffp-contract=off", "-fno-semantic-interposition", "-fPIC", "-shared", "-std=c99")
STATUS_OK, STATUS_NOT_CONVERGED = 0, 1


class CompilerError(RaybotError):
    """No C compiler, or it failed: names the compiler and the file."""


def default_cache_dir() -> Path:
    """$RAYBOT_FMU_CACHE, else $XDG_CACHE_HOME/raybot_fmu, else ~/.cache/raybot_fmu."""
    if os.environ.get("RAYBOT_FMU_CACHE"):
        return Path(os.environ["RAYBOT_FMU_CACHE"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "raybot_fmu"


# --- tracing ------------------------------------------------------------------------------------

def symbols(name: str, shape) -> tuple[casadi.SX, np.ndarray]:
    """An SX column of prod(shape) symbols and the same as a numpy object array of that shape."""
    x = casadi.SX.sym(name, int(np.prod(shape)))
    return x, np.array([x[k] for k in range(x.numel())], dtype=object).reshape(shape)


def column(values) -> casadi.SX:
    """Numbers or traced scalars (any nesting of arrays) as one SX column."""
    flat = np.asarray(values, dtype=object).ravel()
    return casadi.vertcat(casadi.SX(0, 1), *(e if isinstance(e, casadi.SX) else casadi.SX(float(e)) for e in flat))


def trace(owner, fn, shapes, name: str | None = None):
    """fn(owner, *arrays) traced with object arrays of SX symbols of the given shapes: (Function of the
    flattened arrays, the output shapes)."""
    pairs = [symbols(f"x{i}", s) for i, s in enumerate(shapes)]
    outs = [np.asarray(o, dtype=object) for o in fn(owner, *(a for _, a in pairs))]
    function = casadi.Function(name or fn.__name__, [x for x, _ in pairs], [column(o) for o in outs], {"cse": True})
    return function, [o.shape for o in outs]


class Kernel:
    """A traced Function evaluated through Function.buffer() on numpy arrays bound once.

    `inputs` and `outputs` are the bound arrays: write the inputs (or pass them all to the call), then
    `evaluate()`; the outputs are overwritten by the next evaluation (copy what must persist).
    Not thread-safe: one model's kernels serve one caller at a time.
    """

    def __init__(self, function, in_shapes, out_shapes):
        self.function = function
        self._buffer, self.evaluate = function.buffer()
        self.inputs = [np.zeros(s) for s in in_shapes]
        self.outputs = [np.zeros(s) for s in out_shapes]
        for i, a in enumerate(self.inputs):
            self._buffer.set_arg(i, memoryview(a.reshape(-1)))
        for i, a in enumerate(self.outputs):
            self._buffer.set_res(i, memoryview(a.reshape(-1)))

    def __call__(self, *args):
        """Outputs for all inputs args."""
        for bound, a in zip(self.inputs, args):
            bound[...] = a
        self.evaluate()
        return self.outputs


def digest(x, h) -> None:
    """Feed the content of x (arrays, dataclasses, dicts, sequences, scalars) to the hash h. A dataclass field
    marked `metadata={"origin": True}` (where the data came from, such as a vehicle file's path, named only in
    error messages) is left out: equal data read from two places has one digest."""
    if isinstance(x, np.ndarray) and x.dtype == object:  # by element (the bytes would be addresses)
        h.update(f"{x.dtype}{x.shape}".encode())
        for e in x.ravel():
            digest(e, h)
    elif isinstance(x, np.ndarray):
        h.update(f"{x.dtype}{x.shape}".encode())
        h.update(np.ascontiguousarray(x).tobytes())
    elif dataclasses.is_dataclass(x):
        for f in dataclasses.fields(x):
            if f.metadata.get("origin"):
                continue
            h.update(f.name.encode())
            digest(getattr(x, f.name), h)
    elif isinstance(x, dict):
        for k, v in x.items():
            h.update(repr(k).encode())
            digest(v, h)
    elif isinstance(x, (list, tuple)):
        h.update(b"(")
        for v in x:
            digest(v, h)
        h.update(b")")
    elif isinstance(x, _PLAIN):
        h.update(repr(x).encode())
    else:
        raise TypeError(f"digest: {type(x).__qualname__} has no content digest (only arrays, dataclasses, dicts, "
                        "sequences and plain scalars: a repr need not name the content)")


_PLAIN = (str, int, float, bool, type(None), slice, np.generic)  # their repr is their content, exactly


def content_key(*parts) -> str:
    """Hex digest of the content of parts (see `digest`)."""
    h = hashlib.sha256()
    for p in parts:
        digest(p, h)
    return h.hexdigest()


_TRACED = {}  # content key of (owner, function, input shapes) -> (Function, output shapes)
_TRACED_LIMIT = 64


def traced(owner, fn, shapes, name: str | None = None):
    """trace(owner, fn, shapes), shared within the process by owners of equal content."""
    key = content_key(owner, f"{fn.__module__}.{fn.__qualname__}{shapes}{name}")
    if key not in _TRACED:
        if len(_TRACED) >= _TRACED_LIMIT:
            del _TRACED[next(iter(_TRACED))]
        _TRACED[key] = trace(owner, fn, shapes, name)
    return _TRACED[key]


def compiled(owner, fn, shapes) -> Kernel:
    """fn(owner, *arrays of the given shapes) traced (shared by owners of equal content) as a Kernel with its
    own buffers."""
    function, out_shapes = traced(owner, fn, shapes)
    return Kernel(function, shapes, out_shapes)


class KeepsCompiled:
    """Mixin of the frozen models that keep what they compile: `_kept(name, build)` builds it on first use
    and stores it on the instance; pickling (process pools) drops it, since CasADi buffers do not pickle,
    and the copy rebuilds it on its first use."""

    def _kept(self, name: str, build):
        value = self.__dict__.get(name)
        if value is None:
            value = build()
            object.__setattr__(self, name, value)
        return value

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if not k.startswith(_KEPT)}


_KEPT = "_compiled_"  # prefix of the names KeepsCompiled stores


# --- traced pieces composed into one graph -------------------------------------------------------------

def structural_zero(e) -> bool:
    """True for an entry that is zero whatever the inputs: a number 0, or a constant SX zero."""
    return e.is_zero() if isinstance(e, casadi.SX) else float(e) == 0.0


def pattern(values) -> np.ndarray:
    """The entries of an array of numbers/traced scalars that are not structural zeros (bool, same shape)."""
    values = np.asarray(values, dtype=object)
    return np.array([not structural_zero(e) for e in values.ravel()], dtype=bool).reshape(values.shape)


def pack(values, keep: np.ndarray) -> casadi.SX:
    """The entries of `values` where `keep` (a `pattern`), as one SX column: a sparse array passed densely."""
    return column(np.asarray(values, dtype=object)[keep])


def unpack(x, keep: np.ndarray) -> np.ndarray:
    """The object array of shape keep.shape with the entries of x (an SX column or an object array) where `keep`,
    0.0 elsewhere."""
    out = np.zeros(keep.shape, dtype=object)
    out[keep] = list(x) if isinstance(x, np.ndarray) else [x[k] for k in range(x.numel())]
    return out


def sx_function(name: str, fn, sizes, n_out: int | None = None) -> casadi.Function:
    """Function `name` of SX columns of the given sizes: fn(*object arrays (size,)) returns SX columns."""
    pairs = [symbols(f"{name}_{i}", (n,)) for i, n in enumerate(sizes)]
    outs = fn(*(a for _, a in pairs))
    return casadi.Function(name, [x for x, _ in pairs], [o if isinstance(o, casadi.SX) else column(o) for o in outs],
                           {"cse": True})


def repeat_until(name: str, body: casadi.Function, times: int, flag: int) -> Callable:
    """loop(s, k...) -> s (MX) after at most `times` applications of body(s, k...) -> s, stopping once s[flag] is 1:
    an iteration with early exit as one graph of nested conditionals (CasADi's conditional evaluates only the branch
    taken). Level j (j passes left) hands s on unchanged once it is done, else applies body and passes the result
    to level j - 1 — so an exit after n passes copies s about n + 1 times, whatever `times` is. `loop` puts the call
    of the outermost level into the caller's graph (a Function around it would copy s once more)."""
    if not times:
        return lambda s, *k: s
    s = casadi.MX.sym("s", body.numel_in(0))
    k = [casadi.MX.sym(f"k{i}", body.numel_in(i)) for i in range(1, body.n_in())]
    skip = casadi.Function(f"{name}_skip", [s, *k], [s])
    after = body(s, *k)
    level = casadi.Function.conditional(f"{name}_1", [body], skip)  # (done, s, k...): s if done, else a pass
    for j in range(2, times + 1):
        go = casadi.Function(f"{name}_go{j}", [s, *k], [level(after[flag], after, *k)])  # a pass, then level j - 1
        level = casadi.Function.conditional(f"{name}_{j}", [go], skip)
    return lambda s, *k: level(s[flag], s, *k)


def everywhere(condition, fn, owner, *args):
    """fn(owner, *args), whatever the condition: the `guard` of a numpy evaluation (its caller selects with
    `where`)."""
    return fn(owner, *args)


class Guards:
    """The `guard` of a traced Function whose costly pieces run only where they are needed:
    guard(condition, fn, owner, *args) stands for fn(owner, *args) where the traced scalar `condition` is true and
    for zeros of the same shapes where it is false (the caller discards them with `where`, as it discards fn's
    values when both sides are evaluated: `everywhere`). fn, written with numpy, is traced alone (`traced`: owners
    of equal content share one Function, so the C has it once); the call returns object arrays of fresh SX
    symbols for its outputs, and `function` composes the traced Function with the recorded calls, each a CasADi
    conditional (it evaluates only the branch taken). The conditions and the arguments must depend on the
    Function's inputs only (not on another guarded call's outputs)."""

    def __init__(self, name: str):
        self.name = name
        self.calls = []  # (condition, argument columns, conditional Function, output symbol columns)

    def __call__(self, condition, fn, owner, *args):
        taken, shapes = traced(owner, fn, [np.shape(a) for a in args], f"{fn.__name__}_{content_key(owner)[:12]}")
        inputs = [casadi.SX.sym(f"a{i}", taken.numel_in(i)) for i in range(taken.n_in())]
        skipped = casadi.Function(f"{taken.name()}_skipped", inputs,
                                  [casadi.SX.zeros(taken.numel_out(i)) for i in range(taken.n_out())])
        outputs = [symbols(f"{self.name}_{len(self.calls)}_{i}", s) for i, s in enumerate(shapes)]
        self.calls.append((condition, [column(a) for a in args],
                           casadi.Function.conditional(f"{taken.name()}_guard", [skipped], taken), [x for x, _ in outputs]))
        return [a for _, a in outputs]

    def function(self, name: str, inputs, outputs, name_in, name_out, options) -> casadi.Function:
        """The Function `name` of the SX columns `inputs` -> `outputs` (traced with this guard) that evaluates
        each recorded call only where its condition holds (an SX Function when nothing was recorded)."""
        if not self.calls:
            return casadi.Function(name, inputs, outputs, name_in, name_out, options)
        arguments = casadi.Function(f"{name}_guards", inputs, [column([c for c, *_ in self.calls]),
                                                               *(a for _, args, _, _ in self.calls for a in args)], options)
        rest = casadi.Function(f"{name}_guarded", [*inputs, *(o for *_, outs in self.calls for o in outs)], outputs,
                               options)
        mx = [casadi.MX.sym(n, x.numel()) for n, x in zip(name_in, inputs)]
        got, done = arguments.call(mx), []
        at = 1
        for k, (_, args, call, _) in enumerate(self.calls):
            done += call.call([got[0][k], *got[at:at + len(args)]])
            at += len(args)
        return casadi.Function(name, mx, rest.call([*mx, *done]), name_in, name_out)


# --- a component's whole step ------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class StepFunctions:
    """configure(p) -> (x0, y0, c, h_max, status) and step(x, u, c, h) -> (x+, y, status) of one component
    (see the module docstring); sizes n_p, n_u, n_y, n_x, n_c read from the Functions."""

    configure: casadi.Function
    step: casadi.Function
    reasons: tuple[str, ...] = ()  # per parameter: the rule configure checks (for its refusal's message)
    feedthrough: bool = True  # False: the outputs are the state after the step (y at t depends on no input at t)

    def __post_init__(self):
        c, s = self.configure, self.step
        if (c.n_in(), c.n_out(), s.n_in(), s.n_out()) != (1, 5, 4, 3):
            raise ValueError(f"{c.name()}/{s.name()}: configure must map (p) to (x0, y0, c, h_max, status) and "
                             "step (x, u, c, h) to (x+, y, status)")
        sizes = (c.numel_out(0), s.numel_in(0), s.numel_out(0)), (c.numel_out(1), s.numel_out(1)), \
            (c.numel_out(2), s.numel_in(2))
        if any(len(set(group)) != 1 for group in sizes) or s.numel_in(3) != 1 or c.numel_out(3) != 1:
            raise ValueError(f"{c.name()}/{s.name()}: the sizes of x, y, c or h disagree between configure and step")

    @property
    def sizes(self) -> dict[str, int]:
        return {"p": self.configure.numel_in(0), "u": self.step.numel_in(1), "y": self.step.numel_out(1),
                "x": self.step.numel_in(0), "c": self.step.numel_in(2)}


class Parameter(NamedTuple):
    """A tunable parameter of a component's whole step, declared by its physics package (the FMU adapter
    makes a parameter port of it): name, SI unit, frame, description, the vehicle file's value, and the
    rule configure checks (its refusal message: "must be positive", ...)."""

    name: str
    unit: str
    frame: str
    description: str
    value: float
    rule: str


def matrix_names(name: str, rows: int = 3, columns: int = 3) -> tuple[str, ...]:
    """The FMI 2.0 structured names name[1,1], name[1,2], ..., name[rows,columns] of a matrix's entries, in
    row-major order (the order of numpy's ravel)."""
    return tuple(f"{name}[{i},{j}]" for i in range(1, rows + 1) for j in range(1, columns + 1))


def finite(x):
    """|x| < inf for a scalar x: false for NaN and +-inf (a traced condition for a symbol)."""
    return casadi.fabs(x) < casadi.inf


def refusal(p: casadi.SX, ok) -> casadi.SX:
    """status (code, value) of configure: code k + 1 and p[k] for the first k whose condition ok[k] fails
    (ok: one traced condition per entry of p), else (0, 0)."""
    code, value = casadi.SX(0.0), casadi.SX(0.0)
    for k in reversed(range(p.numel())):
        code = casadi.if_else(ok[k], code, float(k + 1))
        value = casadi.if_else(ok[k], value, p[k])
    return casadi.vertcat(code, value)


def whole_step(name: str, parameters, n_x: int, n_u: int, configure, step, guarded: bool = False) -> StepFunctions:
    """The StepFunctions of a component whose constants c are its parameters p (c = p), traced from
    configure(p) -> (x0, y0, h_max, ok) and step(x, u, p, h) -> (x+, y), written with numpy on object arrays
    (ok: one condition per parameter, all of them together making p usable). `parameters` are the
    component's Parameter table, in port order; step's status is always (0, 0) (no iteration). `guarded`:
    step is called as step(x, u, p, h, guard) with a `Guards` (its guarded pieces run only where needed)."""
    n_p = len(parameters)
    p_sx, p = symbols("p", (n_p,))
    x0, y0, h_max, ok = configure(p)
    x_sx, x = symbols("x", (n_x,))
    u_sx, u = symbols("u", (n_u,))
    c_sx, c = symbols("c", (n_p,))
    h_sx, h = symbols("h", (1,))
    guard = Guards(name)
    x_next, y = step(x, u, c, h[0], guard) if guarded else step(x, u, c, h[0])
    options = {"cse": True}
    configure_fn = casadi.Function(
        f"{name}_configure", [p_sx], [column(x0), column(y0), p_sx, column([h_max]), refusal(p_sx, list(ok))],
        ["p"], ["x0", "y0", "c", "h_max", "status"], options)
    step_fn = guard.function(f"{name}_step", [x_sx, u_sx, c_sx, h_sx], [column(x_next), column(y), casadi.SX.zeros(2, 1)],
                             ["x", "u", "c", "h"], ["x_next", "y", "status"], options)
    return StepFunctions(configure_fn, step_fn, tuple(q.rule for q in parameters))


# --- C ------------------------------------------------------------------------------------------------

def c_source(functions, header: bool = False) -> str:
    """Plain C of the Functions (CasADi's code generator; exported under each Function's name)."""
    with tempfile.TemporaryDirectory(prefix="raybot_fmu_c_") as tmp:
        gen = casadi.CodeGenerator("generated.c", {"with_header": header, "casadi_real": "double",
                                                   "casadi_int": "long long int"})
        for f in functions:
            gen.add(f)
        gen.generate(tmp + os.sep)
        return (Path(tmp) / "generated.c").read_text()


def publish(work: Path, final: Path, result: Path) -> None:
    """Move the built folder `work` (a TemporaryDirectory) to the cache entry `final`; when another process
    published it first, keep theirs (its `result` exists). `work` is made again so its TemporaryDirectory can
    clean up."""
    try:
        os.replace(work, final)
    except OSError:  # built concurrently by another process: use theirs
        if not result.is_file():
            raise
    work.mkdir(exist_ok=True)


def find_compiler() -> str | None:
    """The C compiler: $CC, else the first of cc, gcc, clang on the PATH; None if there is none."""
    candidates = [os.environ["CC"]] if os.environ.get("CC") else ["cc", "gcc", "clang"]
    for name in candidates:
        path = shutil.which(name)
        if path:
            return path
    return None


def compile_c(sources: list[Path], out: Path, include: list[Path] = (), compiler: str | None = None,
              flags=C_FLAGS) -> Path:
    """Compile C sources into the shared library `out` (errors: CompilerError naming the compiler and the file)."""
    cc = compiler or find_compiler()
    if cc is None:
        raise CompilerError("no C compiler found (set CC, or install gcc/clang): the native build and the compiled "
                            "physics need one")
    command = [cc, *flags, *(f"-I{d}" for d in include), "-o", str(out), *map(str, sources), "-lm"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise CompilerError(f"{cc} failed on {', '.join(Path(s).name for s in sources)}:\n{done.stderr[-2000:]}")
    return out


def compiled_library(function: casadi.Function, cache_dir: Path | None = None) -> Path | None:
    """The shared library of the Function's C (CasADi's code generator), compiled on a miss and cached by that C
    source and C_FLAGS; None without a C compiler."""
    return cached_library(c_source([function]), cache_dir=cache_dir)


def cached_library(source: str, include: tuple[Path, ...] = (), cache_dir: Path | None = None) -> Path | None:
    """The shared library of the C `source` (compiled with C_FLAGS, the folders `include` searched for headers),
    compiled on a miss and cached by the source, the flags and the include folders; None without a C compiler."""
    key = hashlib.sha256((source + repr(C_FLAGS) + "".join(f"\0{d}" for d in include)).encode()).hexdigest()[:24]
    root = (cache_dir or default_cache_dir()) / "compiled"
    path = root / f"{key}.so"
    if not path.is_file():
        if find_compiler() is None:
            return None
        root.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix=f"{key}.", dir=root) as tmp:
            c = Path(tmp) / f"{key}.c"
            c.write_text(source)
            built = compile_c([c], Path(tmp) / path.name, include=list(include))
            os.replace(built, path)
    return path


@functools.cache
def source_digest(root: Path = Path(__file__).parent) -> str:
    """Digest of the sources of a package (default raybot_fmu): names and bytes of every .py file and of the C
    it ships (the native FMUs' runtime and the master's step loop: a build made with other C is another build)."""
    h = hashlib.sha256()
    for f in sorted(p for pattern in ("*.py", "*.c", "*.h") for p in root.rglob(pattern)):
        h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def trace_digest() -> str:
    """Digest of what a trace reads besides its arguments: the package's Python sources (the traced physics, every
    module-level constant and iteration limit, the C generation), and the versions of Python, numpy and casadi
    (the arithmetic folded while tracing, the graph casadi builds and the C it emits)."""
    return content_key(source_digest(), sys.version, np.__version__, casadi.__version__)


@dataclasses.dataclass(frozen=True)
class Recipe:
    """fn(*args), a casadi.Function or a StepFunctions traced from the physics, not yet traced: `loaded` takes
    its compiled Functions from the cache without calling fn.

    `key` stands for the trace: fn must read nothing but its arguments and the package's modules (no files,
    environment or mutable globals), so that the trace is a function of (fn's qualified name, the content of
    args, trace_digest()) — and the key digests exactly these: args by content (`digest`: arrays by dtype,
    shape and bytes, dataclasses field by field, plain scalars by their exact repr; anything else is refused,
    never keyed by a repr that might not name its content), fn by name (its code and all code it calls are
    in source_digest). Equal keys therefore mean equal traces, and a change of any traced constant, argument
    or source file is a different key (a miss: traced again)."""

    fn: Callable
    args: tuple

    def __call__(self):
        return self.fn(*self.args)

    @property
    def key(self) -> str:
        return content_key(trace_digest(), f"{self.fn.__module__}.{self.fn.__qualname__}", self.args)[:24]


def _functions(result) -> list[casadi.Function]:
    return [result] if isinstance(result, casadi.Function) else [result.configure, result.step]


def _rebuilt(result, functions: list[casadi.Function]):
    if isinstance(result, casadi.Function):
        return functions[0]
    return dataclasses.replace(result, configure=functions[0], step=functions[1])


def _from_record(record: dict, root: Path):
    """The loaded result of a traced/ record, or None if one of its libraries is gone."""
    paths = [root / "compiled" / f"{key}.so" for _, key in record["libraries"]]
    if not all(p.is_file() for p in paths):
        return None
    functions = [casadi.external(name, str(p)) for (name, _), p in zip(record["libraries"], paths)]
    if record["kind"] == "function":
        return functions[0]
    return StepFunctions(*functions, tuple(record["reasons"]), record["feedthrough"])


def loaded(what, cache_dir: Path | None = None, traced_result=None):
    """`what` (a casadi.Function, a StepFunctions or a Recipe of one) with each Function compiled to C
    (`compiled_library`: alone in its library, so equal Functions share one) and loaded (casadi.external).

    A Recipe found in traced/ under its key is loaded without tracing; else it is traced (or `traced_result`,
    its result when the caller has it already, is used), compiled (a library of equal C is reused) and
    recorded. Without a C compiler the traced Functions themselves are returned (CasADi's virtual machine:
    same results, slower)."""
    root = cache_dir or default_cache_dir()
    record_path = root / "traced" / f"{what.key}.json" if isinstance(what, Recipe) else None
    if record_path is not None and record_path.is_file():
        found = _from_record(json.loads(record_path.read_text()), root)
        if found is not None:
            return found
    result = what if not isinstance(what, Recipe) else traced_result if traced_result is not None else what()
    functions = _functions(result)
    paths = [compiled_library(f, root) for f in functions]
    if None in paths:
        return result
    if record_path is not None:
        record = {"recipe": f"{what.fn.__module__}.{what.fn.__qualname__}",
                  "kind": "function" if isinstance(result, casadi.Function) else "step",
                  "libraries": [[f.name(), p.stem] for f, p in zip(functions, paths)]}
        if record["kind"] == "step":
            record.update(reasons=list(result.reasons), feedthrough=result.feedthrough)
        record_path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("w", dir=record_path.parent, suffix=".tmp", delete=False) as tmp:
            json.dump(record, tmp)
        os.replace(tmp.name, record_path)  # whole or not at all, whoever writes last
    return _rebuilt(result, [casadi.external(f.name(), str(p)) for f, p in zip(functions, paths)])


def flat_kernel(function: casadi.Function) -> Kernel:
    """The Function as a Kernel whose buffers are flat arrays of its input and output sizes."""
    return Kernel(function, [(function.numel_in(k),) for k in range(function.n_in())],
                  [(function.numel_out(k),) for k in range(function.n_out())])
