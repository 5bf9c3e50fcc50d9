"""The interface in other languages: :data:`MESSAGES` registered with ``bpy.app.translations`` for the add-on.

Blender translates a panel's ``bl_label``, a label's ``text``, a property's name and an enum item's name in the
default context ``"*"``, an operator's label in the context ``"Operator"`` (its ``bl_translation_context``); so the
keys are ``(context, English text)``. Texts built at draw time (counts, object names) are not translated. Blender's
own catalogue wins where it has the same key (it is looked up first), which keeps common words (Bake, Display) as
the rest of Blender shows them. With the interface language set to German (Preferences › Interface › Translation)
the ProcAge panels, buttons and settings below show in German.
"""

from __future__ import annotations

import bpy

PANEL_CONTEXT = "*"
OPERATOR_CONTEXT = "Operator"

_GERMAN_PANELS = {
    "Building": "Gebäude", "Grid": "Raster", "Semantics": "Semantik", "Simulation": "Simulation",
    "Cache": "Cache", "Aging": "Alterung", "Display": "Anzeige", "ProcAge": "ProcAge", "Add Node": "Knoten hinzufügen",
    "Aged Look": "Gealtertes Aussehen", "Layer View": "Schichtansicht", "Show": "Zeigen",
    "Layer shown as colour:": "Als Farbe gezeigte Schicht:", "On the selected faces:": "Auf den gewählten Flächen:",
    "At 3D Cursor": "Am 3D-Cursor", "Store Painted Damage": "Gemalten Schaden speichern",
    "Click Surface": "Oberfläche klicken", "Show Building": "Gebäude zeigen", "Cache Root": "Cache-Wurzelordner",
    "Memory for Kept Frames": "Speicher für behaltene Frames",
    "Default Cell Size": "Standard-Zellgröße", "Radius": "Radius", "Damage": "Schaden", "Hide Building":
    "Gebäude ausblenden", "District": "Stadtviertel",
}
_GERMAN_OPERATORS = {
    "ProcAge Building": "ProcAge-Gebäude", "Apply Aging at Frame": "Alterung im Frame anwenden", "Bake": "Backen",
    "Bake to Native": "Nativ backen", "Cascade": "Kaskade", "Collapse": "Einsturz", "Corrode": "Korrosion",
    "Deepening": "Vertiefung", "Export Aging Animation": "Alterungsanimation exportieren",
    "Free Cache": "Cache leeren", "Moss and Lichen": "Moos und Flechten", "Import CityJSON": "CityJSON importieren",
    "Insert": "Einsetzen", "Make Ageable": "Alterbar machen", "No insert": "Einsätze entfernen",
    "Add Node": "Knoten hinzufügen", "Node Description": "Knotenbeschreibung", "Move Node": "Knoten verschieben",
    "Remove Node": "Knoten entfernen", "Paint Damage": "Schaden malen", "Peeling": "Abblättern",
    "Rain Cast": "Beregnung", "Rebuild": "Neu aufbauen", "Repeat": "Wiederholen",
    "Ruin Shield": "Schutzschicht-Verfall", "Edit Section": "Abschnitt bearbeiten",
    "Streaks and Stains": "Schlieren und Flecken", "Subdivide Facade": "Fassade unterteilen",
    "Subdivide Grid": "Raster unterteilen", "Subdivide Scope": "Scope unterteilen",
    "Refresh Symbol Table": "Symboltabelle aktualisieren", "Pick Symbols": "Symbole wählen",
    "Edit Row": "Zeile bearbeiten", "Add Suggested Aging": "Vorgeschlagene Alterung hinzufügen",
    "Transfer Support": "Stütze übertragen", "Add Weak Point": "Schwachstelle hinzufügen",
    "Place Weak Points": "Schwachstellen setzen", "Click Surface": "Oberfläche klicken",
    "At 3D Cursor": "Am 3D-Cursor", "Store Painted Damage": "Gemalten Schaden speichern",
    "Bake District": "Stadtviertel backen", "Show Building": "Gebäude zeigen", "Hide Building": "Gebäude ausblenden",
}

MESSAGES: dict[str, dict[tuple[str, str], str]] = {
    "de_DE": {**{(PANEL_CONTEXT, k): v for k, v in _GERMAN_PANELS.items()},
              **{(OPERATOR_CONTEXT, k): v for k, v in _GERMAN_OPERATORS.items()}},
}
"""``{locale: {(context, English text): translation}}`` as ``bpy.app.translations.register`` takes it."""

_KEY = __name__  # the add-on's module path: one registration per loaded copy of the extension


def register() -> None:
    """Register :data:`MESSAGES` (a registration left by an earlier load of this module is replaced)."""
    bpy.app.translations.unregister(_KEY)
    bpy.app.translations.register(_KEY, MESSAGES)


def unregister() -> None:
    """Take :data:`MESSAGES` back."""
    bpy.app.translations.unregister(_KEY)
