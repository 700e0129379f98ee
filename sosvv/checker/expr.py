"""The checker's own parser of the expression grammar of non-polynomial dynamics.

Grammar (docs/certificate-format.md, "Non-polynomial dynamics")::

    expr    := term (("+" | "-") term)*
    term    := unary (("*" | "/") unary)*
    unary   := ("+" | "-") unary | power
    power   := atom ("^" exponent)?
    exponent:= digits | "(" ("+" | "-")? digits ")"
    atom    := number | variable | func "(" expr ")" | "(" expr ")"
    number  := digits ("." digits)?          (an exact decimal)
    func    := sin | cos | exp | tanh

``-x^2`` is ``-(x^2)``; ``a^b^c`` is not allowed.  Whitespace between tokens is
ignored.  The result is a tree of tuples:

    ("num", Fraction) | ("var", index) | ("neg", a) | ("add"|"sub"|"mul"|"div", a, b)
    | ("pow", a, int) | ("fn", name, a)

Nothing is evaluated while parsing, and nothing here calls Python's ``eval``.
"""

from __future__ import annotations

import re
from fractions import Fraction

from sosvv import format as fmt

_TOK = re.compile(r"\s*(?:([0-9]+(?:\.[0-9]+)?)|([A-Za-z_][A-Za-z0-9_]*)|([-+*/^()]))")
MAX_EXPONENT = 64
MAX_DEPTH = 400  # depth of the tree, chains of + - * / included (evaluation recurses)
MAX_NESTING = 100  # parentheses, function calls and unary signs nested (parsing recurses)


class ExpressionError(ValueError):
    """The text is not in the grammar (the message says where)."""


def _tokens(text: str) -> list[tuple[str, object, int]]:
    out = []
    pos = 0
    n = len(text)
    while pos < n:
        if text[pos:].strip() == "":
            break
        m = _TOK.match(text, pos)
        if not m or m.end() == pos:
            raise ExpressionError(f"unexpected character {text[pos]!r} at offset {pos}")
        start = m.start(m.lastindex)
        if m.group(1) is not None:
            out.append(("num", Fraction(m.group(1)), start))
        elif m.group(2) is not None:
            out.append(("name", m.group(2), start))
        else:
            out.append(("op", m.group(3), start))
        pos = m.end()
    out.append(("end", None, n))
    return out


class _Parser:
    def __init__(self, text: str, variables: tuple[str, ...]):
        self.toks = _tokens(text)
        self.i = 0
        self.vars = {v: k for k, v in enumerate(variables)}
        self.nodes = 0
        self.depth = 0

    def peek(self):
        return self.toks[self.i]

    def take(self):
        t = self.toks[self.i]
        self.i += 1
        return t

    def expect(self, op):
        t = self.take()
        if t[0] != "op" or t[1] != op:
            raise ExpressionError(f"expected {op!r} at offset {t[2]}")

    def node(self, *parts):
        self.nodes += 1
        if self.nodes > fmt.MAX_EXPRESSION_NODES:
            raise ExpressionError(f"more than {fmt.MAX_EXPRESSION_NODES} nodes")
        return parts

    def expr(self):
        self.depth += 1
        if self.depth > MAX_NESTING:
            raise ExpressionError(f"nested deeper than {MAX_NESTING}")
        a = self.term()
        while self.peek()[0] == "op" and self.peek()[1] in "+-":
            op = self.take()[1]
            a = self.node("add" if op == "+" else "sub", a, self.term())
        self.depth -= 1
        return a

    def term(self):
        a = self.unary()
        while self.peek()[0] == "op" and self.peek()[1] in "*/":
            op = self.take()[1]
            a = self.node("mul" if op == "*" else "div", a, self.unary())
        return a

    def unary(self):
        t = self.peek()
        if t[0] == "op" and t[1] in "+-":
            self.take()
            self.depth += 1
            if self.depth > MAX_NESTING:
                raise ExpressionError(f"nested deeper than {MAX_NESTING}")
            a = self.unary()
            self.depth -= 1
            return a if t[1] == "+" else self.node("neg", a)
        return self.power()

    def power(self):
        a = self.atom()
        t = self.peek()
        if t[0] == "op" and t[1] == "^":
            self.take()
            k = self.exponent()
            a = self.node("pow", a, k)
            t = self.peek()
            if t[0] == "op" and t[1] == "^":
                raise ExpressionError(f"a^b^c is ambiguous at offset {t[2]}: add parentheses")
        return a

    def exponent(self) -> int:
        t = self.take()
        sign = 1
        if t[0] == "op" and t[1] == "(":
            t = self.take()
            if t[0] == "op" and t[1] in "+-":
                sign = -1 if t[1] == "-" else 1
                t = self.take()
            if t[0] != "num" or t[1].denominator != 1:
                raise ExpressionError(f"exponent must be an integer at offset {t[2]}")
            self.expect(")")
        elif t[0] != "num" or t[1].denominator != 1:
            raise ExpressionError(f"exponent must be an integer at offset {t[2]}")
        k = sign * int(t[1])
        if abs(k) > MAX_EXPONENT:
            raise ExpressionError(f"exponent {k} larger than {MAX_EXPONENT} in magnitude")
        return k

    def atom(self):
        t = self.take()
        if t[0] == "num":
            return self.node("num", t[1])
        if t[0] == "name":
            if t[1] in fmt.NONPOLY_FUNCTIONS:
                self.expect("(")
                a = self.expr()
                self.expect(")")
                return self.node("fn", t[1], a)
            if t[1] not in self.vars:
                raise ExpressionError(f"unknown name {t[1]!r} at offset {t[2]}")
            return self.node("var", self.vars[t[1]])
        if t[0] == "op" and t[1] == "(":
            a = self.expr()
            self.expect(")")
            return a
        where = "end of text" if t[0] == "end" else f"offset {t[2]}"
        raise ExpressionError(f"expected a number, name or '(' at {where}")


def parse(text: str, variables: tuple[str, ...]):
    """Parse ``text`` over ``variables`` (names -> their index); ExpressionError if invalid."""
    p = _Parser(text, variables)
    tree = p.expr()
    t = p.peek()
    if t[0] != "end":
        raise ExpressionError(f"unexpected {t[1]!r} at offset {t[2]}")
    if depth(tree) > MAX_DEPTH:
        raise ExpressionError(f"nested deeper than {MAX_DEPTH} (a long chain of + - * / counts; "
                              "add parentheses to balance it)")
    return tree


def depth(tree) -> int:
    """Depth of a tree, computed without recursion."""
    best, stack = 0, [(tree, 1)]
    while stack:
        t, d = stack.pop()
        best = max(best, d)
        stack += [(c, d + 1) for c in t[1:] if isinstance(c, tuple)]
    return best


def variables_of(tree) -> set[int]:
    """The variable indices an expression tree uses."""
    out: set[int] = set()
    stack = [tree]
    while stack:
        t = stack.pop()
        if t[0] == "var":
            out.add(t[1])
        elif t[0] in ("neg",):
            stack.append(t[1])
        elif t[0] in ("add", "sub", "mul", "div"):
            stack += [t[1], t[2]]
        elif t[0] == "pow":
            stack.append(t[1])
        elif t[0] == "fn":
            stack.append(t[2])
    return out
