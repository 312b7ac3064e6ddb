"""One module per ``uavplan`` command, each with ``run(args) -> exit code``; :mod:`uavplan.app.cli`
parses the arguments and imports the command's module when it runs."""
