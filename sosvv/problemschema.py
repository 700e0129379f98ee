"""The schema of problem files: every table and key the loader accepts, in one place.

:mod:`sosvv.problemfile` takes its lists of allowed keys (and of required
tables) from :data:`SCHEMA`, and the book's reference page
``book/problem-file.md`` is generated from it (:func:`reference_markdown`), so
the page cannot list a key the loader refuses or miss one it accepts
(``tests/test_problem_schema.py`` checks both, and that the committed page is
the generated one)::

    python3 -m sosvv.problemschema --write book/problem-file.md   # regenerate
    python3 -m sosvv.problemschema --check book/problem-file.md   # exit 1 if stale

Pure data and text: nothing here parses a file.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, fields


@dataclass(frozen=True)
class Key:
    """One key of a table: its TOML type, its default ("required" when it has
    none) and what it means."""

    name: str
    type: str
    default: str
    meaning: str

    @property
    def required(self) -> bool:
        """The key must be present."""
        return self.default == "required"


@dataclass(frozen=True)
class Table:
    """A table of the file (``path`` "" is the top level of the file).

    ``keys`` are the fixed keys; ``free`` (when not empty) says what any other
    key means in a table whose keys are the user's names ([parameters]) or are
    not read ([model])."""

    path: str
    header: str
    meaning: str
    keys: tuple[Key, ...] = ()
    free: str = ""

    @property
    def allowed(self) -> frozenset[str]:
        """The key names this table accepts."""
        return frozenset(k.name for k in self.keys)

    @property
    def required(self) -> tuple[str, ...]:
        """The names of its required keys, in schema order."""
        return tuple(k.name for k in self.keys if k.required)


_EXPR = "expression"
_EXPRS = "array of expressions"
_SET_MEANING = (
    "A set of states: the box `box` intersected with the inequalities `constraints` "
    "(at least one of the two is needed)."
)


def _set_keys(box_names: str) -> tuple[Key, ...]:
    return (
        Key("box", "table name = [lower, upper]", "no box",
            f"Bounds of {box_names}; a name left out is not bounded by the box."),
        Key("constraints", _EXPRS, "[]",
            "Polynomial inequalities `g >= 0` in the states (no time, no parameters)."),
    )


def _sets() -> tuple[Table, ...]:
    return (
        Table("X", "[X]",
              _SET_MEANING + " The state space: bounds are claimed only for trajectories that "
              "stay in X on [0, T]. It must bound every state (by `box` or by its own "
              "constraints); each [parameters] interval is added to it.",
              _set_keys("states")),
        Table("X0", "[X0]",
              _SET_MEANING + " The initial states; it must lie inside X (checked). Each "
              "[parameters] interval is added to it.",
              _set_keys("states")),
        Table("XT", "[XT]",
              _SET_MEANING + " Optional terminal set: the terminal obligation is imposed on "
              "XT instead of X, so the bound holds among the trajectories that end in XT.",
              _set_keys("states")),
        Table("XU", "[XU]",
              _SET_MEANING + " Optional unsafe set, read by `sosvv barrier --unsafe` "
              "(a barrier separating X0 from XU). Here `box` and `constraints` may also use "
              "the [parameters] names.",
              (Key("box", "table name = [lower, upper]", "no box",
                   "Bounds of states and parameters."),
               Key("constraints", _EXPRS, "[]",
                   "Polynomial inequalities `g >= 0` in the states and parameters."))),
    )


SCHEMA: tuple[Table, ...] = (
    Table("", "top level",
          "The file is a TOML document; these keys and tables are allowed at its top level "
          "(any other is an error naming it).",
          (Key("name", "string", "the file's stem",
               "Problem name; certificates and output files are named after it."),
           Key("description", "string", "none", "Free text; not read."),
           Key("time", "table", "required", "The time variable and the horizon: [time]."),
           Key("states", "array of tables", "required", "The states, in order: [[states]]."),
           Key("parameters", "table", "none",
               "Uncertain constant parameters: [parameters]."),
           Key("X", "table", "required", "The state space: [X]."),
           Key("X0", "table", "required", "The initial states: [X0]."),
           Key("XT", "table", "none", "A terminal set: [XT]."),
           Key("XU", "table", "none", "An unsafe set: [XU]."),
           Key("cost", "table", "required", "What is bounded: [cost]."),
           Key("cells", "array of tables", "required",
               "The dynamics, one vector field per cell: [[cells]]."),
           Key("relaxation", "table", "none", "Defaults for the solves: [relaxation]."),
           Key("nonpolynomial", "table", "none",
               "Polynomial models of non-polynomial dynamics: [nonpolynomial]."),
           Key("split", "table", "none",
               "Spatio-temporal splitting into pieces, one value function each: [split]."),
           Key("model", "table", "none", "Where the model came from: [model]; not read."))),
    Table("time", "[time]", "The time variable and the horizon T: trajectories run on [0, T].",
          (Key("symbol", "identifier", '"t"',
               "Name of time in expressions (region, running cost, dynamics)."),
           Key("horizon", "number", "required",
               "T > 0 (at least the limit `min_horizon`)."),
           Key("unit", "string", '"s"', "Unit of time, printed with the results."))),
    Table("states", "[[states]]",
          "One table per state, in order; the order is the order of `dynamics` in every "
          "cell.",
          (Key("name", "identifier", "required",
               "ASCII identifier (letter or _, then letters, digits, _), NFKC-normalised; "
               "unique among states, parameters and the time symbol."),
           Key("unit", "string", '""', "Unit of the state, printed with the results."))),
    Table("parameters", "[parameters]",
          "Uncertain constant parameters: each becomes a state with zero dynamics over its "
          "interval (added to X and X0), so one certificate covers every constant value "
          "in the intervals. Parameters may appear in the cost, the dynamics, cell regions "
          "and [XU], not in X, X0 or XT.",
          free="Any identifier = [lower, upper] with lower < upper: the parameter and its "
               "interval."),
    *_sets(),
    Table("cost", "[cost]",
          "The cost whose worst value over X0 is bounded: J = terminal(x(T)) + "
          "integral over [0, T] of running(t, x(t)) dt.",
          (Key("terminal", _EXPR, "required",
               "Polynomial phi(x) of the states (and parameters), evaluated at t = T."),
           Key("running", _EXPR, '"0"',
               "Polynomial h(t, x) of time and states, integrated over [0, T]."),
           Key("unit", "string", '""',
               "Unit of the cost, printed with every bound (without it: \"(cost units)\"); "
               "not part of certificates."))),
    Table("cells", "[[cells]]",
          "One table per cell: a vector field and the region where it applies. The cells' "
          "regions must cover X (proved when the file is loaded); a single vector field is "
          "one cell with no region.",
          (Key("name", "string", '"cell J" (J its index)', "Name of the cell in reports."),
           Key("dynamics", _EXPRS, "required",
               "dx/dt, one expression per state, in the order of [[states]]; may use the "
               "functions below and division (non-polynomial dynamics)."),
           Key("region", _EXPRS, "[] (everywhere)",
               "Polynomial inequalities `g(t, x) >= 0` of the cell."))),
    Table("relaxation", "[relaxation]",
          "Defaults of `sosvv bound` (and of `validate`, `barrier`, `lyapunov` where they "
          "apply); command-line options override them.",
          (Key("orders", "array of integers", "[2, 3]",
               "Relaxation orders to solve, each in 1..`max_degree`."),
           Key("solver", "string", '"auto"', "Solver back-end name."),
           Key("margin", "number or array of numbers", "the back-off list below",
               "Relative back-offs m in [0, 1000] of the certificate's bound gamma*(1 + m), "
               "tried in order until the checker proves one."),
           Key("settings", "table name = number, boolean or string", "{}",
               "Solver settings passed to the back-end (Clarabel's are checked when the "
               "file is loaded)."),
           Key("v_degree", "string", '"uniform"',
               "v's monomials: \"uniform\" (deg v <= 2d + 1 - deg f, GloptiPoly's rule) or "
               "\"lie\" (every monomial whose Lie derivative stays within degree 2d: a "
               "different, tighter program at the same order)."))),
    Table("split", "[split]",
          "Split [0, T] x X into a tensor grid of pieces, on top of the cells; each piece has "
          "its own value function, glued across break times and state faces "
          "(the splitting reference page). Terminal-cost bounds only.",
          (Key("time", "integer or array of numbers", "no split",
               "K (K equal pieces of [0, T]) or break points in the time unit, increasing, "
               "inside (0, T)."),
           Key("states", "table state = integer or array of numbers", "{}",
               "Per state: K equal pieces of its range in X, or break points inside it."))),
    Table("nonpolynomial", "[nonpolynomial]",
          "How non-polynomial dynamics rows are replaced, on each cell, by a polynomial "
          "model with a rigorous error bound.",
          (Key("degree", "integer or table state = integer", "3",
               "Total degree of each row's polynomial model, in 0..`max_degree`; a table "
               "gives it per state (row)."),
           Key("auto", "boolean", "false",
               "`degree` is a cap: per cell and row the lowest degree whose eps is within "
               "1.25 times the smallest is used."),
           Key("polynomial_rows", "string", '"exact"',
               '"exact" keeps polynomial rows as they are; "model" replaces polynomial rows '
               "of higher degree than their model degree by a fit with a rigorous eps (so "
               "that low orders exist)."),
           Key("slack", "number", "1/128",
               "eps = (1 + slack) times the rigorous bound, in [0, 10]; a larger slack makes "
               "the checker's re-proof of the enclosure faster."))),
    Table("model", "[model]",
          "Informational: where the model came from (the F-16 data files record their fits "
          "here). Not read into the problem.",
          free="Any key and value."),
)
"""Every table of a problem file, in the order of the reference page."""

_BY_PATH = {t.path: t for t in SCHEMA}


def table(path: str) -> Table:
    """The :class:`Table` at ``path`` ("" for the top level, "X0", "cells", ...)."""
    return _BY_PATH[path]


def allowed(path: str) -> frozenset[str]:
    """The keys the loader accepts in the table at ``path``."""
    return table(path).allowed


def required(path: str) -> tuple[str, ...]:
    """The keys that must be present in the table at ``path``, in schema order."""
    return table(path).required


EXAMPLE = '''\
# Every table of a problem file. A damped pendulum, theta' = omega,
# omega' = -sin(theta) - c omega + u, with a damping c known only to lie in
# [0.3, 0.7] and a saturated feedback u = sat(-k theta, -0.5, 0.5).
name = "reference-example"
description = "Pendulum with uncertain damping and a saturated feedback"

[model]                       # informational, not read
source = "book/problem-file.md"

[time]
symbol = "t"
horizon = 2.0
unit = "s"

[[states]]
name = "theta"
unit = "rad"

[[states]]
name = "omega"
unit = "rad/s"

[parameters]
c = [0.3, 0.7]                # constant along a trajectory, unknown in the interval

[X]
box = { theta = [-2, 2], omega = [-2, 2] }
constraints = ["4 - theta**2 - omega**2"]          # and inside the disc of radius 2

[X0]
box = { theta = [0.4, 0.6], omega = [-0.1, 0.1] }

[XT]                          # the bound is about trajectories that end in XT
box = { theta = [-1, 1], omega = [-2, 2] }

[XU]                          # for `sosvv barrier --unsafe`: never reached from X0
constraints = ["0.04 - (theta + 1.5)**2 - omega**2"]

[cost]
terminal = "theta**2"
running = "0.1 * omega**2"    # J = theta(T)^2 + 0.1 * integral of omega^2 dt

[[cells]]                     # sat(...) splits it into up to three cells
name = "all"
dynamics = ["omega", "-sin(theta) - c*omega + sat(-2*theta, -0.5, 0.5)"]
region = []

[relaxation]
orders = [2, 3]
solver = "clarabel"
margin = [1e-3, 1e-2, 0.1]
settings = { max_iter = 200 }

[nonpolynomial]
degree = 3                    # cubic models of sin(theta), with rigorous error bounds

[split]                       # two time pieces, each with its own value function
time = 2
'''
"""A problem file using every table (the reference page shows it; a test loads it)."""


def _cell(s: str) -> str:
    return s.replace("|", "\\|")


def reference_markdown() -> str:
    """The book's problem-file reference page (MyST markdown), from :data:`SCHEMA`,
    the loader's limits and allowed functions, and :data:`EXAMPLE`."""
    from .bound import DEFAULT_BACKOFFS
    from .nonpoly import DEFAULT_DEGREE, FILE_FUNCTIONS
    from .problemfile import ProblemLimits

    if table("nonpolynomial").keys[0].default != str(DEFAULT_DEGREE):
        raise AssertionError("schema: [nonpolynomial] degree default differs from nonpoly's")
    out = [
        "<!-- Generated by `python3 -m sosvv.problemschema --write book/problem-file.md`",
        "     from sosvv/problemschema.py, the schema the loader itself uses. Do not edit. -->",
        "",
        "# Problem files: reference",
        "",
        "A problem file is a TOML document read by `sosvv bound`, `validate`, `barrier`,",
        "`lyapunov` and `regenerate` (`sosvv.problemfile.load_problem`). This page is",
        "generated from the schema the loader uses to accept keys, so it lists exactly",
        "what the loader accepts; any other key is an error naming the file and the",
        "field. A wrong type or value is an error naming the field as well (exit code 2).",
        "",
        "## A complete example",
        "",
        "Every table, with the options each may take. It loads as it stands (the test",
        "suite loads it); it shows the syntax, it is not a worked problem (its order-2",
        "bound is not proved): the chapters and `examples/` have those.",
        "",
        "```toml",
        EXAMPLE.rstrip("\n"),
        "```",
        "",
        "## Tables and keys",
        "",
        'A default "required" means the key must be present; "none" means the table or',
        "key is optional and absent by default.",
        "",
    ]
    for t in SCHEMA:
        out += [f"### {t.header if t.path else 'The top level'}", "", t.meaning, ""]
        if t.keys:
            out += ["| key | type | default | meaning |", "|---|---|---|---|"]
            out += [f"| `{k.name}` | {_cell(k.type)} | {_cell(k.default)} | {_cell(k.meaning)} |"
                    for k in t.keys]
            out.append("")
        if t.free:
            out += [f"Keys: {t.free}", ""]
    backoffs = ", ".join(f"{m:g}" for m in DEFAULT_BACKOFFS)
    funcs = ", ".join(f"`{f}`" for f in sorted(FILE_FUNCTIONS) if f != "sat")
    out += [
        f"The default back-off list of `margin` is {backoffs}.",
        "",
        "## Expressions",
        "",
        "Expressions are strings (a number is accepted too) read by a small whitelisting",
        "parser, never by `eval`: numbers, the declared names (states, parameters, the",
        "time symbol), `+ - * / ** ^ ( )` and whitespace. Division is by a nonzero",
        "constant, except in a cell's `dynamics`, which may also use",
        "",
        f"* the functions {funcs} and division by an expression that stays away",
        "  from zero on the cell: each such row is replaced on each cell by a polynomial",
        "  model of degree `[nonpolynomial] degree` and a rigorous bound of its error,",
        "  and the certificate is robust to that error;",
        "* `sat(u, lo, hi)`: u clipped to [lo, hi] (u polynomial, lo < hi numbers); each",
        "  `sat` splits its cell into up to three cells.",
        "",
        "## Limits",
        "",
        "Sizes are bounded before any expression is built (`ProblemLimits`; raise one",
        "with `--limit NAME=VALUE` or `SOSVV_LIMITS=\"NAME=VALUE,...\"`):",
        "",
        "| limit | default |",
        "|---|---|",
    ]
    out += [f"| `{f.name}` | {f.default:g} |" if isinstance(f.default, float)
            else f"| `{f.name}` | {f.default} |" for f in fields(ProblemLimits)]
    out.append("")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    """``python3 -m sosvv.problemschema --write|--check PAGE.md``: write or check the reference page."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2 or args[0] not in ("--write", "--check"):
        print("usage: python3 -m sosvv.problemschema --write|--check PAGE.md", file=sys.stderr)
        return 2
    from pathlib import Path

    page, text = Path(args[1]), reference_markdown()
    if args[0] == "--write":
        page.write_text(text, encoding="utf-8")
        return 0
    if not page.is_file() or page.read_text(encoding="utf-8") != text:
        print(f"{page} is not the page generated from sosvv/problemschema.py; regenerate it "
              f"with: python3 -m sosvv.problemschema --write {page}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
