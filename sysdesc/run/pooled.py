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
"""

from __future__ import annotations

import ast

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


class _Block:
    """A straight run of assignments, rewritten: :meth:`scan` numbers its values and finds
    where each is read last, :meth:`emit` writes the statements."""

    def __init__(self, statements, names: dict, ufuncs):
        for stmt in statements:
            if not (isinstance(stmt, ast.Assign) and len(stmt.targets) == 1):
                raise NotPooled(ast.unparse(stmt))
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
        value = self.values[id(node)] = _Value(self._op(node), any(v.array for v in values))
        return value

    def _operands(self, node):
        """The operand nodes of an operation the rewriting takes, or None."""
        if isinstance(node, ast.BinOp) and type(node.op) in BINARY:
            return [node.left, node.right]
        if isinstance(node, ast.UnaryOp) and type(node.op) in UNARY:
            return [node.operand]
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in self.ufuncs:
            if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
                raise NotPooled(ast.unparse(node))
            return list(node.args)
        if isinstance(node, (ast.Call, ast.Tuple)):
            return None
        raise NotPooled(ast.unparse(node))

    @staticmethod
    def _op(node) -> str:
        if isinstance(node, ast.BinOp):
            return BINARY[type(node.op)][1]
        if isinstance(node, ast.UnaryOp):
            return UNARY[type(node.op)][1]
        return node.func.id

    # -- the second pass ------------------------------------------------------------------
    def emit(self, pool: "_Pool") -> list[str]:
        """The block's statements, each value of an operation on arrays in a buffer."""
        self.clock, self.lines = 0, []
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
        value.buffer = pool.take()
        out = value.buffer if value.op in UFUNCS else f"out={value.buffer}"    # np.minimum's positional out is deprecated
        self.lines.append(f"{value.op}({', '.join(operands)}, {out})")
        if value.last < 0:
            pool.free({value.buffer}, later=True)
        return value.buffer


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


def _blocks(body):
    """The function body's runs of assignments, as (statements, the loop whose body they
    are or None, names read after them), and the body with each run as one item."""
    runs, items, current = [], [], []
    for i, stmt in enumerate(body):
        if isinstance(stmt, ast.Assign):
            current.append(stmt)
            continue
        if current:
            runs.append((current, None, _reads(body[i:])))
            items.append(current)
            current = []
        if isinstance(stmt, ast.For):
            if stmt.orelse or not isinstance(stmt.target, ast.Name):
                raise NotPooled(ast.unparse(stmt)[:80])
            runs.append((stmt.body, stmt, _reads(body[i + 1:]) | _exposed(stmt.body)))
        elif not isinstance(stmt, ast.Return):
            raise NotPooled(ast.unparse(stmt)[:80])
        items.append(stmt)
    if current:
        runs.append((current, None, set()))
        items.append(current)
    return runs, items


def _buffers_of(count: int):
    """A step's buffers: ``count`` rows shaped as its states, made at the first call."""
    rows = []

    def buffers(like):
        if len(rows) != count or rows[0].shape != np.shape(like):
            rows[:] = np.empty((count,) + np.shape(like))
        return rows
    return buffers


def pooled(source: str, function: str, floats, ufuncs: dict, namespace: dict, filename: str):
    """The ``make`` of a generated step's ``source`` with its inner ``function`` rewritten
    to keep its temporaries in buffers (the module's docstring).

    Parameters
    ----------
    source : str
        The source of ``make(...)``, which defines ``function`` (its first parameter the
        list of state arrays, whose first sets the buffers' shape) and returns it.
    floats : set of str
        The parameters of ``function`` that are floats or tuples of floats (time, step).
    ufuncs : dict
        The names the source calls that are numpy ufuncs in ``namespace`` (sin, cos, …).
    namespace, filename
        What the source runs in, and the name its lines are kept under.

    Raises
    ------
    NotPooled
        When ``function`` holds a construct the rewriting does not take.
    """
    tree = ast.parse(source)
    make = tree.body[0]
    inner = next(s for s in make.body if isinstance(s, ast.FunctionDef) and s.name == function)
    names = {p.arg: _Value(None, p.arg not in floats) for p in inner.args.args}
    names.update({k: _Value(None, False) for k, v in namespace.items() if isinstance(v, (int, float))})
    runs, items = _blocks(inner.body)
    blocks = []
    for statements, loop, later in runs:
        if loop is not None:
            names[loop.target.id] = _Value(None, False)    # the substep's number
        block = _Block(statements, names, ufuncs)
        block.scan(later)
        blocks.append(block)
    pool, text = _Pool(), {}
    for block in blocks:
        pool.reset()
        text[id(block.statements)] = [ast.parse(line).body[0] for line in block.emit(pool)]
    new_body = []
    for item in items:
        if isinstance(item, list):
            new_body += text[id(item)]
        else:
            if isinstance(item, ast.For):
                item.body = text[id(item.body)]
            new_body.append(item)
    if pool.count:
        row = ", ".join(f"_b{i}" for i in range(pool.count))
        new_body.insert(0, ast.parse(f"{row}, = _buffers({inner.args.args[0].arg}[0])").body[0])
        make.body.insert(0, ast.parse(f"_buffers = _buffers_of({pool.count})").body[0])
    inner.body = new_body
    ns = dict(namespace, _buffers_of=_buffers_of, **UFUNCS)
    made = compile_source(ast.unparse(ast.fix_missing_locations(tree)), make.name, filename, ns)
    made.buffers = pool.count
    return made

