"""The commands of ``python -m core`` (see core/__main__.py): ``build`` and ``simulate``, and the plots
``simulate --plot`` writes."""
