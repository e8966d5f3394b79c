"""One module per subcommand.

Each module defines ``NAME``, ``HELP`` (one line), ``EXAMPLES`` (shown in
``--help``), ``add_arguments(parser)`` and ``run(args) -> int``. Heavy imports
(pxr, cv2, scipy) stay inside ``run`` so that ``usdanim --help`` is fast.
"""
