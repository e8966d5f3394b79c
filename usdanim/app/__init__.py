"""The application layer: what each command does end to end.

Conversion (:mod:`~usdanim.app.convert`), the cut-out of one picture
(:mod:`~usdanim.app.cutout`), the fit of one picture and its refit
(:mod:`~usdanim.app.fit_run`), the fit of a folder (:mod:`~usdanim.app.fit_batch`),
animate (:mod:`~usdanim.app.animate`) and the demo (:mod:`~usdanim.app.demo`).
It calls the numerical core and the USD edge (``usdanim/usd/``); nothing below
imports it. The layers are in ``docs/DESIGN.md`` ("Layers").
"""
