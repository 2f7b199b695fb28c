"""The writer process's pure helpers (companion/flightlog/writer_process.py), in-process. The
rest of the module runs only in the forked writer process, where an in-process test (and
mutmut's per-test tracing) does not reach it; the end-to-end writer tests
(test_flightlog_writer.py, test_flightlog_crash.py) check it through the files it writes."""
import math

import pytest

from companion.flightlog.writer_process import _media, _t_ns


@pytest.mark.parametrize("name, media", [
    ("config.yaml", "application/yaml"), ("A.YML", "application/yaml"), ("net.json", "application/json"),
    ("notes.txt", "text/plain"), ("trace.CSV", "text/csv"), ("model.bin", "application/octet-stream"),
    ("noext", "application/octet-stream")])
def test_attachment_media_type_by_extension(name, media):
    assert _media(name) == media


def test_log_time_in_ns():
    assert _t_ns(1.5) == 1_500_000_000 and _t_ns(2) == 2_000_000_000
    assert _t_ns(1e-9 * 0.6) == 1 and _t_ns(-0.25) == 0                 # rounded; never negative
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="non-finite time"):
            _t_ns(bad)
