"""The product glue over the engine: pipeline, result files, studies, job driver, client, CLI."""
