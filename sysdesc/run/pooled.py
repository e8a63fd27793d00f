"""The batch's generated step with its temporaries in buffers it keeps (issue 13).

On arrays of a few thousand lanes, much of what one numpy operation costs is the call, and
a fair part of that is making and freeing the array of its result. :func:`pooled` rewrites
a generated step (:func:`master_slave.side.generate_3r` and its remedies' variant, as the
batch runs them) so that each operation on arrays writes into one of a set of buffers the
step allocates once, ``_add(a, b, _b3)`` for ``a + b``; a buffer is taken again once the
value it holds has been read for the last time. The operations, their operands and their
order are the source's; only where the results go changes, so every lane's numbers are
bit for bit the same (``tests/test_batch.py`` holds the two forms equal).

Three kinds of value keep arrays of their own, made as before: what a block hands on (what
the step returns, what a substep carries to the next), what is handed to a call the
rewriting does not know (an operator's or environment's wrench may keep its arguments),
and the elements of a tuple built in the step.

Two more changes leave every value as it was. An operation that a block performs more than
once on the same values (the inlined equations each compute q₂ + q₃, 2 q̇₁, …) is performed
once (:func:`_shared`): about one in twelve of the 3R step's. And a float operand (2.0, the
half step) is read from a row of lanes filled with it, which numpy takes faster than a
Python float: the float in every lane gives the same result.
"""

from __future__ import annotations

import ast
import math

import numpy as np

from master_slave.codegen import compile_source

BINARY = {ast.Add: ("+", "_add"), ast.Sub: ("-", "_sub"), ast.Mult: ("*", "_mul"), ast.Div: ("/", "_div")}
UNARY = {ast.USub: ("-", "_neg")}
UFUNCS = {"_add": np.add, "_sub": np.subtract, "_mul": np.multiply, "_div": np.true_divide, "_neg": np.negative}


class NotPooled(Exception):
    """A construct the rewriting does not take."""


class _Value:
    """A value of the step: the result of an operation (``op``), or one from outside."""

    __slots__ = ("op", "array", "fresh", "last", "buffer")

    def __init__(self, op: str | None, array: bool):
        self.op, self.array, self.fresh, self.last, self.buffer = op, array, False, -1, None

    @property
    def pooled(self) -> bool:
        return self.op is not None and self.array and not self.fresh


def _reads(nodes) -> set[str]:
    return {n.id for s in nodes for n in ast.walk(s) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load)}


def _exposed(statements) -> set[str]:
    """Names a block reads before it binds them."""
    bound, exposed = set(), set()
    for stmt in statements:
        exposed |= _reads([stmt.value]) - bound
        bound |= {n.id for n in ast.walk(stmt.targets[0]) if isinstance(n, ast.Name)}
    return exposed


def _operation(node, ufuncs):
    """(the operation's name, its operand nodes) of an operation the rewriting takes (an
    arithmetic operator, a call of one of ``ufuncs`` by position), or None."""
    if isinstance(node, ast.BinOp) and type(node.op) in BINARY:
        return BINARY[type(node.op)][1], [node.left, node.right]
    if isinstance(node, ast.UnaryOp) and type(node.op) in UNARY:
        return UNARY[type(node.op)][1], [node.operand]
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ufuncs \
            and not node.keywords and not any(isinstance(a, ast.Starred) for a in node.args):
        return node.func.id, list(node.args)
    return None


