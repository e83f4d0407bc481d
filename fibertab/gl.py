"""The import name of the GLSL loader that the README shows (``import fibertab.gl``;
``fibertab.gl.upload(ctx, table)``): this module is :mod:`fibertab.loaders.gl` itself, under a
second name, not a copy. Importing it loads no moderngl (that happens on the first upload)."""

import sys

from fibertab.loaders import gl

sys.modules[__name__] = gl
