"""colada pipeline stages: convert, train, evaluate, deploy, skill library, CLI."""
