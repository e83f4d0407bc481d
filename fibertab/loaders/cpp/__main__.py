"""``python -m fibertab.loaders.cpp``: print the folder of the C++ header, for ``-I``."""

from fibertab.loaders.cpp import include_dir

print(include_dir())
