"""The F-16 variant is one value: CLI flags, manifest tokens and sources, build_case
keywords and names are generated from it and parse back to it."""

import json
import tomllib
from pathlib import Path

import pytest

from sosvv.errors import ModelError
from sosvv.f16 import data
from sosvv.f16.cases import SIDESLIP_DEG, Variant, case_name, variant_kwargs
from sosvv.f16.reproduce import _variant_flags

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("v", [Variant(), Variant(anchored=True), Variant(sideslip_deg=True),
                               Variant(eint_bound=20.0), Variant(True, True, 5.5)])
def test_every_spelling_round_trips(v):
    assert Variant.from_tokens(v.tokens()) == v
    assert Variant.from_kwargs(v.kwargs()) == v
    assert _variant_flags(v.kwargs()) == v.flags()
    assert v.name(3, "lqr") == case_name(3, "lqr", **v.kwargs())
    assert v.source(3, "lqr").split(":")[3:] == list(v.tokens())
    assert Variant.from_source(v.source(3, "lqr")) == (3, "lqr", v)
    # the CLI's own flags (Variant.add_arguments) parse its spelling back to it
    from sosvv.cli import build_parser

    args = build_parser().parse_args(["reproduce", *v.flags().split()])
    assert Variant.from_args(args) == v


def test_the_spellings_of_one_variant():
    v = Variant(sideslip_deg=True, eint_bound=20)
    assert v.tokens() == ("sideslip-deg", "eint=20")  # canonical: not eint=20.0
    assert v.flags() == " --sideslip deg --eint-bound 20"
    assert v.name(3, "mrac") == "f16-case3-mrac-sideslip-deg-eint20"
    assert v.source(3, "mrac") == "f16:3:mrac:sideslip-deg:eint=20"
    assert tuple(variant_kwargs(["sideslip-deg"])["options"].sideslip) == SIDESLIP_DEG
    with pytest.raises(ModelError, match="unknown F-16 variant"):
        Variant.from_tokens(["sideways"])
    for bad in ("f16:4:lqr", "f16:1", "g16:1:lqr"):
        with pytest.raises(ModelError, match="use f16:CASE:CONTROLLER"):
            Variant.from_source(bad)


def test_committed_data_names_and_manifest_sources_agree_with_the_variant():
    for name, spec in data.VARIANTS.items():
        if spec[0] == "interval":
            continue
        case, controller, tokens = spec
        v = Variant.from_tokens(tokens)
        assert v.name(case, controller) == name and v.tokens() == tuple(tokens)
    manifest = tomllib.loads((ROOT / "certificates" / "sources.toml").read_text())
    for e in manifest["certificate"]:
        if e["source"].startswith("f16:"):
            _, case, controller, *tokens = e["source"].split(":")
            v = Variant.from_tokens(tokens)
            assert v.source(int(case), controller) == e["source"]  # canonical already
            doc = json.loads((ROOT / "certificates" / e["output"]).read_text())
            assert doc["problem"]["name"] == v.name(int(case), controller)


def test_the_cli_parser_does_not_load_the_plant():
    """``build_parser`` runs on every ``sosvv`` start: the variant flags come from
    sosvv.f16.variant, which loads neither the F-16 plant nor scipy.optimize (they cost
    about 0.4 s and 18 MB before every command); the lazy sosvv.f16 names still resolve."""
    import subprocess
    import sys

    code = ("import sys, sosvv.cli as c; c.build_parser(); "
            "print(sorted(m for m in ('sosvv.f16.cases', 'sosvv.f16.plant', 'scipy.optimize') "
            "if m in sys.modules)); import sosvv.f16 as f; print(f.build_case.__module__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[:2] == ["[]", "sosvv.f16.cases"]
