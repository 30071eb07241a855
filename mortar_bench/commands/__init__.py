"""The command-line layer, one module per command group; ``mortar_bench.cli`` assembles them."""
