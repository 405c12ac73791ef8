"""The experiments: one module per reproduction or benchmark, importable from an installed wheel.

``scripts/<name>.py`` in a source checkout is a one-line shim that runs the module of the same name.
"""


def run_main(module, argv=None) -> dict:
    """The ``main`` of a reproduction module with ``parse_args``, ``run``, ``make_figures``,
    ``write_files`` and ``headline``: parse, run, write the figures and files, print the headline;
    returns ``result.headline`` with ``files``: {name: path}."""
    cfg = module.parse_args(argv)
    result = module.run(cfg)
    files = {**module.make_figures(result, cfg.out), **module.write_files(result, cfg.out)}
    print(module.headline(result.headline))
    print(f"files in {cfg.out}/")
    return {**result.headline, "files": {k: str(v) for k, v in files.items()}}
