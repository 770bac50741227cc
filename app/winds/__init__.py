"""The day's inputs: wind and atmosphere profiles from soundings, CSV files and gridded forecasts.

``import_file(path, ImportOptions(...)).to_dict()`` gives the spec's ``wind`` and ``atmosphere``
objects and their provenance; `WindImportError` names the file, the line or variable and what was
expected. Heavy readers (xarray, cfgrib) are imported only when a grid is read.
"""

from app.winds.errors import WindImportError
from app.winds.importer import FORMATS, WindImport, detect_format, import_bytes, import_file
from app.winds.options import ImportOptions

__all__ = ["FORMATS", "ImportOptions", "WindImport", "WindImportError", "detect_format", "import_bytes", "import_file"]