class _Keys:
    """What the operations of a block compute: a key per operation, equal for two that
    perform the same operation on the same values. A name's key is that of the value bound
    to it (a copy ``a = b`` gives ``a`` the key of ``b``, ``a = b + c`` that of ``b + c``),
    or its binding for a value the rewriting does not know (an unknown call's, a tuple's);
    an operation's is its operator's and its operands' keys, numbered, so that it hashes in
    constant time; None for what the rewriting does not know."""

    def __init__(self, ufuncs):
        self.ufuncs, self.names, self.numbers, self.bound = ufuncs, {}, {}, 0

    def of(self, node, memo: dict):
        """``node``'s key; ``memo`` keeps those of one statement's nodes, found once."""
        if id(node) not in memo:
            memo[id(node)] = self._find(node, memo)
        return memo[id(node)]

    def _find(self, node, memo):
        if isinstance(node, ast.Name):
            return self.names.get(node.id, ("name", node.id))
        if isinstance(node, ast.Constant):
            return ("constant", type(node.value).__name__, repr(node.value))
        found = _operation(node, self.ufuncs)
        if found is None:
            return None
        key = (found[0], *(self.of(a, memo) for a in found[1]))
        return None if None in key else self.numbers.setdefault(key, ("operation", len(self.numbers)))

    def operations(self, statements) -> list:
        """(id of the node, key) of every operation of ``statements``, in order."""
        found = []
        for stmt in statements:
            memo = {}
            for node in ast.walk(stmt.value):
                if isinstance(node, (ast.BinOp, ast.UnaryOp, ast.Call)) and self.of(node, memo) is not None:
                    found.append((id(node), memo[id(node)]))
            target = stmt.targets[0]
            if isinstance(target, ast.Name) and self.of(stmt.value, memo) is not None:
                # a copy, or a known operation: the name holds that value (two names bound
                # to one operation on the same values read as one)
                self.names[target.id] = self.of(stmt.value, memo)
                continue
            for n in ast.walk(target):
                if isinstance(n, ast.Name):
                    self.bound += 1
                    self.names[n.id] = ("binding", n.id, self.bound)
        return found


def _shared(statements, ufuncs, prefix: str):
    """The statements with each operation computed more than once on the same values
    computed once: bound to a new name (``prefix`` and a number) before the statement that
    first holds it, and that name read wherever it recurs. Operations on arrays and their
    results are deterministic, so every value is the same, bit for bit; only repeated work
    goes (the equations' functions recompute what another has, an angle's sum, 2 q̇₁)."""
    found = _Keys(ufuncs).operations(statements)
    count: dict = {}
    for _, key in found:
        count[key] = count.get(key, 0) + 1
    keys = {node: key for node, key in found if count[key] > 1}        # the operations that recur
    held, out = {}, []

    def replace(node, before):
        key = keys.get(id(node))
        if key is not None and key in held:
            return ast.Name(held[key], ast.Load())
        for field, value in ast.iter_fields(node):
            if isinstance(value, ast.AST):
                setattr(node, field, replace(value, before))
            elif isinstance(value, list):
                setattr(node, field, [replace(v, before) if isinstance(v, ast.AST) else v for v in value])
        if key is None:
            return node
        held[key] = f"{prefix}{len(held)}"
        before.append(ast.Assign([ast.Name(held[key], ast.Store())], node, lineno=0))
        return ast.Name(held[key], ast.Load())
    for stmt in statements:
        before = []
        stmt.value = replace(stmt.value, before)
        out += before + [stmt]
    return out


