"""Generated numeric code; see ballplate_cli.model.codegen."""
