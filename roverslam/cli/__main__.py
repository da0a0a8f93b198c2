"""``python -m roverslam.cli``: the ``roverslam`` command."""

from roverslam.cli import main

main()
