"""What the user sees and edits: ``Object.procage`` and the properties generated from the node schemas, the panel
hooks, the Add Node menus and the sidebar panels."""
