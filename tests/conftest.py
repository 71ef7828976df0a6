import os
import tempfile

# Keep matplotlib's cache and config out of the home folder.
os.environ.setdefault("MPLCONFIGDIR", tempfile.mkdtemp(prefix="sdreapf-mpl-"))
os.environ.setdefault("MPLBACKEND", "Agg")
