"""The command line, `runout` (cli.py; the service verbs in cli_service.py, the shared exit
statuses and printing in cli_common.py, progress lines in cli_progress.py): the top layer.
It may call into everything below it (the runout core, service/, worker/); nothing below
imports it (tests/test_layout.py). The HTTP client, runout.client, is core: it needs only the
contract (api_schemas) and httpx."""
