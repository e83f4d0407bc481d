"""The table files: OpenEXR reading and writing (:mod:`fibertab.io.exrio`, the one module that
imports OpenEXR, on first use) and their JSON self-description (:mod:`fibertab.io.schema`, the
keys and checks of docs/FORMAT.md)."""
