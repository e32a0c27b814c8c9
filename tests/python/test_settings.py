"""cumulo.settings (XML with line numbers, typed attributes) and
cumulo.model.load_settings (presets, layer inheritance)."""
from __future__ import annotations

import dataclasses
import re
import textwrap

import pytest

import cumulo
from cumulo import model, settings as xmlset


def _write(tmp_path, text, name="model.xml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text).lstrip("\n"))
    return p


# ---- parse_xml ---------------------------------------------------------------

def test_parse_xml_tree_and_line_numbers(tmp_path):
    p = _write(tmp_path, """
        <?xml version="1.0"?>
        <!-- a comment
             over two lines -->
        <model preset="thesis">

          <layer amplitude="0.5"/>
          <advection>
            <mask from="0 1 0"/>
          </advection>
        </model>
        """)
    root = xmlset.parse_xml(str(p))
    assert root.tag == "model" and root.line == 4
    assert root.attrs == {"preset": "thesis"}
    assert [c.tag for c in root.children] == ["layer", "advection"]
    layer, adv = root.children
    assert layer.line == 6 and layer.attrs == {"amplitude": "0.5"}
    assert adv.line == 7
    assert adv.children[0].tag == "mask" and adv.children[0].line == 8


def test_parse_xml_errors(tmp_path):
    with pytest.raises(cumulo.IoError, match="no such file"):       # a missing file is an I/O error
        xmlset.parse_xml(str(tmp_path / "missing.xml"))
    empty = _write(tmp_path, "  \n\n", "empty.xml")
    with pytest.raises(cumulo.ParseError, match=r"empty\.xml: empty settings file"):
        xmlset.parse_xml(str(empty))
    bad = _write(tmp_path, """
        <model>
          <layer amplitude="1">
          </layr>
        </model>
        """, "bad.xml")
    with pytest.raises(cumulo.ParseError, match=r"bad\.xml:3: malformed XML"):
        xmlset.parse_xml(str(bad))
    unclosed = _write(tmp_path, '<model preset="thesis>\n', "unclosed.xml")
    with pytest.raises(cumulo.ParseError, match=r"unclosed\.xml:\d+: malformed XML"):
        xmlset.parse_xml(str(unclosed))


# ---- attribute types -----------------------------------------------------------

@pytest.mark.parametrize("text,value", [
    ("1 2 3", (1.0, 2.0, 3.0)),
    ("1,2,3", (1.0, 2.0, 3.0)),
    (" -0.5, 2e3 ,  7 ", (-0.5, 2000.0, 7.0)),
    ("0\t0\t1", (0.0, 0.0, 1.0)),
])
def test_vec3_parses(text, value):
    v = xmlset.vec3_attr()(text)
    assert v == value
    assert isinstance(v, tuple) and all(isinstance(x, float) for x in v)


@pytest.mark.parametrize("text", ["", "1 2", "1 2 3 4", "1 two 3", "1 2 nan", "inf 0 0", "1;2;3"])
def test_vec3_rejects(text):
    with pytest.raises(ValueError):
        xmlset.vec3_attr()(text)


@pytest.mark.parametrize("text,value", [
    ("true", True), ("TRUE", True), (" yes ", True), ("on", True), ("1", True),
    ("false", False), ("False", False), ("no", False), ("off", False), ("0", False),
])
def test_bool_parses(text, value):
    assert xmlset.bool_attr()(text) is value


@pytest.mark.parametrize("text", ["", "maybe", "2", "tru", "nope", "-1"])
def test_bool_rejects(text):
    with pytest.raises(ValueError, match="not a boolean"):
        xmlset.bool_attr()(text)


def test_float_and_int_bounds():
    f = xmlset.float_attr(0, 16)
    assert f("16") == 16.0 and f("0") == 0.0
    for bad in ("-0.1", "16.5", "nan", "inf", "abc", ""):
        with pytest.raises(ValueError):
            f(bad)
    with pytest.raises(ValueError, match="must be > 0"):
        xmlset.float_attr(0, min_exclusive=True)("0")
    i = xmlset.int_attr(0, 10)
    assert i("7") == 7
    for bad in ("1.5", "-1", "11", "x"):
        with pytest.raises(ValueError):
            i(bad)


def test_choice_suggests():
    c = xmlset.choice_attr("thesis", "none")
    assert c("none") == "none"
    with pytest.raises(ValueError, match="did you mean 'thesis'"):
        c("thesys")


# ---- validate ----------------------------------------------------------------

def _check(tmp_path, text):
    p = _write(tmp_path, text)
    root = xmlset.parse_xml(str(p))
    xmlset.validate(root, model.MODEL_SCHEMA, str(p), "model")
    return root


def test_validate_values_are_typed(tmp_path):
    root = _check(tmp_path, """
        <model voxels_across="64" fit="no" half_float="yes">
          <layer translate="1, 2, 3" seed="9"/>
        </model>
        """)
    assert root.values == {"voxels_across": 64.0, "fit": False, "half_float": True}
    assert root.children[0].values == {"translate": (1.0, 2.0, 3.0), "seed": 9}


@pytest.mark.parametrize("text,line,pattern", [
    # misspelt attribute: line, element and the nearest name
    ("""
     <model preset="none">

       <layer octaves="2" amplitdue="0.2"/>
     </model>
     """, 3, r"unknown attribute 'amplitdue' on <layer>; did you mean 'amplitude'\?"),
    ("""
     <model voxles_across="48"/>
     """, 1, r"unknown attribute 'voxles_across' on <model>; did you mean 'voxels_across'\?"),
    ("""
     <model>
       <advection>
         <field_a frequncy="2"/>
       </advection>
     </model>
     """, 3, r"unknown attribute 'frequncy' on <field_a>; did you mean 'frequency'\?"),
    # unknown element
    ("""
     <model>
       <layer/>
       <layr amplitude="1"/>
     </model>
     """, 3, r"unknown element <layr> in <model>; did you mean 'layer'\?"),
    # bad values
    ("""
     <model>
       <layer amplitude="-1"/>
     </model>
     """, 2, r"<layer> amplitude: -1 must be >= 0"),
    ("""
     <model>
       <layer/>
       <layer octaves="abc"/>
     </model>
     """, 3, r"<layer> octaves: 'abc' is not a number"),
    ("""
     <model fit="maybe"/>
     """, 1, r"<model> fit: 'maybe' is not a boolean"),
    ("""
     <model>
       <advection><mask from="1 2"/></advection>
     </model>
     """, 2, r"<mask> from: '1 2' is not three numbers"),
    ("""
     <model preset="thesys"/>
     """, 1, r"<model> preset: 'thesys' is not valid; did you mean 'thesis'\?"),
    ("""
     <model>
       <advection/>
       <advection/>
     </model>
     """, 3, r"<advection> may appear only once in <model>"),
    ("""
     <modle/>
     """, 1, r"root element is <modle>, expected <model>"),
])
def test_validate_errors_name_file_and_line(tmp_path, text, line, pattern):
    p = _write(tmp_path, text)
    with pytest.raises(cumulo.ParseError) as exc:
        model.load_settings(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}:{line}: "), msg
    assert "\n" not in msg
    assert re.search(pattern, msg), msg


def test_unknown_name_far_from_any_lists_valid(tmp_path):
    p = _write(tmp_path, '<model zzzzzzzz="1"/>\n')
    with pytest.raises(cumulo.ParseError, match=r"\(valid: .*voxels_across"):
        model.load_settings(p)


# ---- presets and load_settings -----------------------------------------------

def test_presets_are_what_they_say():
    assert set(model.PRESETS) == {"thesis", "none", "cumulus", "congestus", "stratocumulus", "stratus", "cirrus"}
    t = model.preset("thesis")
    assert len(t.layers) == 3 and t.advection.enabled
    assert [L.amplitude for L in t.layers] == [1.8, 0.6, 0.2]
    n = model.preset("none")
    assert n.layers == [] and not n.advection.enabled
    with pytest.raises(cumulo.InputError, match="unknown preset 'nope'"):
        model.preset("nope")
    # presets are fresh copies: changing one does not change the next
    t.layers[0].amplitude = 99.0
    assert model.preset("thesis").layers[0].amplitude == 1.8


@pytest.mark.parametrize("name", sorted(model.PRESETS))
def test_preset_records_its_own_name(name):
    # the name goes into the output's cumulo_preset metadata; it must be a
    # name that --preset / preset() accepts
    assert model.preset(name).preset == name


def test_layer_inherits_preset_attributes(tmp_path):
    p = _write(tmp_path, """
        <model preset="thesis" voxels_across="48">
          <layer amplitude="0.1"/>
          <layer seed="77" translate="1 2 3"/>
        </model>
        """)
    s = model.load_settings(p)
    t = model.preset("thesis")
    assert s.voxels_across == 48.0
    assert len(s.layers) == 2  # the file's layers replace the preset's
    expect0 = dataclasses.replace(t.layers[0], amplitude=0.1)
    expect1 = dataclasses.replace(t.layers[1], seed=77, translate=(1.0, 2.0, 3.0))
    assert s.layers == [expect0, expect1]
    assert s.advection == t.advection  # untouched


def test_layer_beyond_preset_gets_defaults(tmp_path):
    p = _write(tmp_path, """
        <model preset="none">
          <layer amplitude="0.3"/>
          <layer amplitude="0.1" frequency="4"/>
        </model>
        """)
    s = model.load_settings(p)
    assert s.layers == [model.Layer(amplitude=0.3, seed=1), model.Layer(amplitude=0.1, frequency=4.0, seed=2)]


def test_no_layers_keeps_preset_layers(tmp_path):
    p = _write(tmp_path, '<model preset="thesis" half_width="4" fit="false"/>\n')
    s = model.load_settings(p)
    assert s.layers == model.preset("thesis").layers
    assert s.half_width == 4.0 and s.fit is False


def test_base_used_without_preset_attribute(tmp_path):
    p = _write(tmp_path, """
        <model voxels_across="30">
          <layer gamma="0.7"/>
        </model>
        """)
    base = model.preset("thesis")
    s = model.load_settings(p, base=base)
    assert s.preset == "thesis"
    assert s.layers == [dataclasses.replace(base.layers[0], gamma=0.7)]
    assert base.voxels_across == 200.0 and len(base.layers) == 3  # base not modified
    plain = model.load_settings(p)
    assert plain.layers == [model.Layer(gamma=0.7, seed=1)]


def test_advection_settings(tmp_path):
    p = _write(tmp_path, """
        <model preset="none">
          <advection strength="0.5" substeps="4">
            <field_b frequency="2.5" seed="3"/>
            <mask from="0 0 0" to="1 1 1" space="world"/>
          </advection>
        </model>
        """)
    a = model.load_settings(p).advection
    assert a.enabled is True and a.strength == 0.5 and a.substeps == 4 and a.time == 1.0
    assert a.field_b.frequency == 2.5 and a.field_b.seed == 3
    assert a.field_a == model.Field()
    assert a.mask is True and a.mask_from == (0.0, 0.0, 0.0) and a.mask_to == (1.0, 1.0, 1.0)
    assert a.mask_space == "world"

    off = _write(tmp_path, '<model preset="thesis"><advection enabled="false"/></model>\n', "off.xml")
    assert model.load_settings(off).advection.enabled is False


def test_scaled_settings():
    t = model.preset("thesis")
    s = t.scaled(2.0)
    assert [L.amplitude for L in s.layers] == pytest.approx([3.6, 1.2, 0.4])
    assert [L.frequency for L in s.layers] == pytest.approx([1.25, 1.75, 2.5])
    assert [L.scale for L in s.layers] == pytest.approx([10, 8, 2])
    assert s.advection.strength == pytest.approx(0.5)
    assert s.advection.field_a.frequency == pytest.approx(0.6)
    assert s.density_falloff == pytest.approx(0.5)
    assert t.layers[0].amplitude == 1.8  # a copy
