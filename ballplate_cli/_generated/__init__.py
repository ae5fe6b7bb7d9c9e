"""Generated numeric code; see ballplate_cli.codegen."""
