"""The ``fibertab`` command line (installed as the ``fibertab`` script)."""
