"""usdanim.logtag: a batch item's name on its log lines, the shared records untouched."""

import io
import logging

from usdanim.logtag import tagged_log


def test_tag_is_written_but_records_are_not_changed():
    logger = logging.getLogger("usdanim.test_logtag")
    stream = io.StringIO()
    handler = logging.StreamHandler(stream)
    formatter = logging.Formatter("usdanim: %(levelname)s: %(message)s")
    handler.setFormatter(formatter)
    seen: list[logging.LogRecord] = []

    class Keep(logging.Handler):  # another consumer of the same records (like caplog)
        def emit(self, record: logging.LogRecord) -> None:
            seen.append(record)

    root = logging.getLogger("usdanim")
    keep = Keep()
    saved = root.handlers[:], root.level, root.propagate
    root.handlers[:] = [handler, keep]
    root.setLevel(logging.INFO)
    try:
        with tagged_log("ad_char1"):
            logger.warning("ratio %.2f clamped", 1.5)
        logger.warning("after")
    finally:
        root.handlers[:], root.level, root.propagate = saved
    assert stream.getvalue().splitlines() == [
        "usdanim: WARNING: ad_char1: ratio 1.50 clamped",
        "usdanim: WARNING: after",
    ]
    assert [(r.msg, r.args, r.getMessage()) for r in seen] == [
        ("ratio %.2f clamped", (1.5,), "ratio 1.50 clamped"),
        ("after", (), "after"),
    ]
    assert handler.formatter is formatter  # restored
    assert keep.formatter is None
