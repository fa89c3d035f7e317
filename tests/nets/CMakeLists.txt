# tests for src/nets