class _Block:
    """A straight run of assignments, rewritten: :meth:`scan` numbers its values and finds
    where each is read last, :meth:`emit` writes the statements."""

    def __init__(self, statements, names: dict, ufuncs):
        self.statements, self.names, self.ufuncs = statements, names, ufuncs
        self.values: dict[int, _Value] = {}              # id(operation node) -> its value
        self.reads: dict[int, _Value] = {}               # id(name node read) -> its value then
        self.clock = 0

    # -- the first pass -------------------------------------------------------------------
    def scan(self, live_out: set[str]) -> None:
        """Number the values; those bound at the end to a name of ``live_out`` stay."""
        for stmt in self.statements:
            value = self._value(stmt.value)
            for name, v in self._bind(stmt.targets[0], stmt.value, value):
                self.names[name] = v
        for name in live_out:
            if name in self.names:
                self.names[name].fresh = True

    def _bind(self, target, node, value):
        if isinstance(target, ast.Name):
            return [(target.id, value)]
        if isinstance(target, ast.Tuple) and all(isinstance(e, ast.Name) for e in target.elts) \
                and isinstance(node, (ast.Name, ast.Call)):
            return [(e.id, _Value(None, value.array)) for e in target.elts]      # unpacked from outside
        raise NotPooled(ast.unparse(target))

    def _value(self, node) -> _Value:
        if isinstance(node, ast.Constant):
            return _Value(None, False)
        if isinstance(node, ast.Name):
            value = self.reads[id(node)] = self.names.setdefault(node.id, _Value(None, True))
            return value
        operands = self._operands(node)
        if operands is None:                               # a call it does not know, a tuple
            inner = [self._value(n) for n in ast.walk(node) if isinstance(n, ast.Name) and n is not
                     getattr(node, "func", None)]
            for v in inner:
                v.fresh = True
            return _Value(None, any(v.array for v in inner))
        values = [self._value(n) for n in operands]
        self.clock += 1                                    # numbered after its operands
        for v in values:
            v.last = self.clock
        value = self.values[id(node)] = _Value(_operation(node, self.ufuncs)[0], any(v.array for v in values))
        return value

    def _operands(self, node):
        """The operand nodes of an operation the rewriting takes, or None."""
        found = _operation(node, self.ufuncs)
        if found is not None:
            return found[1]
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in self.ufuncs:
            raise NotPooled(ast.unparse(node))            # by keyword, or starred
        if isinstance(node, (ast.Call, ast.Tuple)):
            return None
        raise NotPooled(ast.unparse(node))

    # -- the second pass ------------------------------------------------------------------
    def emit(self, pool: "_Pool", lanes: _Lanes) -> list[str]:
        """The block's statements, each value of an operation on arrays in a buffer."""
        self.clock, self.lines, self.lanes, self.filled = 0, [], lanes, {}
        for stmt in self.statements:
            text = self._text(stmt.value, pool)
            target = stmt.targets[0]
            if not (isinstance(target, ast.Name) and self._value_of(stmt.value).pooled):
                self.lines.append(f"{ast.unparse(target)} = {text}")    # else the name is its buffer
            pool.release()
        return self.lines

    def _value_of(self, node) -> _Value:
        value = self.reads.get(id(node)) or self.values.get(id(node))
        return value if value is not None else _Value(None, True)

    def _text(self, node, pool: "_Pool") -> str:
        """Source for ``node``'s value; an operation into a buffer is written as a statement
        of its own, and its buffer's name stands for it."""
        if isinstance(node, ast.Name):
            value = self.reads[id(node)]
            return value.buffer if value.pooled else node.id
        value = self.values.get(id(node))
        if value is None:                                  # a constant, a call it does not know, a tuple
            return ast.unparse(node)
        nodes = self._operands(node)
        operands = [self._text(n, pool) for n in nodes]
        self.clock += 1
        dying = {self._value_of(n).buffer for n in nodes
                 if self._value_of(n).pooled and self._value_of(n).last == self.clock}
        if not value.pooled:
            pool.free(dying, later=True)                   # read when the statement runs
            return _expression(node, operands)
        pool.free(dying)                                   # may be written in place
        operands = [self._lane_row(n, text) for n, text in zip(nodes, operands)]
        value.buffer = pool.take()
        out = value.buffer if value.op in UFUNCS else f"out={value.buffer}"    # np.minimum's positional out is deprecated
        self.lines.append(f"{value.op}({', '.join(operands)}, {out})")
        if value.last < 0:
            pool.free({value.buffer}, later=True)
        return value.buffer

    def _lane_row(self, node, text: str) -> str:
        """An operand as an array: a float's row of lanes in its place (numpy takes a Python
        float operand slower than an array; the float in every lane gives the same result)."""
        if isinstance(node, ast.Constant) and type(node.value) is float and math.isfinite(node.value):
            return self.lanes.row(("constant", repr(node.value)))      # repr: 0.0 and -0.0 apart
        if isinstance(node, ast.Name) and not self.reads[id(node)].array:
            row = self.lanes.row(("float", node.id))
            if self.filled.get(node.id) is not self.reads[id(node)]:      # bound since its last fill
                self.filled[node.id] = self.reads[id(node)]
                self.lines.append(f"{row}.fill({node.id})")
            return row
        return text


