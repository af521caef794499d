"""The shared vocabulary of coopgrasp: records, errors, the History buffer, command kinds and the
Protocol of every component kind. It imports nothing else of the package (an import-linter
contract), so every layer above may use it and none of it can grow a cycle."""
