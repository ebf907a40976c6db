"""The viser dashboard of the juggler: GUI generated from the parameter tree, 3D view, plots.

from webapp import serve
serve(params, host="127.0.0.1", port=8080)   # blocks until Ctrl-C
"""

from .app import Dashboard as Dashboard
from .app import serve as serve
