"""Labels ready for translation: the German messages cover every ProcAge panel, menu and operator label under the
context Blender looks each one up in, and registering them is clean (again and again, with the add-on)."""

from __future__ import annotations

import pytest

bpy = pytest.importorskip("bpy")


def _ours(base):
    return [c for c in base.__subclasses__() if c.__name__.startswith("PROCAGE_")]


def test_german_covers_every_panel_menu_and_operator_label(blender):
    tr = blender.mod("procage_addon.translations")
    contexts = bpy.app.translations.contexts
    assert tr.PANEL_CONTEXT == contexts.default and tr.OPERATOR_CONTEXT == contexts.operator_default
    german = tr.MESSAGES["de_DE"]
    for cls in _ours(bpy.types.Panel) + _ours(bpy.types.Menu):
        ctx = cls.bl_rna.translation_context  # "*" unless the class sets its own
        assert (ctx, cls.bl_label) in german, f"{cls.__name__}: {cls.bl_label!r} in context {ctx!r}"
    names = [n for n in dir(bpy.ops.procage)]
    assert "bake_native" in names and "paint_damage" in names
    for name in names:
        rna = getattr(bpy.ops.procage, name).get_rna_type()
        assert (rna.translation_context, rna.name) in german, f"procage.{name}: {rna.name!r}"
    assert german[(contexts.default, "Building")] == "Gebäude"
    assert german[(contexts.operator_default, "Bake to Native")] == "Nativ backen"
    for (ctx, msgid), text in german.items():
        assert ctx in (contexts.default, contexts.operator_default) and msgid and text.strip() == text and text


def test_register_and_unregister_are_clean(blender):
    import addon_utils

    tr = blender.mod("procage_addon.translations")
    tr.register()  # already registered by the add-on: registering again replaces it
    tr.unregister()
    tr.unregister()  # nothing left to take back: no error
    tr.register()
    addon_utils.disable(blender.package, default_set=False)
    try:
        assert not hasattr(bpy.types.Object, "procage")
    finally:
        addon_utils.enable(blender.package, default_set=False)
    assert addon_utils.check(blender.package)[1] and hasattr(bpy.types.Object, "procage")
    assert bpy.ops.procage.bake_native.get_rna_type().name == "Bake to Native"
