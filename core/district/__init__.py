"""A whole city model aged building by building (``python -m core district``).

``plan`` reads the CityJSON file once (the buildings, their footprints and their neighbours within a radius),
``job`` ages one building with its neighbours as rain occluders into its own frame cache (numpy and the
standard library only: it runs the same in a Dask worker and in this process), ``summary`` tells complete
buildings from partial ones and adds the buildings' statistics up, and ``cluster`` is the one module that
imports Dask: it runs the jobs on a ``LocalCluster`` or on an existing scheduler. Nothing here is imported by
``core`` itself: only the district command imports this package.
"""