class _Lanes:
    """The rows of lanes that stand for floats: a constant's, filled when made, and a float
    name's, filled in the step where it is read (:meth:`_Block._lane_row`)."""

    def __init__(self):
        self.rows: dict = {}

    def row(self, key) -> str:
        return self.rows.setdefault(key, f"_l{len(self.rows)}")

    @property
    def constants(self) -> dict:
        """{row's number: value} of the constants' rows (numbered as made, in order)."""
        return {i: float(key[1]) for i, key in enumerate(self.rows) if key[0] == "constant"}


def _expression(node, operands) -> str:
    """An operation not into a buffer, as written in the source."""
    if isinstance(node, ast.BinOp):
        return f"({operands[0]} {BINARY[type(node.op)][0]} {operands[1]})"
    if isinstance(node, ast.UnaryOp):
        return f"({UNARY[type(node.op)][0]}{operands[0]})"
    return f"{node.func.id}({', '.join(operands)})"


class _Pool:
    """The buffers' names: taken, freed, the most recently freed taken first (still in
    the cache)."""

    def __init__(self):
        self.count, self.free_names, self.pending = 0, [], []

    def take(self) -> str:
        if self.free_names:
            return self.free_names.pop()
        self.count += 1
        return f"_b{self.count - 1}"

    def free(self, names, later: bool = False) -> None:
        (self.pending if later else self.free_names).extend(sorted(names))

    def release(self) -> None:
        self.free_names.extend(self.pending)
        self.pending = []

    def reset(self) -> None:
        """A new block: every buffer free."""
        self.free_names = [f"_b{i}" for i in reversed(range(self.count))]
        self.pending = []


def _assignments(statements) -> list:
    """``statements``, each an assignment to one target, or NotPooled."""
    for stmt in statements:
        if not (isinstance(stmt, ast.Assign) and len(stmt.targets) == 1):
            raise NotPooled(ast.unparse(stmt)[:80])
    return statements


def _live(statements) -> set[str]:
    """Names that ``statements`` may read before they bind them: those whose values live
    into them. A loop may run no time, so what its body binds is bound for none after it."""
    bound, live = set(), set()
    for stmt in statements:
        if isinstance(stmt, ast.For):
            live |= (_exposed(_assignments(stmt.body)) | _reads([stmt.iter])) - bound
        elif isinstance(stmt, ast.Assign):
            live |= _reads([stmt.value]) - bound
            bound |= {n.id for n in ast.walk(stmt.targets[0]) if isinstance(n, ast.Name)}
        else:
            live |= _reads([stmt]) - bound
    return live


def _blocks(body):
    """The function body's runs of assignments, as (statements, the loop whose body they
    are or None, names read after them), and the body with each run as one item; NotPooled
    for any other statement."""
    runs, items, current = [], [], []
    for i, stmt in enumerate(body):
        if isinstance(stmt, ast.Assign):
            current.append(stmt)
            continue
        if current:
            runs.append((_assignments(current), None, _live(body[i:])))
            items.append(current)
            current = []
        if isinstance(stmt, ast.For):
            if stmt.orelse or not isinstance(stmt.target, ast.Name):
                raise NotPooled(ast.unparse(stmt)[:80])
            runs.append((_assignments(stmt.body), stmt, _live(body[i + 1:]) | _exposed(stmt.body)))
        elif not isinstance(stmt, ast.Return):
            raise NotPooled(ast.unparse(stmt)[:80])
        items.append(stmt)
    if current:
        runs.append((_assignments(current), None, set()))
        items.append(current)
    return runs, items


