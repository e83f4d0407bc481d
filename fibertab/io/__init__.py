"""Files: the table files' OpenEXR reading and writing (:mod:`fibertab.io.exrio`) and their JSON
self-description (:mod:`fibertab.io.schema`, the keys and checks of docs/FORMAT.md); the figures'
image files, PNG and linear RGB OpenEXR (:mod:`fibertab.io.image`). OpenEXR and Pillow load on
first use."""
