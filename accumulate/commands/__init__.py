"""The method side's sub-commands of ``radsim`` (``radsim/cli.py`` lists them): one module each,
with ``add_arguments(parser)`` and ``run(args) -> int``; the module docstring is the command's
description. The work itself lives in the library (:mod:`accumulate.evaluation`,
:mod:`accumulate.export`, :mod:`accumulate.reporting`)."""
