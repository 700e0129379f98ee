"""sosvv.format: number grammar, RFC 8785 canonical JSON, hashes, the shipped schema."""

from __future__ import annotations

import hashlib
import json
import math
from fractions import Fraction
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sosvv import format as fmt

VALID = Path(__file__).resolve().parent.parent / "certificates" / "valid" / "handmade-decay.json"


@pytest.mark.parametrize(
    "s",
    [
        "0",
        "-7",
        "007",
        "12345678901234567890",
        "1/3",
        "-22/7",
        "0/5",
        "0x1.0000000000000p+0",
        "-0x1.8000000000000p-3",
        "0x0.0p+0",
        "0x0.0000000000001p-1022",
        "0x1.fffffffffffffp+1023",
    ],
)
def test_numbers_in_grammar(s):
    assert fmt.is_number(s)


@pytest.mark.parametrize(
    "s",
    [
        "",
        "1.5",
        "1e3",
        "+1",
        "1/0",
        "-1/-3",
        "1/ 3",
        " 1",
        "0x1.8p-3",
        "0X1.0000000000000P+0",
        "inf",
        "nan",
        "NaN",
        "0x1.0000000000000p+1024",
        "1_000",
        "١٢",
        "0x1.0000000000000p+0 ",
        1,
        1.5,
        None,
    ],
)
def test_numbers_outside_grammar(s):
    assert not fmt.is_number(s)


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_float_encoding_round_trips(x):
    s = fmt.encode_number(x)
    assert (
        fmt.is_number(s)
        and float.fromhex(s) == x
        and math.copysign(1, float.fromhex(s)) == math.copysign(1, x)
    )


@given(st.fractions(max_denominator=10**30))
def test_fraction_encoding_round_trips(q):
    s = fmt.encode_number(q)
    assert fmt.is_number(s) and Fraction(s) == q


def test_encode_number_refuses_non_finite_and_bool():
    for bad in (math.inf, math.nan):
        with pytest.raises(ValueError):
            fmt.encode_number(bad)
    with pytest.raises(TypeError):
        fmt.encode_number(True)


def test_canonical_json_rfc8785_key_order_and_escapes():
    # RFC 8785 section 3.2.3: keys sorted by UTF-16 code units
    obj = {
        "\u20ac": "Euro Sign",
        "\r": "Carriage Return",
        "\ufb33": "Hebrew Letter Dalet With Dagesh",
        "1": "One",
        "\U0001f600": "Emoji: Grinning Face",
        "\u0080": "Control",
        "\u00f6": "Latin Small Letter O With Diaeresis",
    }
    keys = list(json.loads(fmt.canonical_json(obj).decode("utf-8")))
    assert keys == ["\r", "1", "\u0080", "\u00f6", "\u20ac", "\U0001f600", "\ufb33"]
    assert fmt.canonical_json({"b": [1, None, True, False], "a": 'x\n\u001f"\\/\u2028é'}) == (
        b'{"a":"x\\n\\u001f\\"\\\\/\xe2\x80\xa8\xc3\xa9","b":[1,null,true,false]}'
    )
    assert fmt.canonical_json({}) == b"{}"
    assert fmt.sha256_of({}) == "sha256:" + hashlib.sha256(b"{}").hexdigest()


def test_canonical_json_refuses_floats_and_big_ints():
    with pytest.raises(TypeError):
        fmt.canonical_json({"a": 1.5})
    with pytest.raises(ValueError):
        fmt.canonical_json([2**53])


@settings(max_examples=50)
@given(
    st.recursive(
        st.none() | st.booleans() | st.integers(-(2**52), 2**52) | st.text(),
        lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(), c, max_size=4),
        max_leaves=20,
    )
)
def test_canonical_json_is_json_and_order_independent(obj):
    text = fmt.canonical_json(obj)
    assert json.loads(text.decode("utf-8")) == obj
    if isinstance(obj, dict):
        assert fmt.canonical_json(dict(reversed(list(obj.items())))) == text


def test_schema_is_valid_and_accepts_the_handmade_certificate():
    jsonschema = pytest.importorskip("jsonschema")
    schema = fmt.schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    doc = json.loads(VALID.read_text("utf-8"))
    jsonschema.validate(doc, schema)
    bad = json.loads(VALID.read_text("utf-8"))
    bad["certificate"]["gamma"] = "0.5"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def test_schema_key_sets_match_the_constants():
    s = fmt.schema()
    assert tuple(s["required"]) == fmt.TOP_KEYS
    d = s["$defs"]
    for kind in fmt.PROBLEM_KINDS:
        assert set(d[f"problem_{kind}"]["properties"]) == set(fmt.KIND_PROBLEM_KEYS[kind])
        split = kind == fmt.PROBLEM_KIND  # split certificates: optional pieces (docs/splitting.md)
        assert set(d[f"certificate_{kind}"]["properties"]) == set(fmt.KIND_CERTIFICATE_KEYS[kind]) | (
            set(fmt.CERTIFICATE_OPTIONAL_KEYS) if split else set()) | set(
            fmt.KIND_CERTIFICATE_OPTIONAL_KEYS.get(kind, ()))
        sets = d[f"problem_{kind}"]["properties"]["sets"]["properties"]
        assert set(sets) == set(fmt.KIND_SETS_KEYS[kind])
        claim = d[f"problem_{kind}"]["properties"]["claim"]["properties"]
        assert set(claim) == set(fmt.KIND_CLAIM_KEYS[kind])
        obl = d[f"certificate_{kind}"]["properties"]["obligations"]["items"]
        obl = d["obligation"] if "$ref" in obl else obl
        optional = set(fmt.OBLIGATION_OPTIONAL_KEYS) if kind in fmt.NONPOLY_KINDS else set()
        optional |= set(fmt.SPLIT_OBLIGATION_KEYS) if split else set()
        assert set(obl["properties"]) == set(fmt.KIND_OBLIGATION_KEYS[kind]) | optional
        assert set(obl["properties"]["kind"]["enum"]) == set(fmt.KIND_OBLIGATION_KINDS[kind]) | (
            set(fmt.SPLIT_OBLIGATION_KINDS) if split else set())
    assert set(s["properties"]["provenance"]["properties"]) == \
        set(fmt.PROVENANCE_KEYS) | set(fmt.PROVENANCE_OPTIONAL_KEYS)
    assert set(s["properties"]["provenance"]["required"]) == set(fmt.PROVENANCE_KEYS)
    assert set(d["multiplier"]["properties"]) == set(fmt.MULTIPLIER_KEYS)
    assert set(d["cell"]["properties"]) == set(fmt.CELL_KEYS) | set(fmt.CELL_OPTIONAL_KEYS)
    sets = d["constraint"]["oneOf"][2]["properties"]["set"]["enum"] + ["time", fmt.INNER_LEVEL_SET]
    assert d["constraint"]["oneOf"][3]["properties"]["set"]["const"] == fmt.INNER_LEVEL_SET
    assert set(sets) == set(fmt.CONSTRAINT_SETS)
