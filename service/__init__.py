"""The HTTP front end: validation, the job store (the source of truth), auth and limits."""