def _buffers_of(count: int, constants: dict | None = None):
    """A step's buffers: ``count`` rows shaped as its states, made at the first call, those
    of ``constants`` ({row: value}) filled with their value."""
    rows = []

    def buffers(like):
        if len(rows) != count or rows[0].shape != np.shape(like):
            rows[:] = np.empty((count,) + np.shape(like))
            for i, value in (constants or {}).items():
                rows[i].fill(value)
        return rows
    return buffers


def pooled(source: str, function, floats, ufuncs: dict, namespace: dict, filename: str):
    """The ``make`` of a generated step's ``source`` with its inner ``function`` rewritten
    to keep its temporaries in buffers (the module's docstring).

    Parameters
    ----------
    source : str
        The source of ``make(...)``, which defines ``function`` (its first parameter the
        list of state arrays, whose first sets the buffers' shape) and returns it.
    function : str or tuple of str
        The inner function, or functions, to rewrite (each with buffers of its own).
    floats : set of str
        The parameters of ``function`` that are floats or tuples of floats (time, step).
    ufuncs : dict
        The names the source calls that are numpy ufuncs in ``namespace`` (sin, cos, …).
    namespace, filename
        What the source runs in, and the name its lines are kept under.

    Returns
    -------
    function
        ``make``; its ``buffers`` the count of buffers of the (first) function rewritten.

    Raises
    ------
    NotPooled
        When ``function`` holds a construct the rewriting does not take.
    """
    tree = ast.parse(source)
    make = tree.body[0]
    counts = [_rewrite(make, name, floats, ufuncs, namespace)
              for name in ((function,) if isinstance(function, str) else function)]
    ns = dict(namespace, _buffers_of=_buffers_of, **UFUNCS)
    made = compile_source(ast.unparse(ast.fix_missing_locations(tree)), make.name, filename, ns)
    made.buffers = counts[0]
    return made


def _rewrite(make, function: str, floats, ufuncs: dict, namespace: dict) -> int:
    """Rewrite ``make``'s inner ``function`` in place (:func:`pooled`); its buffers' count."""
    inner = next(s for s in make.body if isinstance(s, ast.FunctionDef) and s.name == function)
    names = {p.arg: _Value(None, p.arg not in floats) for p in inner.args.args}
    names.update({k: _Value(None, False) for k, v in namespace.items() if isinstance(v, (int, float))})
    runs, items = _blocks(inner.body)
    blocks = []
    for number, (statements, loop, later) in enumerate(runs):
        if loop is not None:
            names[loop.target.id] = _Value(None, False)    # the substep's number
        statements[:] = _shared(statements, ufuncs, f"_s{number}_")
        block = _Block(statements, names, ufuncs)
        block.scan(later)
        blocks.append(block)
    pool, lanes, text = _Pool(), _Lanes(), {}
    for block in blocks:
        pool.reset()
        text[id(block.statements)] = [ast.parse(line).body[0] for line in block.emit(pool, lanes)]
    new_body = []
    for item in items:
        if isinstance(item, list):
            new_body += text[id(item)]
        else:
            if isinstance(item, ast.For):
                item.body = text[id(item.body)]
            new_body.append(item)
    if pool.count:
        rows = [f"_b{i}" for i in range(pool.count)] + list(lanes.rows.values())
        constants = {pool.count + i: value for i, value in lanes.constants.items()}
        made = f"_buffers_{function}"
        new_body.insert(0, ast.parse(f"{', '.join(rows)}, = {made}({inner.args.args[0].arg}[0])").body[0])
        make.body.insert(0, ast.parse(f"{made} = _buffers_of({len(rows)}, {constants!r})").body[0])
    inner.body = new_body
    return pool.count
