import os
import signal
import tempfile

# Keep matplotlib's cache and config out of the home folder.
os.environ.setdefault("MPLCONFIGDIR", tempfile.mkdtemp(prefix="sdreapf-mpl-"))
os.environ.setdefault("MPLBACKEND", "Agg")

# A shell that starts pytest in the background (`cmd &`, no job control) leaves SIGINT ignored, and
# child processes inherit an ignored signal: the interrupt tests, which send SIGINT to real
# `sdreapf` processes, would wait for a run that never stops. A handled signal is reset to the
# default in a child, so handle it here.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
