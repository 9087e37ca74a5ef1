"""One module per `ltmem` subcommand (see ltmem.cli)."""
