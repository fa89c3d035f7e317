# tests for src/features
