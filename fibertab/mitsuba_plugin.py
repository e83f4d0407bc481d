"""The import name of the Mitsuba plugin that the README shows (``import fibertab.mitsuba_plugin;
fibertab.mitsuba_plugin.register()``): this module is :mod:`fibertab.loaders.mitsuba_plugin` itself,
under a second name, not a copy."""

import sys

from fibertab.loaders import mitsuba_plugin

sys.modules[__name__] = mitsuba_plugin
