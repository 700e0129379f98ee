"""An F-16 problem variant as a value (:class:`Variant`), in a module of its own that
imports neither the plant nor sympy/scipy: the CLI builds its parser from it on every
start, and the heavy modules load only when a variant is built."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from sosvv.errors import ModelError


@dataclass(frozen=True)
class Variant:
    """One F-16 problem variant the commands expose, as a value: the CLI flags of
    ``sosvv reproduce``, the manifest tokens of ``f16:CASE:CONTROLLER:TOKEN...``,
    the :func:`build_case` keywords and the name (:func:`case_name`) are all
    generated from it (and parsed back to it), so they cannot drift apart.

    ``anchored``: fit the polynomial model through the trim equilibrium;
    ``sideslip_deg``: read the case-3 law beta = 15 alpha + 0.1 in degrees;
    ``eint_bound``: half-width of the e_int box in deg s (the paper's 10).
    """

    anchored: bool = False
    sideslip_deg: bool = False
    eint_bound: float = 10.0

    @classmethod
    def from_tokens(cls, tokens) -> Variant:
        """From manifest tokens ``anchored``, ``sideslip-deg``, ``eint=N``; a typed error otherwise."""
        kw: dict = {}
        for tok in tokens:
            if tok == "anchored":
                kw["anchored"] = True
            elif tok == "sideslip-deg":
                kw["sideslip_deg"] = True
            elif tok.startswith("eint="):
                try:
                    kw["eint_bound"] = float(tok[5:])
                except ValueError:
                    raise ModelError(f"variant {tok!r}: eint=N needs a number of deg s") from None
            else:
                raise ModelError(f"unknown F-16 variant {tok!r}: use anchored, sideslip-deg or eint=N")
        return cls(**kw)

    @classmethod
    def from_kwargs(cls, kw: Mapping) -> Variant:
        """From :func:`build_case` keywords (``anchor_equilibrium``, ``options``, ``eint_bound``)."""
        from sosvv.f16.cases import SIDESLIP_DEG

        opts = kw.get("options")
        return cls(anchored=bool(kw.get("anchor_equilibrium", False)),
                   sideslip_deg=opts is not None and tuple(opts.sideslip) == SIDESLIP_DEG,
                   eint_bound=10.0 if kw.get("eint_bound") is None else float(kw["eint_bound"]))

    def tokens(self) -> tuple[str, ...]:
        """The manifest tokens, canonical (``eint=20``, not ``eint=20.0``)."""
        return ((("anchored",) if self.anchored else ())
                + (("sideslip-deg",) if self.sideslip_deg else ())
                + ((f"eint={self.eint_bound:g}",) if self.eint_bound != 10.0 else ()))

    def kwargs(self) -> dict:
        """The :func:`build_case` keywords of this variant (only the non-default ones)."""
        kw: dict = {}
        if self.anchored:
            kw["anchor_equilibrium"] = True
        if self.sideslip_deg:  # the plant module (and scipy) only when a variant needs it
            from sosvv.f16.cases import SIDESLIP_DEG
            from sosvv.f16.plant import DEFAULT_OPTIONS

            kw["options"] = DEFAULT_OPTIONS.replace(sideslip=SIDESLIP_DEG)
        if self.eint_bound != 10.0:
            kw["eint_bound"] = float(self.eint_bound)
        return kw

    @staticmethod
    def add_arguments(parser) -> None:
        """Add the flags that select a variant (``--sideslip``, ``--eint-bound``,
        ``--anchored``) to an argparse ``parser``; :meth:`from_args` reads them back
        and :meth:`flags` spells a variant in them."""
        parser.add_argument("--sideslip", choices=["rad", "deg"], default="rad",
                            help="case 3: read beta = 15 alpha + 0.1 in rad (as printed, "
                                 "default) or deg")
        parser.add_argument("--eint-bound", type=float, metavar="DEG_S",
                            help="half-width of the e_int box in deg s (paper: 10)")
        parser.add_argument("--anchored", action="store_true",
                            help="fit the polynomial model through the trim equilibrium")

    @classmethod
    def from_args(cls, args) -> Variant:
        """From the parsed flags of :meth:`add_arguments`."""
        return cls(anchored=bool(args.anchored), sideslip_deg=args.sideslip == "deg",
                   eint_bound=10.0 if args.eint_bound is None else float(args.eint_bound))

    def flags(self) -> str:
        """The ``sosvv reproduce`` flags that select it (leading space; empty for the default)."""
        return ((" --anchored" if self.anchored else "")
                + (" --sideslip deg" if self.sideslip_deg else "")
                + (f" --eint-bound {self.eint_bound:g}" if self.eint_bound != 10.0 else ""))

    def name(self, case: int, controller: str) -> str:
        """The problem and certificate name, :func:`case_name` of the variant."""
        from sosvv.f16.cases import case_name

        return case_name(case, controller, **self.kwargs())

    def source(self, case: int, controller: str) -> str:
        """The manifest source ``f16:CASE:CONTROLLER[:TOKEN...]``."""
        return ":".join((f"f16:{case}:{controller}",) + self.tokens())

    @classmethod
    def from_source(cls, source: str) -> tuple[int, str, Variant]:
        """(case, controller, variant) of a manifest source ``f16:CASE:CONTROLLER[:TOKEN...]``,
        the inverse of :meth:`source`; a typed error for anything else."""
        parts = source.split(":")
        if len(parts) < 3 or parts[0] != "f16" or parts[1] not in ("1", "2", "3"):
            raise ModelError("use f16:CASE:CONTROLLER[:VARIANT...] with CASE 1, 2 or 3 "
                             "(variants: anchored, sideslip-deg, eint=N)")
        return int(parts[1]), parts[2], cls.from_tokens(parts[3:])
