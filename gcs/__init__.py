"""gcs: a ground-control bridge that flies a UAV fleet over a moving flood with a USV as its base."""

import os as _os

__version__ = "0.1.0"

# Recordings are written without rerun's footer and given it at the end (gcs.recording.add_footer),
# so rerun's warning that a footer-less file reads slowly is not news. rerun reads RUST_LOG once,
# when it is first imported, so this must come before that; a RUST_LOG of the user's wins.
_os.environ.setdefault("RUST_LOG", "warn,re_log_encoding::rrd::file_sink=error")
