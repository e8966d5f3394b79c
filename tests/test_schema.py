"""The codeless schema plugin: registry contents, placeholders, regeneration, absent plugin."""

import importlib.util
import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from conftest import REPO
from pxr import Sdf, Usd

import usdanim.names as names
from usdanim.usd import schema

SCHEMA = REPO / "schemas" / "schema.usda"
PLUGIN = REPO / "usdanim" / "usd" / "plugin"
APIS = (names.PICTURE_API, names.FIT_API)
_LAYER = Sdf.Layer.FindOrOpen(str(SCHEMA))  # kept alive: specs die with their layer


def _declared(api: str):
    """Properties of ``api`` as written in schemas/schema.usda (read with Sdf, not the registry)."""
    spec = _LAYER.GetPrimAtPath(f"/{api}")
    assert spec, api
    return list(spec.properties)


@pytest.mark.parametrize("api", APIS)
def test_registry_reports_every_property_with_type_and_doc(api):
    schema.register()
    definition = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(api)
    assert definition is not None, f"{api} is not registered"
    declared = _declared(api)
    assert sorted(definition.GetPropertyNames()) == sorted(p.name for p in declared)
    for spec in declared:
        prop = definition.GetPropertyDefinition(spec.name)
        assert prop, spec.name
        assert spec.name.startswith("usdanim:")
        doc = spec.documentation.strip()
        assert doc, f"{spec.name} has no doc string"
        # the registry keeps the doc's first sentence; ours are one sentence each
        assert prop.GetDocumentation().rstrip(".") == doc.rstrip("."), spec.name
        if isinstance(spec, Sdf.AttributeSpec):
            attr = definition.GetAttributeDefinition(spec.name)
            assert attr.GetTypeName() == spec.typeName, spec.name
        else:
            assert prop.IsRelationship()


def test_value_types_are_real_usd_types():
    schema.register()
    d = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(names.PICTURE_API)
    expect = {
        names.ATTR_CONTOUR_POINTS: Sdf.ValueTypeNames.Float2Array,
        names.ATTR_CONTOUR_COUNTS: Sdf.ValueTypeNames.IntArray,
        names.ATTR_CONTOUR_PARTS: Sdf.ValueTypeNames.TokenArray,
        names.ATTR_PICTURE_SOURCE: Sdf.ValueTypeNames.Asset,
        names.ATTR_PICTURE_SIZE: Sdf.ValueTypeNames.Int2,
    }
    for name, type_name in expect.items():
        assert d.GetAttributeDefinition(name).GetTypeName() == type_name
    fit = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(names.FIT_API)
    assert fit.GetAttributeDefinition(names.ATTR_JOINT_BARYCENTRICS).GetTypeName() == (
        Sdf.ValueTypeNames.Float3Array
    )
    assert fit.GetAttributeDefinition(names.ATTR_JOINT_TRIANGLES).GetTypeName() == (
        Sdf.ValueTypeNames.Int3Array
    )


def test_every_schema_property_name_is_in_names():
    values = {getattr(names, n) for n in names.__all__ if isinstance(getattr(names, n), str)}
    for api in APIS:
        assert api in values
        for spec in _declared(api):
            assert spec.name in values, f"{spec.name} missing from usdanim/names.py"


def test_plug_info_has_no_placeholder_and_is_a_resource_plugin():
    text = (PLUGIN / "plugInfo.json").read_text()
    assert "@PLUG_INFO_" not in text, "plugInfo.json still has a generator placeholder"
    info = json.loads("".join(ln for ln in text.splitlines() if not ln.strip().startswith("#")))
    plugin = info["Plugins"][0]
    assert plugin["Type"] == "resource" and plugin["Name"] == "usdanim"
    assert set(plugin["Info"]["Types"]) == set(APIS)
    assert (PLUGIN / plugin["Root"] / plugin["ResourcePath"] / "generatedSchema.usda").is_file()


def test_regenerating_the_schema_gives_the_committed_files(tmp_path):
    if importlib.util.find_spec("jinja2") is None:
        pytest.skip("usdGenSchema needs jinja2 (pip install -e '.[test]')")
    result = subprocess.run(
        [sys.executable, str(REPO / "tools" / "gen_schema.py"), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr
    for name in ("plugInfo.json", "generatedSchema.usda"):
        assert (tmp_path / name).read_text() == (PLUGIN / name).read_text(), (
            f"{name} is out of date: run python tools/gen_schema.py"
        )


def test_gen_schema_fixes_placeholders():
    sys.path.insert(0, str(REPO / "tools"))
    try:
        from gen_schema import fix_plug_info
    finally:
        sys.path.pop(0)
    raw = (
        '{\n "LibraryPath": "@PLUG_INFO_LIBRARY_PATH@", \n'
        ' "ResourcePath": "@PLUG_INFO_RESOURCE_PATH@",\n "Root": "@PLUG_INFO_ROOT@"\n}'
    )
    fixed = json.loads(fix_plug_info(raw))
    assert fixed == {"ResourcePath": ".", "Root": "."}


def test_stage_with_the_schema_opens_with_its_values_without_the_plugin(tmp_path):
    from usdanim.camera import PictureCamera
    from usdanim.image.contour import ContourLoop
    from usdanim.usd.picture import PictureRecord, write_picture_stage

    loop = ContourLoop(np.array([[10.0, 5.0], [5.0, 20.0], [20.0, 20.0]]), "body")
    record = PictureRecord(
        camera=PictureCamera(40, 30, 0.01),
        loops=(loop,),
        source="pic.png",
        plate="pic_plate.png",
        original_size=(40, 30),
    )
    path = tmp_path / "cut.usda"
    write_picture_stage(record, path)
    code = textwrap.dedent(
        f"""
        from pxr import Usd
        stage = Usd.Stage.Open({str(path)!r})
        fit = stage.GetPrimAtPath({names.FIT_PATH!r})
        assert not Usd.SchemaRegistry().FindAppliedAPIPrimDefinition("UsdanimPictureAPI")
        print(list(fit.GetPrimTypeInfo().GetAppliedAPISchemas()))
        print(list(fit.GetAttribute("usdanim:contour:points").Get()))
        print(list(fit.GetAttribute("usdanim:contour:parts").Get()))
        print(fit.GetAttribute("usdanim:picture:plate").Get().path)
        print(fit.GetAttribute("usdanim:camera:metersPerPixel").Get())
        """
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0] == "['UsdanimPictureAPI']"
    assert lines[1] == "[Gf.Vec2f(10.0, 5.0), Gf.Vec2f(5.0, 20.0), Gf.Vec2f(20.0, 20.0)]"
    assert lines[2] == "['body']" and lines[3] == "pic_plate.png" and lines[4] == "0.01"


def test_pxr_pluginpath_name_makes_other_usd_apps_see_the_schema(tmp_path):
    """What docs/FILES.md tells usdview users: PXR_PLUGINPATH_NAME=<usdanim>/usd/plugin."""
    import os

    code = (
        "from pxr import Usd\n"
        "d = Usd.SchemaRegistry().FindAppliedAPIPrimDefinition('UsdanimPictureAPI')\n"
        "print(d.GetAttributeDefinition('usdanim:contour:points').GetTypeName())\n"
    )
    env = dict(os.environ, PXR_PLUGINPATH_NAME=str(schema.PLUGIN_DIR))
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "float2[]"
