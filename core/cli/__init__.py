"""The commands of ``python -m core`` (see core/__main__.py): ``build``, ``simulate`` and ``district``
(the buildings of a city model on Dask), and the plots
``simulate --plot`` writes."""
